"""Normalization of the generalized plant for the H-infinity formulas, and its inverse.

Zhou, Doyle & Glover 1996, section 17.2 (the loop-shifting of Safonov, Limebeer &
Chiang 1989): orthogonal changes of w and z and invertible changes of u and y
bring D12 to [0; I] and D21 to [0, I] (:func:`normalize`); D22 is set aside and
restored on the controller by ``K = K0 (I + D22 K0)^-1`` (:func:`restore_controller`).
The normalized plant is then balanced by a diagonal state similarity (SLICOT
TB01ID, :func:`balance`), so that the gamma tests see the same problem whatever the
realization of P.  :func:`parrott_bound` is the D11 lower bound of every feasible gamma.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from slycot import tb01id

from robustfdi.errors import VerificationError
from robustfdi.robust.hinf_lapack import condition_number, identity_minus, identity_plus, singular_values, solve, svd

__all__ = ["NormalizedPlant", "normalize", "balance", "parrott_bound", "restore_controller"]


@dataclass(frozen=True)
class NormalizedPlant:
    """The plant with D12 = [0; I], D21 = [0, I], D22 set aside (ZDG section 17.2).

    Original signals: w = Tw w~, z~ = Tz^T z, u = Tu u~, y~ = Ty y.
    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D22: np.ndarray
    Tu: np.ndarray
    Ty: np.ndarray
    B: np.ndarray        # [B1 B2]
    C: np.ndarray        # [C1; C2]
    D1_: np.ndarray      # [D11 D12], D12 = [0; I]
    D_1: np.ndarray      # [D11; D21], D21 = [0, I]


def normalize(A, B1, B2, C1, C2, D11, D12, D21, D22, factors=None) -> NormalizedPlant:
    """The plant with D12 = [0; I], D21 = [0, I] (ZDG section 17.2); ``factors``: the SVDs
    ``(U, s, Vt)`` of D12 and D21 (as check_assumptions returns them), computed if None."""
    p1, m2 = D12.shape
    p2, m1 = D21.shape
    if factors is None:
        factors = svd(D12), svd(D21)
    (U12, s12, V12t), (U21, s21, V21t) = factors     # D12 = U12 [S; 0] V12^T, D21 = U21 [S, 0] V21^T
    Tz = np.concatenate((U12[:, m2:], U12[:, :m2]), axis=1)    # z~ = Tz^T z puts the range of D12 last
    Tu = V12t.T / s12                             # u = Tu u~ makes D12 Tu orthonormal
    Tw = np.concatenate((V21t[p2:].T, V21t[:p2].T), axis=1)    # w = Tw w~ puts the row space of D21 last
    Ty = (U21 / s21).T                            # y~ = Ty y
    B1, B2, C1, C2, D11 = B1 @ Tw, B2 @ Tu, Tz.T @ C1, Ty @ C2, Tz.T @ D11 @ Tw
    D12n, D21n = np.zeros((p1, m2)), np.zeros((p2, m1))          # [0; I] and [0, I]
    D12n[np.arange(p1 - m2, p1), np.arange(m2)] = 1.0
    D21n[np.arange(p2), np.arange(m1 - p2, m1)] = 1.0
    return NormalizedPlant(
        A=A, B1=B1, B2=B2, C1=C1, C2=C2, D11=D11, D22=Ty @ D22 @ Tu, Tu=Tu, Ty=Ty,
        B=np.concatenate((B1, B2), axis=1), C=np.concatenate((C1, C2)),
        D1_=np.concatenate((D11, D12n), axis=1), D_1=np.concatenate((D11, D21n)),
    )


def parrott_bound(D11, m2, p2) -> float:
    """max(||[D1111, D1112]||, ||[D1111; D1121]||): no gamma below it is feasible (ZDG 17.1)."""
    p1, m1 = D11.shape
    top, left = D11[: p1 - m2, :], D11[:, : m1 - p2]
    return max(_largest_singular_value(top), _largest_singular_value(left))


def _largest_singular_value(M) -> float:
    """||M||_2 (0 for an empty M); numpy's SVD without vectors costs half of ``norm(M, 2)``."""
    return float(singular_values(M)[0]) if M.size else 0.0


def balance(p: NormalizedPlant) -> NormalizedPlant:
    """The normalized plant in balanced state coordinates x = S x~ (S diagonal, SLICOT
    TB01ID on [A B; C 0]).

    A state similarity changes neither the gamma problem nor F_l(P, K) (only the
    controller's realization) and acts on the Hamiltonians as the symplectic
    diag(S^-1, S), so every acceptance test sees the same problem whatever the
    realization of P.  After the normalization, an opposite scaling of w and z
    (which leaves every closed-loop norm unchanged) is a scalar state scaling, so
    balancing B against C covers it too.  It keeps ||H|| near the size of the
    dynamics, which is what the Hamiltonian and Riccati tolerances are relative to.
    """
    n = p.A.shape[0]
    _, A, B, C, _ = tb01id(n, p.B.shape[1], p.C.shape[0], 0.0, p.A.copy(), p.B.copy(), p.C.copy(), job="A")
    m1, p1 = p.B1.shape[1], p.C1.shape[0]
    return replace(p, A=A, B1=B[:, :m1], B2=B[:, m1:], C1=C[:p1], C2=C[p1:], B=B, C=C)


def restore_controller(p: NormalizedPlant, AK, BK, CK, DK):
    """Undo the normalization: put D22 back (K = K0 (I + D22 K0)^-1), then u = Tu u~, y~ = Ty y."""
    loop = identity_plus(DK @ p.D22)
    if condition_number(loop) > 1e12:       # np.linalg.cond's value
        raise VerificationError("the controller makes the loop with D22 ill posed (I + DK D22 singular)")
    M_C, M_D = solve(loop, CK), solve(loop, DK)      # dgesv: np.linalg.solve's values
    AK = AK - BK @ p.D22 @ M_C
    BK = BK @ identity_minus(p.D22 @ M_D)
    return AK, BK @ p.Ty, p.Tu @ M_C, p.Tu @ M_D @ p.Ty
