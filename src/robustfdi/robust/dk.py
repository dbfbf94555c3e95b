"""μ synthesis by D-K iteration (the paper's section 3, eq. 24; its Table 1).

D-K iteration approximately solves ``min_K min_D ‖D F_l(P, K) D⁻¹‖∞`` by alternating
(Doyle 1985; Balas, Doyle, Glover, Packard & Smith, *μ-Analysis and Synthesis Toolbox*;
Zhou, Doyle & Glover 1996, sec. 11.6; Skogestad & Postlethwaite 2005, sec. 8.12):

1. **K step**: with the D scales fixed as stable, minimum-phase transfer functions,
   synthesize the H∞ controller of the scaled plant ``D_L P D_R⁻¹``
   (:func:`robustfdi.robust.hinf.hinfsyn`; ``γ`` achieved is certified by the independent
   :func:`robustfdi.robust.norms.cross_checked_hinf_norm`).
2. **μ step**: μ bounds of the *unscaled* closed loop ``F_l(P, K)`` on a frequency grid
   (:func:`robustfdi.robust.mu.mussv`), with the optimal scalings ``d_i(ω)``.
3. **D step**: fit each ``d_i(ω)`` by a stable, minimum-phase rational ``d̂_i(s)``
   (:mod:`robustfdi.robust.dscale`).  The fit weights are the curvature of
   σ̄(D F_l D⁻¹) in ln d_i (how much a fit error raises the bound there) times
   (μ̄(ω)/max μ̄)² (emphasis where μ is near its peak); on the S&P distillation example
   this weighting is what takes D-K from a 1.045 plateau to 1.02.  The order of each fit
   is the smallest whose fitted scaling keeps ``max_ω σ̄(D̂ F_l(P,K) D̂⁻¹)`` within
   ``order_rtol`` of the largest order's (a larger order only buys a bigger controller).
   A common factor on all d̂_i (which leaves D F_l D⁻¹ unchanged) balances the scaled
   plant's exogenous channels before the next K step.

Practice built in: iterations need not decrease μ monotonically (the paper's Table 1:
1.419, 1.918, 1.362, 0.974), so the best iterate is kept and returned; the K step may use
a slightly suboptimal γ (``gamma_factor``), which gives better-conditioned controllers;
the loop stops on a relative tolerance, on ``patience`` iterations without improvement,
or at ``max_iter``; each finished iteration is reported to ``progress`` and a
``KeyboardInterrupt`` returns the best controller found so far (``interrupted=True``).

The returned ``mu_peak`` is not the iteration's own number: the best controller's closed
loop is re-analysed by :func:`robustfdi.robust.mu.mu_analysis` on its own adaptive grid
(refined around the peak), independent of the iteration grid.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control
import numpy as np

from robustfdi.errors import InputError, RobustFDIError, VerificationError
from robustfdi.robust.dscale import full_block_dimensions, scale_plant, select_magnitude_fit
from robustfdi.robust.hinf import hinf_controller, hinfsyn
from robustfdi.robust.mu import mu_analysis, mussv
from robustfdi.robust.norms import freqresp, lft_lower

__all__ = ["DKIteration", "DKResult", "dksyn", "default_frequency_grid"]

# Smallest fit weight relative to the largest curvature (keeps every point in the fit).
_CURVATURE_FLOOR = 1e-6


def default_frequency_grid(w_min: float = 1e-6, w_max: float = 1e3, points: int = 181) -> np.ndarray:
    """The iteration grid used when none is given: ``points`` log-spaced frequencies
    from ``w_min`` to ``w_max`` rad/s (default 20 per decade over 1e-6…1e3).

    The low end matters: as D-K progresses on the paper's plant the RP peak moves to a
    low-frequency plateau (μ flat below ~1e-3 rad/s, peaks found down to 1e-9 rad/s),
    which a grid starting at 1e-3 only sees at its edge."""
    if not (0 < w_min < w_max) or points < 2:
        raise InputError(f"need 0 < w_min < w_max and points >= 2, got {w_min!r}, {w_max!r}, {points!r}")
    return np.geomspace(w_min, w_max, int(points))


@dataclass(frozen=True)
class DKIteration:
    """One D-K iteration: a row of the paper's Table 1 and what produced it.

    ``controller_order`` is K's state dimension; ``dscale_order`` the number of states
    the fitted D scales add to the plant (D and D⁻¹ together, the paper's count) and
    ``dscale_fit_orders`` the McMillan degree of each fitted d̂_i (the last, performance
    block is 1); ``gamma`` the certified ‖D̂ F_l(P, K) D̂⁻¹‖∞ of the K step;
    ``mu_upper``/``mu_lower`` the peaks over the iteration grid of the μ bounds of
    F_l(P, K), ``mu_frequency`` where the upper peak sits; ``fit_bound`` the peak of
    σ̄(D̂ F_l(P, K_prev) D̂⁻¹) with the fitted scalings and the previous controller (the
    γ the fit promises, NaN in iteration 1); ``fit_errors`` the weighted RMS log-errors
    of the fits; ``seconds`` the wall time of the iteration, of which ``seconds_d_step``
    went into the D-scale fits, ``seconds_k_step`` into the H∞ synthesis (with its
    certificate) and ``seconds_mu_step`` into the closed loop's μ bounds on the grid;
    ``mu_upper_grid`` is the μ upper bound of F_l(P, K) at each grid frequency;
    ``hinf_rtol`` the γ tolerance the K step was certified at (``dksyn``'s ``hinf_rtol``,
    or a backed-off one, see ``hinf_backoff``).
    """

    iteration: int
    controller_order: int
    dscale_order: int
    dscale_fit_orders: tuple[int, ...]
    gamma: float
    mu_upper: float
    mu_lower: float
    mu_frequency: float
    fit_bound: float
    fit_errors: tuple[float, ...]
    seconds: float
    K: control.StateSpace = field(repr=False, compare=False)
    dscales: tuple = field(repr=False, compare=False)
    seconds_d_step: float = 0.0
    seconds_k_step: float = 0.0
    seconds_mu_step: float = 0.0
    mu_upper_grid: tuple = field(default=(), repr=False, compare=False)
    hinf_rtol: float = float("nan")

    def to_dict(self) -> dict:
        return {
            "iteration": self.iteration,
            "controller_order": self.controller_order,
            "dscale_order": self.dscale_order,
            "dscale_fit_orders": list(self.dscale_fit_orders),
            "gamma": float(self.gamma),
            "mu_upper": float(self.mu_upper),
            "mu_lower": float(self.mu_lower),
            "mu_frequency": float(self.mu_frequency),
            "fit_bound": float(self.fit_bound) if np.isfinite(self.fit_bound) else None,
            "fit_errors": [float(e) for e in self.fit_errors],
            "seconds": float(self.seconds),
            "seconds_d_step": float(self.seconds_d_step),
            "seconds_k_step": float(self.seconds_k_step),
            "seconds_mu_step": float(self.seconds_mu_step),
            "mu_upper_grid": [float(x) for x in self.mu_upper_grid],
            "hinf_rtol": float(self.hinf_rtol),
        }


def _ss_dict(sys: control.StateSpace) -> dict:
    return {name: np.asarray(getattr(sys, name), float).tolist() for name in ("A", "B", "C", "D")}


@dataclass(frozen=True)
class DKResult:
    """The outcome of :func:`dksyn`.

    ``K`` is the best iterate's controller (u = K y); ``mu_peak`` / ``mu_peak_lower`` the
    robust-performance μ bounds of F_l(P, K) verified by ``mu_analysis`` on its own
    dense adaptive grid, at ``mu_peak_frequency`` rad/s; ``best_iteration`` the number
    of the iterate kept; ``iterations`` all finished iterations; ``stop_reason`` why the
    loop ended; ``interrupted`` whether a KeyboardInterrupt ended it; ``dscales`` the
    fitted d̂_i (SISO ``StateSpace``) the best K was designed with; ``w`` the iteration
    grid; ``analysis`` the ``MuAnalysis`` (RS, NP, RP on the dense grid) that verified
    ``mu_peak``, for reuse (figures, controller reduction) without recomputing it.
    """

    K: control.StateSpace
    mu_peak: float
    mu_peak_lower: float
    mu_peak_frequency: float
    best_iteration: int
    iterations: tuple[DKIteration, ...]
    stop_reason: str
    interrupted: bool
    dscales: tuple = field(repr=False)
    w: tuple = field(repr=False)
    analysis: object = field(default=None, repr=False, compare=False)

    def table(self, reference: dict | None = None) -> str:
        """The iteration summary in the layout of the paper's Table 1.

        ``reference`` optionally maps row names (``"Controller order"``, ``"D-scale
        order"``, ``"Gamma achieved"``, ``"Peak mu value"``) to a list of published
        values, printed in brackets after ours.
        """
        rows = [
            ("Controller order", [str(r.controller_order) for r in self.iterations]),
            ("D-scale order", [str(r.dscale_order) for r in self.iterations]),
            ("Gamma achieved", [f"{r.gamma:.3f}" for r in self.iterations]),
            ("Peak mu value", [f"{r.mu_upper:.3f}" for r in self.iterations]),
            ("Peak mu lower", [f"{r.mu_lower:.3f}" for r in self.iterations]),
        ]
        reference = reference or {}
        header = ["Iteration"] + [f"#{r.iteration}" + ("*" if r.iteration == self.best_iteration else "")
                                  for r in self.iterations]
        lines = [header]
        for name, values in rows:
            ref = reference.get(name)
            if ref is not None:
                values = [v + (f" ({ref[i]})" if i < len(ref) else "") for i, v in enumerate(values)]
            lines.append([name] + values)
        widths = [max(len(line[c]) for line in lines) for c in range(len(header))]
        text = ["  ".join(cell.ljust(widths[c]) for c, cell in enumerate(line)).rstrip() for line in lines]
        text.append(
            f"* kept: iteration {self.best_iteration}; verified on a dense grid: "
            f"{self.mu_peak_lower:.4f} <= mu_RP <= {self.mu_peak:.4f} at {self.mu_peak_frequency:.4g} rad/s; "
            f"stop: {self.stop_reason}"
        )
        return "\n".join(text)

    def to_dict(self) -> dict:
        return {
            "mu_peak": float(self.mu_peak),
            "mu_peak_lower": float(self.mu_peak_lower),
            "mu_peak_frequency": float(self.mu_peak_frequency),
            "best_iteration": self.best_iteration,
            "controller_order": int(self.K.nstates),
            "stop_reason": self.stop_reason,
            "interrupted": bool(self.interrupted),
            "iterations": [r.to_dict() for r in self.iterations],
            "controller": _ss_dict(self.K),
            "dscales": [_ss_dict(d) for d in self.dscales],
            "w": [float(x) for x in self.w],
        }


# --------------------------------------------------------------------------- steps


def _k_step(P_scaled, nmeas, ncon, gamma_factor, hinf_rtol, hinf_tolerances, hinf_backoff):
    """H∞ controller of the scaled plant (:func:`robustfdi.robust.hinf.hinfsyn`, certified
    by the independent closed-loop norm) and the γ tolerance it was certified at; with
    ``gamma_factor > 1`` the central controller at ``gamma_factor`` times the bisected
    optimal γ.

    The scaled plant spans many time scales (slow weights and D-scale zeros, fast D-scale
    poles); ``hinfsyn`` balances it and judges each γ by scale-aware tests.  On a D-scaled
    plant with ‖X‖ ~ 1e9 no double-precision central controller within ``hinf_rtol`` of
    the optimum may pass the independent check (``hinfsyn``'s documented limitation; the
    S&P distillation case, iteration 7: controllers designed for γ 1.0162-1.0168 achieve
    1.065-1.120).  Then the synthesis is repeated with ``hinf_rtol`` times each factor of
    ``hinf_backoff`` in turn (a certified controller up to that much above the optimum);
    the last failure is raised.
    """
    factors = (1.0, *hinf_backoff)
    for attempt, factor in enumerate(factors):
        rtol = hinf_rtol * factor
        try:
            result = hinfsyn(P_scaled, nmeas, ncon, rtol=rtol, tolerances=hinf_tolerances)
            break
        except VerificationError:
            if attempt == len(factors) - 1:
                raise
    if gamma_factor > 1.0:
        result = hinf_controller(P_scaled, nmeas, ncon, gamma_factor * result.gamma, rtol=rtol,
                                 tolerances=hinf_tolerances)
    return result, rtol


def _closed_loop_response(P, K, nmeas, ncon, w):
    N = lft_lower(P, K, nmeas, ncon)
    if N.nstates:
        abscissa = float(np.max(np.real(np.linalg.eigvals(N.A))))
        if abscissa >= 0:
            raise VerificationError(f"closed loop F_l(P, K) is unstable: spectral abscissa {abscissa:.3g}")
    return N, freqresp(N, w)


def _scaling_vector(dims, values):
    """Per-frequency diagonal entries of D_L and D_R for per-block scalars values[i] (nw,)."""
    left = np.concatenate([np.repeat(v[:, None], c, axis=1) for v, (_, c) in zip(values, dims)], axis=1)
    right = np.concatenate([np.repeat(v[:, None], r, axis=1) for v, (r, _) in zip(values, dims)], axis=1)
    return left, right


def _scaled_sigma(Nw, dims, values):
    """σ̄(D N(jω) D⁻¹) per frequency for per-block scalars values[i] (nw,)."""
    left, right = _scaling_vector(dims, values)
    return np.linalg.norm(left[:, :, None] * Nw / right[:, None, :], ord=2, axis=(1, 2))


def _scaled_peak(Nw, dims, values):
    return float(np.max(_scaled_sigma(Nw, dims, values)))


def _curvatures(Nw, dims, values, step):
    """∂²σ̄(D N D⁻¹)/∂(ln d_i)² per frequency (central differences of width ``step``)."""
    base = _scaled_sigma(Nw, dims, values)
    curvatures = []
    for i in range(len(values) - 1):
        up, down = list(values), list(values)
        up[i], down[i] = values[i] * np.exp(step), values[i] * np.exp(-step)
        curvatures.append((_scaled_sigma(Nw, dims, up) + _scaled_sigma(Nw, dims, down) - 2 * base) / step**2)
    return curvatures


def _d_step(bounds, Nw, w, dims, max_order, weight_exponent, order_rtol, fit_options, curvature_step,
            previous_selections):
    """Fit the scalings of every block but the last; choose each block's order.

    At the optimal scalings the first derivative of σ̄(D N D⁻¹) in ln d_i vanishes, so
    a fit error δ_i(ω) = ln d̂_i − ln d_i raises the scaled bound by ≈ ½ H_ii(ω) δ_i²
    (H_ii the curvature, ≥ 0 by convexity in ln D).  Each d_i is therefore fitted by
    log-magnitude least squares with weights H_ii(ω)·(μ̄(ω)/max μ̄)^weight_exponent: a
    second-order model of the bound's excess, emphasized where μ is near its peak.
    ``previous_selections`` (the fits of the previous D step, or None) warm-start the
    fits of the same block and order.  Returns (d̂ scales, orders, RMS errors, fitted
    peak, the fits of every order per block).
    """
    upper = np.asarray(bounds.upper)
    emphasis = (upper / upper.max()) ** weight_exponent
    nfree = len(dims) - 1
    ones = np.ones_like(w)
    data = [np.asarray(bounds.D_blocks[i], float) for i in range(nfree)]
    curvatures = _curvatures(Nw, dims, data + [ones], curvature_step)
    selections = []
    for i in range(nfree):
        h = np.maximum(curvatures[i], _CURVATURE_FLOOR * max(float(np.max(curvatures[i])), np.finfo(float).tiny))
        warm = previous_selections[i].fits if previous_selections else ()
        selections.append(select_magnitude_fit(w, data[i], max_order, weights=h * emphasis, warm_starts=warm,
                                               **fit_options))
    responses = [[np.abs(f.system(1j * w)).ravel() for f in sel.fits] for sel in selections]
    orders = [max_order] * nfree

    def peak(order_choice):
        return _scaled_peak(Nw, dims, [responses[i][n] for i, n in enumerate(order_choice)] + [ones])

    target = peak(orders)
    for i in range(nfree):
        for n in range(max_order + 1):
            trial = orders[:i] + [n] + orders[i + 1:]
            if peak(trial) <= (1.0 + order_rtol) * target:
                orders = trial
                break
    fits = [sel.fits[n] for sel, n in zip(selections, orders)]
    dscales = tuple(f.system for f in fits) + (control.ss([], [], [], [[1.0]]),)
    return dscales, tuple(orders), tuple(f.rms_log_error for f in fits), peak(orders), tuple(selections)


# --------------------------------------------------------------------------- driver


def _validate(P, nmeas, ncon, blocks, max_iter, max_dscale_order, tol, gamma_factor, w):
    if not isinstance(P, control.StateSpace):
        raise InputError(f"P must be a control.StateSpace, got {type(P).__name__}")
    dims = full_block_dimensions(blocks)
    if len(dims) < 2:
        raise InputError(f"D-K iteration needs at least two blocks (one is normalized), got {len(dims)}")
    n_z, n_w = sum(c for _, c in dims), sum(r for r, _ in dims)
    if P.noutputs != n_z + nmeas or P.ninputs != n_w + ncon:
        raise InputError(
            f"P has {P.noutputs} outputs / {P.ninputs} inputs but blocks {np.asarray(blocks).tolist()} with "
            f"nmeas={nmeas}, ncon={ncon} need {n_z + nmeas} / {n_w + ncon}"
        )
    if int(max_iter) != max_iter or max_iter < 1:
        raise InputError(f"max_iter must be a positive integer, got {max_iter!r}")
    if int(max_dscale_order) != max_dscale_order or max_dscale_order < 0:
        raise InputError(f"max_dscale_order must be a non-negative integer, got {max_dscale_order!r}")
    if not tol >= 0:
        raise InputError(f"tol must be >= 0, got {tol!r}")
    if not gamma_factor >= 1.0:
        raise InputError(f"gamma_factor must be >= 1, got {gamma_factor!r}")
    w = default_frequency_grid() if w is None else np.asarray(w, float).ravel()
    if w.size < 2 or not np.all(np.isfinite(w)) or np.any(w <= 0) or np.any(np.diff(w) <= 0):
        raise InputError("frequency grid w must be increasing, finite, > 0, with at least 2 points")
    return dims, w


def dksyn(P: control.StateSpace, nmeas: int, ncon: int, blocks, *, max_iter: int = 15,
          max_dscale_order: int = 4, tol: float = 0.0, w=None, gamma_factor: float = 1.0,
          hinf_rtol: float = 1e-3, hinf_tolerances=None, hinf_backoff=(10.0, 100.0),
          patience: int = 2, weight_exponent: float = 2.0,
          order_rtol: float = 1e-4, curvature_step: float = 0.05, progress=None,
          fit_options: dict | None = None, initial_dscales=None, on_candidate=None) -> DKResult:
    """μ-synthesis by D-K iteration for full complex block structures.

    Parameters
    ----------
    P : generalized plant; inputs ``[w_Δ (ΣR); w_perf…; u (ncon)]``, outputs
        ``[z_Δ (ΣC); …; y (nmeas)]`` in the order of ``blocks`` (MATLAB ``mussv`` rows,
        uncertainty first, performance block last; full complex blocks).
    max_iter : number of K steps at most (iteration 1 is the plain H∞ design).
    max_dscale_order : largest McMillan degree of each fitted d̂_i(s).
    tol : stop when the best grid μ peak improved by at most ``tol`` (relative) over the
        last ``patience`` iterations.  On the paper's plant D-K first creeps (1.52286,
        1.52284, 1.5224, 1.5197: single steps from 1e-5 to 2e-3) before it descends to
        1.36; the former rule (one step changing by less than 1e-3) stopped in the
        creep at 1.524, and tol = 1e-4 in this windowed test still stopped it at 1.5236
        on a 271-point grid (steps of 1e-5 and 5e-5).  The default 0 stops only when
        the best μ has not improved at all in ``patience`` iterations (or at
        ``max_iter``, or when a K step fails): 1.358-1.360 on every grid tried.
    w : iteration frequency grid (rad/s); default :func:`default_frequency_grid`.
    gamma_factor : K step at ``gamma_factor`` × the optimal γ of the scaled plant (1 =
        optimal; 1.05 gives better-conditioned controllers at a small cost in μ).
    hinf_rtol : relative tolerance of the γ bisection.
    hinf_tolerances : ``hinf.HinfTolerances`` for the K steps (None: hinfsyn's defaults).
    hinf_backoff : factors of ``hinf_rtol`` tried in turn when no central controller within
        ``hinf_rtol`` of the optimum passes the independent check (see ``_k_step``); each
        iteration records the tolerance it used (``DKIteration.hinf_rtol``); ``()`` turns
        the back-off off (such an iteration then ends the loop).
    patience : stop after this many consecutive iterations without a better μ peak;
        also the window of the ``tol`` test.
    weight_exponent : the D fit weights are (μ̄(ω)/max μ̄)^weight_exponent.
    order_rtol : a fit order is adequate when its fitted-scaling peak is within this
        relative amount of the peak with the largest order.  The peak alone is a weak
        test where RP is pinned by NP (the paper's plant: μ_RP = μ_NP = 1.524 at
        0.13 rad/s, where σ̄ hardly depends on d): 1e-3 picked orders 2 and 1 (RMS
        log-error 0.51) and lost the D shape on the low-frequency plateau; 1e-4 keeps
        orders 3–4 and lets D-K descend.
    curvature_step : step in ln d_i of the finite differences that give the fit weights'
        curvature factor (see ``_d_step``).
    progress : callable receiving each finished :class:`DKIteration`.
    on_candidate : callable receiving each iterate about to be verified on the dense grid
        (best first; the next one only if the previous failed), before its analysis: a
        caller can start work that needs only the controller meanwhile (the study flies its
        nonlinear runs), and must drop it if the returned ``K`` is not that iterate's.
    fit_options : extra keyword arguments for ``dscale.select_magnitude_fit``; the
        default ``starts`` is 2 here (not 7): each fit is also warm-started from the
        previous iteration's fit of the same order; measured with 2 and 7: the paper's
        plant reaches 1.35942 both ways, the distillation iterates agree to 1e-4, and the
        D steps take about half the time.  ``{"ftol": 1e-6}`` (the local fits stop when a
        step gains less than 1e-6, not 1e-8) took the S&P distillation test case (8
        iterations) to 1.0140 instead of 1.0150 in 5.7 s instead of 12.0 s CPU, and the
        paper's plant to 1.359414 instead of 1.359422 (orders 19 and 13 unchanged); it is
        not the default because it moves the study's downstream numbers in the 4th digit
        (elevator peak 1.2520 -> 1.2534 deg) with no measured gain on the paper's plant
        (6.14 s CPU with it, 6.05 s without, in one benchmarks/bench_dk.py run).
    initial_dscales : optional D scales (one stable, minimum-phase, biproper SISO
        ``StateSpace`` per block, e.g. constants) for iteration 1's K step, which is then
        the H∞ design of the scaled plant instead of the plain one.

    Returns a :class:`DKResult` whose ``mu_peak`` is verified by ``mu_analysis`` on a
    dense grid.  Raises ``InputError`` on bad arguments; the errors of ``hinfsyn`` if
    the first iteration fails; a later iteration whose K step or μ certificate fails
    ends the loop (``stop_reason`` says why) and the best finished iterate is returned.
    """
    dims, w = _validate(P, nmeas, ncon, blocks, max_iter, max_dscale_order, tol, gamma_factor, w)
    if not all(np.isfinite(f) and f > 1.0 and hinf_rtol * f < 1.0 for f in hinf_backoff):
        raise InputError(f"hinf_backoff factors must be > 1 with hinf_rtol x factor < 1, got {tuple(hinf_backoff)} "
                         f"(hinf_rtol = {hinf_rtol})")
    if initial_dscales is not None and len(initial_dscales) != len(dims):
        raise InputError(f"initial_dscales needs one D scale per block ({len(dims)}), got {len(initial_dscales)}")
    fit_options = {"starts": 2, **(fit_options or {})}
    records: list[DKIteration] = []
    best = None
    best_index = -1
    stop_reason = f"max_iter = {max_iter} reached"
    interrupted = False
    dscales = (tuple(control.ss([], [], [], [[1.0]]) for _ in dims) if initial_dscales is None
               else tuple(initial_dscales))
    fit_orders, fit_errors, fit_bound = (0,) * (len(dims) - 1), (0.0,) * (len(dims) - 1), float("nan")
    selections = None
    try:
        for k in range(1, int(max_iter) + 1):
            start = time.perf_counter()
            if k > 1:
                dscales, fit_orders, fit_errors, fit_bound, selections = _d_step(
                    bounds, Nw, w, dims, int(max_dscale_order), weight_exponent, order_rtol, fit_options,
                    curvature_step, selections)
            d_done = time.perf_counter()
            P_scaled = P if k == 1 and initial_dscales is None else scale_plant(P, nmeas, ncon, blocks,
                                                                                list(dscales))
            try:
                hinf, k_rtol = _k_step(P_scaled, nmeas, ncon, gamma_factor, hinf_rtol, hinf_tolerances,
                                       tuple(hinf_backoff))
                k_done = time.perf_counter()
                _, Nw = _closed_loop_response(P, hinf.K, nmeas, ncon, w)
                bounds = mussv(Nw, blocks)
            except RobustFDIError as exc:
                if k == 1:
                    raise
                stop_reason = f"iteration {k} failed: {exc}"
                break
            end = time.perf_counter()
            upper = np.asarray(bounds.upper)
            peak_index = int(np.argmax(upper))
            record = DKIteration(
                iteration=k, controller_order=int(hinf.K.nstates),
                dscale_order=int(P_scaled.nstates - P.nstates), dscale_fit_orders=tuple(fit_orders) + (0,),
                gamma=float(hinf.achieved_norm), mu_upper=float(upper[peak_index]),
                mu_lower=float(np.max(bounds.lower)), mu_frequency=float(w[peak_index]),
                fit_bound=float(fit_bound), fit_errors=tuple(fit_errors),
                seconds=end - start, K=hinf.K, dscales=dscales,
                seconds_d_step=d_done - start, seconds_k_step=k_done - d_done,
                seconds_mu_step=end - k_done, mu_upper_grid=tuple(upper.tolist()), hinf_rtol=k_rtol,
            )
            records.append(record)
            if best is None or record.mu_upper < best.mu_upper:
                best, best_index = record, len(records) - 1
            if progress is not None:
                progress(record)
            if len(records) > patience:
                before = min(r.mu_upper for r in records[:-patience])
                if before - best.mu_upper <= tol * before:
                    stop_reason = (f"converged: best mu peak improved by <= tol = {tol:g} (relative) "
                                   f"in the last {patience} iterations")
                    break
            if len(records) - 1 - best_index >= patience:
                stop_reason = f"no improvement in {patience} iterations"
                break
    except KeyboardInterrupt:
        if best is None:
            raise
        interrupted = True
        stop_reason = f"interrupted after {len(records)} finished iteration(s)"
    # verify on the dense grid, best first; an iterate whose dense-grid analysis cannot be
    # certified is passed over for the next best (said in stop_reason), never reported
    failures = []
    for candidate in sorted(records, key=lambda r: r.mu_upper):
        if on_candidate is not None:
            on_candidate(candidate)
        try:
            analysis = mu_analysis(lft_lower(P, candidate.K, nmeas, ncon), blocks)
        except RobustFDIError as exc:
            failures.append(f"iteration {candidate.iteration}: {exc}")
            continue
        best = candidate
        break
    else:
        raise VerificationError("no D-K iterate passed the dense-grid mu analysis: " + "; ".join(failures))
    if failures:
        stop_reason += "; dense-grid analysis failed for " + "; ".join(failures)
    return DKResult(
        K=best.K, mu_peak=float(analysis.rp_peak.upper), mu_peak_lower=float(analysis.rp_peak.lower),
        mu_peak_frequency=float(analysis.rp_peak.frequency), best_iteration=best.iteration,
        iterations=tuple(records), stop_reason=stop_reason, interrupted=interrupted,
        dscales=best.dscales, w=tuple(float(x) for x in w), analysis=analysis,
    )
