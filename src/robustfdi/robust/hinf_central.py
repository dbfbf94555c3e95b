"""The central (Q = 0) H-infinity controller from the Riccati solutions at one gamma
(Zhou, Doyle & Glover 1996, section 17.1, general D11), in the coordinates of the
normalized plant (:mod:`robustfdi.robust.hinf_normalization`).
"""

from __future__ import annotations

from robustfdi.robust.hinf_lapack import identity_minus, solve
from robustfdi.robust.hinf_normalization import NormalizedPlant

__all__ = ["central_controller"]


def central_controller(p: NormalizedPlant, gamma, X, Y, R, Rt, _rho):
    """Central (Q = 0) controller of the normalized plant (ZDG section 17.1, general D11).

    With F = -R^-1 (D1.' C1 + B' X), L = -(B1 D.1' + Y C') Rt^-1 partitioned as in
    ZDG (F11, F12, F2 by the rows of [w; u]; L11, L12, L2 by the columns of [z; y]),
    Z = (I - Y X / gamma^2)^-1 and
    DK = -D1121 D1111' (gamma^2 I - D1111 D1111')^-1 D1112 - D1122,
    the controller is
    BK = -Z L2 + Z (B2 + L12) DK,  CK = F2 - DK (C2 + F12),  AK = A + B F - BK (C2 + F12).
    The factors D^12, D^21 of ZDG's parametrization cancel out of the central controller.
    """
    p1, m1 = p.D11.shape
    m2, p2 = p.B2.shape[1], p.C2.shape[0]
    F = -solve(R, p.D1_.T @ p.C1 + p.B.T @ X)
    L = -solve(Rt.T, (p.B1 @ p.D_1.T + Y @ p.C.T).T).T
    F12, F2 = F[m1 - p2:m1], F[m1:]
    L12, L2 = L[:, p1 - m2:p1], L[:, p1:]
    D1111 = p.D11[:p1 - m2, :m1 - p2]
    D1112 = p.D11[:p1 - m2, m1 - p2:]
    D1121 = p.D11[p1 - m2:, :m1 - p2]
    D1122 = p.D11[p1 - m2:, m1 - p2:]
    gram = identity_minus(D1111 @ D1111.T, gamma**2)      # gamma^2 I - D1111 D1111'
    DK = -D1121 @ D1111.T @ solve(gram, D1112) - D1122 if gram.size else -D1122
    n = p.A.shape[0]
    Z_inv = identity_minus((Y @ X) / gamma**2)
    BK = solve(Z_inv, -L2 + (p.B2 + L12) @ DK)
    CK = F2 - DK @ (p.C2 + F12)
    AK = p.A + p.B @ F - BK @ (p.C2 + F12)
    return AK, BK, CK, DK
