"""``mussv`` of two checkouts, alternated: CPU time of each on the same cases in the same minutes.

The shared machine's speed drifts by up to 2x within minutes, so two versions timed apart
are not comparable; alternating them is.  Each round runs every case in a fresh
interpreter per checkout (``PYTHONPATH`` = its ``src``; old first in odd rounds, new first
in even ones), each the best of ``--repeats`` calls of CPU time (``time.process_time``,
BLAS on one thread).  Prints every old/new pair and its ratio new/old, then per case the
minimum of each side and the median of the pairwise ratios.

Cases: the distillation RP loop on 1000 frequencies, complex (``[[1, 1], [1, 1], [2, 2]]``)
and mixed (``[[-1, 0], [-1, 0], [2, 2]]``), and 1000 random complex 3×3 (blocks
``[[1, 1], [2, 2]]``), the matrices of ``benchmarks/bench_mu.py``.

Run: python benchmarks/bench_mu_ab.py OLD_CHECKOUT NEW_CHECKOUT [--rounds 6] [--repeats 15]
(e.g. ``git worktree add --detach /tmp/old main`` for the old one).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

CASES = ("complex", "mixed", "random")

# The child: times one case of the checkout on its PYTHONPATH and prints the best CPU time in s.
_CHILD = r"""
import os, sys, time
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"
sys.path.insert(0, sys.argv[3])
import numpy as np
from bench_mu import distillation_inverse_based_loop, random_batch
from robustfdi.robust.mu import mussv
from robustfdi.robust.norms import freqresp
case, repeats = sys.argv[1], int(sys.argv[2])
if case == "random":
    M, blocks = random_batch(1000), [[1, 1], [2, 2]]
else:
    M = freqresp(distillation_inverse_based_loop(), np.logspace(-3, 2, 1000))
    blocks = [[1, 1], [1, 1], [2, 2]] if case == "complex" else [[-1, 0], [-1, 0], [2, 2]]
mussv(M, blocks)
best = float("inf")
for _ in range(repeats):
    start = time.process_time()
    mussv(M, blocks)
    best = min(best, time.process_time() - start)
print(best)
"""


def run(checkout: Path, case: str, repeats: int) -> float:
    env = {**os.environ, "PYTHONPATH": str(checkout / "src")}
    done = subprocess.run([sys.executable, "-c", _CHILD, case, str(repeats), str(Path(__file__).parent)], env=env,
                          capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"{checkout}: {case} failed:\n{done.stderr}")
    return float(done.stdout.split()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated subset of " + ", ".join(CASES))
    args = parser.parse_args()
    cases = args.cases.split(",")
    pairs = {case: [] for case in cases}
    for k in range(args.rounds):
        for case in cases:
            order = ("old", "new") if k % 2 == 0 else ("new", "old")
            times = {side: run(args.old if side == "old" else args.new, case, args.repeats) for side in order}
            pairs[case].append((times["old"], times["new"]))
            print(f"round {k + 1} {case:8s} old {times['old'] * 1e3:7.2f} ms  new {times['new'] * 1e3:7.2f} ms  "
                  f"new/old {times['new'] / times['old']:.3f}  (load {os.getloadavg()[0]:.1f})", flush=True)
    print()
    summary = {}
    for case in cases:
        old, new = zip(*pairs[case])
        ratio = statistics.median(n / o for o, n in pairs[case])
        summary[case] = {"old_min_ms": min(old) * 1e3, "new_min_ms": min(new) * 1e3, "median_ratio": ratio}
        print(f"{case:8s} min old {min(old) * 1e3:7.2f} ms, min new {min(new) * 1e3:7.2f} ms, "
              f"min new / min old {min(new) / min(old):.3f}, median of pair ratios {ratio:.3f}")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
