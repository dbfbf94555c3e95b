"""Batched Newton minimization of the smoothed D-scaled norm for diagonal scalings.

For a structure whose every block is full or 1×1 (:attr:`DScaling.scalar`) the scaled
matrix is elementwise, ``A_rc(x) = M_rc · exp(x_{b(r)} − x_{b(c)})`` (``b`` the block of a
row or column), so ``∂A/∂x_i = S_i ∘ A`` with ``S_i[r, c] = [b(r) = i] − [b(c) = i]``.  The
log-sum-exp surrogate of :mod:`robustfdi.robust.mu_upper`,

    f_t(x) = (1/t) log Σ_k σ_k(A)^t = (1/t) log F + ½ log c,   F = Σ_k (λ_k/c)^{t/2},

(λ_k the eigenvalues of the Gram matrix ``A Aᴴ``, ``c = λ_max``) has the exact Hessian of a
spectral function (Daleckii–Krein; Bhatia, *Matrix Analysis*, thm. V.3.3; Lewis &
Overton 1996, sec. 5):

    ∂²F/∂x_i∂x_j = Σ_k ψ(λ_k) (Ĝ_ij)_kk + Σ_kl ψ^[1](λ_k, λ_l) (Ĝ_i)_kl (Ĝ_j)_lk,

with ``ψ = dF/dλ``, ``ψ^[1]`` its first divided difference and ``Ĝ_i``, ``Ĝ_ij`` the first
and second derivatives of the Gram matrix in its eigenbasis.  A damped Newton step on
the ``b − 1`` free scalings (the last block fixes the gauge) then converges in a few
steps per sharpness stage where BFGS needs tens: every step is one batched ``eigh`` of
the whole active batch plus ``O(b²)`` small matrix products.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from robustfdi.robust.mu_bfgs import PARAMETER_LIMIT
from robustfdi.robust.mu_lower import gram_eigh, take_rows
from robustfdi.robust.mu_scaling import DScaling, d_scaling
from robustfdi.robust.mu_structure import last_axis_sum

__all__ = ["newton_dscaled_norm", "batched_newton"]

# Armijo constant and backtracking factor of the damped Newton step; steps tried per iteration.
_ARMIJO = 1e-4
_BACKTRACK = 0.25
_MAX_BACKTRACKS = 8
# Largest change of a log-scaling in one Newton step (a trust region on the quadratic model).
_MAX_STEP = 2.0
def _divided_difference(u, kappa):
    """D_kl = (u_k^κ − u_l^κ)/(u_k − u_l) (κ u^(κ−1) on the diagonal) for u in [0, 1], batched.

    With δ = |log u_k − log u_l| and u_h the larger: ``D = u_h^(κ−1)·expm1(−κδ)/expm1(−δ)``,
    which neither cancels (expm1) nor overflows (u_h ≤ 1, the ratio ≤ κ); the limit δ → 0 is
    κ u^(κ−1)."""
    with np.errstate(divide="ignore", under="ignore", invalid="ignore"):
        logu = np.log(np.maximum(u, 1e-300))
        top = np.exp((kappa - 1.0) * logu)          # monotone in u: the pair's larger one below
        delta = np.abs(logu[:, :, None] - logu[:, None, :])
        ratio = np.where(delta > 0, np.expm1(-kappa * delta) / np.expm1(-delta), kappa)
    return np.maximum(top[:, :, None], top[:, None, :]) * ratio


class _ScaledGram:
    """The block patterns S_i of a scalar-scaled structure, on the smaller Gram side."""

    def __init__(self, scaling: DScaling):
        st = scaling.structure
        self.scaling = scaling
        self.transpose = st.n_in > st.n_out
        b = len(st)
        rows = (st.in_block[None, :] == np.arange(b)[:, None]).astype(float)     # (b, ΣC)
        cols = (st.out_block[None, :] == np.arange(b)[:, None]).astype(float)    # (b, ΣR)
        S = rows[:, :, None] - cols[:, None, :]                                    # (b, ΣC, ΣR)
        free = S[:-1]                                   # the last block fixes the gauge
        self.S = np.swapaxes(free, 1, 2) if self.transpose else free
        p = self.S.shape[0]
        self.pairs = [(i, j) for i in range(p) for j in range(i, p)]
        self.pair_masks = [self.S[i] * self.S[j] for i, j in self.pairs]      # ∂²A/∂x_i∂x_j = S_i S_j ∘ A

    def values(self, M, x, t, eigen=None, scaled=None):
        """(f_t, log σ̄, log(σ₂/σ̄), derivatives) at each row of x (nw, b), where
        ``derivatives(sel=None)`` returns (∇f_t, ∇²f_t) with respect to x[:, :-1] of the rows
        ``sel`` (all rows if None) from this evaluation's eigendecomposition: a line search
        needs them only at the points it accepts.  ``eigen``: the Gram eigendecomposition of
        the scaled matrix at x (:func:`robustfdi.robust.mu_lower.gram_eigh`), and ``scaled`` that
        matrix (:meth:`DScaling.scaled`), where the caller has them already."""
        A = self.scaling.scaled(M, x) if scaled is None else scaled
        if self.transpose:
            A = np.conj(np.swapaxes(A, 1, 2))
        lam, V = gram_eigh(A) if eigen is None else eigen
        c = np.maximum(lam[:, -1], 1e-150)          # c² stays a normal number
        u = np.clip(lam / c[:, None], 0.0, 1.0)
        u[:, -1] = 1.0                    # also where A = 0 (λ_max = 0 < c)
        with np.errstate(divide="ignore", under="ignore"):
            power = np.exp(0.5 * t * np.log(np.maximum(u, 1e-300)))               # u^{t/2}
        F = last_axis_sum(power)
        f = np.log(F) / t + 0.5 * np.log(c)
        second = 0.5 * np.log(np.maximum(u[:, -2], 1e-300)) if u.shape[1] > 1 else np.full(x.shape[0], -np.inf)

        def derivatives(sel=None):
            if sel is None:
                return self._derivatives(A, V, u, c, power, F, t)
            return self._derivatives(A[sel], V[sel], u[sel], c[sel], power[sel], F[sel], t)

        return f, 0.5 * np.log(c), second, derivatives

    def _derivatives(self, A, V, u, c, power, F, t):
        """(∇f_t, ∇²f_t) from the Gram eigendecomposition (V, u·c) of the scaled A."""
        kappa = 0.5 * t - 1.0
        psi = 0.5 * t * power / np.maximum(u, 1e-300) / c[:, None]                 # dF/dλ_k
        psi1 = 0.5 * t * _divided_difference(u, kappa) / (c * c)[:, None, None]   # ψ^[1]
        VH = np.conj(np.swapaxes(V, 1, 2))
        Y = VH @ A
        Yi = [VH @ (Si * A) for Si in self.S]
        YH, Y_conj, Yi_conj = np.conj(np.swapaxes(Y, 1, 2)), np.conj(Y), [np.conj(Yk) for Yk in Yi]
        Gi = []
        for Yk in Yi:
            P = Yk @ YH
            Gi.append(P + np.conj(np.swapaxes(P, 1, 2)))
        D1 = np.stack(Gi, axis=1)                                             # (nw, p, n, n)
        grad_F = np.einsum("kiaa,ka->ki", D1.real, psi)
        # Σ_ab ψ^[1]_ab (Ĝ_i)_ab (Ĝ_j)_ba with (Ĝ_j)_ba = conj((Ĝ_j)_ab): one batched product
        flat = D1.reshape(D1.shape[0], D1.shape[1], -1)
        weighted = flat * psi1.reshape(psi1.shape[0], 1, -1)
        hess_F = np.real(weighted @ np.conj(np.swapaxes(flat, 1, 2)))
        for (i, j), Sij in zip(self.pairs, self.pair_masks):
            Yij = VH @ (Sij * A)
            diag = 2.0 * np.real(last_axis_sum(Yij * Y_conj + Yi[i] * Yi_conj[j]))
            second = np.einsum("ka,ka->k", diag, psi)
            hess_F[:, i, j] += second
            if i != j:
                hess_F[:, j, i] += second
        grad = grad_F / (t * F[:, None])
        hess = hess_F / (t * F[:, None, None]) - t * grad[:, :, None] * grad[:, None, :]
        return grad, hess


@lru_cache(maxsize=64)
def _scaled_gram(structure) -> _ScaledGram:
    """The :class:`_ScaledGram` of a structure, built once (~17 µs of index arrays a call)."""
    return _ScaledGram(d_scaling(structure))


# The Newton direction floors the Hessian's eigenvalues at this fraction of the largest.
_EIGEN_FLOOR = 1e-10


def _newton_direction(grad, hess):
    """−H⁻¹g with H made positive definite (eigenvalues floored at ``_EIGEN_FLOOR`` of the
    largest), scaled so that no parameter moves by more than ``_MAX_STEP``; the steepest-descent
    direction where H vanishes (a linear objective: μ = 0 with the infimum not attained).
    For more than two parameters, a batch whose every H is positive definite beyond the floor
    (:func:`_clear_of_floor`) is solved directly, ``−H⁻¹g`` being then the floored step itself;
    the eigendecomposition only serves batches where the floor acts."""
    H = 0.5 * (hess + np.swapaxes(hess, 1, 2))
    if H.shape[1] > 2 and _clear_of_floor(H):
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            step = -np.linalg.solve(H, grad[:, :, None])[:, :, 0]
    else:
        w, Q = _symmetric_eigh(H)
        floor = _EIGEN_FLOOR * np.max(np.abs(w), axis=1)
        w = np.maximum(w, floor[:, None])
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            step = -np.einsum("kij,kj->ki", Q, np.einsum("kji,kj->ki", Q, grad) / w)
    flat = ~np.all(np.isfinite(step), axis=1)
    step[flat] = -grad[flat]
    big = np.max(np.abs(step), axis=1)
    return step * np.minimum(1.0, _MAX_STEP / np.maximum(big, 1e-300))[:, None]


def _clear_of_floor(H) -> bool:
    """Whether every symmetric H (nw, p, p) of the batch has λ_min > ``_EIGEN_FLOOR``·λ_max:
    true where the Cholesky factorization of ``H − τI`` with ``τ = _EIGEN_FLOOR·‖H‖_F ≥
    _EIGEN_FLOOR·λ_max`` exists for every matrix (LAPACK ``potrf``, a tenth of an
    eigendecomposition's cost for 4×4)."""
    tau = _EIGEN_FLOOR * np.sqrt(np.sum(H * H, axis=(1, 2)))
    if not np.all(np.isfinite(tau)):
        return False
    try:
        factor = np.linalg.cholesky(H - tau[:, None, None] * np.eye(H.shape[1]))
    except np.linalg.LinAlgError:
        return False
    return bool(np.all(np.isfinite(factor)))


def _symmetric_eigh(H):
    """(w, Q) of the real symmetric batch H (nw, p, p), ascending as ``np.linalg.eigh``; for
    p ≤ 2 in closed form: the rotation by θ = ½·atan2(2h₁₂, h₁₁ − h₂₂) diagonalizes a 2×2 H,
    with eigenvalues m ± r, m = (h₁₁ + h₂₂)/2, r = hypot((h₁₁ − h₂₂)/2, h₁₂) (absolute error
    of order ε‖H‖, as LAPACK's)."""
    p = H.shape[1]
    if p == 1:
        return H[:, :, 0], np.ones_like(H)
    if p != 2:
        return np.linalg.eigh(H)
    a, b, d = H[:, 0, 0], H[:, 0, 1], H[:, 1, 1]
    m, r = 0.5 * (a + d), np.hypot(0.5 * (a - d), b)
    theta = 0.5 * np.arctan2(2.0 * b, a - d)
    c, s = np.cos(theta), np.sin(theta)
    # (c, s) belongs to m + r, (−s, c) to m − r
    Q = np.empty_like(H)
    Q[:, 0, 0], Q[:, 1, 0], Q[:, 0, 1], Q[:, 1, 1] = -s, c, c, s
    w = np.empty((H.shape[0], 2))
    w[:, 0], w[:, 1] = m - r, m + r
    return w, Q


def batched_newton(evaluate, z0, *, sharpness, max_newton: int = 8, rtol: float = 1e-12, stop_below=None,
                   lower=-PARAMETER_LIMIT, upper=PARAMETER_LIMIT, check_first=None, evaluate_first=None):
    """Damped Newton minimization of ``evaluate(rows, z, t) -> (f, true, separation, derivatives)``
    (``derivatives(sel=None) -> (∇f, ∇²f)`` of the evaluated rows ``sel``, all if None: the
    line search asks for them only at the trial points it accepts), one independent problem
    per row, for each sharpness ``t`` in turn (continuation), all rows advanced by array
    operations; return (smallest true value met, its z, finished).

    Steps are :func:`_newton_direction` with Armijo backtracking, z clipped to
    [``lower``, ``upper``].  A stage stops for a row when the Newton decrement ``gᵀH⁻¹g``
    falls below ``rtol`` or the line search fails.  A row is finished (leaves the active set)
    when its stage converged where ``t·separation < log 1e-16`` (the surrogate's weight on the
    second eigenvalue is below 1e-16: it equals the true objective near z, so z minimizes the
    convex true objective), or when its true value drops below ``stop_below`` (per row), or
    when it took no step in a stage and is also stationary for the last, sharpest surrogate
    (:func:`_stationary_at`, one evaluation instead of the stages between).  Rows marked in
    ``check_first`` (e.g. already nearly certified) are tested for that stationarity at z0
    before any stage, evaluated by ``evaluate_first`` (same contract as ``evaluate``, for z0
    only: e.g. reusing work done there) where given.
    """
    z = z0.copy()
    nw = z.shape[0]
    best = np.full(nw, np.inf)
    best_z = z.copy()
    done = np.zeros(nw, dtype=bool)

    def track(idx, zs, true):
        better = true < best[idx]
        best[idx[better]] = true[better]
        best_z[idx[better]] = zs[better]

    if check_first is not None and len(sharpness) > 1:
        done |= _stationary_at(evaluate if evaluate_first is None else evaluate_first, np.flatnonzero(check_first),
                               z, sharpness[-1], rtol, track)
    for stage, t in enumerate(sharpness):
        active = np.flatnonzero(~done)
        if active.size == 0:
            break
        f, true, separation, derivatives = evaluate(active, z[active], t)
        g, H = derivatives()
        track(active, z[active], true)
        smooth = np.zeros(nw, dtype=bool)
        moved = np.zeros(nw, dtype=bool)
        for _ in range(max_newton):
            if stop_below is not None:
                going = best[active] >= stop_below[active]
                active, f, g, H, separation = active[going], f[going], g[going], H[going], separation[going]
            if active.size == 0:
                break
            step = _newton_direction(g, H)
            slope = np.einsum("ki,ki->k", step, g)
            moving = slope < -rtol
            smooth[active[~moving]] = t * separation[~moving] < np.log(1e-16)
            active, f, g, H, step, slope, separation = (active[moving], f[moving], g[moving], H[moving],
                                                        step[moving], slope[moving], separation[moving])
            alpha = np.ones(active.size)
            accepted = np.zeros(active.size, dtype=bool)
            # only the accepted rows are kept below
            fn, gn, Hn, sn = np.empty_like(f), np.empty_like(g), np.empty_like(H), np.empty_like(separation)
            todo = np.arange(active.size)
            for _ls in range(_MAX_BACKTRACKS):
                if todo.size == 0:
                    break
                rows = active[todo]
                trial = np.clip(z[rows] + alpha[todo, None] * step[todo], lower, upper)
                ft, tt, st, derivatives = evaluate(rows, trial, t)
                track(rows, trial, tt)
                ok = ft <= f[todo] + _ARMIJO * alpha[todo] * slope[todo]
                sel = todo[ok]
                z[active[sel]] = trial[ok]
                moved[active[sel]] = True
                if sel.size:
                    fn[sel], sn[sel] = ft[ok], st[ok]
                    gn[sel], Hn[sel] = derivatives(None if sel.size == ok.size else np.flatnonzero(ok))
                accepted[sel] = True
                todo = todo[~ok]
                alpha[todo] *= _BACKTRACK
            active, f, g, H, separation = (active[accepted], fn[accepted], gn[accepted], Hn[accepted],
                                           sn[accepted])
        z = best_z.copy()
        done |= smooth
        if stop_below is not None:
            done |= best < stop_below
        if stage + 1 < len(sharpness):
            done |= _stationary_at(evaluate, np.flatnonzero(~done & ~moved), z, sharpness[-1], rtol, track)
    return best, best_z, done


def _stationary_at(evaluate, rows, z, t, rtol, track):
    """(nw,) mask of the ``rows`` whose Newton decrement at sharpness t is below ``rtol`` at z.

    A row that took no step in a continuation stage sits at that stage's stationary point;
    where it is also stationary for the sharpest surrogate, the stages between cannot move it
    to a better point of the (convex) last one, so it is finished without them."""
    out = np.zeros(z.shape[0], dtype=bool)
    if rows.size == 0:
        return out
    _, true, _, derivatives = evaluate(rows, z[rows], t)
    g, H = derivatives()
    track(rows, z[rows], true)
    out[rows] = np.einsum("ki,ki->k", _newton_direction(g, H), g) >= -rtol
    return out


def newton_dscaled_norm(scaling: DScaling, M, x0, *, sharpness, max_newton: int = 8, rtol: float = 1e-12,
                        check_first=None, start_eigen=None, start_scaled=None):
    """Minimize σ̄(D_L M D_R⁻¹) over scalar scalings by :func:`batched_newton` on the smoothed
    objective (the last block's scaling fixed at 1); return (best log σ̄, its x, finished).
    The reported value is the smallest true log σ̄ evaluated: a valid bound whatever the
    iteration does.  ``check_first``: see :func:`batched_newton`.  ``start_eigen``: the Gram
    eigendecomposition (:func:`robustfdi.robust.mu_lower.gram_eigh`) of the scaled matrix at
    x0, and ``start_scaled`` that matrix (:meth:`DScaling.scaled` of M at x0), reused by the
    ``check_first`` evaluation where x0's last scaling is already 1."""
    gram = _scaled_gram(scaling.structure)
    x = x0 - x0[:, -1:]
    if gram.S.shape[0] == 0:          # one block: nothing to scale
        A = scaling.scaled(M, x)
        top = np.linalg.eigvalsh(A @ np.conj(np.swapaxes(A, 1, 2)))[:, -1]
        return 0.5 * np.log(np.maximum(top, 1e-300)), x, np.ones(x.shape[0], dtype=bool)
    pad = np.zeros((1, 1))

    def evaluate(rows, z, t, eigen=None, scaled=None):
        x = np.concatenate([z, np.broadcast_to(pad, (z.shape[0], 1))], axis=1)
        return gram.values(M[rows] if scaled is None else None, x, t, eigen=eigen, scaled=scaled)

    first = None
    if start_eigen is not None and np.all(x0[:, -1] == 0):
        # x = x0 here: the scaled matrix at z0 is the one start_eigen decomposes
        def first(rows, z, t):
            return evaluate(rows, z, t, tuple(take_rows(e, rows) for e in start_eigen),
                            None if start_scaled is None else take_rows(start_scaled, rows))

    best, z, done = batched_newton(evaluate, x[:, :-1], sharpness=sharpness, max_newton=max_newton, rtol=rtol,
                                   check_first=check_first, evaluate_first=first)
    return best, np.concatenate([z, np.zeros((z.shape[0], 1))], axis=1), done
