"""Frequency responses, the H-infinity norm and the lower LFT of state-space systems.

* :func:`freqresp` (from :mod:`robustfdi.robust.frequency_response`, re-exported
  here) evaluates ``G(jw) = C (jwI - A)^-1 B + D`` at many frequencies.
* :func:`hinf_norm` is the Hamiltonian imaginary-axis-eigenvalue method of
  Boyd, Balakrishnan & Kabamba (1989) in the quadratically convergent form of
  Bruinsma & Steinbuch (1990), "A fast algorithm to compute the H-infinity norm
  of a transfer function matrix", Systems & Control Letters 14.  It shares no
  code with :mod:`robustfdi.robust.hinf` (beyond the LAPACK call for eigenvalues of
  :mod:`robustfdi.robust.hinf_lapack`), so it can certify that module's results.
* :func:`lft_lower` forms the closed loop ``F_l(P, K)`` with ``u = K y``
  (positive feedback, the paper's eq. 13).

These functions are used across the package (synthesis, mu analysis, detection
filters), so they take and return :class:`control.StateSpace` objects.
"""

from __future__ import annotations

import math

import control
import numpy as np

from robustfdi.errors import ConvergenceError, InputError
from robustfdi.robust.hinf_lapack import (complex_solve, condition_exceeds, condition_number, eigvals, exceeds_norm,
                                         identity_minus, singular_values, solve)
from robustfdi.robust.hinf_riccati import nearest_mirror_distances
from robustfdi.robust.frequency_response import (  # noqa: F401  (freqresp: re-exported)
    balanced_realization as _balanced,
    estimated_response,
    freqresp,
    is_discrete,
    modal_form,
    state_space_arrays as _matrices,
    strictly_proper_response,
)
# the modal evaluation under its former name, for tests/robust/test_norms.py
from robustfdi.robust.frequency_response import _transfer_modal  # noqa: F401

__all__ = ["freqresp", "hinf_norm", "linf_norm", "cross_checked_hinf_norm", "cross_checked_hinf_norms", "lft_lower",
           "lft_lower_response"]


def _lu_responses(A, B, C, D, w) -> np.ndarray:
    """D + C (jw I - A)^-1 B at each w by LU solves, shape (len(w), ny, nu)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return D + strictly_proper_response(A, B, C, 1j * np.asarray(w, dtype=float), "lu", 0.0)


def _max_singular_values(A, B, C, D, w, few=4) -> np.ndarray:
    """sigma_max(D + C (jw I - A)^-1 B) at each w, by LU solves (up to ``few`` points, one
    SVD call each: numpy's batched values without its overhead)."""
    G = _lu_responses(A, B, C, D, w)
    if G.shape[0] <= few:
        return _largest_singular_values(G)
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def _largest_singular_values(G) -> np.ndarray:
    """sigma_max of each matrix of the stack G, one LAPACK call each (np.linalg.svd's values)."""
    return np.array([singular_values(M)[0] for M in G]) if G.size else np.zeros(G.shape[0])


def _starting_frequencies(poles: np.ndarray) -> np.ndarray:
    """Test frequencies for the initial lower bound (Bruinsma & Steinbuch, step 1).

    The pole with the largest |Im / (Re |p|)| (the most lightly damped one) gives
    the classical candidate |p|; a coarse logarithmic grid spanning the pole
    magnitudes guards against a poor first guess at negligible cost.
    """
    candidates = [0.0]
    magnitudes = np.abs(poles)
    if poles.size:
        complex_poles = poles[np.abs(poles.imag) > 0]
        if complex_poles.size:
            damping_ratio = np.abs(complex_poles.imag / (complex_poles.real * np.abs(complex_poles)))
            candidates.append(float(np.abs(complex_poles[np.argmax(damping_ratio)])))
        else:
            candidates.append(float(np.min(magnitudes)))
        positive = magnitudes[magnitudes > 0]
        if positive.size:
            lo, hi = np.log10(positive.min()) - 1, np.log10(positive.max()) + 1
            candidates.extend(np.logspace(lo, hi, 30))
        candidates.extend(np.abs(poles.imag))
    return np.unique(np.asarray(candidates, dtype=float))


def _hamiltonian_eigenvalues(A, B, C, D, gamma):
    """Eigenvalues of the Hamiltonian of :func:`_imaginary_axis_frequencies` at gamma."""
    n, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    # D'D - gamma^2 I and D D' - gamma^2 I by a diagonal update in place (the same numbers:
    # the identity's zeros subtract 0 off the diagonal)
    R, S = D.T @ D, D @ D.T
    R.flat[::nu + 1] -= gamma**2
    S.flat[::ny + 1] -= gamma**2
    Rinv_DtC_Bt = solve(R, np.concatenate((D.T @ C, B.T), axis=1))     # [R^-1 D'C, R^-1 B'] (dgesv: numpy's values)
    F = A - B @ Rinv_DtC_Bt[:, :n]
    # assembled in place: np.block costs a sizeable part of the eigenvalues at n = 26
    H = np.empty((2 * n, 2 * n))
    H[:n, :n], H[:n, n:] = F, -gamma * B @ Rinv_DtC_Bt[:, n:]
    H[n:, :n], H[n:, n:] = gamma * C.T @ solve(S, C), -F.T
    # LAPACK dgeev as np.linalg.eigvals calls it (the same values), without numpy's
    # wrapper, which costs a fifth of the eigenvalues at n = 26
    return eigvals(H)


def _imaginary_axis_frequencies(A, B, C, D, gamma, axis_tol, spectrum=None):
    """Nonnegative frequencies w where some singular value of G(jw) equals gamma.

    They are the imaginary eigenvalues of the Hamiltonian matrix (Boyd et al. 1989)
        H = [[A - B R^-1 D^T C,      -gamma B R^-1 B^T            ],
             [gamma C^T S^-1 C,      -(A - B R^-1 D^T C)^T         ]]
    with R = D^T D - gamma^2 I, S = D D^T - gamma^2 I (both negative definite for
    gamma > sigma_max(D)).

    An imaginary eigenvalue of a Hamiltonian matrix can be very ill conditioned
    (we met real parts of 1e-3 at |lambda| = 2 on a closed loop with peak 4.5e5), so
    two tests are combined: the real part is below ``axis_tol`` relative to
    max(1, |lambda|), or the mirror image -conj(lambda), which the spectrum of a
    Hamiltonian matrix contains for every eigenvalue off the axis, is missing (no
    other eigenvalue is closer to it than |Re lambda|).  A spurious candidate only
    refines the partition of the frequency axis and cannot make the result wrong.
    ``spectrum`` (a list) receives the Hamiltonian's eigenvalues.
    """
    eig = _hamiltonian_eigenvalues(A, B, C, D, gamma)
    if spectrum is not None:
        spectrum.append(eig)
    return _axis_crossings(eig, axis_tol)


def _axis_crossings(eig, axis_tol):
    """|Im lambda| (sorted, unique) of the eigenvalues of a Hamiltonian spectrum that
    :func:`_imaginary_axis_frequencies` counts as on the axis."""
    on_axis = np.abs(eig.real) <= axis_tol * np.maximum(1.0, np.abs(eig))
    if not np.count_nonzero(on_axis) and _mirrors_found(eig):
        return np.zeros(0)
    distance = np.abs(eig[None, :] + eig.conj()[:, None])    # |lambda_j - (-conj(lambda_i))|
    np.fill_diagonal(distance, np.inf)
    candidates = on_axis | (distance.min(axis=1) > np.abs(eig.real))      # or the mirror is missing
    if not np.logical_or.reduce(candidates):
        return np.zeros(0)          # np.unique's value on no candidate, without its cost
    return np.unique(np.abs(eig[candidates].imag))


def _mirrors_found(eig) -> bool:
    """Whether every eigenvalue (none with Re = 0) has, in the other half-plane, an eigenvalue
    closer than |Re lambda| to its mirror image -conj(lambda).

    The nearest mirror candidate over the other half-plane only is at least the nearest over
    all other eigenvalues, so where this holds no eigenvalue is a candidate of
    :func:`_imaginary_axis_frequencies` by a missing mirror (the same verdict as its full
    matrix, from a quarter of it); where it fails the full matrix decides."""
    left = eig.real < 0.0
    stable, rest = eig[left], eig[~left]
    if stable.size == 0 or rest.size == 0:
        return False
    to_stable, to_rest = nearest_mirror_distances(stable, rest)
    return (np.count_nonzero(to_stable < np.abs(stable.real)) == stable.size
            and np.count_nonzero(to_rest < np.abs(rest.real)) == rest.size)


def linf_norm(sys, *, rtol: float = 1e-8, axis_tol: float = 1e-7, max_iter: int = 100,
              screen_tol: float = 1e-6):
    """L-infinity norm sup_w sigma_max(G(jw)) of a continuous-time system.

    Returns ``(peak, frequency_rad_s)``: ``peak = sigma_max(G(j frequency))`` is a
    value actually attained, and the true supremum lies in
    ``[peak, peak (1 + 2 rtol)]``.  ``frequency`` is ``inf`` when the peak is the
    feedthrough ``sigma_max(D)``.  Poles on the imaginary axis (real part below
    ``axis_tol`` relative to max(1, |p|)) give ``(inf, |Im p|)``.

    Algorithm: Bruinsma & Steinbuch (1990).  A lower bound ``gamma_lb`` from test
    frequencies; then repeatedly the imaginary-axis eigenvalues of the Hamiltonian
    at ``gamma = (1 + 2 rtol) gamma_lb`` mark the frequency intervals where
    sigma_max exceeds gamma, and the midpoints of those intervals raise the lower
    bound.  When no imaginary eigenvalue remains, ``gamma`` is an upper bound.
    The system is balanced first, the sigma_max values come from LU solves
    (``freqresp(..., method="lu")``), and imaginary eigenvalues are also recognised
    by their missing Hamiltonian mirror image (see _imaginary_axis_frequencies).
    On very ill-conditioned systems the Hamiltonian eigenvalues can still be wrong
    by O(1), so a converged value is checked against a dense grid (200 log-spaced
    points plus 13 across each resonance, :func:`_grid_points_above`); a grid point
    above the peak restarts the iteration from there.  The upper bound is then as
    reliable as that grid, not a proof.  The grid is screened by ``freqresp``'s
    evaluation at accuracy ``screen_tol`` (1e-6, relative to the response), and every
    point that the screen's error bound does not place below the peak is re-evaluated
    by LU.
    """
    A, B, C, D = _matrices(sys)
    if is_discrete(sys):
        raise InputError("linf_norm/hinf_norm handle continuous-time systems only (dt = 0)")
    A, B, C = _balanced(A, B, C)
    if rtol <= 0 or axis_tol <= 0 or not 0 < screen_tol < 1:
        raise InputError(f"tolerances must be positive (screen_tol below 1), got rtol={rtol}, "
                         f"axis_tol={axis_tol}, screen_tol={screen_tol}")
    sigma_d = float(np.linalg.norm(D, 2)) if D.size else 0.0
    n = A.shape[0]
    if n == 0 or B.shape[1] == 0 or C.shape[0] == 0:
        return sigma_d, float("inf")
    poles = np.linalg.eigvals(A)
    near_axis = np.abs(poles.real) <= axis_tol * np.maximum(1.0, np.abs(poles))
    if np.any(near_axis):
        return float("inf"), float(np.min(np.abs(poles[near_axis].imag)))

    test_w, grid = _starting_frequencies(poles), _check_frequencies(poles)
    screen = _Screen(A, B, C, D, np.concatenate([test_w, grid]), screen_tol)
    on_grid = np.arange(test_w.size + grid.size) >= test_w.size
    peak, peak_w = screen.best(~on_grid)
    if sigma_d >= peak:
        peak, peak_w = sigma_d, float("inf")
    if peak == 0.0:
        return 0.0, 0.0
    for _ in range(max_iter):
        peak, peak_w = _bruinsma_steinbuch(A, B, C, D, peak, peak_w, rtol, axis_tol, max_iter)
        # Guard against imaginary Hamiltonian eigenvalues lost to ill conditioning
        # (closed loops with cond(A) ~ 1e13): a higher grid value restarts the iteration.
        above = screen.above(peak * (1.0 + 2.0 * rtol), on_grid)
        if above is None:
            return peak, peak_w
        peak, peak_w = above
    raise ConvergenceError(f"H-infinity norm iteration did not converge in {max_iter} restarts "
                           f"(last lower bound {peak:.6g} at {peak_w:.6g} rad/s)")


class _Screen:
    """sigma_max(G(jw)) at many frequencies w, screened cheaply with an error estimate,
    so that LU (the evaluation whose values decide) is needed only where the screen
    cannot rank a point.

    First every point comes from :func:`estimated_response` at ``screen_tol`` (the
    modal form with its a-posteriori error bound, O(n nu) a point; Schur with
    refinement, or LU, where that bound exceeds screen_tol relative).  A modal point
    that matters to the decision of :meth:`above` but whose bound is too loose to
    settle it is then refined, at most ``max_steps`` times: x = V (sI -
    Lambda)^-1 W b, then iterative refinement whose residual B - (jw I - A) x is
    formed with A itself (O(n^2 nu) a point and step); the last correction of C x,
    plus n eps max (|C| |x|), becomes its error estimate (the standard estimate once
    the refinement contracts, and an overestimate, as that correction has been
    applied).  With e the entrywise error estimate of a point, sigma_max is within
    sqrt(ny nu) e of its screened value (||E||_2 <= ||E||_F); twice that is the
    point's ``slack``.
    """

    def __init__(self, A, B, C, D, w, screen_tol, *, max_steps=2, max_cond=1e8):
        self.A, self.B, self.C, self.D, self.w, self.max_steps = A, B, C, D, w, max_steps
        n, nu = B.shape
        s = 1j * w
        self.form = modal_form(A, max_cond)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            self.G, self.error = estimated_response(A, B, C, s, screen_tol, max_cond, self.form)
        # points the modal form settled can be refined; the others are final
        settled_by_modal = np.zeros(w.size, dtype=bool)
        if self.form is not None:
            settled_by_modal = self.error <= screen_tol * np.abs(self.G).max(axis=(1, 2))
        self.steps = np.where(settled_by_modal, 0, max_steps)
        self.X = np.zeros((n, w.size, nu), dtype=complex)
        self.sigma, self.slack = np.zeros(w.size), np.zeros(w.size)
        self._update(np.ones(w.size, dtype=bool))

    def _solve(self, rhs, mask):
        """(s_k I - A)^-1 rhs at the points ``mask`` by the modal form, rhs (n, k, nu)."""
        lam, V, W, _ = self.form
        n, k, nu = rhs.shape
        resolvent = 1.0 / (1j * self.w[mask][None, :, None] - lam[:, None, None])
        z = (W @ rhs.reshape(n, k * nu)).reshape(n, k, nu)
        return (V @ (resolvent * z).reshape(n, k * nu)).reshape(n, k, nu)

    def _refine(self, mask):
        """One refinement step at the points ``mask`` (a first modal solve where none has
        been kept); updates G and the error estimate."""
        n, nu = self.B.shape
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            fresh = mask & (self.steps == 0)
            if np.any(fresh):
                self.X[:, fresh] = self._solve(np.repeat(self.B[:, None, :], int(fresh.sum()), axis=1), fresh)
            X = self.X[:, mask]
            k = X.shape[1]
            s = 1j * self.w[mask]
            residual = self.B[:, None, :] - s[None, :, None] * X + (self.A @ X.reshape(n, k * nu)).reshape(n, k, nu)
            correction = self._solve(residual, mask)
            X += correction
            change = np.abs(self.C @ correction.reshape(n, k * nu)).reshape(-1, k, nu).max(axis=(0, 2))
            rounding = (n * np.finfo(float).eps
                        * (np.abs(self.C) @ np.abs(X).reshape(n, k * nu)).reshape(-1, k, nu).max(axis=(0, 2)))
        self.X[:, mask] = X
        self.G[mask] = (self.C @ X.reshape(n, k * nu)).reshape(-1, k, nu).transpose(1, 0, 2)
        error = change + rounding
        error[~np.isfinite(error)] = np.inf
        self.error[mask] = error
        self.steps[mask] += 1

    def _update(self, mask):
        G = self.D + self.G[mask]
        gram = G.conj().transpose(0, 2, 1) @ G if G.shape[2] <= G.shape[1] else G @ G.conj().transpose(0, 2, 1)
        self.sigma[mask] = np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[:, -1], 0.0)) if G.shape[0] else 0.0
        self.slack[mask] = 2.0 * np.sqrt(self.D.size) * self.error[mask]

    def _sharpen(self, candidates_of):
        """Refine the points ``candidates_of()`` (a boolean mask, recomputed after each
        step) while the refinement can still move them."""
        for _ in range(self.max_steps):
            refinable = candidates_of() & (self.steps < self.max_steps)
            if not np.any(refinable):
                break
            self._refine(refinable)
            self._update(refinable)
        return candidates_of()

    def _lu(self, candidates):
        """(sigma_max, w) at the LU-best of the candidate points (a boolean mask)."""
        w = self.w[candidates]
        sigmas = _max_singular_values(self.A, self.B, self.C, self.D, w)
        best = int(np.argmax(sigmas))
        return float(sigmas[best]), float(w[best])

    def best(self, subset):
        """(sigma_max, w), LU-evaluated, of the highest of the points ``subset`` (a boolean
        mask): LU at every point that the screen does not place below the screened best
        (its value minus slack).  Not refined: any LU value is a valid lower bound to
        start the iteration from, and LU on a flat response's few dozen starting
        frequencies costs less than refining them."""
        low_end = np.where(subset, self.sigma - self.slack, -np.inf)
        floor = np.max(low_end[np.isfinite(low_end)], initial=-np.inf)
        return self._lu(subset & ~(self.sigma + self.slack < floor))     # NaN counts as a candidate

    def above(self, level, subset):
        """(sigma_max, w) of the highest of the points ``subset`` whose LU-evaluated
        sigma_max exceeds ``level``, or None: only the points whose screened sigma_max
        reaches level - slack can, and all of those are evaluated by LU."""
        candidates = self._sharpen(lambda: subset & ~(self.sigma + self.slack < level))
        if not np.any(candidates):
            return None
        sigma, w = self._lu(candidates)
        return (sigma, w) if sigma > level else None


def _check_frequencies(poles: np.ndarray) -> np.ndarray:
    """A dense test grid: 200 log-spaced points beyond the pole magnitudes, plus 13
    points across the resonance of every complex pole (|Im p| +- 3 |Re p|)."""
    magnitudes = np.abs(poles[np.abs(poles) > 0])
    if magnitudes.size == 0:
        return np.array([0.0, 1.0])
    grid = [np.logspace(np.log10(magnitudes.min()) - 1, np.log10(magnitudes.max()) + 1, 200)]
    resonant = poles[poles.imag > 0]
    if resonant.size:
        offsets = np.linspace(-3.0, 3.0, 13)
        grid.append((resonant.imag[:, None] + np.abs(resonant.real)[:, None] * offsets).ravel())
    grid = np.concatenate(grid)
    return np.unique(grid[grid >= 0])


def _bruinsma_steinbuch(A, B, C, D, peak, peak_w, rtol, axis_tol, max_iter, spectrum=None):
    """Raise the lower bound (peak, peak_w) until the Hamiltonian at (1 + 2 rtol) peak
    has no imaginary eigenvalue (Bruinsma & Steinbuch 1990, quadratically convergent).
    ``spectrum`` (a list) receives each Hamiltonian's eigenvalues, the last at the final level."""
    for _ in range(max_iter):
        gamma = (1.0 + 2.0 * rtol) * peak
        crossings = _imaginary_axis_frequencies(A, B, C, D, gamma, axis_tol, spectrum)
        if crossings.size == 0:         # gamma bounds the norm (the edges below would be [0] alone)
            return peak, peak_w
        # G(-jw) = conj(G(jw)): the interval (-w1, w1) is represented by (0, w1).
        edges = np.unique(np.concatenate(([0.0], crossings)))
        if edges.size < 2:
            return peak, peak_w
        midpoints = 0.5 * (edges[:-1] + edges[1:])
        sigmas = _max_singular_values(A, B, C, D, midpoints)
        best = int(np.argmax(sigmas))
        if sigmas[best] <= peak:
            # The crossings did not bracket any frequency above the current bound:
            # sigma_max only touches gamma within rounding, so gamma bounds the norm.
            return peak, peak_w
        peak, peak_w = float(sigmas[best]), float(midpoints[best])
    raise ConvergenceError(f"H-infinity norm iteration did not converge in {max_iter} steps "
                           f"(last lower bound {peak:.6g} at {peak_w:.6g} rad/s)")


def hinf_norm(sys, *, rtol: float = 1e-8, axis_tol: float = 1e-7):
    """H-infinity norm of a continuous-time system: ``(peak, frequency_rad_s)``.

    For a stable system this is :func:`linf_norm` (``peak`` attained at
    ``frequency``; the true norm lies in ``[peak, peak (1 + 2 rtol)]``).  An
    unstable system (a pole with real part above ``-axis_tol`` relative to
    max(1, |p|)) has infinite H-infinity norm: the result is ``(inf, frequency)``
    with the magnitude of the imaginary part of the rightmost pole.
    """
    A, _, _, _ = _matrices(sys)
    if is_discrete(sys):
        raise InputError("linf_norm/hinf_norm handle continuous-time systems only (dt = 0)")
    if A.shape[0]:
        poles = np.linalg.eigvals(A)
        unstable = poles.real >= -axis_tol * np.maximum(1.0, np.abs(poles))
        if np.any(unstable):
            rightmost = poles[np.argmax(poles.real)]
            return float("inf"), float(abs(rightmost.imag))
    return linf_norm(sys, rtol=rtol, axis_tol=axis_tol)


def cross_checked_hinf_norm(sys, *, rtol: float = 1e-8, axis_tol: float = 1e-7, agree_tol: float = 1e-6,
                            near_axis_tol: float = 1e-3, max_cond: float = 1e9, poles=None):
    """:func:`hinf_norm` of a stable system, ``(peak, frequency_rad_s)``, with slycot's ab13dd
    and targeted LU checks in the place of the dense-grid guard.

    ab13dd (SLICOT, without equilibration; Bruinsma & Steinbuch with its own
    structure-preserving eigensolver) gives a peak frequency w0; sigma_max at w0 by an LU
    solve of the balanced system (a value attained) must agree with ab13dd's value to
    ``agree_tol`` (1e-6, relative).  :func:`_bruinsma_steinbuch` (our Hamiltonian, our LU
    values) starts from the larger of that value and sigma_max(G(0)) and must not rise by
    more than ``agree_tol``.  Where the Hamiltonian test fails on an ill-conditioned loop
    (cond(A) 1e11-1e13: the peak at w = 0 of a D-scaled distillation loop, 9e-6 above
    the value found, and one 1e-4 above on a D-scaled F-16 loop), the missed crossings
    are Hamiltonian eigenvalues pushed off the axis by rounding, so sigma_max is also
    evaluated (LU) at |Im lambda| of every eigenvalue with |Re lambda| <= near_axis_tol
    |lambda| (1e-3) at the final level: a value above the peak (1 + agree_tol), like any
    disagreement, a peak at infinite frequency (D), a pole near the axis or an ab13dd
    failure, gives :func:`hinf_norm` itself (with its grid guard); so does a loop whose
    balanced A has cond > ``max_cond`` (1e9): on 219 closed loops (hinfsyn's controllers
    at 1, 1.01 and 1.2 times the optimum for the paper's, distillation, SLICOT, D-scaled
    and 60 random plants) the value found this way was below hinf_norm's by more than
    1e-7 only on loops with balanced cond(A) >= 2.2e10 (by 3e-7 to 2.4e-5); the paper's
    closed loop has 8.9e6.

    ``poles``: ``np.linalg.eigvals(sys.A)`` where the caller has computed it already (the
    certificate of ``hinfsyn`` does, for its stability check); see :func:`cross_checked_hinf_norms`.
    """
    return cross_checked_hinf_norms(sys, [(slice(None), slice(None))], rtol=rtol, axis_tol=axis_tol,
                                    agree_tol=agree_tol, near_axis_tol=near_axis_tol, max_cond=max_cond,
                                    poles=poles)[0]


def cross_checked_hinf_norms(sys, channels, *, rtol: float = 1e-8, axis_tol: float = 1e-7, agree_tol: float = 1e-6,
                             near_axis_tol: float = 1e-3, max_cond: float = 1e9,
                             poles=None) -> list[tuple[float, float]]:
    """:func:`cross_checked_hinf_norm` of the subsystems ``sys[rows, columns]``, one
    ``(peak, frequency_rad_s)`` for each ``(rows, columns)`` of ``channels`` (slices or index
    arrays of the outputs and inputs).

    The subsystems share A, so its poles, its balancing (which depends on A only) and the
    condition number of the balanced A are computed once; every value is the one
    :func:`cross_checked_hinf_norm` gives on that subsystem alone (same operations on the
    same numbers), with the same checks and the same fall-back to :func:`hinf_norm`.
    ``poles``, if given, must be ``np.linalg.eigvals(sys.A)`` (one per state; a caller that
    has them saves recomputing them): they decide the stability test as the recomputed ones
    would, and a wrong length raises InputError.
    """
    A, B, C, D = _matrices(sys)
    if poles is not None:
        poles = np.asarray(poles)
        if poles.shape != (A.shape[0],):
            raise InputError(f"poles must hold the {A.shape[0]} eigenvalues of A, got shape {poles.shape}")
    return _cross_checked_norms(A, B, C, D, sys.dt, channels, rtol=rtol, axis_tol=axis_tol, agree_tol=agree_tol,
                                near_axis_tol=near_axis_tol, max_cond=max_cond, poles=poles)


def _cross_checked_norms(A, B, C, D, dt, channels, *, rtol=1e-8, axis_tol=1e-7, agree_tol=1e-6, near_axis_tol=1e-3,
                         max_cond=1e9, poles=None):
    """:func:`cross_checked_hinf_norms` (the same defaults) of the system (A, B, C, D) with time
    base ``dt``, from its finite arrays; ``poles``: those of A, or None."""
    def fallback(rows, columns):
        sub = control.ss(A, B[:, columns], C[rows], D[rows][:, columns], dt)
        return hinf_norm(sub, rtol=rtol, axis_tol=axis_tol)

    if dt not in (None, 0) or A.shape[0] == 0:
        return [fallback(rows, columns) for rows, columns in channels]
    if poles is None:
        poles = np.linalg.eigvals(A)
    Ab, Bb, Cb = _balanced(A, B, C)
    # the SVD's verdict on cond(Ab) > max_cond, its SVD only where ||Ab||_F ||Ab^-1||_F leaves it open
    trusted = not (np.count_nonzero(poles.real >= -axis_tol * np.maximum(1.0, np.abs(poles)))
                   or condition_exceeds(Ab, max_cond))
    results = []
    for rows, columns in channels:
        Bs, Cs, Ds = B[:, columns], C[rows], D[rows][:, columns]
        if not trusted or Bs.shape[1] == 0 or Cs.shape[0] == 0:
            results.append(fallback(rows, columns))
            continue
        checked = _ab13dd_cross_checked(A, Bs, Cs, Ds, Ab, Bb[:, columns], Cb[rows], rtol=rtol, axis_tol=axis_tol,
                                        agree_tol=agree_tol, near_axis_tol=near_axis_tol)
        results.append(fallback(rows, columns) if checked is None else checked)
    return results


def _ab13dd_cross_checked(A, B, C, D, Ab, Bb, Cb, *, rtol, axis_tol, agree_tol, near_axis_tol):
    """The cross-checked peak of :func:`cross_checked_hinf_norm` for a stable, well-conditioned
    system (A, B, C, D) with balanced (Ab, Bb, Cb), or None where a check sends it to hinf_norm."""
    import slycot

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    try:
        value, w0 = (float(v) for v in slycot.ab13dd("C", "I", "N", "D", n, m, p, A, np.eye(n), B, C, D,
                                                      tol=rtol))
    except (slycot.exceptions.SlycotError, ValueError, ArithmeticError):
        return None
    return _checked_peak(Ab, Bb, Cb, D, value, w0, rtol=rtol, axis_tol=axis_tol, agree_tol=agree_tol,
                         near_axis_tol=near_axis_tol)


def _checked_peak(Ab, Bb, Cb, D, value, w0, *, rtol, axis_tol, agree_tol, near_axis_tol):
    """(peak, frequency) of the stable system (Ab, Bb, Cb, D) (balanced) from a claimed peak
    ``value`` at ``w0`` (slycot ab13dd's), if the claim passes a two-sided check; else None.

    Lower bound: sigma_max(G(j w0)) by an LU solve, a value attained, must agree with
    ``value`` to ``agree_tol`` (relative), and w0 must be finite with value above
    sigma_max(D).  Upper bound (bounded real lemma; Boyd, Balakrishnan & Kabamba 1989): for
    a stable A and gamma > sigma_max(D), ||G||_inf < gamma exactly when the Hamiltonian of
    :func:`_imaginary_axis_frequencies` at gamma has no imaginary eigenvalue.  It is tested
    at gamma = (1 + 2 rtol) start, start the larger of the LU values at w0 and at w = 0
    (:func:`_bruinsma_steinbuch`, which rises where crossings are found): a rise of more
    than ``agree_tol`` rejects the claim (ab13dd missed a higher peak).  Imaginary
    eigenvalues that rounding pushed off the axis are caught by evaluating sigma_max (LU)
    at |Im lambda| of every eigenvalue with |Re lambda| <= near_axis_tol |lambda| at the
    final level: one above the peak (1 + agree_tol) rejects the claim too.  On acceptance
    the norm lies in [peak, (1 + 2 rtol) peak], peak a value attained at the returned
    frequency; on a well-placed claim the check costs one Hamiltonian eigenvalue problem
    and a few LU solves.
    """
    # value > sigma_max(D) (np.linalg.norm(D, 2)'s value; its SVD only where ||D||_F does not settle it)
    if not (math.isfinite(w0) and math.isfinite(value)) or not exceeds_norm(value, D):
        return None
    at_w0, at_zero = _lu_responses(Ab, Bb, Cb, D, [w0, 0.0])
    start, start_w = float(singular_values(at_w0)[0]) if at_w0.size else 0.0, float(w0)
    if not abs(start - value) <= agree_tol * value:
        return None
    if not exceeds_norm(start, at_zero):       # sigma_max(G(0)) may be the larger (rarely: its SVD)
        zero = float(singular_values(at_zero)[0])
        if zero > start:
            start, start_w = zero, 0.0
    spectrum = []
    peak, peak_w = _bruinsma_steinbuch(Ab, Bb, Cb, D, start, start_w, rtol, axis_tol, 100, spectrum)
    if peak > start * (1.0 + agree_tol):
        return None
    suspects = spectrum[-1]
    suspects = np.abs(suspects[np.abs(suspects.real) <= near_axis_tol * np.abs(suspects)].imag)
    if suspects.size and np.max(_max_singular_values(Ab, Bb, Cb, D, suspects)) > peak * (1.0 + agree_tol):
        return None
    return peak, peak_w


def lft_lower_response(P, K, nmeas: int, ncon: int, w) -> np.ndarray:
    """F_l(P, K)(jw) from the responses of P and K (LU solves of each balanced system):
    P11 + P12 K (I - P22 K)^-1 P21, shape (len(w), nz, nw); u = K y as in :func:`lft_lower`.

    A second evaluation of the closed loop that never forms its realization (so it does
    not share the rounding of F_l(P, K)'s A matrix); continuous time only.
    """
    return _lft_lower_response(_matrices(P), _matrices(K), nmeas, ncon, w)


def _lft_lower_response(plant, controller, nmeas, ncon, w, few=4):
    """:func:`lft_lower_response` from the arrays (A, B, C, D) of P and K (up to ``few``
    frequencies with one zgesv each for the loop: numpy's batched values)."""
    def response(A, B, C, D):
        A, B, C = _balanced(A, B, C)
        return D + strictly_proper_response(A, B, C, 1j * np.asarray(w, dtype=float), "lu", 0.0)

    Pw, Kw = response(*plant), response(*controller)
    nz, nw = plant[2].shape[0] - nmeas, plant[1].shape[1] - ncon
    P11, P12, P21, P22 = Pw[:, :nz, :nw], Pw[:, :nz, nw:], Pw[:, nz:, :nw], Pw[:, nz:, nw:]
    loop = identity_minus(P22 @ Kw)
    if loop.shape[0] <= few:
        closing = np.empty(P21.shape, dtype=complex)
        for k in range(loop.shape[0]):
            closing[k] = complex_solve(loop[k], P21[k])
    else:
        closing = np.linalg.solve(loop, P21)
    return P11 + P12 @ Kw @ closing


def lft_lower(P, K, nmeas: int, ncon: int):
    """Closed loop ``F_l(P, K)`` of the generalized plant ``P`` and controller ``K``.

    ``P`` has inputs ``[w; u]`` (the last ``ncon`` are u) and outputs ``[z; y]``
    (the last ``nmeas`` are y); ``K`` maps y to u with ``u = K y`` (positive
    feedback, eq. 13).  With D22 and DK the feedthroughs of P22 and K, the
    interconnection is well posed when ``I - DK D22`` is invertible; otherwise
    InputError.  The closed-loop state is ``[x_P; x_K]``; the signal names of w
    and z are kept.
    """
    A, B, C, D = _matrices(P)
    Ak, Bk, Ck, Dk = _matrices(K)
    if is_discrete(P) != is_discrete(K) or (is_discrete(P) and P.dt != K.dt):
        raise InputError(f"plant and controller time bases differ (dt={P.dt} vs dt={K.dt})")
    Acl, Bcl, Ccl, Dcl = _lft_lower(A, B, C, D, Ak, Bk, Ck, Dk, nmeas, ncon)
    nz, nw = C.shape[0] - nmeas, B.shape[1] - ncon
    return control.ss(Acl, Bcl, Ccl, Dcl, P.dt,
                      inputs=list(P.input_labels[:nw]), outputs=list(P.output_labels[:nz]))


def _lft_lower(A, B, C, D, Ak, Bk, Ck, Dk, nmeas, ncon):
    """(A, B, C, D) of :func:`lft_lower`'s closed loop from the arrays of P and K."""
    nz, nw = C.shape[0] - nmeas, B.shape[1] - ncon
    if not (0 <= nmeas <= C.shape[0] and 0 <= ncon <= B.shape[1]):
        raise InputError(f"nmeas={nmeas}, ncon={ncon} do not fit a plant with "
                         f"{C.shape[0]} outputs and {B.shape[1]} inputs")
    if Dk.shape != (ncon, nmeas):
        raise InputError(f"controller has {Dk.shape[1]} inputs and {Dk.shape[0]} outputs; "
                         f"the plant needs {nmeas} and {ncon}")
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    loop = identity_minus(Dk @ D22)
    if loop.size and condition_number(loop) > 1e12:       # np.linalg.cond's value
        raise InputError("the loop is ill posed: I - DK D22 is singular")
    # u = M (DK C2 x + CK xK + DK D21 w), M = (I - DK D22)^-1, one solve for the three
    n, nk = A.shape[0], Ak.shape[0]
    Mu = solve(loop, np.concatenate((Dk @ C2, Ck, Dk @ D21), axis=1))
    Mu_x, Mu_xk, Mu_w = Mu[:, :n], Mu[:, n:n + nk], Mu[:, n + nk:]
    # y = C2 x + D21 w + D22 u
    Y_x, Y_xk, Y_w = C2 + D22 @ Mu_x, D22 @ Mu_xk, D21 + D22 @ Mu_w
    # assembled in place (np.block costs as much as the rest of the LFT here)
    Acl = np.empty((n + nk, n + nk))
    Acl[:n, :n], Acl[:n, n:], Acl[n:, :n], Acl[n:, n:] = A + B2 @ Mu_x, B2 @ Mu_xk, Bk @ Y_x, Ak + Bk @ Y_xk
    Bcl = np.concatenate((B1 + B2 @ Mu_w, Bk @ Y_w))
    Ccl = np.concatenate((C1 + D12 @ Mu_x, D12 @ Mu_xk), axis=1)
    Dcl = D11 + D12 @ Mu_w
    return Acl, Bcl, Ccl, Dcl
