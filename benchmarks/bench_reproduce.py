"""Time the whole `robustfdi reproduce` (target: 8 s, issue 11 item 4), step by step.

Prints the wall time from process start to exit, the child's CPU time (user + system,
which preemption on the shared machine does not inflate) and the study's own per-step
wall times (results.json ``timings_s``); ``--profile`` adds the CPU time of each step
and of the heaviest functions inside it (cProfile with the CPU clock, in-process).

Also times our exact linear closed-loop simulation (mixed-hold matrix exponential)
against python-control's `forced_response` on the same closed loop and scenario, and
prints their agreement.  Run: python benchmarks/bench_reproduce.py [--preset NAME|PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import control as ct
import numpy as np

TARGET_S = 8.0


def bench_reproduce(preset: str) -> Path:
    out = Path(tempfile.mkdtemp(prefix="bench_reproduce_"))
    start = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    command = [sys.executable, "-c", "import sys; from robustfdi.cli import main; sys.exit(main())",
               "reproduce", "--preset", preset, "--out", str(out), "--quiet"]
    completed = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    print(completed.stdout)
    if completed.returncode not in (0, 1):
        print(completed.stderr, file=sys.stderr)
        raise SystemExit(f"reproduce failed with exit code {completed.returncode}")
    results = json.loads((out / "results.json").read_text())
    print(f"robustfdi reproduce --preset {preset}: {wall:.1f} s wall (process start to exit), {cpu:.1f} s CPU, "
          f"target {TARGET_S:.0f} s -> ratio {wall / TARGET_S:.2f} (wall), {cpu / TARGET_S:.2f} (CPU) of the target; "
          f"load average {os.getloadavg()[0]:.1f}")
    for step, seconds in results["timings_s"].items():
        print(f"  {step:<10} {seconds:8.2f} s")
    return out


def bench_linear_simulation(out: Path, repeats: int = 5):
    from robustfdi.robust.plant import pitch_axis_plant
    from robustfdi.sim.closed_loop import LoopComponents, closed_loop, simulate_linear
    from robustfdi.sim.scenarios import scenarios_from_preset

    def load(name):
        r = json.loads((out / f"{name}.json").read_text())
        return ct.ss(np.array(r["A"]), np.array(r["B"]), np.array(r["C"]), np.array(r["D"]))

    plant = pitch_axis_plant("paper")
    filt = load("filter")
    components = LoopComponents(plant.airframe, plant.actuator, tuple(plant.sensors[n] for n in ("alpha", "q", "an")),
                                load("controller"), filt, tuple(f"r{i}" for i in range(filt.noutputs)))
    system = closed_loop(components)
    scenario = scenarios_from_preset(plant.preset["scenario"])["faults_noise"]
    t = scenario.time
    u = np.column_stack([scenario.deterministic_inputs(t), scenario.noise_inputs(t)])

    def best(fn):
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            value = fn()
            times.append(time.perf_counter() - start)
        return min(times), value

    ours_s, run = best(lambda: simulate_linear(components, scenario, system))
    peer_s, peer = best(lambda: ct.forced_response(system, T=t, U=u.T))
    q_peer = peer.outputs[list(system.output_labels).index("q")]
    # forced_response interpolates the piecewise-constant signals linearly between samples
    # (first-order hold), ours holds them exactly: they differ by O(dt) near each switch,
    # and the peer on a 10x finer grid comes 10x closer (shown below).
    print(f"\nlinear closed loop ({system.nstates} states, {len(t)} samples, faults + noise):")
    print(f"  robustfdi simulate_linear   {1e3 * ours_s:8.1f} ms")
    print(f"  control.forced_response     {1e3 * peer_s:8.1f} ms   ratio peer/ours = {peer_s / ours_s:.1f}")
    print(f"  max |q_ours - q_peer| = {np.max(np.abs(run['q'] - q_peer)):.2e} deg/s "
          f"(peak |q| {np.max(np.abs(run['q'])):.3f})")
    fine = np.arange(10 * (len(t) - 1) + 1) * scenario.dt / 10
    u_fine = np.column_stack([scenario.deterministic_inputs(fine), scenario.noise_inputs(fine)])
    start = time.perf_counter()
    q_fine = ct.forced_response(system, T=fine, U=u_fine.T).outputs[list(system.output_labels).index("q")][::10]
    print(f"  peer on a 10x finer grid: {1e3 * (time.perf_counter() - start):8.1f} ms, "
          f"max |q_ours - q_peer| = {np.max(np.abs(run['q'] - q_fine)):.2e} deg/s")


STEP_PREFIX = "_step_"


def profile_steps(preset: str, top: int = 6):
    """CPU time of each study step and of its heaviest functions (cProfile, CPU clock)."""
    import cProfile
    import pstats

    from robustfdi.cli import main as cli_main

    out = Path(tempfile.mkdtemp(prefix="bench_reproduce_profile_"))
    profiler = cProfile.Profile(time.process_time)
    profiler.enable()
    try:
        cli_main(["reproduce", "--preset", preset, "--out", str(out), "--quiet"])
    except SystemExit:
        pass
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    total = sum(t for (_, _, name), (_, _, t, _, _) in stats.items() if name == "run_study")
    print(f"\nCPU per step under cProfile (inflated by the profiler; run_study {total:.1f} s):")
    steps = sorted(((ct, name) for (_, _, name), (_, _, _, ct, _) in stats.items()
                    if name.startswith(STEP_PREFIX)), reverse=True)
    for seconds, name in steps:
        print(f"  {name[len(STEP_PREFIX):]:<12} {seconds:7.2f} s  {100 * seconds / total:5.1f} %")
    print(f"  heaviest functions (cumulative CPU, top {top} outside the study driver):")
    skip = {"run_study", "main", "_run_reproduce", "<module>"} | {name for _, name in steps}
    ranked = sorted(((ct, f"{Path(file).parent.name}/{Path(file).name}:{name}")
                     for (file, _, name), (_, _, _, ct, _) in stats.items()
                     if "robustfdi" in file and name not in skip), reverse=True)
    for seconds, label in ranked[:top]:
        print(f"    {label:<60} {seconds:7.2f} s")


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--profile", action="store_true", help="also the CPU time per step (in-process cProfile)")
    args = parser.parse_args()
    out = bench_reproduce(args.preset)
    bench_linear_simulation(out)
    if args.profile:
        profile_steps(args.preset)


if __name__ == "__main__":
    main()
