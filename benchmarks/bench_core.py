"""Issue 11's table in one run: ``hinfsyn``, ``mussv`` and ``dksyn`` against their peers and
against the code the issue measured (commit 571d371), on the same problems.

Rows (the README's table "What it achieves, measured"):

* ``hinfsyn`` on the paper's pitch-axis plant (default preset, rtol 1e-3) against
  ``control.hinfsyn`` (slycot sb10ad); the γ each reports and the H∞ norm its controller
  achieves (``norms.hinf_norm``);
* ``mussv`` on the S&P distillation RP loop at 1000 frequencies, complex structure, against
  slycot ``ab13md`` called per frequency (the better of cold and warm-started);
* ``mussv`` on 1000 random complex 3×3 matrices, blocks ``[[1, 1], [2, 2]]``, against ``ab13md``;
* ``mussv`` on the distillation loop with real input gains (mixed), against ``ab13md``;
* ``dksyn`` on the paper's plant with the preset's ``[dk]`` settings (the D-K step of
  ``robustfdi reproduce``) against dkpy 0.1.9, whose LMI solver panics on this plant;
* ``dksyn`` on dkpy's published distillation plant with dkpy's budget (1 + 3 K steps,
  order-4 fits) against dkpy, both controllers judged by the same referee (``mussv`` on an
  801-point grid 1e-4..1e4).

The former code (``--former``, default 571d371, the main branch when issue 11 was written;
``''`` skips it) runs the same ``hinfsyn``, ``mussv`` and ``dksyn`` calls on the same data in
a worker process on its own source (``git archive``), row by row right after ours and the
peer's: the "issue's code" column is measured in the same minutes, so the speed-ups it gives
do not depend on how fast the shared machine happens to be (its speed drifts up to 2x within
minutes; the issue's own numbers were taken at another moment).

Times are CPU seconds (``time.process_time``, BLAS on one thread), the minimum over the
repeats of each call and over ``--rounds`` alternations of the three (ours, the peer, the
issue's code; the D-K rows once: they take seconds to half a minute); the peers' slow calls
run fewer times.  Ratios > 1 mean ours is faster.

Run: python benchmarks/bench_core.py [--repeats 3] [--rounds 3] [--former 571d371 | --former ''] [--no-dkpy]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ["RUST_BACKTRACE"] = "0"      # dkpy's solver panics on the paper's plant: its message, not a backtrace

import argparse  # noqa: E402
import json  # noqa: E402
import pickle  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402
from bench_dk import dkpy_or_failure, former_source, referee  # noqa: E402  (same directory: run as a script)
from bench_hinf import best_time  # noqa: E402
from bench_mu import bench_mussv, distillation_inverse_based_loop, random_batch  # noqa: E402

from robustfdi.robust.dk import dksyn  # noqa: E402
from robustfdi.robust.hinf import hinfsyn  # noqa: E402
from robustfdi.robust.mu import mu_analysis, mussv  # noqa: E402
from robustfdi.robust.norms import freqresp, hinf_norm, lft_lower  # noqa: E402
from robustfdi.robust.plant import pitch_axis_plant  # noqa: E402

CPU = time.process_time
HINF_RTOL = 1e-3
HINF_CALLS = 100            # hinfsyn takes milliseconds: the best of many calls
HINF_ROW = "`hinfsyn`, paper plant (13 states)"
MU_CASES = (                # (row, data key, mussv blocks, ab13md nblock, ab13md itype)
    ("`mussv`, complex, 1000 frequencies", "distillation", [[1, 1], [1, 1], [2, 2]], [1, 1, 2], [2, 2, 2]),
    ("`mussv`, 1000 random 3×3", "random", [[1, 1], [2, 2]], [1, 2], [2, 2]),
    ("`mussv`, mixed real/complex", "distillation", [[-1, 0], [-1, 0], [2, 2]], [1, 1, 2], [1, 1, 2]),
)

# The former code's side: a worker on the former source that times the same calls on the same
# data (a pickle of plain arrays, so that neither side depends on the other's classes) when
# asked for a row on stdin, and answers with one JSON line: each row's three measurements
# (ours, the peer, the former code) are then taken within seconds of each other.
_FORMER_WORKER = r"""
import json, pickle, sys, time
import control, numpy as np
from robustfdi.robust.dk import dksyn
from robustfdi.robust.hinf import hinfsyn
from robustfdi.robust.mu import mussv
data = pickle.load(open(sys.argv[1], "rb"))
cpu = time.process_time
def best(fn, repeats):
    times, value = [], None
    for _ in range(repeats):
        start = cpu(); value = fn(); times.append(cpu() - start)
    return min(times), value
def run(row):
    if row == "hinf":
        P = control.ss(*data["hinf_plant"])
        t, r = best(lambda: hinfsyn(P, data["nmeas"], data["ncon"], rtol=data["rtol"]), data["hinf_calls"])
        return {"cpu": t, "gamma": float(r.gamma)}
    if row in data["mu_cases"]:
        key, blocks = data["mu_cases"][row]
        t, b = best(lambda: mussv(data[key], blocks), data["repeats"])
        return {"cpu": t, "upper": float(np.max(b.upper)), "lower": float(np.max(b.lower))}
    case = data["dk_cases"][row]
    P, w = control.ss(*case["plant"]), np.asarray(case["w"])
    t, r = best(lambda: dksyn(P, case["nmeas"], case["ncon"], case["blocks"], w=w, **case["options"]), 1)
    return {"cpu": t, "upper": float(r.mu_peak), "lower": float(r.mu_peak_lower),
            "arrays": [np.asarray(M).tolist() for M in (r.K.A, r.K.B, r.K.C, r.K.D)]}
print("ready", flush=True)
for line in sys.stdin:
    try:
        answer = run(line.strip())
    except Exception as exc:
        answer = {"error": f"{type(exc).__name__}: {exc}"}
    print(json.dumps(answer), flush=True)
"""


def arrays(sys_):
    return tuple(np.asarray(M, dtype=float) for M in (sys_.A, sys_.B, sys_.C, sys_.D))


def problems():
    """Every row's data: the plants, the frequency batches, the D-K settings."""
    paper_hinf = pitch_axis_plant()
    paper_dk = pitch_axis_plant("paper")
    d = paper_dk.preset["dk"]
    import dkpy

    eg = dkpy.example_skogestad2006_p325()
    return {
        "hinf": paper_hinf,
        "distillation": freqresp(distillation_inverse_based_loop(), np.logspace(-3, 2, 1000)),
        "random": random_batch(1000),
        "dk": {
            "`dksyn`, paper plant": dict(
                P=paper_dk.P, nmeas=paper_dk.nmeas, ncon=paper_dk.ncon, blocks=paper_dk.blocks,
                w=np.geomspace(d["w_min"], d["w_max"], d["n_frequencies"]),
                options=dict(max_iter=d["max_iter"], max_dscale_order=d["max_dscale_order"], tol=d["tol"],
                             patience=d["patience"]),
                referee=None),
            "`dksyn`, distillation": dict(
                P=control.ss(eg["P"]), nmeas=eg["n_y"], ncon=eg["n_u"], blocks=[[1, 1], [1, 1], [2, 2]],
                w=np.geomspace(1e-3, 1e3, 61), options=dict(max_dscale_order=4, max_iter=4), referee="dense"),
        },
    }


class FormerWorker:
    """The former code (``git archive <commit> src``) in a subprocess, asked row by row."""

    def __init__(self, commit, data, repeats):
        payload = {
            "hinf_plant": arrays(data["hinf"].P), "nmeas": data["hinf"].nmeas, "ncon": data["hinf"].ncon,
            "rtol": HINF_RTOL, "hinf_calls": max(10, HINF_CALLS // 4), "repeats": repeats,
            "distillation": data["distillation"], "random": data["random"],
            "mu_cases": {row: (key, blocks) for row, key, blocks, _, _ in MU_CASES},
            "dk_cases": {row: {"plant": arrays(c["P"]), "nmeas": c["nmeas"], "ncon": c["ncon"],
                               "blocks": c["blocks"], "w": c["w"], "options": c["options"]}
                         for row, c in data["dk"].items()},
        }
        with tempfile.NamedTemporaryFile(suffix=".pkl", delete=False) as handle:
            pickle.dump(payload, handle)
        self.payload = Path(handle.name)
        env = {**os.environ, "PYTHONPATH": str(former_source(commit))}
        self.process = subprocess.Popen([sys.executable, "-c", _FORMER_WORKER, handle.name], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True, env=env)
        if self.process.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the former code ({commit}) did not start")

    def ask(self, row):
        self.process.stdin.write(row + "\n")
        self.process.stdin.flush()
        return json.loads(self.process.stdout.readline())

    def close(self):
        self.process.stdin.close()
        self.process.wait()
        self.payload.unlink()


def hinf_row(plant):
    t_ours, ours = best_time(lambda: hinfsyn(plant.P, plant.nmeas, plant.ncon, rtol=HINF_RTOL), HINF_CALLS,
                             clock=CPU)
    t_peer, (K_peer, _, gamma_peer, _) = best_time(lambda: control.hinfsyn(plant.P, plant.nmeas, plant.ncon), 3,
                                                   clock=CPU)
    achieved_peer = hinf_norm(lft_lower(plant.P, K_peer, plant.nmeas, plant.ncon))[0]
    return {"ours": t_ours, "peer": t_peer, "peer_name": "`control.hinfsyn`",
            "result": f"γ {ours.gamma:.6f} (achieved {ours.achieved_norm:.6f})",
            "peer_result": f"reports {gamma_peer:.6f}, achieves {achieved_peer:.6f}"}


def mu_row(name, M, blocks, nblock, itype, repeats):
    """bench_mu's comparison of one batch (it prints its detail: bounds frequency by frequency)."""
    r = bench_mussv(name, M, blocks, nblock, itype, repeats)
    return {"ours": r["time_mussv"], "peer": r["time_ab13md"], "peer_name": "`ab13md` loop",
            "result": f"μ {r['peak_lower']:.6f} ≤ μ ≤ {r['peak_upper']:.6f}",
            "peer_result": f"μ ≤ {r['peak_upper_ab13md']:.6f}"}


def dk_row(case, use_dkpy):
    t_ours, r = best_time(lambda: dksyn(case["P"], case["nmeas"], case["ncon"], case["blocks"], w=case["w"],
                                        **case["options"]), 1, clock=CPU)
    lower, upper = (referee(case["P"], r.K, case["nmeas"], case["ncon"], case["blocks"])
                    if case["referee"] else (r.mu_peak_lower, r.mu_peak))
    row = {"ours": t_ours, "peer": None, "peer_name": "dkpy 0.1.9",
           "result": f"μ {lower:.4f} ≤ μ ≤ {upper:.4f}", "peer_result": "not run"}
    if use_dkpy:
        timing, error = dkpy_or_failure(case["P"], case["nmeas"], case["ncon"], case["blocks"], case["w"], 1)
        if error:
            row["peer_result"] = f"fails: {error[:60]}"
        else:
            row["peer"] = timing[1]
            K = timing[2]
            if case["referee"]:
                peer_lower, peer_upper = referee(case["P"], K, case["nmeas"], case["ncon"], case["blocks"])
            else:
                peak = mu_analysis(lft_lower(case["P"], K, case["nmeas"], case["ncon"]), case["blocks"]).rp_peak
                peer_lower, peer_upper = peak.lower, peak.upper
            row["peer_result"] = f"μ {peer_lower:.4f} ≤ μ ≤ {peer_upper:.4f}"
    return row


def former_result(row, entry, case=None):
    """The former code's result in the table's words (its D-K controller judged by our referee
    where ours is)."""
    if "gamma" in entry:
        return f"γ {entry['gamma']:.6f}"
    if case is not None and case["referee"]:
        K = control.ss(*(np.asarray(M, dtype=float) for M in entry["arrays"]))
        lower, upper = referee(case["P"], K, case["nmeas"], case["ncon"], case["blocks"])
        return f"μ {lower:.4f} ≤ μ ≤ {upper:.4f}"
    digits = 4 if row.startswith("`dksyn`") else 6
    return f"μ {entry['lower']:.{digits}f} ≤ μ ≤ {entry['upper']:.{digits}f}"


def print_table(rows, former, commit):
    def ms(seconds):
        return "—" if seconds is None else (f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s")

    label = f"issue's code ({commit})" if commit else "issue's code (not run)"
    print(f"\n| work | {label} | now | now vs issue's code | peer | peer / now | result: ours; peer; issue's code |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, r in rows.items():
        f = former.get(name, {})
        then = f.get("cpu")
        speedup = f"{then / r['ours']:.1f}×" if then else "—"
        ratio = f"{r['peer'] / r['ours']:.1f}×" if r["peer"] else "—"
        print(f"| {name} | {ms(then)} | {ms(r['ours'])} | {speedup} | {r['peer_name']} {ms(r['peer'])} | {ratio} | "
              f"{r['result']}; {r['peer_result']}; {f.get('result', f.get('error', 'not run'))} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="repeats of each mussv call and ab13md loop")
    parser.add_argument("--rounds", type=int, default=3,
                        help="alternations of ours, the peer and the issue's code per row (D-K rows: one)")
    parser.add_argument("--former", default="571d371", help="commit of the issue's code ('' to skip)")
    parser.add_argument("--no-dkpy", action="store_true", help="skip dkpy (its distillation run takes ~30 s)")
    args = parser.parse_args()
    data = problems()
    former = None
    if args.former:
        try:
            former = FormerWorker(args.former, data, args.repeats)
        except (subprocess.CalledProcessError, RuntimeError, OSError) as exc:   # no git history here, say
            print(f"the issue's code ({args.former}) is not available ({exc}); its column stays empty")
    print(f"machine load average {os.getloadavg()[0]:.2f} at the start")
    rows, then = {}, {}

    def measure(name, ours, key, rounds):
        """``rounds`` alternations of ours with the peer, then the former code: the minimum of each."""
        for _ in range(rounds):
            row = ours()
            if name in rows:
                for tool in ("ours", "peer"):
                    if row[tool] is not None and rows[name][tool] is not None:
                        row[tool] = min(row[tool], rows[name][tool])
            rows[name] = row
            if former is not None:
                entry = former.ask(key)
                if name in then and "cpu" in entry and "cpu" in then[name]:
                    entry["cpu"] = min(entry["cpu"], then[name]["cpu"])
                then[name] = entry
        if name in then and "error" not in then[name]:
            then[name]["result"] = former_result(name, then[name], data["dk"].get(name))

    try:
        measure(HINF_ROW, lambda: hinf_row(data["hinf"]), "hinf", args.rounds)
        for name, key, blocks, nblock, itype in MU_CASES:
            measure(name, lambda: mu_row(name, data[key], blocks, nblock, itype, args.repeats), name, args.rounds)
        for name, case in data["dk"].items():      # seconds each: one round
            measure(name, lambda: dk_row(case, not args.no_dkpy), name, 1)
    finally:
        if former is not None:
            former.close()
    print(f"machine load average {os.getloadavg()[0]:.2f} at the end")
    print_table(rows, then, args.former)


if __name__ == "__main__":
    main()
