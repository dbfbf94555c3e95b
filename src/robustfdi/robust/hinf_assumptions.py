"""The generalized plant as :func:`robustfdi.robust.hinf.hinfsyn` takes it: partition and
standing assumptions.

:func:`partition_plant` splits ``P`` into the blocks of

    P = [A  | B1  B2 ]      inputs [w; u] (u: the last ``ncon``),
        [C1 | D11 D12]      outputs [z; y] (y: the last ``nmeas``),
        [C2 | D21 D22]

and :func:`check_assumptions` raises the named error of :mod:`robustfdi.errors` for
the first violated standing assumption of the H-infinity problem (Zhou, Doyle &
Glover 1996, "Robust and Optimal Control", section 17.1): (A, B2) stabilizable,
(C2, A) detectable, D12 full column rank, D21 full row rank, and the two
j-omega-axis rank conditions.
"""

from __future__ import annotations

import control
import numpy as np

from robustfdi.errors import DetectabilityError, InputError, RankConditionError, StabilizabilityError
from robustfdi.robust.hinf_lapack import all_finite, eigvals, frobenius_bound, singular_values, svd

__all__ = ["partition_plant", "check_assumptions"]


def partition_plant(P, nmeas, ncon):
    if not isinstance(P, control.StateSpace):
        raise InputError(f"P must be a control.StateSpace, got {type(P).__name__}")
    if P.dt not in (None, 0):
        raise InputError(f"hinfsyn designs continuous-time controllers; P has dt = {P.dt}")
    A, B, C, D = (np.asarray(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    if not all(all_finite(M) for M in (A, B, C, D)):
        raise InputError("P has non-finite entries")
    nw, nz = B.shape[1] - ncon, C.shape[0] - nmeas
    if not (0 < ncon <= B.shape[1] and 0 < nmeas <= C.shape[0]):
        raise InputError(f"ncon={ncon}, nmeas={nmeas} do not fit P with {B.shape[1]} inputs "
                         f"and {C.shape[0]} outputs")
    if A.shape[0] == 0:
        raise InputError("P has no states; a static problem is not handled by hinfsyn")
    return (A, B[:, :nw], B[:, nw:], C[:nz], C[nz:],
            D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:])


def _format_mode(lam: complex) -> str:
    if abs(lam.imag) > 0:
        return f"{lam.real:+.4g}\u00b1{abs(lam.imag):.4g}j"
    return f"{lam.real:+.4g}"


def _uncontrollable_modes(A, B, eigenvalues, rank_tol):
    """Eigenvalues in ``eigenvalues`` at which [A - lambda I, B] loses row rank (PBH test)."""
    if not eigenvalues:
        return []
    n = A.shape[0]
    AB = np.concatenate((A, B), axis=1)
    # ||[A, B]||_2 <= ||[A, B]||_F: a pencil whose smallest singular value clears
    # rank_tol max(1, ||[A, B]||_F) is controllable at lambda whatever the 2-norm, which
    # is then only computed (numpy's SVD without vectors) for a pencil below that bound
    frobenius_scale = max(1.0, frobenius_bound(AB, 0.0))
    scale = None
    uncontrollable = []
    for lam in eigenvalues:
        pencil = AB.astype(complex) if lam.imag else AB.copy()   # a real mode's pencil in real arithmetic
        # the diagonal of the A part, as a strided view of the fresh (C-ordered) copy
        pencil.reshape(-1)[:n * (n + B.shape[1] + 1):n + B.shape[1] + 1] -= lam if lam.imag else lam.real
        smallest = singular_values(pencil)[-1]
        if smallest > rank_tol * frobenius_scale:
            continue
        if scale is None:
            scale = max(1.0, float(singular_values(AB)[0]))
        if smallest <= rank_tol * scale:
            uncontrollable.append(lam)
    return uncontrollable


def _unstable(eigenvalues, axis_tol):
    """The eigenvalues (numpy scalars, in order) with Re lambda >= -axis_tol max(1, |lambda|)."""
    return list(eigenvalues[eigenvalues.real >= -axis_tol * np.maximum(1.0, np.abs(eigenvalues))])


def _on_axis(eigenvalues, axis_tol):
    """The eigenvalues (numpy scalars, in order) with |Re lambda| <= axis_tol max(1, |lambda|)."""
    return list(eigenvalues[np.abs(eigenvalues.real) <= axis_tol * np.maximum(1.0, np.abs(eigenvalues))])


def check_assumptions(A, B1, B2, C1, C2, D11, D12, D21, rank_tol, axis_tol):
    """Raise the named error of the first violated standing assumption (ZDG section 17.1);
    return the SVDs ``(U, s, Vt)`` of D12 and of D21 it computed (for
    :func:`robustfdi.robust.hinf_normalization.normalize`)."""
    eig_A = eigvals(A)
    unstable = _unstable(eig_A, axis_tol)
    for lam in _uncontrollable_modes(A, B2, unstable, rank_tol):
        raise StabilizabilityError(f"(A, B2) is not stabilizable: mode {_format_mode(lam)} is uncontrollable")
    for lam in _uncontrollable_modes(A.T, C2.T, unstable, rank_tol):
        raise DetectabilityError(f"(C2, A) is not detectable: mode {_format_mode(lam)} is unobservable")
    D = np.zeros((D11.shape[0] + D21.shape[0], D11.shape[1] + D12.shape[1]))
    D[:D11.shape[0], :D11.shape[1]], D[:D11.shape[0], D11.shape[1]:], D[D11.shape[0]:, :D11.shape[1]] = D11, D12, D21
    # the rank tests against rank_tol d_scale, d_scale = max(1, ||D||_2): a smallest singular
    # value above rank_tol max(1, frobenius_bound(D)) passes whatever ||D||_2, which is then
    # only computed (its SVD) for a value below that bound
    d_bound = max(1.0, frobenius_bound(D))
    d_scale = []

    def below_scale(smallest):
        if smallest > rank_tol * d_bound:
            return False
        if not d_scale:
            d_scale.append(max(1.0, float(singular_values(D)[0])))
        return smallest <= rank_tol * d_scale[0]

    U12, s12, V12t = svd(D12)
    if D12.shape[0] < D12.shape[1] or (s12.size and below_scale(s12[-1])):
        raise RankConditionError(
            f"D12 ({D12.shape[0]}x{D12.shape[1]}) does not have full column rank: "
            f"smallest singular value {s12[-1] if s12.size else 0.0:.3g}")
    U21, s21, V21 = svd(D21)
    if D21.shape[1] < D21.shape[0] or (s21.size and below_scale(s21[-1])):
        raise RankConditionError(
            f"D21 ({D21.shape[0]}x{D21.shape[1]}) does not have full row rank: "
            f"smallest singular value {s21[-1] if s21.size else 0.0:.3g}")
    # [A - jwI, B2; C1, D12] loses column rank exactly at the eigenvalues of
    # A - B2 D12^+ C1 that are unobservable through D12perp^T C1 (D12^+ the
    # pseudo-inverse, D12perp an orthonormal basis of the complement of range D12).
    # D12^+ = V12 S12^-1 U12[:, :m2]' and D21^+ = V21[:p2]' S21^-1 U21' (full rank, checked above)
    m2, p2 = D12.shape[1], D21.shape[0]
    # (the output and input matrices of the two PBH tests are formed only for modes on the axis)
    A_z = A - B2 @ (V12t.T @ ((U12[:, :m2].T @ C1) / s12[:, None]))
    modes = _on_axis(eigvals(A_z), axis_tol)
    for lam in _uncontrollable_modes(A_z.T, (U12[:, m2:].T @ C1).T, modes, rank_tol) if modes else ():
        raise RankConditionError(
            f"[A - jwI, B2; C1, D12] loses column rank at w = {abs(lam.imag):.6g} rad/s "
            f"(invariant zero {_format_mode(lam)} on the imaginary axis)")
    A_y = A - ((B1 @ V21[:p2].T) / s21[None, :]) @ U21.T @ C2
    modes = _on_axis(eigvals(A_y), axis_tol)
    for lam in _uncontrollable_modes(A_y, B1 @ V21[p2:].T, modes, rank_tol) if modes else ():
        raise RankConditionError(
            f"[A - jwI, B1; C2, D21] loses row rank at w = {abs(lam.imag):.6g} rad/s "
            f"(invariant zero {_format_mode(lam)} on the imaginary axis)")
    return (U12, s12, V12t), (U21, s21, V21)
