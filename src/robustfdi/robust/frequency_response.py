"""Frequency responses of state-space systems: ``G(jw) = C (jwI - A)^-1 B + D``.

:func:`freqresp` evaluates many frequencies at once from the modal form
``A = V Lambda V^-1`` of the balanced A (O(n ny nu) per frequency) where an
a-posteriori bound of its error says it is accurate, else from one complex Schur
reduction ``A = U T U^H`` (a triangular solve per frequency, done for all
frequencies at once by back substitution, each solution refined once), and the
frequencies whose correction is not small by LU (``method="lu"``: one LU solve per
frequency everywhere, slower but accurate on closed loops with poles spread over
many decades).  The array-level helpers (:func:`strictly_proper_response`,
:func:`estimated_response` with its per-point error estimate, :func:`modal_form`)
serve :mod:`robustfdi.robust.norms`.
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as la
from scipy.linalg.lapack import dgebal as _dgebal

from robustfdi.errors import InputError
from robustfdi.robust.hinf_lapack import all_finite, complex_solve

__all__ = ["freqresp", "PreparedResponse", "state_space_arrays", "require_finite", "balanced_realization",
           "is_discrete", "strictly_proper_response", "estimated_response", "modal_form"]

#: cond(V) above which the modal form is not tried (:func:`modal_form`).
_MAX_MODAL_COND = 1e8


def state_space_arrays(sys):
    """Return (A, B, C, D) of a StateSpace as float arrays, or raise InputError."""
    if not isinstance(sys, control.StateSpace):
        raise InputError(f"expected a control.StateSpace, got {type(sys).__name__}")
    return require_finite(tuple(np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D)))


def require_finite(arrays):
    """The state-space arrays (A, B, C, D), or InputError naming the first with a non-finite entry."""
    for name, M in zip("ABCD", arrays):
        if not all_finite(M):
            raise InputError(f"state-space matrix {name} has non-finite entries")
    return arrays


def balanced_realization(A, B, C):
    """Diagonal state scaling T^-1 A T, T^-1 B, C T that balances A (LAPACK gebal).

    A similarity leaves the transfer function unchanged, but closed loops with
    widely spread poles (a near-optimal central controller has fast ones) can
    otherwise lose most significant digits in the Schur/Hamiltonian steps.
    """
    if A.shape[0] == 0:
        return A, B, C
    # LAPACK dgebal itself: scipy's matrix_balance(permute=False) returns the same scaled
    # matrix and scaling through more wrapper code than the balancing of a small A costs
    A_bal, _, _, scale, info = _dgebal(A, scale=1, permute=0)
    if info < 0:
        raise InputError(f"dgebal rejected argument {-info} while balancing A")
    return A_bal, B / scale[:, None], C * scale[None, :]


def is_discrete(sys) -> bool:
    return sys.dt not in (None, 0)


def freqresp(sys, w, *, method: str = "auto", refine_tol: float = 1e-8) -> np.ndarray:
    """Frequency response of ``sys`` at the angular frequencies ``w`` (rad/s).

    Returns a complex array of shape ``(len(w), ny, nu)``.  Continuous-time systems
    are evaluated at ``s = jw``, discrete-time ones at ``z = exp(jw dt)``.  A
    diagonal similarity first balances A.

    ``method="auto"`` (default): the modal form of :func:`_transfer_modal` at the
    frequencies where its a-posteriori error bound is below ``refine_tol`` relative
    to the response, ``"schur"`` at the others (all of them when the eigenvector
    matrix is too ill conditioned to be worth trying).  On well-conditioned systems
    every frequency is modal (5000 frequencies of a 60-state 3x3 system: about 2x
    python-control's speed, agreeing with LU to 1e-12); on dkpy's controller below
    none is.

    ``method="schur"`` (for many frequencies): one complex Schur form
    ``A = U T U^H`` (O(n^3) once), then ``x = U (sI - T)^-1 (U^H B)`` by back
    substitution vectorised over all frequencies (O(n^2 nu) per frequency).  The
    Schur reduction is only normwise backward stable, so every solution gets one
    step of iterative refinement (the residual formed with the balanced A, the
    correction solved with the same Schur form: about twice the cost); where the
    correction of C x exceeds ``refine_tol`` (1e-8) relative, the Schur form does
    not represent that frequency's solve and it is recomputed by LU.  On
    well-scaled systems and on the paper's closed loops nothing is recomputed and
    the result agrees with LU to 1e-10; on a dkpy D-K controller with
    ||A|| ~ 2e10 and modes at 1e-6 rad/s, where the Schur values alone are off by a
    factor 3e4, every frequency is.

    ``method="lu"``: an LU factorization of ``sI - A`` per frequency (O(n^3) each,
    batched).  On the balanced matrix this keeps the small entries' accuracy; on the
    example above it agrees with 40-digit arithmetic to 1e-8.  :func:`hinf_norm`
    uses it for the values it returns.

    A frequency at which ``sI - A`` is exactly singular (a pole on the evaluation
    contour) gives ``inf``/``nan`` entries rather than an error.
    """
    return PreparedResponse(sys, method=method, refine_tol=refine_tol)(w)


class PreparedResponse:
    """:func:`freqresp` of one system on grids given later, its O(n^3) set-up done once.

    ``PreparedResponse(sys)(w)`` is ``freqresp(sys, w)`` to the bit: the same balanced
    realization, and the same modal form and complex Schur form of its A (each computed
    on first use and kept), so a caller evaluating one system at many small batches of
    frequencies (the peak refinement of :func:`robustfdi.robust.mu_analysis.mu_analysis`:
    about 40 batches of 1 to 500 points per closed loop) pays the eigen- and Schur
    decompositions once instead of per batch.  ``method`` and ``refine_tol`` as for
    :func:`freqresp`.
    """

    def __init__(self, sys, *, method: str = "auto", refine_tol: float = 1e-8):
        if method not in ("auto", "schur", "lu"):
            raise InputError(f"method must be 'auto', 'schur' or 'lu', got {method!r}")
        A, B, C, self.D = state_space_arrays(sys)
        self.A, self.B, self.C = balanced_realization(A, B, C)
        self.dt, self.method, self.refine_tol = sys.dt, method, refine_tol
        self._forms = {}

    def __call__(self, w) -> np.ndarray:
        """The response at the angular frequencies ``w`` (rad/s), shape ``(len(w), ny, nu)``."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if w.ndim != 1:
            raise InputError(f"frequencies must be a 1-D array, got shape {w.shape}")
        if not np.all(np.isfinite(w)):
            raise InputError("frequencies must be finite")
        s = np.exp(1j * w * self.dt) if is_discrete(self) else 1j * w
        return self.D + strictly_proper_response(self.A, self.B, self.C, s, self.method, self.refine_tol,
                                                 self._forms)


def strictly_proper_response(A, B, C, s, method, refine_tol, forms=None):
    """C (s_k I - A)^-1 B at the points s by ``method`` (see :func:`freqresp`), shape (K, ny, nu).
    ``forms``: a dict that keeps A's modal and Schur forms between calls on the same A
    (filled here as they are computed, see :class:`PreparedResponse`)."""
    if A.shape[0] == 0 or B.shape[1] == 0 or C.shape[0] == 0:
        return np.zeros((s.size, C.shape[0], B.shape[1]), dtype=complex)
    forms = {} if forms is None else forms
    with np.errstate(divide="ignore", invalid="ignore"):
        if method == "lu":
            return _transfer_lu(A, B, C, s)
        if method == "schur":
            return _transfer_schur(A, B, C, s, refine_tol, forms)[0]
        if "modal" not in forms:
            forms["modal"] = modal_form(A, _MAX_MODAL_COND)
        return estimated_response(A, B, C, s, refine_tol, _MAX_MODAL_COND, forms["modal"], forms)[0]


def estimated_response(A, B, C, s, refine_tol, max_cond=_MAX_MODAL_COND, form=None, forms=None):
    """(G, error) of the ``"auto"`` method: modal where its entrywise error bound is at most
    ``refine_tol`` max |G(s_k)|, Schur-with-refinement (or LU) elsewhere; ``error`` is the
    bound or the refinement's correction (absolute, per point).  ``form``: see
    :func:`_modal_response`; ``forms``: as for :func:`strictly_proper_response`."""
    G, error = _modal_response(A, B, C, s, refine_tol, max_cond, form)
    redo = ~(error <= refine_tol * np.abs(G).max(axis=(1, 2)))
    if np.any(redo):
        G[redo], error[redo] = _transfer_schur(A, B, C, s[redo], refine_tol, forms)
    return G, error


def _transfer_modal(A, B, C, s, refine_tol, max_cond=1e8):
    """(G, accurate): C (s_k I - A)^-1 B for all k from the eigendecomposition
    A V = V Lambda, and where an a-posteriori first-order error bound is at most
    ``refine_tol`` times max |G(s_k)|.

    x = V y, y = (sI - Lambda)^-1 z, z = W B with W = V^-1 (computed), has the
    residual r = B - (sI - A) x = (B - V z) + R y, R = A V - V Lambda (an identity:
    R and B - V z are measured once), and the error of C x is C (sI - A)^-1 r =
    C V (sI - Lambda)^-1 (dz + W R y) to first order, dz = W (B - V z).  First, the
    cheap estimate sum_i |C v_i| |dz_i| / |s - lambda_i| + ||C V (sI - Lambda)^-1||_F
    ||W|| sum_i ||R e_i|| ||y_i|| (mode by mode, so that the rounding-level residual
    of a fast mode is not multiplied by the large amplitude of a slow one; O(n (ny +
    nu)) per frequency); where it exceeds the tolerance, the same with W R taken
    entrywise, sum_j |C v_j| / |s - lambda_j| sum_i |(W R)_ji| ||y_i|| (O(n^2)); where
    that exceeds it too, the first-order correction itself (one step of iterative
    refinement in modal coordinates, O(n^2 nu) per frequency) is added and must be
    below it.  The rounding of the modal sum adds n eps sum_i |c_i| |y_i|
    to both.  A defective or nearly defective A (cond(V) > ``max_cond``) is not
    tried: every frequency is reported inaccurate.
    """
    G, error = _modal_response(A, B, C, s, refine_tol, max_cond)
    return G, error <= refine_tol * np.abs(G).max(axis=(1, 2))


def modal_form(A, max_cond):
    """(lam, V, W, ||W||_2) with A V = V diag(lam) and W = V^-1 computed, or None where A
    is defective or nearly so (cond(V) > max_cond)."""
    lam, V = np.linalg.eig(A)
    try:
        W = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return None
    W_norm = np.linalg.norm(W, 2)
    if not np.isfinite(W_norm) or W_norm * np.linalg.norm(V, 2) > max_cond:
        return None
    return lam, V, W, W_norm


def _modal_response(A, B, C, s, refine_tol, max_cond, form=None):
    """(G, error): the modal C (s_k I - A)^-1 B of :func:`_transfer_modal` and, at each
    s_k, the a-posteriori bound of its entrywise error (absolute; inf where the modal
    form is not tried).  The cheaper bounds are tightened only where they exceed
    ``refine_tol`` max |G(s_k)|.  ``form``: :func:`modal_form` of A if already known."""
    n = A.shape[0]
    G = np.zeros((s.size, C.shape[0], B.shape[1]), dtype=complex)
    form = modal_form(A, max_cond) if form is None else form
    if form is None:
        return G, np.full(s.size, np.inf)
    lam, V, W, W_norm = form
    R = A @ V - V * lam
    R_columns = np.sqrt(np.sum(np.abs(R) ** 2, axis=0))              # ||A v_i - lambda_i v_i||
    WB, CV = W @ B, C @ V
    abs_CV_sum = np.abs(CV).sum(axis=0)
    dz = W @ (B - V @ WB)                                             # error estimate of W B
    # mode-major layout (n, K, nu): every product over the modes is one matrix product
    resolvent = 1.0 / (s[None, :] - lam[:, None])                   # (n, K)
    abs_resolvent = np.abs(resolvent)
    Y = resolvent[:, :, None] * WB[:, None, :]                        # (n, K, nu)
    K, nu = s.size, B.shape[1]
    G = (CV @ Y.reshape(n, K * nu)).reshape(-1, K, nu).transpose(1, 0, 2)   # (K, ny, nu)
    mode_norms = np.sqrt(np.sum(Y.real**2 + Y.imag**2, axis=2))       # (n, K)
    c_weight = np.sqrt(np.sum(np.abs(CV) ** 2, axis=0) @ abs_resolvent**2)   # ||C V (sI - L)^-1||_F
    rounding = n * np.finfo(float).eps * (abs_CV_sum @ np.abs(Y).sum(axis=2))
    input_error = (abs_CV_sum * np.abs(dz).sum(axis=1)) @ abs_resolvent
    error = c_weight * W_norm * (R_columns @ mode_norms) + input_error + rounding
    error[~np.isfinite(error)] = np.inf
    size = np.abs(G).max(axis=(1, 2))
    check = ~(error <= refine_tol * size) & np.isfinite(size)
    WR = W @ R
    if np.any(check):        # componentwise: sum_j |C v_j| / |s - lambda_j| sum_i |(W R)_ji| ||y_i||
        spread = abs_resolvent[:, check] * (np.abs(WR) @ mode_norms[:, check])
        error[check] = np.minimum(error[check], abs_CV_sum @ spread + input_error[check] + rounding[check])
        check &= ~(error <= refine_tol * size)
    if np.any(check):
        k = int(np.count_nonzero(check))
        inner = (WR @ Y[:, check].reshape(n, k * nu)).reshape(n, k, nu) + dz[:, None, :]
        correction = (CV @ (resolvent[:, check, None] * inner).reshape(n, k * nu)).reshape(-1, k, nu)
        correction = correction.transpose(1, 0, 2)
        G[check] += correction
        error[check] = np.abs(correction).max(axis=(1, 2)) + rounding[check]
    return np.ascontiguousarray(G), error


def _transfer_schur(A, B, C, s, refine_tol, forms=None):
    """(G, error): C (s_k I - A)^-1 B for all k, shape (len(s), ny, nu), by one complex Schur form,
    with one step of iterative refinement per frequency.

    The orthogonal Schur reduction is only normwise backward stable: on a
    realization with ||A|| far above its slow eigenvalues (a dkpy controller with
    ||A|| ~ 2e10 and modes at 1e-6 rad/s) its responses can be wrong by O(1), while a
    pivoted LU solve of s_k I - A stays accurate.  So the residual
    r = B - (s_k I - A) x is formed in the coordinates of A and the correction
    d = (s_k I - A)^-1 r solved with the same Schur form: x + d is returned where
    ||C d|| <= refine_tol ||C x|| (the refinement contracts, and the correction
    estimates the error), and every other frequency is recomputed by
    :func:`_transfer_lu`.  ``forms``: a dict keeping A's Schur form between calls.
    """
    n, nu = B.shape
    forms = {} if forms is None else forms
    if "schur" not in forms:
        forms["schur"] = la.schur(A.astype(complex), output="complex")
    T, U = forms["schur"]
    Uh = U.conj().T
    shift = np.repeat(s, nu)

    def solve(rhs):                           # (sI - T)^-1 rhs for all columns at once
        X = np.empty_like(rhs)               # row i: x_i at every (frequency, input)
        # einsum, not BLAS: a multithreaded zgemv on these small operands can be
        # thousands of times slower on a loaded machine (thread contention)
        for i in range(n - 1, -1, -1):       # (sI - T) X = rhs, T upper triangular
            X[i] = (rhs[i] + np.einsum("k,km->m", T[i, i + 1:], X[i + 1:])) / (shift - T[i, i])
        return X

    B_all = np.tile(B, (1, s.size))
    X = solve(np.tile(Uh @ B, (1, s.size)))                # Schur coordinates
    residual = B_all - shift * (U @ X) + (A @ U) @ X       # b - (sI - A) U X, coordinates of A
    correction = solve(Uh @ residual)
    CU = C @ U
    X += correction

    def per_frequency(M):                    # max |entry| of C U M at each frequency
        return np.abs(CU @ M).reshape(C.shape[0], s.size, nu).max(axis=(0, 2))

    error = per_frequency(correction)
    with np.errstate(divide="ignore", invalid="ignore"):
        estimate = error / per_frequency(X)
    G = (CU @ X).reshape(C.shape[0], s.size, nu).transpose(1, 0, 2)
    inaccurate = ~(np.nan_to_num(estimate, nan=0.0) <= refine_tol)
    if np.any(inaccurate):
        G[inaccurate] = _transfer_lu(A, B, C, s[inaccurate])
        # LU is the reference evaluation: rounding level only
        error[inaccurate] = n * np.finfo(float).eps * np.abs(G[inaccurate]).max(axis=(1, 2))
    return G, error


def _transfer_lu(A, B, C, s, chunk=256, few=4):
    """C (s_k I - A)^-1 B for all k by batched LU solves, ``chunk`` frequencies at a time
    (up to ``few`` points one zgesv each: the same numbers without the batched solve's
    overhead, which exceeds a 26 x 26 complex LU)."""
    n = A.shape[0]
    out = np.empty((s.size, n, B.shape[1]), dtype=complex)   # (s_k I - A)^-1 B
    eye = np.eye(n)
    if s.size <= few:
        _solve_each(s[:, None, None] * eye - A, B, out)
        return C @ out
    for start in range(0, s.size, chunk):
        sk = s[start:start + chunk]
        pencil = sk[:, None, None] * eye - A
        try:
            out[start:start + chunk] = np.linalg.solve(pencil, np.broadcast_to(B, (sk.size,) + B.shape))
        except np.linalg.LinAlgError:   # a pole exactly on the contour: solve point by point
            _solve_each(pencil, B, out[start:start + chunk])
    return C @ out


def _solve_each(pencils, B, out):
    """out[k] = pencils[k]^-1 B, one zgesv each (numpy's values), inf where a pencil is exactly
    singular (a pole on the evaluation contour)."""
    for k, matrix in enumerate(pencils):
        try:
            out[k] = complex_solve(matrix, B)
        except np.linalg.LinAlgError:
            out[k] = np.inf
