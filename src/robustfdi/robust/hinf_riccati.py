"""The stabilizing solution X = Ric(H) of a Hamiltonian matrix, with scale-aware checks.

For ``H = [F G; Q -F']`` the solution of ``X F + F'X + X G X - Q = 0`` with
``F + G X`` stable comes from the stable invariant subspace of an ordered real
Schur form (LAPACK dgees and dtrsen, :func:`_ordered_schur`); it is accepted only if no
eigenvalue is numerically on the imaginary axis (relative to its own magnitude or
by its missing Hamiltonian mirror image, :func:`near_axis_frequency`), the basis
has a graph form, the Riccati residual after Newton refinement is small relative
to the equation's terms and condition, and X >= 0 (Zhou, Doyle & Glover 1996,
section 13.1, dom(Ric)).  Otherwise :class:`RiccatiFailure` names the failed check.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
from scipy.linalg.lapack import dgees as _dgees, dtrsen as _dtrsen

from robustfdi.robust.hinf_lapack import all_finite, eigh, eigvalsh, solve

__all__ = ["RiccatiFailure", "near_axis_frequency", "nearest_mirror_distances", "stabilizing_solution"]

_TINY, _EPS = np.finfo(float).tiny, np.finfo(float).eps      # looked up once: each lookup costs microseconds
# the reductions behind ndarray.min/max/sum, called without the methods' Python wrappers (the
# same ufunc reductions, so the same numbers; a trial makes a dozen on 13-26 entries); boolean
# any/all are counts of True (np.count_nonzero, cheaper than a logical reduction), and the
# extremes of a few finite floats come from Python's min/max over their list (the same number)
_min, _max, _sum = np.minimum.reduce, np.maximum.reduce, np.add.reduce


class RiccatiFailure(Exception):
    """The Hamiltonian has no acceptable stabilizing solution; the message says which check failed."""


def _no_selection(real, imag):
    """The selection callback dgees requires even when it does not sort."""
    return 0


def _ordered_schur(H, name):
    """(Z, eigenvalues, number of stable eigenvalues): the real Schur form H = Z T Z' with
    the eigenvalues of negative real part leading, and T's eigenvalues in that order.

    LAPACK dgees without sorting, then dtrsen on the selection Re lambda < 0: what
    dgees does when given a selection function (``scipy.linalg.schur(sort='lhp')``,
    the same T and Z to the bit), without a Python call per eigenvalue and without
    scipy's workspace query.  As in dgees, the reordering fails when it moves an
    eigenvalue across the axis (rounding on nearly imaginary eigenvalues).
    """
    T, _, real, _, Z, _, info = _dgees(_no_selection, H, compute_v=1, sort_t=0)
    if info:
        raise RiccatiFailure(f"{name}: the QR algorithm did not converge on the Hamiltonian")
    T, Z, real, imag, _, _, _, info = _dtrsen(real < 0.0, T, Z, job="N")
    stable = real < 0.0
    sdim = int(np.count_nonzero(stable))
    if info or np.count_nonzero(stable[:sdim]) != sdim:
        raise RiccatiFailure(f"{name}: Hamiltonian eigenvalues too close to the imaginary axis "
                             "to separate")
    return Z, real + 1j * imag, sdim


def near_axis_frequency(eigenvalues, axis_tol):
    """The smallest |Im lambda| of an eigenvalue of a Hamiltonian matrix that is
    numerically on the imaginary axis, or None.

    The spectrum of a real Hamiltonian matrix is symmetric about the imaginary axis:
    with lambda off the axis, its mirror -conj(lambda) is an eigenvalue too, at
    distance 2 |Re lambda|; an eigenvalue on the axis is its own mirror.  So lambda
    counts as on the axis when |Re lambda| <= axis_tol |lambda| (relative to its own
    magnitude, so that a slow mode at -1e-6 rad/s is as clearly stable as one at -1),
    or when no other computed eigenvalue lies within |Re lambda| of -conj(lambda):
    its real part is then rounding error (an imaginary eigenvalue perturbed off the
    axis has no partner), whatever the eigenvalue's condition number or ||H||.
    Both tests are invariant under a scaling of H and under similarities.
    """
    eigenvalues = np.asarray(eigenvalues, dtype=complex)
    left = eigenvalues.real < 0.0
    ordered = np.concatenate([eigenvalues[left], eigenvalues[~left]])
    return _near_axis_frequency(ordered, np.abs(ordered), np.abs(ordered.real), int(np.count_nonzero(left)),
                                axis_tol)


def _near_axis_frequency(eigenvalues, magnitudes, abs_real, sdim, axis_tol):
    """:func:`near_axis_frequency` of eigenvalues whose first ``sdim`` are exactly those with
    Re < 0, given their magnitudes and |Re|.

    Only the other half-plane can hold a mirror image closer than |Re lambda|: for mu on
    lambda's side |mu + conj(lambda)| >= |Re mu + Re lambda| >= |Re lambda|, and both
    the rounded sum of two reals of one sign and the rounded modulus are monotone, so
    in floating point too such a mu never makes the distance smaller.  So one
    sdim x (2n - sdim) matrix of |mu + conj(lambda)| between the halves gives each
    eigenvalue's nearest mirror candidate, the same numbers (entry by entry, to the bit)
    as the full matrix without its diagonal.
    """
    nearest = np.concatenate(nearest_mirror_distances(eigenvalues[:sdim], eigenvalues[sdim:]))
    on_axis = (abs_real <= axis_tol * magnitudes) | (nearest >= abs_real)
    if not np.count_nonzero(on_axis):
        return None
    return float(np.abs(eigenvalues[on_axis].imag).min())


def nearest_mirror_distances(stable, rest):
    """(for each of ``stable``, for each of ``rest``): the distance from the mirror image
    -conj(lambda) of an eigenvalue of one half-plane to the nearest eigenvalue of the other
    (inf where the other is empty), from one len(rest) x len(stable) matrix of
    |u_i + conj(s_j)| = |s_j + conj(u_i)|.  Only the other half-plane can hold a mirror
    closer than |Re lambda| (see :func:`_near_axis_frequency`)."""
    distance = np.abs(rest[:, None] + stable.conj()[None, :])
    return _min(distance, axis=0, initial=np.inf), _min(distance, axis=1, initial=np.inf)


def _riccati_residual(X, F, G, Q, H_norm=0.0, good_enough=0.0):
    """(relative residual, residual matrix): ||X F + F'X + X G X - Q||_1 relative to
    size = 2 || |X| |F| ||_1 + || |X| |G| |X| ||_1 + ||Q||_1 + ||H||_1 (entrywise absolute
    values: the scale of the rounding errors of the residual's own evaluation, so that
    the measure does not depend on cancellation inside X G X; ||H||_1, the rounding
    level of Q formed with cancellation, keeps a solution that is zero in exact
    arithmetic from being judged by the ratio of two rounding errors).

    size >= ||H||_1 (the last term bounds it from above), so when the residual relative
    to ``H_norm`` = ||H||_1 is already at most ``good_enough``, that upper bound of the
    relative residual is returned without forming size (most trials: 2e-15 against an
    allowed 1e-8 on the paper's plant)."""
    XF = X @ F
    residual = XF + XF.T          # then + X G X - Q in place: the same sums in the same order
    residual += X @ G @ X
    residual -= Q
    residual_norm = _norm1(np.abs(residual))
    if H_norm > 0 and residual_norm <= good_enough * H_norm:
        return residual_norm / H_norm, residual
    absX, absF, absG, absQ = np.abs(X), np.abs(F), np.abs(G), np.abs(Q)
    h_norm = _norm1(absF) + _norm1(absQ), _norm1(absG) + _max(_sum(absF, axis=1))
    size = 2.0 * _norm1(absX @ absF) + _norm1(absX @ absG @ absX) + _norm1(absQ) + max(h_norm)
    return residual_norm / max(size, _TINY), residual


def _norm1(M):
    """||M||_1 (maximum column sum) of an entrywise nonnegative matrix."""
    return float(_max(_sum(M, axis=0))) if M.size else 0.0


def stabilizing_solution(H, name, *, axis_tol, basis_cond_tol, residual_tol, residual_cond_tol, newton_steps,
                         psd_tol, damping=None, eigenvectors=False):
    """(X, (lam, V)): X = Ric(H) = X2 X1^-1 from the stable invariant subspace [X1; X2] of
    H = [F G; Q -F'], with the eigenvalues lam of X (and its eigenvectors V if
    ``eigenvectors``, else None).

    Checks (ZDG section 13.1, dom(Ric)): no eigenvalue of H numerically on the
    imaginary axis (:func:`near_axis_frequency`), exactly n stable eigenvalues,
    ||X|| < 1 / basis_cond_tol (for an orthonormal basis cond(X1) is about
    sqrt(1 + ||X||^2)); the symmetric part of X, after at most ``newton_steps``
    Newton refinements (each a Lyapunov solve), solves the Riccati equation
    X F + F' X + X G X - Q = 0 with a relative residual (:func:`_riccati_residual`)
    <= max(residual_tol, residual_cond_tol eps kappa), where kappa = ||H||_1 /
    (2 min |Re lambda_stable|) estimates the condition of the equation; and
    X >= -psd_tol max(1, ||X||).  All the measures are relative, so a state
    similarity of the plant or a scaling of H does not change the verdict.
    ``damping`` (a list) receives min |Re lambda| / |lambda| over the spectrum of H.
    """
    n = H.shape[0] // 2
    Z, eigenvalues, sdim = _ordered_schur(H, name)
    magnitudes, abs_real = np.abs(eigenvalues), np.abs(eigenvalues.real)
    if damping is not None:
        damping.append(min((abs_real / np.maximum(magnitudes, _TINY)).tolist()))      # finite ratios
    omega = _near_axis_frequency(eigenvalues, magnitudes, abs_real, sdim, axis_tol)
    if omega is not None:
        raise RiccatiFailure(f"{name}: Hamiltonian has an imaginary-axis eigenvalue (w = {omega:.4g} rad/s)")
    if sdim != n:
        raise RiccatiFailure(f"{name}: {sdim} stable eigenvalues instead of {n}")
    X1, X2 = Z[:n, :n], Z[n:, :n]
    try:
        X = solve(X1.T, X2.T).T
    except np.linalg.LinAlgError:
        raise RiccatiFailure(f"{name}: stable subspace has no graph form (X1 singular)") from None
    X = X + X.T
    X *= 0.5                           # the symmetric part, in place
    if not all_finite(X):
        raise RiccatiFailure(f"{name}: stable subspace has no graph form (X1 singular)")
    spectrum = eigh if eigenvectors else eigvalsh
    eig = spectrum(X)                  # ||X||_2 = max |eig| (X symmetric)
    lam = eig[0] if eigenvectors else eig
    if max(abs(lam[0]), abs(lam[-1])) * basis_cond_tol >= 1.0:
        raise RiccatiFailure(f"{name}: stable subspace has no graph form (X1 singular)")
    F, G, Q = H[:n, :n], H[:n, n:], H[n:, :n]
    # The Riccati equation is as ill conditioned as the Lyapunov operator of the closed
    # loop F + G X, whose eigenvalues are the stable ones of H: kappa ~ ||H|| / (2 min |Re|).
    # A weight pole at -1e-6 beside dynamics at 1e2 gives kappa ~ 1e8, and no double-
    # precision X has a relative residual below about eps kappa.
    H_norm = _norm1(np.abs(H))
    kappa = H_norm / max(-2.0 * max(eigenvalues.real[:n].tolist()), _TINY)      # finite (dgees')
    allowed = max(residual_tol, residual_cond_tol * _EPS * kappa)
    relative, residual = _riccati_residual(X, F, G, Q, H_norm, allowed)
    for _ in range(newton_steps):
        if relative <= allowed:
            break
        # Newton (Kleinman) refinement: (F + G X)' dX + dX (F + G X) = -residual
        step = la.solve_continuous_lyapunov((F + G @ X).T, -residual)
        X = X + 0.5 * (step + step.T)
        relative, residual = _riccati_residual(X, F, G, Q, H_norm, allowed)
        eig = spectrum(X)
        lam = eig[0] if eigenvectors else eig
    if not relative <= allowed:
        raise RiccatiFailure(f"{name}: Riccati residual {relative:.2g} (relative) exceeds {allowed:.2g}")
    # An X that is zero in exact arithmetic (no disturbance reaches an unstable mode)
    # comes out as rounding noise of either sign.  X = X2 X1^-1 from an orthonormal
    # basis of the balanced Hamiltonian carries absolute errors of about eps: floor 1.
    if lam[0] < -psd_tol * max(1.0, abs(lam[0]), abs(lam[-1])):
        raise RiccatiFailure(f"{name}: solution is not positive semidefinite (eigenvalue {lam[0]:.3g})")
    return X, (lam, eig[1] if eigenvectors else None)
