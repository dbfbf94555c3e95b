"""μ analysis of a stable closed loop: robust stability, nominal and robust performance.

For the closed loop ``M(s)`` (inputs: the perturbation outputs, then the exogenous
inputs; outputs: the perturbation inputs, then the errors) and the robust-performance
structure ``blocks`` (uncertainty blocks first, the ``performance_blocks`` last rows
the fictitious performance block), the paper's eqs. 18–22 (Skogestad & Postlethwaite
sec. 8.10):

* RS ⇔ ``sup_ω μ_Δu(M11(jω)) < 1`` (uncertainty blocks on M11);
* NP ⇔ ``sup_ω μ_ΔP(M22(jω)) < 1`` (σ̄(M22) for one full performance block);
* RP ⇔ ``sup_ω μ_Δ(M(jω)) < 1`` (the full structure).

Each is bracketed by :func:`robustfdi.robust.mu.mussv` on a frequency grid that is
refined around every peak: each local maximum of the upper bound within
``peak_fraction`` of the largest is bracketed by its grid neighbours and the bracket is
shrunk by repeated dense local sampling (``refine_points`` per round) until it is
narrower than ``peak_xtol`` decades, so the peak reported is the peak of the curve,
not of the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from robustfdi.errors import InputError
from robustfdi.robust.mu_bounds import MuBounds, mussv
from robustfdi.robust.mu_structure import BlockStructure
from robustfdi.robust.frequency_response import PreparedResponse

__all__ = ["MuPeak", "MuAnalysis", "mu_analysis"]


@dataclass(frozen=True)
class MuPeak:
    """Peak of a μ curve: ``upper`` (largest upper bound, at ``frequency`` rad/s) and
    ``lower`` (largest lower bound on the grid, so ``lower ≤ sup_ω μ``)."""

    upper: float
    lower: float
    frequency: float

    def to_dict(self) -> dict:
        return {"upper": self.upper, "lower": self.lower, "frequency": self.frequency}


@dataclass(frozen=True)
class MuAnalysis:
    """RS, NP and RP bounds versus frequency (``w`` rad/s, the refined grid) and their peaks.

    ``rp_bounds`` keeps the full :class:`MuBounds` of the RP computation on ``w``
    (D scales, perturbations) for D-scale fitting or worst-case analysis.
    """

    w: np.ndarray
    rs_upper: np.ndarray
    rs_lower: np.ndarray
    np_upper: np.ndarray
    np_lower: np.ndarray
    rp_upper: np.ndarray
    rp_lower: np.ndarray
    rs_peak: MuPeak
    np_peak: MuPeak
    rp_peak: MuPeak
    blocks: tuple
    performance_blocks: int
    rp_bounds: MuBounds

    @property
    def robustly_stable(self) -> bool:
        return self.rs_peak.upper < 1.0

    @property
    def nominal_performance(self) -> bool:
        return self.np_peak.upper < 1.0

    @property
    def robust_performance(self) -> bool:
        return self.rp_peak.upper < 1.0

    def to_dict(self) -> dict:
        """Curves and peaks (the D scales and perturbations are left out)."""
        return {
            "w": self.w.tolist(),
            "rs_upper": self.rs_upper.tolist(), "rs_lower": self.rs_lower.tolist(),
            "np_upper": self.np_upper.tolist(), "np_lower": self.np_lower.tolist(),
            "rp_upper": self.rp_upper.tolist(), "rp_lower": self.rp_lower.tolist(),
            "rs_peak": self.rs_peak.to_dict(), "np_peak": self.np_peak.to_dict(),
            "rp_peak": self.rp_peak.to_dict(),
            "blocks": [list(r) for r in self.blocks], "performance_blocks": self.performance_blocks,
        }


def _check_closed_loop(sys, stability_margin):
    if not isinstance(sys, control.StateSpace):
        raise InputError(f"mu_analysis needs a control.StateSpace closed loop, got {type(sys).__name__}")
    if sys.dt not in (None, 0):
        raise InputError("mu_analysis handles continuous-time closed loops only (dt = 0)")
    A = np.asarray(sys.A, dtype=float)
    if not np.all(np.isfinite(A)):
        raise InputError("closed-loop A matrix has non-finite entries")
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0)
    unstable = poles.real >= -stability_margin * np.maximum(1.0, np.abs(poles))
    if np.any(unstable):
        p = poles[np.argmax(poles.real)]
        raise InputError(f"the closed loop is not stable: pole {p.real:.6g}{p.imag:+.6g}j "
                         f"(mu bounds robustness only for a nominally stable loop)")
    return poles


def _default_grid(poles, points):
    """Log grid two decades beyond the pole magnitudes, plus the lightly damped natural frequencies."""
    mags = np.abs(poles[np.abs(poles) > 0])
    lo = 1e-2 * (mags.min() if mags.size else 1.0)
    hi = 1e2 * (mags.max() if mags.size else 1.0)
    lo, hi = min(lo, 1e-3), max(hi, 1e3)
    w = np.logspace(np.log10(lo), np.log10(hi), points)
    resonant = poles[(poles.imag > 0) & (-poles.real < 0.5 * np.abs(poles))]
    return np.unique(np.concatenate([w, np.abs(resonant)]))


class _Curve:
    """One μ problem (sub-matrix selector + structure) evaluated on a growing grid.
    ``response``: the closed loop's :class:`PreparedResponse`, shared by the curves."""

    def __init__(self, response, rows, cols, blocks):
        self.response, self.rows, self.cols, self.blocks = response, rows, cols, blocks

    def evaluate(self, w, options):
        G = self.response(w)[:, self.rows][:, :, self.cols]
        return mussv(G, self.blocks, **options)


def _concatenate(a: MuBounds, b: MuBounds) -> MuBounds:
    """Two batch MuBounds (same structure) joined along the frequency axis."""
    def cat(x, y):
        return np.concatenate([np.asarray(x), np.asarray(y)], axis=0)
    return MuBounds(upper=cat(a.upper, b.upper), lower=cat(a.lower, b.lower), D=cat(a.D, b.D),
                    D_right=cat(a.D_right, b.D_right),
                    D_blocks=tuple(cat(x, y) for x, y in zip(a.D_blocks, b.D_blocks)),
                    G_left=cat(a.G_left, b.G_left), G_middle=cat(a.G_middle, b.G_middle),
                    G_right=cat(a.G_right, b.G_right), Delta=cat(a.Delta, b.Delta), blocks=a.blocks,
                    lower_fallback=cat(a.lower_fallback, b.lower_fallback))


def _select(a: MuBounds, index) -> MuBounds:
    """The frequencies ``index`` (an index array) of a batch MuBounds."""
    return MuBounds(upper=a.upper[index], lower=a.lower[index], D=a.D[index], D_right=a.D_right[index],
                    D_blocks=tuple(np.asarray(d)[index] for d in a.D_blocks), G_left=a.G_left[index],
                    G_middle=a.G_middle[index], G_right=a.G_right[index], Delta=a.Delta[index], blocks=a.blocks,
                    lower_fallback=np.asarray(a.lower_fallback)[index])


def _replace(a: MuBounds, k: int, single: MuBounds) -> MuBounds:
    """``a`` with frequency ``k`` replaced by the one-frequency batch ``single``."""
    n = a.upper.size
    joined = _concatenate(a, single)
    index = np.arange(n)
    index[k] = n
    return _select(joined, index)


def _local_maxima(values, fraction, limit):
    """Indices of the local maxima of ``values`` within ``fraction`` of the largest (at most ``limit``)."""
    n = values.size
    if n == 1:
        return np.array([0])
    left = np.r_[-np.inf, values[:-1]]
    right = np.r_[values[1:], -np.inf]
    peaks = np.flatnonzero((values >= left) & (values >= right) & (values >= fraction * values.max()))
    return peaks[np.argsort(values[peaks])[::-1][:limit]]


def _refine(curve: _Curve, w, upper, *, fraction, limit, points, xtol, max_rounds, options):
    """(new frequencies around each peak of ``upper`` on ``w`` (sorted), by bracket
    shrinking, and the curve's :class:`MuBounds` there, or None if there are none).

    All peaks of the curve are refined together: each round samples ``points`` interior
    points of every open bracket in one batched :func:`mussv` call, then shrinks each
    bracket to the neighbours of its best point so far.
    """
    logw = np.log10(w)
    peaks = _local_maxima(upper, fraction, limit)
    lo = logw[np.maximum(peaks - 1, 0)]
    hi = logw[np.minimum(peaks + 1, w.size - 1)]
    center, best = logw[peaks].copy(), upper[peaks].copy()
    added, found = [], []
    for _ in range(max_rounds):
        open_ = np.flatnonzero(hi - lo >= xtol)
        if open_.size == 0:
            break
        trial = np.stack([np.linspace(lo[k], hi[k], points + 2)[1:-1] for k in open_])   # (peaks, points)
        found.append(curve.evaluate(10.0 ** trial.ravel(), options))
        vals = found[-1].upper.reshape(trial.shape)
        added.append(trial.ravel())
        for row, k in enumerate(open_):
            j = int(np.argmax(vals[row]))
            if vals[row, j] > best[k]:
                center[k], best[k] = trial[row, j], vals[row, j]
            # new bracket: the sampled neighbours of the best point, ignoring samples that
            # coincide with it up to rounding (a symmetric bracket samples its own centre)
            pts = np.r_[lo[k], trial[row], hi[k]]
            tie = 1e-9 * (hi[k] - lo[k])
            below, above = pts[pts < center[k] - tie], pts[pts > center[k] + tie]
            lo[k] = below.max() if below.size else lo[k]
            hi[k] = above.min() if above.size else hi[k]
    if not added:
        return np.zeros(0), None
    bounds = found[0]
    for more in found[1:]:
        bounds = _concatenate(bounds, more)
    return 10.0 ** np.concatenate(added), bounds


def _on_points(curve: _Curve, points, known_w, known: MuBounds | None, options) -> MuBounds:
    """The curve's bounds at ``points``: taken from ``known`` (the bounds at ``known_w``)
    where a point is one of ``known_w``, evaluated for the others.  :func:`mussv` bounds
    each frequency by itself, so a bound taken over is that of a new evaluation up to the
    rounding of the frequency response, which BLAS computes in a batch-size-dependent order
    (≤ 1.5e-14 relative measured on the paper's D-K and H∞ loops; both are certified bounds)."""
    if known is None or known_w.size == 0:
        return curve.evaluate(points, options)
    order = np.argsort(known_w, kind="stable")
    position = np.minimum(np.searchsorted(known_w[order], points), known_w.size - 1)
    hit = known_w[order][position] == points
    source = np.empty(points.size, dtype=int)
    source[hit] = order[position[hit]]
    missing = points[~hit]
    source[~hit] = known_w.size + np.arange(missing.size)
    if missing.size:
        known = _concatenate(known, curve.evaluate(missing, options))
    return _select(known, source)


def mu_analysis(closed_loop, blocks, w=None, *, performance_blocks: int = 1, grid_points: int = 200,
                peak_fraction: float = 0.8, max_peaks: int = 4, refine_points: int = 9,
                peak_xtol: float = 1e-8, max_refine_rounds: int = 16, stability_margin: float = 1e-9,
                grid_lower_iterations: int = 60, peak_lower_iterations: int = 2000, peak_lower_starts: int = 10,
                edge_decades: int = 6, **mussv_options) -> MuAnalysis:
    """RS, NP and RP μ bounds of a stable closed loop versus frequency (the paper's eqs. 18–22).

    Parameters
    ----------
    closed_loop : control.StateSpace, continuous time, inputs [perturbation outputs,
        exogenous], outputs [perturbation inputs, errors], e.g. ``norms.lft_lower(P, K, ...)``.
    blocks : the RP structure in MATLAB ``mussv`` rows, uncertainty blocks first and the
        ``performance_blocks`` performance block(s) last (e.g. ``[[1, 1], [5, 2]]``).
    w : base frequency grid in rad/s (positive); default ``grid_points`` log-spaced
        frequencies two decades beyond the closed-loop pole magnitudes plus the natural
        frequencies of its lightly damped poles.
    edge_decades : if a curve peaks at an end of the grid (still rising, e.g. toward
        ω → ∞), the grid is extended by this many decades on that side, one point each.
    peak_fraction, max_peaks : refine every local maximum of an upper-bound curve within
        this fraction of its largest value (at most ``max_peaks`` per curve).
    refine_points, peak_xtol, max_refine_rounds : points per refinement round, and the
        bracket width (decades) or round count at which refinement stops.
    stability_margin : poles with real part ≥ −margin·max(1, |p|) count as unstable.
    grid_lower_iterations : power-iteration limit of the lower bound on the grid;
        ``peak_lower_iterations`` and ``peak_lower_starts`` are used again at each curve's
        peak frequency, whose lower bound matters most.
    mussv_options : passed on to :func:`mussv`.

    Raises InputError for an unstable or discrete-time loop, a structure that does not
    match the loop's size, or no uncertainty block.
    """
    st = BlockStructure(blocks)
    if not 1 <= performance_blocks < len(st):
        raise InputError(f"performance_blocks = {performance_blocks} must leave at least one uncertainty "
                         f"block in the {len(st)}-block structure {st.rows.tolist()}")
    poles = _check_closed_loop(closed_loop, stability_margin)
    ny, nu = closed_loop.noutputs, closed_loop.ninputs
    if (ny, nu) != (st.n_in, st.n_out):
        raise InputError(f"closed loop has {ny} outputs and {nu} inputs; the structure {st.rows.tolist()} "
                         f"needs (sum C, sum R) = ({st.n_in}, {st.n_out})")
    if w is None:
        base = _default_grid(poles, grid_points)
    else:
        base = np.unique(np.asarray(w, dtype=float).ravel())
        if base.size == 0 or not np.all(np.isfinite(base)) or base[0] <= 0:
            raise InputError("frequency grid w must be non-empty, finite and positive (rad/s)")
    last_uncertainty = st.blocks[-performance_blocks - 1]
    n_unc_in, n_unc_out = last_uncertainty.rows.stop, last_uncertainty.cols.stop
    rows = st.rows.tolist()
    response = PreparedResponse(closed_loop)  # one eigen- and Schur decomposition for every batch
    curves = {
        "rs": _Curve(response, np.arange(n_unc_in), np.arange(n_unc_out), rows[:-performance_blocks]),
        "np": _Curve(response, np.arange(n_unc_in, ny), np.arange(n_unc_out, nu), rows[-performance_blocks:]),
        "rp": _Curve(response, np.arange(ny), np.arange(nu), rows),
    }
    grid_options = {"lower_iterations": grid_lower_iterations, **mussv_options}
    peak_options = {"lower_iterations": peak_lower_iterations, "lower_starts": peak_lower_starts, **mussv_options}
    bounds = {name: c.evaluate(base, grid_options) for name, c in curves.items()}
    # a curve still rising at an end of the grid: extend it by decades on that side
    at_low = any(int(np.argmax(b.upper)) == 0 for b in bounds.values())
    at_high = any(int(np.argmax(b.upper)) == base.size - 1 for b in bounds.values())
    steps = 10.0 ** np.arange(1, edge_decades + 1)
    ends = np.r_[base[0] / steps if at_low else [], base[-1] * steps if at_high else []]
    if ends.size:
        order = np.argsort(np.r_[base, ends])
        bounds = {name: _select(_concatenate(bounds[name], c.evaluate(ends, grid_options)), order)
                  for name, c in curves.items()}
        base = np.r_[base, ends][order]
    refined = {name: _refine(c, base, bounds[name].upper, fraction=peak_fraction, limit=max_peaks,
                             points=refine_points, xtol=peak_xtol, max_rounds=max_refine_rounds,
                             options=grid_options) for name, c in curves.items()}
    # every curve on every refined frequency; a curve's own refinement points are not evaluated again
    extra = np.setdiff1d(np.concatenate([points for points, _ in refined.values()]), base)
    grid = np.r_[base, extra]
    order = np.argsort(grid)
    grid = grid[order]
    for name, c in curves.items():
        if extra.size:
            on_extra = _on_points(c, extra, *refined[name], grid_options)
            bounds[name] = _select(_concatenate(bounds[name], on_extra), order)
        # the peak's lower bound with a longer, multi-start power iteration
        k = int(np.argmax(bounds[name].upper))
        thorough = c.evaluate(grid[k:k + 1], peak_options)
        if thorough.lower[0] > bounds[name].lower[k]:
            bounds[name] = _replace(bounds[name], k, thorough)

    def peak(b):
        k = int(np.argmax(b.upper))
        return MuPeak(upper=float(b.upper[k]), lower=float(np.max(b.lower)), frequency=float(grid[k]))

    return MuAnalysis(
        w=grid,
        rs_upper=bounds["rs"].upper, rs_lower=bounds["rs"].lower,
        np_upper=bounds["np"].upper, np_lower=bounds["np"].lower,
        rp_upper=bounds["rp"].upper, rp_lower=bounds["rp"].lower,
        rs_peak=peak(bounds["rs"]), np_peak=peak(bounds["np"]), rp_peak=peak(bounds["rp"]),
        blocks=tuple(tuple(r) for r in rows), performance_blocks=performance_blocks,
        rp_bounds=bounds["rp"],
    )
