"""Batched Monte Carlo of the FDI decision logic on the paper preset's full closed loop.

    PYTHONPATH=src python3 benchmarks/bench_montecarlo.py [--design DIR] [--runs N] [--deltas N]
                                                          [--variant noise_optimal|augmented|four_state] [--quick]

1. Throughput: N noisy 40-s runs of the full linear loop (airframe with gust, actuator,
   sensors, controller, filter) as one batched simulation (``FdiMonteCarlo.runs``:
   ``sim.lti.simulate_batch``) against a Python loop of today's per-run simulation
   (``sim.closed_loop.simulate_linear`` on the same loop, timed on a subset and scaled),
   in this process; best of 3.  Prints runs per second and the ratio.
2. Item 2: thresholds from ``--calibration-runs`` fault-free runs for ``--rate`` false
   alarms per flight hour (defaults 10000 and 0.01), then
   false alarms, detection, isolation and delays of the paper's faults on N fresh runs,
   with the adaptive (uncertainty) dead zone and without it.
3. Item 3: the Delta campaign (``--deltas`` random Delta plus the mu worst case, with the
   pilot's doublet and a 5 deg/s doublet; faults under Delta) and the guaranteed fault
   sizes.

``--design DIR``: a ``robustfdi design`` output directory whose controller.json is used
(the D-K controller); without it an H-infinity controller is designed here.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _pitch_loop import pitch_loop  # noqa: E402

from robustfdi.sim.closed_loop import closed_loop, simulate_linear  # noqa: E402
from robustfdi.sim.montecarlo import FdiMonteCarlo, calibrate, evaluate, fdi_loop  # noqa: E402
from robustfdi.sim.scenarios import Scenario, SensorNoise, doublet, step  # noqa: E402
from robustfdi.sim.uncertainty import (delta_campaign, guaranteed_fault_size,  # noqa: E402
                                       uncertainty_gain)
from robustfdi.study.fdi_statistics import (DRIFT_SIGMAS, decision_logic, fluid_delays,  # noqa: E402
                                            paper_fault_cases)
from robustfdi.study.evaluation import noise_std  # noqa: E402


def best_of(fn, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def throughput(components, setup, runs):
    rng = np.random.default_rng(0)
    batched = best_of(lambda: setup.runs(runs, rng))
    system = closed_loop(components)
    loop_runs = max(5, runs // 50)
    scenarios = [Scenario("n", setup.t_final, setup.dt, command=setup.command,
                          noise=SensorNoise(setup.noise_std, setup.dt, seed)) for seed in range(loop_runs)]
    looped = best_of(lambda: [simulate_linear(components, s, system) for s in scenarios]) * runs / loop_runs
    print(f"throughput ({runs} runs of {setup.t_final:g} s, dt {setup.dt:g}, {setup.system.nstates} states; "
          f"machine shared and loaded: ratios are the measure)")
    print(f"  batched  {batched:8.3f} s  {runs / batched:9.0f} runs/s")
    print(f"  loop     {looped:8.3f} s  {runs / looped:9.0f} runs/s  (simulate_linear per run, "
          f"{loop_runs} runs timed, scaled)")
    print(f"  ratio    {looped / batched:8.1f}x")
    return {"runs": runs, "batched_s": batched, "loop_s": looped, "ratio": looped / batched,
            "runs_per_s": runs / batched}


def detection(setup, logic, cases, runs, label, *, calibration_runs, rate, calibrated=None):
    """Calibrate ``logic`` (unless ``calibrated`` is given) and evaluate it on ``runs`` fresh runs."""
    start = time.perf_counter()
    if calibrated is None:
        calibrated = calibrate(setup, logic, alarms_per_hour=rate, n_runs=calibration_runs, seed=0,
                               drift_sigmas=DRIFT_SIGMAS)
    result = evaluate(setup, calibrated, cases, n_runs=runs, seed=1)
    seconds = time.perf_counter() - start
    print(f"{label}: drifts {np.round(calibrated.drift, 4).tolist()}, thresholds "
          f"{np.round(calibrated.thresholds, 4).tolist()} from {calibration_runs} runs for {rate:g}/h "
          f"({[e['method'] for e in calibrated.calibration['estimates']]}); {result.false_alarms} false alarms "
          f"in {runs} fault-free runs (95 % upper bound {result.false_alarm_upper_per_hour:.3f} per hour); "
          f"{seconds:.1f} s")
    predicted = fluid_delays(setup, calibrated, cases)
    for f in result.faults:
        print(f"  {f.name:9s} detected {f.detection_rate:.4f}, isolated {f.isolation_rate:.4f}, "
              f"median delay {f.median_delay:.2f} s (mean-path prediction {predicted[f.name]:.2f} s), "
              f"max {f.max_delay:.2f} s, early {f.early_alarm_rate:.4f}")
    return calibrated, result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default=None)
    parser.add_argument("--variant", default=None, help="filter in the loop (default: the study's main filter)")
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--deltas", type=int, default=1000)
    parser.add_argument("--calibration-runs", type=int, default=10000)
    parser.add_argument("--rate", type=float, default=0.01, help="target false alarms per flight hour")
    parser.add_argument("--quick", action="store_true", help="throughput only")
    parser.add_argument("--skip-throughput", action="store_true")
    parser.add_argument("--skip-nominal", action="store_true", help="no run of the logic without dead zone")
    parser.add_argument("--json", default=None, help="write the numbers to this file")
    args = parser.parse_args()
    plant, components, _ = pitch_loop(args.design, args.variant)
    faults = Scenario("faults", 40.0, 0.01, command=doublet(1.0, 1.0, 3.0, 5.0),
                      elevator_fault=step(1.0, 20.0), q_sensor_fault=doublet(0.2, 10.0, 17.5, 25.0))
    setup = FdiMonteCarlo(fdi_loop(components, plant.weights["W_dist"], plant.weights["W_r"]), 40.0, 0.01,
                          noise_std(plant), 1.0, faults.command)
    record = {} if args.skip_throughput else {"throughput": throughput(components, setup, args.runs)}
    if args.quick:
        return
    cases = paper_fault_cases(faults)
    adaptive = decision_logic(components, plant, 0.01)
    options = {"calibration_runs": args.calibration_runs, "rate": args.rate}
    logic, result = detection(setup, adaptive, cases, args.runs, "adaptive logic (dead zone)", **options)
    record["adaptive"] = {"logic": logic.to_dict(), "evaluation": result.to_dict()}
    if not args.skip_nominal:
        # calibrate fits the peaks of the statistic without the dead zone: the same thresholds serve both
        without_bound = type(logic)(logic.residuals, logic.dt, logic.time_constant, logic.drift,
                                    logic.thresholds, None, logic.calibration)
        _, nominal = detection(setup, without_bound, cases, args.runs, "nominal logic (no dead zone)",
                               calibrated=without_bound, **options)
        record["nominal"] = nominal.to_dict()
    gain, w0 = uncertainty_gain(setup.system)
    print(f"||T_vd||_inf = {gain:.4f} at {w0:.3f} rad/s (small gain: robustly stable for every Delta)")
    start = time.perf_counter()
    commands = {"pilot 1 deg/s doublet": doublet(1.0, 1.0, 3.0, 5.0),
                "5 deg/s doublet": doublet(5.0, 1.0, 3.0, 5.0)}
    totals = {"deltas": 0, "runs": 0, "false_alarms": 0, "unstable": 0}
    hits = {case.name: [0.0, 0.0, 0] for case in cases}
    for chunk, begin in enumerate(range(0, args.deltas, 100)):
        part = delta_campaign(setup, logic, n_deltas=min(100, args.deltas - begin), commands=commands,
                              faults=cases, seed=3 + chunk, include_worst_case=chunk == 0)
        totals["deltas"] += part.n_deltas
        totals["runs"] += part.fault_free_runs
        totals["false_alarms"] += part.false_alarms
        totals["unstable"] += part.unstable_loops
        for name, entry in part.detection.items():
            detected = entry["detection_rate"] * entry["runs"]
            hits[name][0] += detected
            hits[name][1] += entry["isolation_rate"] * detected if detected else 0.0
            hits[name][2] += entry["runs"]
        print(f"  ... {totals['deltas']} Delta: {totals['false_alarms']} false alarms in {totals['runs']} runs "
              f"({time.perf_counter() - start:.0f} s)", flush=True)
    print(f"Delta campaign: {totals['deltas']} Delta ({args.deltas} random + mu worst case) x {len(commands)} "
          f"manoeuvres: {totals['false_alarms']} false alarms in {totals['runs']} runs, "
          f"{totals['unstable']} unstable loops; {time.perf_counter() - start:.1f} s")
    detection_under_delta = {}
    for name, (detected, isolated, n) in hits.items():
        detection_under_delta[name] = {"runs": n, "detection_rate": detected / n, "isolation_rate": isolated / detected}
        print(f"  {name:9s} under Delta: detected {detected / n:.4f}, isolated {isolated / detected:.4f} ({n} runs)")
    record["delta_campaign"] = {**totals, "detection": detection_under_delta}
    sizes = []
    for case_name, unit, residual, onset, make in (
            ("elevator step", "deg", 0, 20.0, lambda a: type(cases[0])("e", 0, 20.0, elevator_fault=step(a, 20.0))),
            ("q-sensor doublet", "deg/s", 1, 10.0,
             lambda a: type(cases[0])("q", 1, 10.0, q_fault=doublet(a, 10.0, 17.5, 25.0)))):
        size = guaranteed_fault_size(setup, logic, make, name=case_name, unit=unit, residual=residual, onset=onset)
        print(f"guaranteed: {case_name} of {size.amplitude:.4f} {unit} (every admissible Delta, noise within its "
              f"{size.noise_quantile:.0%} bounds), detected {size.detection_delay:.2f} s after onset at 1.01x")
        sizes.append(size.to_dict())
    record["guaranteed"] = sizes
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(record, handle, indent=1, default=float)


if __name__ == "__main__":
    main()
