"""μ upper bounds: complex D-scaling ``μ(M) ≤ inf_D σ̄(D_L M D_R⁻¹)`` (the paper's eq. 23),
vectorized over a batch of frequencies (Packard & Doyle 1993, sec. 9).

1. **Start.**  Structures of full and 1×1 blocks (diagonal scalings): the block Osborne
   balancing (:func:`robustfdi.robust.mu_scaling.osborne_start`, elementwise); others: the
   Perron scalings of the block-norm matrix (Safonov 1982).  A frequency whose start is
   already certified (below) is finished.
2. **Smoothed minimization.**  ``σ̄`` is not differentiable where the largest singular
   values coalesce, which is where the optimum usually is.  We minimize the smooth
   log-sum-exp surrogate

       f_t(D) = (1/t) log Σ_k σ_k(D_L M D_R⁻¹)^t,   log σ̄ ≤ f_t ≤ log σ̄ + log(n)/t,

   for an increasing sequence of sharpness ``t`` (continuation), each stage warm-started
   from the previous one.  Diagonal scalings: damped Newton with the exact Hessian
   (:mod:`robustfdi.robust.mu_newton`), one batched ``eigh`` per step, a few steps per
   stage.  Repeated blocks: BFGS (:mod:`robustfdi.robust.mu_bfgs`) on a lower-triangular
   ``L_i`` with a positive diagonal, reported as the Hermitian ``(L_iᴴ L_i)^½`` (same σ̄:
   the polar factor is a block unitary), with the exact gradient
   ``df = Re tr(dD_L D_L⁻¹ Pᴸ) − Re tr(dD_R D_R⁻¹ Pᴿ)``, ``Pᴸ = U diag(w) Uᴴ``,
   ``Pᴿ = V diag(w) Vᴴ``, ``w = softmax(t log σ)``.
3. The returned bound is the smallest true ``σ̄`` met at any evaluated point, so it is
   a valid upper bound whatever the optimizer does; its accuracy is measured in the
   tests against the lower bound (equal to μ for ≤ 3 full blocks), SLICOT and the
   previous release.

The mixed real/complex D-G bound is :mod:`robustfdi.robust.mu_upper_mixed`.
"""

from __future__ import annotations

import numpy as np

from robustfdi.robust.mu_bfgs import batched_bfgs
from robustfdi.robust.mu_lower import (eigen_score, frobenius_norms, gram_eigh, leading_singular, staged_candidates,
                                       structured_unitary, take_rows)
from robustfdi.robust.mu_newton import newton_dscaled_norm
from robustfdi.robust.mu_scaling import DScaling, d_scaling
from robustfdi.robust.mu_structure import BlockStructure, real_scaled, row_norms

__all__ = ["minimize_dscaled_norm", "subspace_candidate", "left_solve", "SHARPNESS",
           "NEWTON_SHARPNESS"]

# Gradient norm of log σ̄ (w.r.t. the log-scalings) below which a smooth point is optimal.
_STATIONARY = 1e-9
# Sharpness sequence of the log-sum-exp continuation: the last stage's smoothing bias
# log(k)/t is below 1e-7 for clusters of k ≤ 4 singular values.
SHARPNESS = (8.0, 64.0, 512.0, 4096.0, 32768.0, 262144.0, 2097152.0, 16777216.0)
# The Newton continuation takes larger steps in t (each stage converges in a few steps) and
# goes sharper: its last stage's minimizer is where the true σ̄ is smallest to ~1e-11.
NEWTON_SHARPNESS = (512.0, 32768.0, 2097152.0, 134217728.0, 1073741824.0)


def _evaluate_complex(scaling: DScaling, M, x, t):
    """Smoothed objective f_t (log units), its gradient and the true log σ̄ at each row of x.

    The singular values and vectors come from the Hermitian eigendecomposition of the
    smaller Gram matrix (A Aᴴ = U Σ² Uᴴ, or Aᴴ A), half the cost of an SVD; the other
    side's projector follows without dividing by σ: ``Σ_k w_k v_k v_kᴴ = Aᴴ U diag(w/σ²) Uᴴ A``
    with ``w_k/σ_k² = σ_k^(t−2)/(σ̄^t Σ)``, finite also where σ_k = 0.  σ̄ = √λ_max carries a
    relative rounding error of order ε as the SVD's does; the reported bound is recomputed
    by an SVD at the optimum anyway.
    """
    st = scaling.structure
    A = scaling.scaled(M, x)
    left = st.n_in <= st.n_out
    AH = np.conj(np.swapaxes(A, 1, 2))
    lam, W = np.linalg.eigh(A @ AH if left else AH @ A)
    lam, W = lam[:, ::-1], W[:, :, ::-1]
    logs = 0.5 * np.log(np.maximum(lam, 1e-300))
    e = np.exp(t * (logs - logs[:, :1]))
    total = np.sum(e, axis=1)
    f = logs[:, 0] + np.log(total) / t
    w = e / total[:, None]
    w_over_s2 = np.exp((t - 2.0) * logs - t * logs[:, :1]) / total[:, None]
    B = AH @ W if left else A @ W
    if scaling.scalar:
        # diagonal scalings: only the projectors' diagonals enter the gradient
        near = np.einsum("kra,ka->kr", W.real ** 2 + W.imag ** 2, w)
        far = np.einsum("kra,ka->kr", B.real ** 2 + B.imag ** 2, w_over_s2)
        g = scaling.block_sums(*((near, far) if left else (far, near)))
        return f, g, logs[:, 0]
    near = (W * w[:, None, :]) @ np.conj(np.swapaxes(W, 1, 2))
    far = (B * w_over_s2[:, None, :]) @ np.conj(np.swapaxes(B, 1, 2))
    Pl, Pr = (near, far) if left else (far, near)
    parts = scaling.blocks_of(x)
    g = scaling.gradient(parts, scaling.inverse_blocks(parts), Pl, Pr)
    return f, g, logs[:, 0]


# The start's certificate (minimize_dscaled_norm): candidates whose eigenvector estimate has a Rayleigh residual above this
# (relative) are far from the optimum's alignment and cannot certify a gap of 1e-11: they
# score 0 without a dense eigensolve (which only costs time; the score never loosens a bound).
_GAP_SCREEN_RTOL = 1e-6


# The start's certificate: the double-σ̄ candidate is tried only where σ₂ ≥ σ̄·(1 − this): it is built
# for a double σ̄ and is not expected to reach ρ(MQ) = σ̄·(1 − gap_rtol) elsewhere.  This only
# decides whether a frequency stops early; it never enters a bound.
_GAP_DOUBLE_RTOL = 1e-4


# minimize_dscaled_norm: a start whose candidate reaches σ̄·(1 − this) is first tested for
# stationarity on the sharpest surrogate (one Newton evaluation; it only orders the work).
_NEARLY_CERTIFIED = 1e-9


def left_solve(D_left: np.ndarray, u: np.ndarray) -> np.ndarray:
    """D_L⁻¹u per row: an elementwise division where every D_L is diagonal (``D_left`` given
    as the diagonals (nw, ΣC), or as matrices (nw, ΣC, ΣC) that all are)."""
    if D_left.ndim == 2:
        return real_scaled(u, 1.0 / D_left)
    diagonal = np.diagonal(D_left, axis1=1, axis2=2)
    if np.array_equal(D_left, diagonal[:, :, None] * np.eye(D_left.shape[1])):
        return u / diagonal
    return np.linalg.solve(D_left, u[:, :, None])[:, :, 0]


def subspace_candidate(structure: BlockStructure, M: np.ndarray, A: np.ndarray, D_left: np.ndarray,
                       D_right: np.ndarray, *, screen_rtol=None, double_rtol=None, eigen=None):
    """The best structured Q from the leading singular vectors of the scaled A = D_L M D_R⁻¹
    (:func:`robustfdi.robust.mu_lower.singular_subspace_candidates`, tried in the order of
    :func:`robustfdi.robust.mu_lower.staged_candidates`).

    Returns ``(σ, (value, Q, λ, b, w))``: all singular values of A (descending; σ̄ is the upper
    bound at these scalings) and, per row, ``value = |λ|`` with λ an eigenvalue of MQ
    (:func:`eigen_score` from the eigenvector estimate ``b = D_L⁻¹u``, returned refined), and
    ``w = D_R v`` (with b, a power-iteration start).  Diagonal scalings may be given as their
    diagonals, ``D_left`` (nw, ΣC) and ``D_right`` (nw, ΣR).  ``screen_rtol`` and ``double_rtol`` are
    passed on (a screened candidate scores 0); every value is a lower bound of μ.  ``eigen``:
    A's Gram eigendecomposition (:func:`robustfdi.robust.mu_lower.gram_eigh`) if computed."""
    s, U, V = leading_singular(A, eigen=eigen)
    nw = M.shape[0]
    frobenius = frobenius_norms(M)
    kept = [np.full(nw, -1.0), np.zeros((nw, structure.n_out, structure.n_in), dtype=complex),
            np.zeros(nw, dtype=complex), np.zeros((nw, structure.n_in), dtype=complex),
            np.zeros((nw, structure.n_out), dtype=complex)]       # value, Q, λ, b, w of the best so far

    def score(rows, u, v):
        Q = structured_unitary(structure, u, v)
        b = left_solve(take_rows(D_left, rows), u)
        b = real_scaled(b, 1.0 / row_norms(b)[:, None])
        val, lam, b = eigen_score(take_rows(M, rows), Q, b, screen_rtol=screen_rtol, return_vectors=True,
                                  frobenius=take_rows(frobenius, rows))
        best = kept[0]
        better = val > best[rows]
        if better.all() and take_rows(best, rows) is best:
            # every row, all better (the first candidate): the new arrays are the best ones
            w = real_scaled(v, D_right) if D_right.ndim == 2 else np.einsum("kij,kj->ki", D_right, v)
            kept[:] = [val.copy(), Q, lam, b, w]
            return val
        k = rows[better]
        best[k], kept[1][k], kept[2][k], kept[3][k] = val[better], Q[better], lam[better], b[better]
        kept[4][k] = (real_scaled(v[better], D_right[k]) if D_right.ndim == 2
                      else np.einsum("kij,kj->ki", D_right[k], v[better]))
        return np.maximum(val, best[rows])

    staged_candidates(structure, U, V, s, score, double_rtol=double_rtol)
    best, Q_best, lam_best, b_best, w_best = kept
    return s, (np.maximum(best, 0.0), Q_best, lam_best, b_best, w_best)


def minimize_dscaled_norm(structure: BlockStructure, M: np.ndarray, x0: np.ndarray, *,
                          rtol: float = 1e-9, gap_rtol: float = 1e-11, max_iter_per_stage: int = 60,
                          sharpness=SHARPNESS, newton_sharpness=NEWTON_SHARPNESS):
    """Minimize σ̄(D_L M D_R⁻¹) over the scalings, batched; return (upper, x_best, certified,
    start): ``certified`` marks the rows finished at the start by the gap certificate below,
    ``start = (σ̄, (value, Q, λ, b, w))`` is :func:`subspace_candidate` at x0 (None without
    ``gap_rtol``): a lower bound's candidate, also where x stays at x0.

    ``rtol``: a BFGS stage stops for a frequency when the smoothed objective decreases
    by less than ``rtol`` (relative, in log scale) in an iteration or its gradient norm
    drops below ``rtol``.  ``upper`` is the smallest true σ̄ evaluated (a valid bound).
    ``gap_rtol``: a frequency is finished (at the start, and after each continuation
    stage) once a structured Q from the leading singular vectors certifies
    ``ρ(MQ) ≥ σ̄·(1 − gap_rtol)``: μ lies in between, so no scaling can lower σ̄ by more
    (``None``: no such stop).  Scalar scalings (full and 1×1 blocks) are optimized by
    :func:`robustfdi.robust.mu_newton.newton_dscaled_norm` over ``newton_sharpness``,
    the others by BFGS (:func:`robustfdi.robust.mu_bfgs.batched_bfgs`) over ``sharpness``.
    """
    scaling = d_scaling(structure)

    def certified(idx, xs):
        Mi = take_rows(M, idx)
        if scaling.scalar:
            D_left, D_right = scaling.diagonals(xs)
            A = scaling.scaled(Mi, xs)
        else:
            parts = scaling.blocks_of(xs)
            D_left, D_right = structure.assemble(parts, "left"), structure.assemble(parts, "right")
            A = D_left @ Mi @ structure.assemble(scaling.inverse_blocks(parts), "right")
        if gap_rtol is None:
            return np.zeros(idx.size, dtype=bool), np.linalg.svd(A, compute_uv=False)[:, 0], None, None, A
        eigen = gram_eigh(A)
        s, candidate = subspace_candidate(structure, Mi, A, D_left, D_right, screen_rtol=_GAP_SCREEN_RTOL,
                                          double_rtol=_GAP_DOUBLE_RTOL, eigen=eigen)
        return candidate[0] >= s[:, 0] * (1.0 - gap_rtol), s[:, 0], candidate, eigen, A

    def separated(idx, xs, t_next):
        # done when σ̄ is simple with (σ₂/σ̄)^t < 1e-16 (sharper surrogates equal log σ̄ near
        # x) and stationary there: x then minimizes the (convex) log σ̄ itself; or certified
        done = certified(idx, xs)[0]
        s = np.linalg.svd(scaling.scaled(M[idx], xs), compute_uv=False)
        if s.shape[1] < 2:
            return np.ones(idx.size, dtype=bool)
        apart = t_next * np.log(np.maximum(s[:, 1], 1e-300) / np.maximum(s[:, 0], 1e-300)) < np.log(1e-16)
        todo = np.flatnonzero(apart & ~done)
        if todo.size:
            _, grad, _ = _evaluate_complex(scaling, M[idx[todo]], xs[todo], t_next)
            done[todo] = np.linalg.norm(grad, axis=1) < _STATIONARY
        return done

    upper, x = np.empty(M.shape[0]), x0.copy()
    done, s0, candidate, eigen, A0 = certified(np.arange(M.shape[0]), x0)
    start = None if candidate is None else (s0, candidate)
    upper[done] = s0[done]
    rest = np.flatnonzero(~done)
    if rest.size and scaling.scalar:
        # nearly certified: most likely at the optimum already, tested there first
        near = start[1][0][rest] >= s0[rest] * (1.0 - _NEARLY_CERTIFIED) if start is not None else None
        # the start's scaled matrix and its Gram eigendecomposition serve the first
        # (stationarity) evaluation at x0
        best, x[rest], _ = newton_dscaled_norm(scaling, M[rest], x0[rest], sharpness=newton_sharpness,
                                               check_first=near,
                                               start_eigen=None if eigen is None else tuple(e[rest] for e in eigen),
                                               start_scaled=A0[rest])
        upper[rest] = np.exp(best)
    elif rest.size:
        best, x[rest] = batched_bfgs(lambda idx, xs, t: _evaluate_complex(scaling, M[rest[idx]], xs, t), x0[rest],
                                      sharpness=sharpness, rtol=rtol, max_iter_per_stage=max_iter_per_stage,
                                      smooth_at=lambda idx, xs, t: separated(rest[idx], xs, t))
        upper[rest] = np.exp(best)
    return upper, x, done, start


# -- mixed real / complex: D-G scaling --------------------------------------------------------
