"""μ bounds: our batched ``mussv`` against SLICOT ``ab13md`` (slycot) called per frequency.

Cases (same matrices for both tools, one process):

* the Skogestad & Postlethwaite distillation column with the inverse-based controller
  (RP structure: two 1×1 input-uncertainty blocks and the 2×2 performance block) at
  ``--points`` log-spaced frequencies, complex structure;
* the same loop with the input gains uncertain but real (``[-1, 0]`` blocks): mixed μ;
* ``--points`` random complex 3×3 matrices (seed 0), blocks ``[[1, 1], [2, 2]]``;
* the SLICOT AB13MD documentation example (one 6×6 matrix, mixed structure).

A table at the end gives, per case, both times, the speed-up ab13md/mussv and the peak μ
each tool reaches.

For each case: the best CPU time (``time.process_time``, BLAS on one thread) over
``--repeats`` for both tools (ab13md cold and warm-started with its own ``x`` from the
previous frequency), the time ratio, the peak
upper bound each reports, how our upper bound compares with ab13md's frequency by
frequency (it is a valid bound either way; lower is better), and our lower bound
(ab13md has none) with the worst relative gap upper − lower.

The D-K benchmark (dksyn against dkpy and the former dksyn) is ``benchmarks/bench_dk.py``.

BLAS runs single-threaded (OPENBLAS_NUM_THREADS=1 unless set): on the shared 2-core
machine threaded BLAS on these small matrices only adds contention.  CPU time, not wall
time, so that other processes on a loaded machine inflate neither side; the ratios of one
run are what to compare (issue 11 targets: complex ≥ 15×, mixed ≥ 2× ab13md).

Run: python benchmarks/bench_mu.py [--points 1000] [--repeats 3] [--save FILE.npz] [--reference FILE.npz]
(``--save`` with one version of the code on PYTHONPATH, ``--reference`` with another: the
largest change of either bound per case, frequency by frequency.)
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402
from bench_hinf import best_time  # noqa: E402  (same directory: run as a script)
from slycot import ab13md  # noqa: E402

from robustfdi.robust.mu import mussv  # noqa: E402
from robustfdi.robust.norms import freqresp, lft_lower  # noqa: E402

_AB13MD_ROWS = [[-1 + 6j, 2 - 3j, 3 + 8j, 3 + 8j, -5 - 9j, -6 + 2j],
                [4 + 2j, -2 + 5j, -6 - 7j, -4 + 11j, 8 - 7j, 12 - 1j],
                [5 - 4j, -4 - 8j, 1 - 3j, -6 + 14j, 2 - 5j, 4 + 16j]]


def distillation_inverse_based_loop(eps=1e-5):
    """S&P distillation RP loop: P with inputs [u_Δ, r, u], outputs [W_I u, W_P (y − r), r − y],
    y = G (u + u_Δ), closed by K = 0.7 (75s+1)/(s+eps) G0⁻¹ (u = K v)."""
    s = control.tf("s")
    G0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    lag = control.ss(1 / (75 * s + 1))
    G = control.append(lag, lag) * control.ss([], [], [], G0)
    Wi = control.ss((s + 0.2) / (0.5 * s + 1))
    Wp = control.ss((s / 2 + 0.05) / (s + eps))
    I2, Z2 = np.eye(2), np.zeros((2, 2))
    y = G * control.ss([], [], [], np.hstack([I2, Z2, I2]))
    r = control.ss([], [], [], np.hstack([Z2, I2, Z2]))
    u = control.ss([], [], [], np.hstack([Z2, Z2, I2]))
    P = control.append(control.append(Wi, Wi) * u, control.append(Wp, Wp) * (y - r), r - y)
    P = control.minreal(P * control.ss([], [], [], np.vstack([np.eye(6)] * 3)), verbose=False)
    k = control.ss(control.tf([0.7 * 75, 0.7], [1, eps]))
    K = control.append(k, k) * control.ss([], [], [], np.linalg.inv(G0))
    return lft_lower(P, K, 2, 2)


def run_ab13md(M, nblock, itype, warm):
    bounds, x = np.empty(M.shape[0]), None
    for k, Mk in enumerate(M):
        out = ab13md(Mk, nblock, itype, x) if (warm and x is not None) else ab13md(Mk, nblock, itype)
        bounds[k], x = out[0], out[3]
    return bounds


def bench_mussv(name, M, blocks, nblock, itype, repeats):
    """Time and compare mussv (batched) with ab13md (per frequency) on the batch M."""
    nblock, itype = np.asarray(nblock), np.asarray(itype)
    cpu = time.process_time
    t_ours, ours = best_time(lambda: mussv(M, blocks), repeats, clock=cpu)
    t_cold, cold = best_time(lambda: run_ab13md(M, nblock, itype, warm=False), repeats, clock=cpu)
    t_warm, warm = best_time(lambda: run_ab13md(M, nblock, itype, warm=True), repeats, clock=cpu)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    mussv(M, blocks)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
    upper, lower = np.atleast_1d(ours.upper), np.atleast_1d(ours.lower)
    ref = np.minimum(cold, warm)
    rel = (upper - ref) / ref
    gap = (upper - lower) / upper
    print(f"\n{name}: {M.shape[0]} frequencies, blocks {blocks}")
    print(f"  CPU    mussv {t_ours:8.3f} s | ab13md cold {t_cold:8.3f} s, warm {t_warm:8.3f} s | "
          f"ratio mussv/ab13md(best) = {t_ours / min(t_cold, t_warm):.2f}; page faults in one more mussv call: {faults}")
    print(f"  peak upper   mussv {upper.max():.10g} | ab13md {ref.max():.10g}   (mussv lower peak {lower.max():.10g})")
    print(f"  upper vs ab13md per frequency: max {rel.max():+.2e}, min {rel.min():+.2e}; "
          f"mussv lower at {np.mean(rel <= 1e-9):.1%} of frequencies (<= +1e-9)")
    print(f"  mussv gap (upper-lower)/upper: max {gap.max():.2e}, median {np.median(gap):.2e}")
    return {"name": name, "time_mussv": t_ours, "time_ab13md": min(t_cold, t_warm), "peak_upper": float(upper.max()),
            "peak_upper_ab13md": float(ref.max()), "peak_lower": float(lower.max()),
            "worst_upper_vs_ab13md": float(rel.max()), "worst_gap": float(gap.max()), "upper": upper, "lower": lower}


def compare_bounds(rows, reference):
    """Frequency by frequency against the bounds another version of mussv saved (``--save``):
    the largest rise of the upper bound and the largest fall of the lower bound, both relative
    to the reference upper bound (> 0: worse than the reference)."""
    print("\nbounds against the reference run (relative to its upper bound; > 0 is worse):")
    for k, r in enumerate(rows):
        up, lo = reference[f"upper_{k}"], reference[f"lower_{k}"]
        rise, fall = (r["upper"] - up) / up, (lo - r["lower"]) / up
        print(f"  {r['name'][:60]:60s} upper rise max {rise.max():+.1e} (min {rise.min():+.1e}), "
              f"lower fall max {fall.max():+.1e} (min {fall.min():+.1e})")


def print_mussv_table(rows):
    """One line per case: both times, the speed-up ab13md/mussv (> 1: mussv faster) and the
    peak μ each tool reaches (ab13md: upper bound only)."""
    print("\n| case | mussv | ab13md | ab13md / mussv | peak mu: mussv lower, upper | ab13md upper | "
          "worst upper vs ab13md | worst gap |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['name']} | {r['time_mussv'] * 1e3:.1f} ms | {r['time_ab13md'] * 1e3:.1f} ms | "
              f"{r['time_ab13md'] / r['time_mussv']:.1f}x | {r['peak_lower']:.10g}, {r['peak_upper']:.10g} | "
              f"{r['peak_upper_ab13md']:.10g} | {r['worst_upper_vs_ab13md']:+.1e} | {r['worst_gap']:.1e} |")


def random_batch(points, seed=0):
    """``points`` random complex 3×3 matrices (standard normal real and imaginary parts)."""
    rng = np.random.default_rng(seed)
    return rng.standard_normal((points, 3, 3)) + 1j * rng.standard_normal((points, 3, 3))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--save", help="write every case's bounds to this .npz (a reference for --reference)")
    parser.add_argument("--reference", help="compare every case's bounds with a --save file, frequency by frequency")
    args = parser.parse_args()
    N = distillation_inverse_based_loop()
    w = np.logspace(-3, 2, args.points)
    Nw = freqresp(N, w)
    rows = [bench_mussv("distillation RP, complex input uncertainty", Nw, [[1, 1], [1, 1], [2, 2]],
                        [1, 1, 2], [2, 2, 2], args.repeats),
            bench_mussv(f"{args.points} random complex 3x3", random_batch(args.points), [[1, 1], [2, 2]],
                        [1, 2], [2, 2], args.repeats),
            bench_mussv("distillation RP, real input-gain uncertainty (mixed)", Nw, [[-1, 0], [-1, 0], [2, 2]],
                        [1, 1, 2], [1, 1, 2], args.repeats)]
    Z = np.array(_AB13MD_ROWS + _AB13MD_ROWS)[None]
    rows.append(bench_mussv("SLICOT AB13MD documentation example (published upper bound 41.74753408)", Z,
                            [[-1, 0], [-1, 0], [2, 2], [1, 1], [1, 1]], [1, 1, 2, 1, 1], [1, 1, 2, 2, 2],
                            args.repeats))
    print_mussv_table(rows)
    if args.save:
        np.savez(args.save, **{f"{kind}_{k}": r[kind] for k, r in enumerate(rows) for kind in ("upper", "lower")})
    if args.reference:
        compare_bounds(rows, np.load(args.reference))


if __name__ == "__main__":
    main()
