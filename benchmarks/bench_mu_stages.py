"""Where ``mussv``'s time goes: CPU time of each stage on the distillation RP loop (1000
frequencies), best of ``--repeats`` runs, and the number of Newton evaluations (rows).

Stages are timed by wrapping the functions ``mussv`` calls (``robustfdi.robust.mu_bounds``'s
imports and two of ``mu_upper``'s), so the total is ``mussv`` itself and a stage includes the
stages it calls (e.g. the subspace candidate at the start is part of the D-scaling
minimization).  CPU time (``time.process_time``), BLAS on one thread.

Run: python benchmarks/bench_mu_stages.py [--case complex|mixed] [--repeats 10]
(with PYTHONPATH pointing at an older checkout's ``src`` it profiles that one: stages it does
not have are skipped.)
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from bench_mu import distillation_inverse_based_loop  # noqa: E402  (same directory: run as a script)

import robustfdi.robust.mu_bounds as mu_bounds  # noqa: E402
import robustfdi.robust.mu_newton as mu_newton  # noqa: E402
import robustfdi.robust.mu_upper as mu_upper  # noqa: E402
import robustfdi.robust.mu_upper_mixed as mu_upper_mixed  # noqa: E402
from robustfdi.robust.norms import freqresp  # noqa: E402

BLOCKS = {"complex": [[1, 1], [1, 1], [2, 2]], "mixed": [[-1, 0], [-1, 0], [2, 2]]}
STAGES = [(mu_bounds, "osborne_start", "Osborne start"),
          (mu_upper, "gram_eigh", "start certificate: Gram eigh (since mu20)"),
          (mu_upper, "subspace_candidate", "start certificate (SVD + candidate Q)"),
          (mu_upper, "certified_gap", "start certificate (SVD + candidate Q)"),   # before 2026-12-17
          (mu_upper, "newton_dscaled_norm", "D Newton"),
          (mu_bounds, "minimize_dscaled_norm", "D minimization (all of the above)"),
          (mu_bounds, "_neighbour_restarts", "neighbour warm starts"),
          (mu_bounds, "_subspace_lower", "final candidate Q (where not reused)"),
          (mu_bounds, "complex_power_iteration", "power iteration"),
          (mu_bounds, "_mixed_upper", "D-G Newton + YND certificate"),
          (mu_bounds, "mixed_lower_bound", "mixed lower-bound search"),
          (mu_bounds, "certified_lower", "lower-bound certificate (Δ checked)")]


def _wrap(times, module, name, label):
    inner = getattr(module, name, None)
    if inner is None:           # a stage of another version of the code
        return

    def timed(*args, **kwargs):
        start = time.process_time()
        try:
            return inner(*args, **kwargs)
        finally:
            times[label] = times.get(label, 0.0) + time.process_time() - start

    setattr(module, name, timed)


def _count_newton(counts):
    # the Newton search calls ``values``, whose ``derivatives`` is asked only for the
    # accepted rows: both are counted
    for cls in (mu_newton._ScaledGram, mu_upper_mixed._DGNewton):
        inner = cls.values

        def counted(self, M, x, *args, _inner=inner, _name=cls.__name__, **kwargs):
            # rows from x: M is None where the caller passes the scaled matrix itself
            _add(counts, f"{_name}.values", x.shape[0])
            *out, derivatives = _inner(self, M, x, *args, **kwargs)

            def derivatives_counted(sel=None, _derivatives=derivatives):
                _add(counts, f"{_name} derivatives", x.shape[0] if sel is None else len(sel))
                return _derivatives(sel)

            return (*out, derivatives_counted)

        cls.values = counted


def _add(counts, name, rows):
    calls, total = counts.get(name, (0, 0))
    counts[name] = (calls + 1, total + rows)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--case", choices=sorted(BLOCKS), default="complex")
    parser.add_argument("--points", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    M = freqresp(distillation_inverse_based_loop(), np.logspace(-3, 2, args.points))
    times, counts = {}, {}
    for module, name, label in STAGES:
        _wrap(times, module, name, label)
    _count_newton(counts)
    mu_bounds.mussv(M, BLOCKS[args.case])
    best, best_times, best_counts = np.inf, None, None
    for _ in range(args.repeats):
        times.clear()
        counts.clear()
        start = time.process_time()
        mu_bounds.mussv(M, BLOCKS[args.case])
        total = time.process_time() - start
        if total < best:
            best, best_times, best_counts = total, dict(times), dict(counts)
    print(f"mussv, distillation RP, {args.case}, {args.points} frequencies: {best * 1e3:.1f} ms (best of "
          f"{args.repeats}; load average {os.getloadavg()[0]:.1f})")
    for label in dict.fromkeys(label for _, _, label in STAGES):
        if label in best_times:
            print(f"  {label:42s} {best_times[label] * 1e3:7.2f} ms")
    for name, (calls, rows) in best_counts.items():
        print(f"  {name}: {calls} batched evaluations, {rows} frequency-evaluations")


if __name__ == "__main__":
    main()
