"""Batched quasi-Newton minimization: one small independent problem per frequency, all
frequencies advanced together by array operations (no Python loop per frequency).

BFGS with Armijo backtracking (Nocedal & Wright 2006, alg. 6.1 and sec. 3.1) on a smooth
surrogate whose sharpness ``t`` is raised stage by stage (continuation): the μ upper
bounds of :mod:`robustfdi.robust.mu_upper` (log-sum-exp of singular values) and
:mod:`robustfdi.robust.mu_upper_mixed` (log-sum-exp of eigenvalues).  Rows that converge
leave the active set, so the cost follows the frequencies still moving.
"""

from __future__ import annotations

import numpy as np

__all__ = ["batched_bfgs", "PARAMETER_LIMIT"]

# Armijo backtracking steps (factor 0.3 each) before a row's BFGS stage gives up.
_MAX_BACKTRACKS = 15
# Bound on every optimization parameter (log-scalings: d ≤ e^60 ≈ 1e26).
PARAMETER_LIMIT = 60.0


def batched_bfgs(evaluate, x0, *, sharpness, rtol, max_iter_per_stage, stop_below=None, smooth_at=None):
    """BFGS with Armijo backtracking on ``evaluate(idx, x, t) -> (f, grad, true_value)``,
    one independent problem per row, for each sharpness ``t`` in turn.

    Returns the smallest true value met per row and the point where it was met.  Rows
    whose true value drops below ``stop_below`` (if given) are finished, and so are rows
    for which ``smooth_at(idx, x, t_next)`` says that the next sharper surrogate equals
    the true objective near x (the maximum is well separated: nothing left to smooth).
    """
    nw, P = x0.shape
    x = x0.copy()
    best = np.full(nw, np.inf)
    best_x = x.copy()

    def track(xs, true, idx):
        better = true < best[idx]
        best[idx[better]] = true[better]
        best_x[idx[better]] = xs[better]

    finished = np.zeros(nw, dtype=bool)
    f, g = np.zeros(nw), np.zeros((nw, P))
    for stage, t in enumerate(sharpness):
        idx = np.flatnonzero(~finished)
        if idx.size == 0:
            break
        f[idx], g[idx], tv = evaluate(idx, x[idx], t)
        track(x[idx], tv, idx)
        H = np.broadcast_to(np.eye(P), (nw, P, P)).copy()
        active = ~finished if stop_below is None else (~finished) & (best >= stop_below)
        for _ in range(max_iter_per_stage):
            ia = np.flatnonzero(active)
            if ia.size == 0:
                break
            ga = g[ia]
            p = -np.einsum("kij,kj->ki", H[ia], ga)
            slope = np.einsum("ki,ki->k", p, ga)
            bad = slope >= 0           # not a descent direction: restart with steepest descent
            if np.any(bad):
                H[ia[bad]] = np.eye(P)
                p[bad] = -ga[bad]
                slope[bad] = -np.einsum("ki,ki->k", ga[bad], ga[bad])
            # cap the first trial step so that no parameter moves by more than 2
            step = np.minimum(1.0, 2.0 / np.maximum(np.max(np.abs(p), axis=1), 1e-300))
            accepted = np.zeros(ia.size, dtype=bool)
            xn, fn, gn = x[ia].copy(), f[ia].copy(), g[ia].copy()
            todo = np.arange(ia.size)
            for _ls in range(_MAX_BACKTRACKS):
                if todo.size == 0:
                    break
                # bounded parameters: where the infimum is not attained (μ = 0, e.g. a
                # nilpotent M) the scalings would otherwise run off to overflow
                xt = np.clip(x[ia[todo]] + step[todo, None] * p[todo], -PARAMETER_LIMIT, PARAMETER_LIMIT)
                ft, gt, tvt = evaluate(ia[todo], xt, t)
                track(xt, tvt, ia[todo])
                ok = ft <= f[ia[todo]] + 1e-4 * step[todo] * slope[todo]
                sel = todo[ok]
                xn[sel], fn[sel], gn[sel] = xt[ok], ft[ok], gt[ok]
                accepted[sel] = True
                todo = todo[~ok]
                step[todo] *= 0.3
            s = xn - x[ia]
            y = gn - g[ia]
            sy = np.einsum("ki,ki->k", s, y)
            upd = accepted & (sy > 1e-16 * np.einsum("ki,ki->k", s, s) + 1e-300)
            if np.any(upd):
                k = ia[upd]
                sk, yk, rho = s[upd], y[upd], 1.0 / sy[upd]
                left = np.eye(P) - rho[:, None, None] * sk[:, :, None] * yk[:, None, :]
                H[k] = left @ H[k] @ np.swapaxes(left, 1, 2) + rho[:, None, None] * sk[:, :, None] * sk[:, None, :]
            decrease = np.abs(f[ia] - fn)
            x[ia], f[ia], g[ia] = xn, fn, gn
            done = (~accepted) | (decrease < rtol * np.maximum(1.0, np.abs(fn))) | (np.linalg.norm(gn, axis=1) < rtol)
            if stop_below is not None:
                done |= best[ia] < stop_below[ia]
            active[ia[done]] = False
        x = best_x.copy()
        if smooth_at is not None and stage + 1 < len(sharpness):
            idx = np.flatnonzero(~finished)
            finished[idx] = smooth_at(idx, x[idx], sharpness[stage + 1])
    return best, best_x
