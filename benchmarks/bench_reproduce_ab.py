"""`robustfdi reproduce` of two checkouts, alternated: which is faster on this machine now.

The shared machine's speed drifts by up to 2x within minutes, so two versions timed a
minute apart are not comparable; alternating them run by run is.  Each run is
``python -m robustfdi reproduce --quiet`` in a fresh interpreter with ``PYTHONPATH`` set to
the checkout's ``src``; the wall time is process start to exit.  Prints every pair, then
the minimum and median of each and the median of the pairwise ratios.

Run: python benchmarks/bench_reproduce_ab.py OLD_CHECKOUT NEW_CHECKOUT [--pairs N] [--preset NAME]
(e.g. ``git worktree add /tmp/old <commit>`` for the old one).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(checkout: Path, preset: str) -> float:
    with tempfile.TemporaryDirectory(prefix="reproduce_ab_") as out:
        env = {**os.environ, "PYTHONPATH": str(checkout / "src")}
        start = time.perf_counter()
        completed = subprocess.run([sys.executable, "-m", "robustfdi", "reproduce", "--preset", preset,
                                    "--out", out, "--quiet"], env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
    if completed.returncode not in (0, 1):  # 1: a check failed, which reproduce reports by design
        raise SystemExit(f"{checkout}: reproduce failed ({completed.returncode}):\n{completed.stderr}")
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--pairs", type=int, default=6)
    parser.add_argument("--preset", default="paper")
    args = parser.parse_args()
    times = {"old": [], "new": []}
    for pair in range(args.pairs):
        for name in ("old", "new"):
            times[name].append(run(getattr(args, name), args.preset))
        print(f"pair {pair + 1}: old {times['old'][-1]:.2f} s, new {times['new'][-1]:.2f} s, "
              f"load {os.getloadavg()[0]:.2f}", flush=True)
    for name, values in times.items():
        print(f"{name}: min {min(values):.2f} s, median {statistics.median(values):.2f} s, max {max(values):.2f} s")
    ratios = [n / o for o, n in zip(times["old"], times["new"])]
    print(f"new / old per pair: median {statistics.median(ratios):.3f} (range {min(ratios):.3f}-{max(ratios):.3f})")


if __name__ == "__main__":
    main()
