"""Monte Carlo campaigns of the FDI decision logic on the linear closed loop.

The loop of :func:`fdi_loop` is the pitch-axis loop of :mod:`robustfdi.sim.closed_loop`
with two more inputs: the vertical gust ``w_gust`` through ``W_dist`` (eq. 45) into the
airframe's gust input, and the uncertainty channel ``d`` added at the actuator output
(``elevator = delta_act + d + f_elevator``, eq. 10); its outputs are the raw residuals,
the command ``u`` and ``v = W_r delta_act`` (the uncertainty's input).  Closing
``d = Delta v`` gives the uncertain loops of :mod:`robustfdi.sim.uncertainty`.

Random inputs per run: sensor noise with per-sample standard deviations W_n (eqs.
47-49) and the gust's white input with per-sample standard deviation ``gust_std``
(1 by default: W_dist carries the gust's size, as in the H-infinity design), sampled
every ``dt`` and held first-order, as :class:`robustfdi.sim.scenarios.SensorNoise`.
The deterministic part (command, faults) is simulated once per scenario and added
(linearity); the random parts of all runs go through one
:class:`robustfdi.sim.lti.BlockRecursion` (exact mixed-hold discretization and its
lifted matrices computed once, the noise's standard deviations folded into them),
``chunk_runs`` runs at a time: their unit normal samples are drawn into one reused
buffer (the stream, run after run, does not depend on the chunk size) and the block
recursion adds the deterministic response as it writes the runs' outputs.

:func:`calibrate` sets the thresholds of a :class:`robustfdi.fdi.decision.DecisionLogic`
for a target number of false alarms per flight hour from fault-free runs;
:func:`evaluate` measures false alarms, detection, delays and isolation on fresh seeds,
and the ROC data (thresholds scaled from 0.3x to 5x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.stats import beta as beta_distribution

from robustfdi.errors import InputError, VerificationError
from robustfdi.fdi.decision import DecisionLogic
from robustfdi.fdi.sequential import first_alarms, per_run_probability, threshold_for_rate
from robustfdi.robust.norms import freqresp
from robustfdi.sim.closed_loop import AIRFRAME_OUTPUTS, LoopComponents, controller_side
from robustfdi.sim.interconnection import connect
from robustfdi.sim.lti import BlockRecursion
from robustfdi.sim.scenarios import PiecewiseConstant, zero_signal

__all__ = ["LOOP_INPUTS", "fdi_loop", "uncertainty_maps", "FdiMonteCarlo", "FaultCase", "FaultStatistics",
           "FdiEvaluation", "calibrate", "evaluate"]

LOOP_INPUTS = ("r", "f_elevator", "f_q", "n_alpha", "n_q", "n_an", "w_gust", "d")
RANDOM_INPUTS = ("n_alpha", "n_q", "n_an", "w_gust")
#: Runs simulated at a time: their noise (4 x nt samples each) and block state stay in cache
#: (256 was the fastest of 64-1024 on the study's loop, benchmarks/bench_montecarlo.py).
RUN_CHUNK = 256


def _named(sys, inputs, outputs, name):
    return ct.ss(sys.A, sys.B, sys.C, sys.D, inputs=list(inputs), outputs=list(outputs), name=name)


def fdi_loop(components: LoopComponents, W_dist: ct.StateSpace, W_r: ct.StateSpace) -> ct.StateSpace:
    """The closed loop with gust and uncertainty channel: inputs :data:`LOOP_INPUTS`,
    outputs the raw residual signals, ``u`` and ``v``.  ``components.airframe`` must
    have the inputs ``elevator`` and a gust input (second column, ft/s)."""
    c = components
    if c.residual_generator is None:
        raise InputError("fdi_loop needs a residual generator in the loop components")
    if c.airframe.ninputs != 2:
        raise InputError(f"fdi_loop: the airframe needs inputs (elevator, gust), got {c.airframe.ninputs}")
    systems = [
        controller_side(c),
        _named(c.actuator, ["u"], ["delta_act"], "actuator"),
        ct.summing_junction(["delta_act", "d", "f_elevator"], "elevator", name="sum_elevator"),
        _named(W_dist, ["w_gust"], ["gust"], "W_dist"),
        _named(W_r, ["delta_act"], ["v"], "W_r"),
        _named(c.airframe, ["elevator", "gust"], list(AIRFRAME_OUTPUTS), "airframe"),
    ]
    outputs = [*c.residual_signals, "u", "v"]
    return connect(systems, LOOP_INPUTS, outputs, name="fdi_loop")


def uncertainty_maps(components: LoopComponents, W_r: ct.StateSpace, *,
                     minreal_tols: tuple = (1e-8, 1e-10, 1e-6), match_rtol: float = 1e-6):
    """``(R_y S G_elevator, W_r G_act)``: d -> raw residuals and u -> v (module
    :mod:`robustfdi.fdi.guaranteed`); both open-loop, minimal realizations.

    An exact filter cancels the airframe's unstable mode in ``R_y S G`` by a zero;
    ``control.minreal``'s default tolerance keeps the numerically inexact cancellation,
    so the reduction tries the tolerances ``minreal_tols`` in turn (minreal's outcome is not
    monotone in its tolerance: on the test loop 1e-8 merges two distinct modes, 1e-10 does
    not) and keeps the first reduced map that is stable and whose frequency response equals
    the product's within ``match_rtol`` of its peak; ``VerificationError`` if none is.
    """
    c = components
    sensed = ct.append(*c.sensors) * c.elevator_airframe
    R = c.residual_generator
    R_y = ct.ss(R.A, R.B[:, 1:], R.C, R.D[:, 1:])
    product = R_y * sensed
    w = np.logspace(-3, 3, 61)
    full = freqresp(product, w)
    scale = max(np.max(np.abs(full)), np.finfo(float).tiny)
    tried = []
    for tol in minreal_tols:
        residual_map = ct.minreal(product, tol=tol, verbose=False)
        mismatch = np.max(np.abs(full - freqresp(residual_map, w))) / scale
        stable = residual_map.nstates == 0 or np.max(np.linalg.eigvals(np.asarray(residual_map.A)).real) < 0
        if mismatch <= match_rtol and stable:
            return residual_map, ct.minreal(W_r * c.actuator, verbose=False)
        tried.append(f"tol {tol:g}: mismatch {mismatch:.2e}{'' if stable else ', unstable'}")
    raise VerificationError(f"no minimal d -> residual map is stable and equals R_y S G within {match_rtol:g} "
                            f"of its peak ({'; '.join(tried)})")


@dataclass(frozen=True)
class FdiMonteCarlo:
    """A campaign's setting: the :func:`fdi_loop` system, the grid and the noise levels
    (alpha deg, q deg/s, an g per sample; gust input per sample), the pilot command."""

    system: ct.StateSpace
    t_final: float
    dt: float
    noise_std: tuple
    gust_std: float = 1.0
    command: PiecewiseConstant = PiecewiseConstant()

    def __post_init__(self):
        for value in (*self.noise_std, self.gust_std):
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"noise intensities must be finite and >= 0, got "
                                 f"{list(self.noise_std) + [self.gust_std]}")
        if len(self.noise_std) != 3:
            raise InputError(f"noise_std needs 3 values (alpha, q, an), got {self.noise_std}")
        if not (np.isfinite(self.dt) and self.dt > 0 and np.isfinite(self.t_final) and self.t_final > self.dt):
            raise InputError(f"need 0 < dt < t_final, got dt = {self.dt}, t_final = {self.t_final}")

    @property
    def time(self) -> np.ndarray:
        return np.arange(int(round(self.t_final / self.dt)) + 1) * self.dt

    @property
    def residual_count(self) -> int:
        return self.system.noutputs - 2

    def runs(self, n_runs: int, rng, *, elevator_fault: PiecewiseConstant = zero_signal(),
             q_fault: PiecewiseConstant = zero_signal(), command: PiecewiseConstant | None = None,
             system: ct.StateSpace | None = None, chunk_runs: int = RUN_CHUNK):
        """Raw residuals (runs, m, nt) and commands u (runs, nt) of ``n_runs`` noisy runs
        of one scenario (the setup's command unless ``command`` is given), see
        :meth:`scenario_runs`."""
        command = self.command if command is None else command
        if int(n_runs) != n_runs or n_runs < 1:
            raise InputError(f"n_runs must be a positive integer, got {n_runs}")
        return self._noisy_runs([(command, elevator_fault, q_fault)], np.zeros(int(n_runs), dtype=int), rng,
                                system, chunk_runs)

    def scenario_runs(self, scenarios, rng, *, system: ct.StateSpace | None = None,
                      chunk_runs: int = RUN_CHUNK):
        """One noisy run per scenario ``(command, elevator_fault, q_fault)`` (PiecewiseConstant
        each), in one batch: raw residuals (runs, m, nt) and commands u (runs, nt).

        The result equals ``runs(1, rng, ...)`` called once per scenario in order (same
        noise draws).  The noise of run i is ``rng.standard_normal((4, nt))`` scaled by
        ``(noise_std, gust_std)``, drawn run after run, ``chunk_runs`` runs at a time
        (the stream, hence the result, does not depend on ``chunk_runs`` beyond
        rounding: ``tests/sim/test_montecarlo.py``).  The deterministic response of each
        distinct scenario is simulated once and added (linearity).
        """
        scenarios = [tuple(s) for s in scenarios]
        if not scenarios or any(len(s) != 3 for s in scenarios):
            raise InputError("scenario_runs needs at least one (command, elevator_fault, q_fault) triple")
        distinct = list(dict.fromkeys(scenarios))
        which = np.array([distinct.index(s) for s in scenarios], dtype=int)
        return self._noisy_runs(distinct, which, rng, system, chunk_runs)

    def _noisy_runs(self, scenarios, which, rng, system, chunk_runs):
        """Runs ``k`` of scenario ``scenarios[which[k]]``: residuals and u (module docstring)."""
        system = self.system if system is None else system
        if int(chunk_runs) < 1:
            raise InputError(f"chunk_runs must be >= 1, got {chunk_runs}")
        t = self.time
        labels = list(system.input_labels)
        deterministic = [labels.index(name) for name in ("r", "f_elevator", "f_q")]
        random = [labels.index(name) for name in RANDOM_INPUTS]
        wanted = range(system.noutputs - 1)                  # residuals, then u, v: v is not needed
        u_det = np.stack([[signal(t) for signal in scenario] for scenario in scenarios])
        base = BlockRecursion(system, self.dt, inputs=deterministic, outputs=wanted, foh_inputs=random).run(u_det)
        noisy = BlockRecursion(system, self.dt, inputs=random, outputs=wanted, foh_inputs=random,
                               input_scale=[*self.noise_std, self.gust_std])
        y = np.empty((which.size, len(wanted), t.size))
        chunk = int(chunk_runs)
        samples = np.empty((min(chunk, which.size), len(RANDOM_INPUTS), t.size))
        for start in range(0, which.size, chunk):
            part = slice(start, min(start + chunk, which.size))
            unit = samples[:part.stop - part.start]
            rng.standard_normal(out=unit)
            noisy.run(unit, out=y[part], offset=base[0] if len(scenarios) == 1 else base[which[part]])
        return y[:, :-1], y[:, -1]


def calibrate(setup: FdiMonteCarlo, logic: DecisionLogic, *, n_runs: int, alarms_per_hour: float | None = None,
              probability: float | None = None,
              seed: int = 0, settle_time: float = 0.0, tail_count: int = 50,
              max_extrapolation: float = 100.0, drift_sigmas: float | None = None,
              chunk_runs: int = 1000) -> DecisionLogic:
    """``logic`` with thresholds for ``alarms_per_hour`` false alarms per flight hour
    (in (0, 1)), or for a per-run false-alarm ``probability`` (in (0, 1)); give one.

    Per run of ``t_final - settle_time`` seconds the allowed probability is
    :func:`per_run_probability` of the hourly rate, split equally over the m residuals (Bonferroni); each
    residual's threshold is :func:`threshold_for_rate` of its fault-free peaks
    (``tail_count``, ``max_extrapolation`` as there; too few runs raise
    ``InsufficientRunsError``).  ``drift_sigmas``: if given, each drift becomes
    ``min(logic.drift_i, drift_sigmas * sigma_i)`` with ``sigma_i`` the std of the
    post-filtered fault-free residual in the first ``chunk_runs`` runs (the runs are
    simulated ``chunk_runs`` at a time), so that the statistic has a tail to fit
    whatever the filter's noise level (the calibration record keeps ``post_filtered_std``).

    With an uncertainty dead zone (``logic.delta_bound``) the peaks are those of the
    same statistic *without* it on the noise-only runs: by :func:`robustfdi.fdi.sequential.dead_zone`
    the dead-zoned statistic under any admissible Delta is pathwise at most that one (``S+``
    is nondecreasing in ``max(x_k, 0)`` and ``max(dz(n + r_delta, b), 0) <= max(n, 0)``), so
    its false-alarm probability is at most the target for every Delta.  The dead-zoned
    noise-only statistic is smaller still but does not bound the Delta case (and on a
    quiet filter it stays at 0: no tail to fit).
    """
    run_seconds = setup.t_final - settle_time
    if (alarms_per_hour is None) == (probability is None):
        raise InputError("calibrate: give exactly one of alarms_per_hour and probability")
    if probability is not None and not (np.isfinite(probability) and 0 < probability < 1):
        raise InputError(f"per-run false-alarm probability must be in (0, 1), got {probability}")
    p = per_run_probability(alarms_per_hour, run_seconds) if probability is None else float(probability)
    if alarms_per_hour is None:
        alarms_per_hour = -math.log1p(-p) * 3600.0 / run_seconds
    m = setup.residual_count
    if n_runs < 1:
        raise InputError(f"n_runs must be positive, got {n_runs}")
    if drift_sigmas is not None and not (np.isfinite(drift_sigmas) and drift_sigmas > 0):
        raise InputError(f"drift_sigmas must be positive and finite, got {drift_sigmas}")
    rng = np.random.default_rng(seed)
    start = int(round(settle_time / setup.dt))
    drift = np.asarray(logic.drift, dtype=float)
    peaks, probe, sigma = [], None, None
    for begin in range(0, n_runs, chunk_runs):
        r, u = setup.runs(min(chunk_runs, n_runs - begin), rng)
        if probe is None:                 # the drifts come from the first chunk's noise level
            sigma = logic.post_filter(r)[:, :, start:].std(axis=(0, 2))
            if drift_sigmas is not None:
                drift = np.minimum(drift, drift_sigmas * sigma)
            probe = DecisionLogic(logic.residuals, logic.dt, logic.time_constant,
                                  tuple(float(d) for d in drift), (1.0,) * m, logic.delta_bound)
            dominating = DecisionLogic(logic.residuals, logic.dt, logic.time_constant, probe.drift, (1.0,) * m)
        peaks.append(dominating.statistic(r)[:, :, start:].max(axis=2))
    peaks = np.concatenate(peaks)
    estimates = [threshold_for_rate(peaks[:, i], p / m, tail_count=tail_count,
                                    max_extrapolation=max_extrapolation) for i in range(m)]
    calibration = {"alarms_per_hour": alarms_per_hour, "run_seconds": run_seconds, "drift_sigmas": drift_sigmas,
                   "post_filtered_std": sigma.tolist(),
                   "per_run_probability": p, "n_runs": n_runs,
                   "peaks_of": "the statistic without the dead zone on noise-only runs (it bounds the dead-zoned "
                               "statistic pathwise under every admissible Delta)", "seed": seed, "settle_time": settle_time,
                   "noise_std": list(setup.noise_std), "gust_std": setup.gust_std,
                   "estimates": [e.to_dict() for e in estimates]}
    return probe.with_thresholds([e.threshold for e in estimates], calibration)


@dataclass(frozen=True)
class FaultCase:
    """One fault scenario: its signals and the index of the residual that should isolate it."""

    name: str
    residual: int
    onset: float
    elevator_fault: PiecewiseConstant = PiecewiseConstant()
    q_fault: PiecewiseConstant = PiecewiseConstant()


@dataclass(frozen=True)
class FaultStatistics:
    """Detection of one fault over seeded runs (delays in s, NaN if never detected)."""

    name: str
    n_runs: int
    detection_rate: float
    isolation_rate: float
    median_delay: float
    max_delay: float
    mean_delay: float
    early_alarm_rate: float

    def to_dict(self) -> dict:
        return {k: (v if isinstance(v, (str, int)) else float(v)) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class FdiEvaluation:
    """False alarms on fault-free runs, :class:`FaultStatistics` per fault and ROC data.

    ``false_alarm_upper_per_hour``: the 95 % Clopper-Pearson upper bound of the
    per-run false-alarm probability, converted to alarms per hour with
    ``-ln(1 - p) 3600 / T``.  ``roc``: for each threshold scale, the false-alarm rate
    and per fault the detection rate and median delay.
    """

    n_runs: int
    seed: int
    run_seconds: float
    false_alarms: int
    false_alarm_rate: float
    false_alarm_upper_per_hour: float
    faults: tuple
    roc: dict

    def to_dict(self) -> dict:
        return {"n_runs": self.n_runs, "seed": self.seed, "run_seconds": self.run_seconds,
                "false_alarms": self.false_alarms, "false_alarm_rate": self.false_alarm_rate,
                "false_alarm_upper_per_hour": self.false_alarm_upper_per_hour,
                "faults": [f.to_dict() for f in self.faults], "roc": self.roc}


def clopper_pearson_upper(count: int, n: int, confidence: float = 0.95) -> float:
    """One-sided upper confidence bound of a binomial probability (Clopper & Pearson 1934)."""
    if count >= n:
        return 1.0
    return float(beta_distribution.ppf(confidence, count + 1, n - count))


#: Threshold scales of the ROC curves (x the calibrated thresholds).
ROC_SCALES = tuple(np.geomspace(0.3, 5.0, 15))


def run_outcomes(setup: FdiMonteCarlo, logic: DecisionLogic, cases, *, n_runs: int, rng, settle_time: float = 0.0,
                 roc_scales=ROC_SCALES) -> dict:
    """The per-run outcomes of ``n_runs`` fault-free runs and ``n_runs`` runs of each fault
    case, drawn from ``rng`` in that order: ``peak_ratio`` (fault-free max of statistic /
    threshold after ``settle_time``) and per case ``first`` (first alarm sample from the
    settle time on, -1 if none), ``after`` and ``decided`` (first alarm from the onset on
    and the residual it isolates), ``roc_after`` (``after`` at each threshold scale).
    Arrays of runs, so that batches of runs concatenate (:func:`summarize_outcomes`)."""
    start = int(round(settle_time / setup.dt))
    scales = np.asarray(roc_scales, dtype=float)
    h = np.asarray(logic.thresholds)
    r0, u0 = setup.runs(n_runs, rng)
    g0 = logic.statistic(r0, u0)
    outcomes = {"peak_ratio": (g0[:, :, start:] / h[None, :, None]).max(axis=(1, 2)), "cases": {}}
    for case in cases:
        r, u = setup.runs(n_runs, rng, elevator_fault=case.elevator_fault, q_fault=case.q_fault)
        g = logic.statistic(r, u)
        onset_k = int(round(case.onset / setup.dt))
        first, _ = first_alarms(g, h, start)
        after, decided = first_alarms(g, h, onset_k)
        outcomes["cases"][case.name] = {"first": first, "after": after, "decided": decided,
                                        "roc_after": np.stack([first_alarms(g, h * s, onset_k)[0] for s in scales])}
    return outcomes


def summarize_outcomes(setup: FdiMonteCarlo, cases, outcomes: dict, *, seed, settle_time: float = 0.0,
                       roc_scales=ROC_SCALES) -> FdiEvaluation:
    """:class:`FdiEvaluation` of :func:`run_outcomes` (one batch, or batches concatenated run
    by run).  A fault run counts as detected when an alarm occurs at or after the onset; an
    alarm before it is counted as early."""
    t = setup.time
    scales = np.asarray(roc_scales, dtype=float)
    peak_ratio = np.asarray(outcomes["peak_ratio"], dtype=float)
    n_runs = int(peak_ratio.size)
    false_alarms = int(np.sum(peak_ratio > 1))
    run_seconds = setup.t_final - settle_time
    upper_p = clopper_pearson_upper(false_alarms, n_runs)
    upper_per_hour = float("inf") if upper_p >= 1 else -math.log1p(-upper_p) * 3600 / run_seconds
    roc = {"threshold_scale": scales.tolist(),
           "false_alarm_rate": [float(np.mean(peak_ratio > s)) for s in scales]}
    stats = []
    for case in cases:
        runs = {k: np.asarray(v, dtype=int) for k, v in outcomes["cases"][case.name].items()}
        onset_k = int(round(case.onset / setup.dt))
        after, decided = runs["after"], runs["decided"]
        hit = after >= 0
        delays = t[after[hit]] - case.onset
        count = int(hit.sum())
        nan = float("nan")
        stats.append(FaultStatistics(
            case.name, n_runs, count / n_runs,
            float(np.mean(decided[hit] == case.residual)) if count else nan,
            float(np.median(delays)) if count else nan, float(np.max(delays)) if count else nan,
            float(np.mean(delays)) if count else nan,
            float(np.mean((runs["first"] >= 0) & (runs["first"] < onset_k)))))
        roc_rates, roc_delays = [], []
        for idx in runs["roc_after"]:
            hit = idx >= 0
            roc_rates.append(float(np.mean(hit)))
            roc_delays.append(float(np.median(t[idx[hit]] - case.onset)) if hit.any() else float("nan"))
        roc[case.name] = {"detection_rate": roc_rates, "median_delay": roc_delays}
    return FdiEvaluation(n_runs, seed, run_seconds, false_alarms, false_alarms / n_runs, upper_per_hour,
                         tuple(stats), roc)


def evaluate(setup: FdiMonteCarlo, logic: DecisionLogic, cases, *, n_runs: int, seed: int = 1,
             settle_time: float = 0.0, roc_scales=None) -> FdiEvaluation:
    """Fault-free and faulty Monte Carlo runs of ``logic`` (fresh ``seed``), in this process:
    :func:`run_outcomes` from ``default_rng(seed)`` and :func:`summarize_outcomes`.  The same
    campaign in seeded batches on Dask: :func:`robustfdi.study.fdi_campaign.montecarlo_campaign`.
    """
    scales = ROC_SCALES if roc_scales is None else roc_scales
    outcomes = run_outcomes(setup, logic, cases, n_runs=n_runs, rng=np.random.default_rng(seed),
                            settle_time=settle_time, roc_scales=scales)
    return summarize_outcomes(setup, cases, outcomes, seed=seed, settle_time=settle_time, roc_scales=scales)
