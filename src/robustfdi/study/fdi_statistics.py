"""The study's FDI-statistics step: decision logic, thresholds, detection figures, ROC.

On the paper's scenario (40 s, the pilot's 1 deg/s doublet, sensor noise W_n and the
W_dist gust, :mod:`robustfdi.sim.montecarlo`) this

1. builds the :class:`robustfdi.fdi.decision.DecisionLogic` of the study's filter:
   post-filter time constants :data:`POST_FILTER_S`, CUSUM drifts :data:`DRIFT` capped at
   :data:`DRIFT_SIGMAS` noise standard deviations, and the
   uncertainty-adaptive dead zone of :mod:`robustfdi.fdi.guaranteed`;
2. sets its thresholds from the preset's ``[fdi] monte_carlo_runs`` fault-free runs
   for the per-run false-alarm probability ``[fdi] false_alarm_rate`` (reported also
   as alarms per flight hour);
3. measures false alarms, detection, isolation and delays of the paper's faults on
   fresh seeds, and the ROC (thresholds scaled 0.3x-5x): :func:`plot_roc`; and predicts the
   median delays from the statistic's mean path (:func:`fluid_delays`);
4. computes the smallest elevator step and q-sensor doublet guaranteed to be detected
   for every admissible Delta (:func:`robustfdi.sim.uncertainty.guaranteed_fault_size`,
   noise bounds from the same number of runs).

The full-size campaigns (>= 1000 runs, the Delta campaign and the guaranteed fault
sizes) are ``benchmarks/bench_montecarlo.py``; the study keeps the preset's run count
so that ``robustfdi reproduce`` stays fast.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from robustfdi.errors import InsufficientRunsError
from robustfdi.fdi.decision import DecisionLogic
from robustfdi.fdi.guaranteed import DeltaBound
from robustfdi.fdi.sequential import fluid_delay
from robustfdi.sim.montecarlo import FaultCase, FdiMonteCarlo, calibrate, evaluate, fdi_loop, uncertainty_maps
from robustfdi.sim.scenarios import PiecewiseConstant, step
from robustfdi.sim.uncertainty import guaranteed_fault_size, uncertainty_gain
from robustfdi.study import figures as figs

#: Post-filter time constants (elevator, q residual), s: each trades the residual noise against delay.
#: Elevator 0.3 s (docs/VALIDATION.md: 0.5 s adds 0.1-0.2 s of delay, 0.2 s gains < 0.1 s). The q residual's
#: own (3/(s+3))^2 fault response already smooths its noise and its delay is that lag plus the
#: post-filter's: at 0.05 s the paper's doublet has a median / worst delay of 0.92 / 1.33 s (0.3 s: 1.19 /
#: 1.52 s; benchmarks/bench_montecarlo.py; docs/VALIDATION.md, "Decision logic: a post-filter per
#: residual"); 0.03 s gains 0.03 s but raises the
#: guaranteed doublet size from 0.18 to 0.19 deg/s (0.12 at 0.3 s).
POST_FILTER_S = (0.3, 0.05)
#: Largest CUSUM drifts (deg, deg/s): Page's nu/2 for the paper's 0.2 deg/s q fault; for the 1 deg
#: elevator step 0.3 < nu/2 leaves room for the uncertainty dead zone the fault's own command opens.
DRIFT = (0.3, 0.1)
#: The drifts are at most this many post-filtered noise standard deviations (calibrate's drift_sigmas):
#: with more the fault-free statistic stays at 0 in many runs (4 at 0.3 s: in nearly all), and the
#: threshold's tail fit on the study's 20 runs gets few positive peaks (3 at 0.1 s on the q residual:
#: a false alarm in the seeded study's 20 fresh runs).
DRIFT_SIGMAS = 2.0
#: Smallest number of largest peaks in the tail fit of the thresholds.
MIN_TAIL_COUNT = 5


def paper_fault_cases(faults_scenario) -> list[FaultCase]:
    """The paper's two faults as :class:`FaultCase` (one at a time), from the study's fault scenario."""
    elevator, q = faults_scenario.elevator_fault, faults_scenario.q_sensor_fault
    return [FaultCase("elevator", 0, elevator.times[0], elevator_fault=elevator),
            FaultCase("q_sensor", 1, q.times[0], q_fault=q)]


def decision_logic(components, plant, dt: float) -> DecisionLogic:
    """The study's decision logic (thresholds still to calibrate) for the loop's filter."""
    residual_map, uncertainty_input = uncertainty_maps(components, plant.weights["W_r"])
    bound = DeltaBound.from_systems(residual_map, uncertainty_input, dt, [math.exp(-dt / tau) for tau in POST_FILTER_S])
    return DecisionLogic(tuple(components.residual_names), dt, POST_FILTER_S, DRIFT,
                         (1.0,) * len(components.residual_names), bound)


def fdi_statistics(plant, components, scenarios, noise, settings, out_dir: Path):
    """``(record, figures)``: the decision logic with its calibration and the measured
    statistics (results.json ``scenarios.fdi_statistics``), and the ROC figure.  If the
    preset's runs cannot support its false-alarm rate the record holds the ``error``."""
    faults = scenarios["faults"]
    seed = faults.noise.seed if faults.noise else 0
    setup = FdiMonteCarlo(fdi_loop(components, plant.weights["W_dist"], plant.weights["W_r"]),
                          faults.t_final, faults.dt, tuple(noise), 1.0, faults.command)
    n_runs = settings["monte_carlo_runs"]
    p = settings["false_alarm_rate"]
    per_hour = -math.log1p(-p) * 3600.0 / setup.t_final
    try:
        logic = calibrate(setup, decision_logic(components, plant, faults.dt), probability=p,
                          n_runs=n_runs, seed=seed, tail_count=max(MIN_TAIL_COUNT, min(50, n_runs // 4)),
                          drift_sigmas=DRIFT_SIGMAS)
    except InsufficientRunsError as exc:   # recorded, not fatal: the rest of the study stands
        return {"error": f"{type(exc).__name__}: {exc}", "target_per_run_probability": p,
                "target_alarms_per_hour": per_hour}, {}
    cases = paper_fault_cases(faults)
    result = evaluate(setup, logic, cases, n_runs=n_runs, seed=seed + 1)
    gain, _ = uncertainty_gain(setup.system)
    # without small gain (||T_vd|| >= 1, mu_RS > 1) no fault size is guaranteed for every
    # admissible Delta: recorded as such, the rest of the statistics stand
    guaranteed = ([size.to_dict() for size in guaranteed_sizes(setup, logic, faults, n_runs)] if gain < 1 else
                  {"error": f"||T_vd||_inf = {gain:.4g} >= 1: the loop is not robustly stable by small gain, "
                            "so no fault size is guaranteed for every admissible Delta"})
    record = {"decision_logic": logic.to_dict(), "target_per_run_probability": p,
              "target_alarms_per_hour": per_hour, **result.to_dict(),
              "fluid_median_delays": fluid_delays(setup, logic, cases), "uncertainty_loop_gain": gain,
              "guaranteed": guaranteed}
    path = plot_roc(result.roc, [c.name for c in cases], Path(out_dir) / "fdi_roc.png")
    caption = (f"ROC of the decision logic ({n_runs} runs per point): detection rate and median delay "
               "against the false-alarm rate, thresholds scaled 0.3x-5x")
    return record, {"fdi_roc": (path, caption)}


def fluid_delays(setup: FdiMonteCarlo, logic: DecisionLogic, cases) -> dict:
    """Predicted median delay (s) of each fault case: :func:`robustfdi.fdi.sequential.fluid_delay` of
    its noise-free post-filtered response on its residual, with the calibration's post-filtered noise
    std and the dead zone of the noise-free command (``inf`` if the mean path never crosses)."""
    quiet = FdiMonteCarlo(setup.system, setup.t_final, setup.dt, (0.0, 0.0, 0.0), 0.0, setup.command)
    sigma = logic.calibration.get("post_filtered_std")
    delays = {}
    for case in cases:
        r, u = quiet.runs(1, np.random.default_rng(0), elevator_fault=case.elevator_fault, q_fault=case.q_fault)
        i = case.residual
        bound = logic.bound(u)
        delays[case.name] = fluid_delay(logic.post_filter(r)[0, i], logic.drift[i], logic.thresholds[i], logic.dt,
                                        noise_std=0.0 if sigma is None else sigma[i],
                                        bound=bound[0, i] if np.ndim(bound) else 0.0,
                                        start=int(round(case.onset / setup.dt)))
    return delays


def guaranteed_sizes(setup, logic, faults_scenario, n_noise_runs: int):
    """Guaranteed sizes of the paper's elevator step and q-sensor doublet (their timing)."""
    elevator, q = faults_scenario.elevator_fault, faults_scenario.q_sensor_fault
    q_shape = np.asarray(q.levels) / q.amplitude
    step_at = elevator.times[0]
    return [
        guaranteed_fault_size(setup, logic, lambda a: FaultCase("e", 0, step_at, elevator_fault=step(a, step_at)),
                              name="elevator step", unit="deg", residual=0, onset=step_at,
                              n_noise_runs=n_noise_runs, rtol=1e-2),
        guaranteed_fault_size(setup, logic, lambda a: FaultCase("q", 1, q.times[0], q_fault=PiecewiseConstant(
                                  q.times, tuple(a * q_shape))),
                              name="q-sensor doublet", unit="deg/s", residual=1, onset=q.times[0],
                              n_noise_runs=n_noise_runs, rtol=1e-2)]


def plot_roc(roc: dict, faults, path) -> Path:
    """Detection rate and median delay against the false-alarm rate (one curve per fault)."""
    figure, axes = figs.new_figure(1, 2, height=3.4, width=9.0, margins=figs.SINGLE_COLUMN_MARGINS, column_gap=0.9)
    far = np.asarray(roc["false_alarm_rate"])
    for name in faults:
        axes[0, 0].plot(far, roc[name]["detection_rate"], "o-", label=name)
        axes[0, 1].plot(far, roc[name]["median_delay"], "o-", label=name)
    axes[0, 0].set(xlabel="false-alarm rate per 40 s run", ylabel="detection rate", title="detection")
    axes[0, 1].set(xlabel="false-alarm rate per 40 s run", ylabel="median delay (s)", title="delay")
    for ax in axes[0]:
        ax.set_xscale("symlog", linthresh=0.01)
        ax.grid(True, alpha=0.3)
        ax.legend()
    return figs.save_figure(figure, path)
