"""Time the whole `robustfdi reproduce` (target: 8 s, issue 11 item 4), stage by stage.

Runs the command ``--repeat`` times, each in a fresh interpreter as ``python -m robustfdi
reproduce`` would, and prints the minimum over the runs of: the wall time from process
start to exit, the child's CPU time (user + system of it and its background worker,
which preemption on the shared machine does not inflate), and, measured inside the child
(an instrumented driver, :data:`CHILD`): interpreter start, the imports before the study,
each study stage's wall and CPU time (``_Study.begin`` to ``done``), and the time spent in
the main process on figures (building, or drawing when inline), writing files
(results.json, controller/filter .json/.mat, report.html) and waiting for the background
figures.  ``--background on|off`` forces the figures into a worker or inline (default:
the study's own choice); ``--cpus 1`` pins the run to one CPU (the study then draws
inline by itself).

Also times our exact linear closed-loop simulation (mixed-hold matrix exponential)
against python-control's `forced_response` on the same closed loop and scenario, and
prints their agreement.  ``--profile`` adds the CPU time of each step and of the heaviest
functions inside it (cProfile with the CPU clock, in-process).
Run: python benchmarks/bench_reproduce.py [--preset NAME|PATH] [--repeat N] [--background auto|on|off] [--cpus N]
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

#: The instrumented child: ``python -c CHILD <timings.json> <background> reproduce ...``.
CHILD = r"""
import time
_wall0, _cpu0 = time.perf_counter(), time.process_time()
import json, sys
timings_path, background = sys.argv[1], sys.argv[2]
sys.argv = ["robustfdi", *sys.argv[3:]]
from robustfdi.cli import build_parser, main
build_parser()
import robustfdi.study.pitch_axis as pa
record = {"import": [time.perf_counter() - _wall0, time.process_time() - _cpu0], "stages": {}, "buckets": {},
          "background_stages": {}}

def clock():
    return time.perf_counter(), time.process_time()

depths = {}
def timed(bucket, function):
    # nested calls of one bucket (plot_* -> save_figure) count once
    def wrapper(*args, **kwargs):
        if depths.get(bucket):
            return function(*args, **kwargs)
        depths[bucket] = 1
        (w, c), outside = clock(), current["stage"] is None
        try:
            return function(*args, **kwargs)
        finally:
            depths[bucket] = 0
            w, c = time.perf_counter() - w, time.process_time() - c
            entry = record["buckets"].setdefault(bucket, [0.0, 0.0, 0.0, 0.0])
            entry[0] += w; entry[1] += c
            if outside:
                entry[2] += w; entry[3] += c
    wrapper.__wrapped__ = getattr(function, "__wrapped__", function)
    return wrapper

current = {"stage": None, "start": None}
begin, done = pa._Study.begin, pa._Study.done
def timed_begin(self, step, what):
    current.update(stage=step, start=clock())
    return begin(self, step, what)
def timed_done(self, step, summary, **kwargs):
    if current["stage"] != step:  # finished in the background beside a later stage (mu_hinf beside dk)
        record["background_stages"][step] = kwargs.get("seconds", 0.0)
        return done(self, step, summary, **kwargs)
    (w, c), current["stage"] = current["start"], None
    record["stages"][step] = [time.perf_counter() - w, time.process_time() - c]
    return done(self, step, summary, **kwargs)
pa._Study.begin, pa._Study.done = timed_begin, timed_done

import robustfdi.study.figures as figs, robustfdi.study.files as files, robustfdi.study.report as report
import robustfdi.study.fdi_statistics as fdi_statistics, robustfdi.study.nonlinear_deviation as deviation
for name in ("plot_weights", "plot_mu_panels", "plot_dk_iterations", "plot_time_histories", "save_figure"):
    setattr(figs, name, timed("figures", getattr(figs, name)))
fdi_statistics.plot_roc = timed("figures", fdi_statistics.plot_roc)
if hasattr(deviation, "_figure"):
    deviation._figure = timed("figures", deviation._figure)
if hasattr(figs, "BackgroundFigures"):
    figs.BackgroundFigures.wait = timed("figure_wait", figs.BackgroundFigures.wait)
    import robustfdi.study.background as background_module
    background_module.Background.close = timed("worker_close", background_module.Background.close)
for module in (pa, files):
    module.write_json = timed("write", module.write_json)
pa.render_html = timed("write", pa.render_html)
files.write_system_file = timed("write", files.write_system_file)
if background in ("on", "off"):  # as `reproduce --background on|off`, which the release before it lacks
    rendering = figs.rendering
    figs.rendering = lambda choice=None: rendering(background == "on")
try:
    code = main()
finally:
    record["total_in_child"] = [time.perf_counter() - _wall0, time.process_time() - _cpu0]
    with open(timings_path, "w") as handle:
        json.dump(record, handle)
sys.exit(code)
"""


def _interpreter_start(repeats: int) -> tuple[float, float]:
    walls, cpus = [], []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        walls.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return min(walls), min(cpus)


def run_once(preset: str, background: str, cpus: int | None) -> tuple[dict, Path, str]:
    out = Path(tempfile.mkdtemp(prefix="bench_reproduce_"))
    timings = out / "bench_timings.json"
    command = [sys.executable, "-c", CHILD, str(timings), background,
               "reproduce", "--preset", preset, "--out", str(out / "rep"), "--quiet"]
    pin = (lambda: os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[:cpus]))) if cpus else None
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    completed = subprocess.run(command, capture_output=True, text=True, preexec_fn=pin)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if completed.returncode not in (0, 1):
        print(completed.stderr, file=sys.stderr)
        raise SystemExit(f"reproduce failed with exit code {completed.returncode}")
    record = json.loads(timings.read_text())
    record["process"] = [wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)]
    record["load"] = os.getloadavg()[0]
    return record, out / "rep", completed.stdout


def bench_reproduce(preset: str, repeats: int, background: str, cpus: int | None) -> Path:
    start_wall, start_cpu = _interpreter_start(5)
    runs, stdouts = [], set()
    for _ in range(repeats):
        record, out, stdout = run_once(preset, background, cpus)
        runs.append(record)
        stdouts.add(stdout.replace(str(out), "OUT"))
    print(stdouts.pop() if len(stdouts) == 1 else "PRINTED OUTPUT DIFFERS BETWEEN REPEATS")
    print(f"(the last run's files: {out})")

    def best(get):
        values = [get(r) for r in runs]
        return [min(v[i] for v in values) for i in range(len(values[0]))]

    wall, cpu = best(lambda r: r["process"])
    loads = [r["load"] for r in runs]
    print(f"robustfdi reproduce --preset {preset} (figures: {background}, CPUs: {cpus or 'all'}), "
          f"min of {repeats}: {wall:.2f} s wall (process start to exit), {cpu:.2f} s CPU incl. the background "
          f"worker; target {TARGET_S:.0f} s -> ratio {wall / TARGET_S:.2f} (wall); load average during the runs "
          f"{min(loads):.1f}-{max(loads):.1f} on {os.cpu_count()} CPUs")
    print(f"  {'part':<28}{'wall s':>8}{'CPU s':>8}   (main process; min over the runs)")
    print(f"  {'interpreter start':<28}{start_wall:8.2f}{start_cpu:8.2f}   (python -c pass)")
    w, c = best(lambda r: r["import"])
    print(f"  {'imports before the study':<28}{w - start_wall:8.2f}{c - start_cpu:8.2f}")
    stages_wall = stages_cpu = 0.0
    for step in runs[0]["stages"]:
        w, c = best(lambda r: r["stages"][step])
        stages_wall, stages_cpu = stages_wall + w, stages_cpu + c
        print(f"  {'stage ' + step:<28}{w:8.2f}{c:8.2f}")
    print(f"  {'stages together':<28}{stages_wall:8.2f}{stages_cpu:8.2f}")
    for step in runs[0].get("background_stages", {}):
        seconds = min(r["background_stages"][step] for r in runs)
        print(f"  {'stage ' + step + ' (worker)':<28}{seconds:8.2f}{'':>8}   (in the background worker, beside the next stage)")
    for bucket, meaning in (("figures", "figures (main process)"), ("figure_wait", "waiting for background figs"),
                            ("worker_close", "stopping the worker"), ("write", "writing files")):
        if all(bucket in r["buckets"] for r in runs):
            total_w, total_c, out_w, out_c = best(lambda r: r["buckets"][bucket])
            print(f"  {meaning:<28}{total_w:8.2f}{total_c:8.2f}   of which outside the stages {out_w:.2f} s wall, "
                  f"{out_c:.2f} s CPU")
    w, c = best(lambda r: [r["total_in_child"][0] - r["import"][0] - sum(s[0] for s in r["stages"].values()),
                           r["total_in_child"][1] - r["import"][1] - sum(s[1] for s in r["stages"].values())])
    print(f"  {'after the stages':<28}{w:8.2f}{c:8.2f}   (figure wait, results.json, report.html, summary)")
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
    # cumulative CPU (the 4th entry); steps are the study driver's _step_* functions only
    # (scipy's LSODA has a _step_impl too)
    total = sum(ct for (_, _, name), (_, _, _, ct, _) in stats.items() if name == "run_study")
    print(f"\nCPU per step under cProfile (inflated by the profiler; run_study {total:.1f} s):")
    steps = sorted(((ct, name) for (file, _, name), (_, _, _, ct, _) in stats.items()
                    if name.startswith(STEP_PREFIX) and file.endswith("pitch_axis.py")), reverse=True)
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
    parser.add_argument("--repeat", type=int, default=3, help="runs of the command (the minimum is printed)")
    parser.add_argument("--background", choices=("auto", "on", "off"), default="auto",
                        help="auto: the study decides (a second CPU usable and idle: figures in a worker); "
                             "on: always a worker; off: figures inline")
    parser.add_argument("--cpus", type=int, default=None, help="pin the command to this many CPUs")
    parser.add_argument("--no-linear", action="store_true", help="skip the linear-simulation comparison")
    parser.add_argument("--profile", action="store_true", help="also the CPU time per step (in-process cProfile)")
    args = parser.parse_args()
    out = bench_reproduce(args.preset, args.repeat, args.background, args.cpus)
    if args.no_linear:
        return
    bench_linear_simulation(out)
    if args.profile:
        profile_steps(args.preset)


if __name__ == "__main__":
    main()
