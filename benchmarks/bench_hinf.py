"""Our certified hinfsyn against python-control's hinfsyn (slycot sb10ad), same process.

For each plant (the paper's pitch-axis plant from the default preset, the
Skogestad & Postlethwaite distillation RP plant as published in dkpy, the paper's
weights around the airframe as PRINTED in eqs. 36-37 with its misprints, and the
D-scaled F-16 plant of the second D-K iteration) it prints, for
each tool: the best CPU time over the repeats, the gamma the tool reports, the
H-infinity norm its controller really achieves (our norms.hinf_norm and, as a second
opinion, slycot ab13dd via control.linfnorm), whether the closed loop is stable, and
whether the reported gamma is honest (sigma_max solved in 40-digit arithmetic at the
peak frequencies found by either norm algorithm <= gamma (1 + rtol)); then the time ratio.
Then, for the closed loop of each of our controllers, norms.hinf_norm against slycot
ab13dd (control.linfnorm): time ratio and the two values.  Then where the time of our
hinfsyn goes on the paper's plant (each phase timed alone, CPU, best of the repeats:
plant preparation, the gamma search with its Riccati pairs, one trial and its parts,
the central controller, and the certificate: closed loop, stability, the cross-checked
norm and the spread at the peak).
Finally norms.freqresp against python-control's frequency_response (5000 frequencies,
random stable 3x3 systems of 13, 30 and 60 states): time ratio and the largest
difference from the batched-LU evaluation relative to the response.

BLAS runs single-threaded for both tools (OPENBLAS_NUM_THREADS=1 unless set): on a
shared 2-core machine, threaded BLAS on these small matrices is dominated by thread
contention (we measured control.hinfsyn at 17 s instead of 0.5 s on the paper's plant).

``--against TREE`` times only hinfsyn on the paper's plant, here and in another source tree
(a worktree of main, say), alternated in two worker processes (the machine's speed drifts up
to 2x within minutes, so old and new are compared in the same minutes), then compares what
the two trees' hinfsyn return on the four plants, to the bit.

Run: python benchmarks/bench_hinf.py [--repeats N] [--profile-only | --against TREE [--rounds R]]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

from robustfdi.robust.hinf import hinfsyn  # noqa: E402
from robustfdi.robust.norms import hinf_norm, lft_lower  # noqa: E402

RTOL = 1e-3


def best_time(function, repeats, clock=time.perf_counter):
    """(best time over ``repeats`` calls, last value); ``clock=time.process_time`` measures
    CPU time, which preemption on a loaded machine does not inflate."""
    best, value = np.inf, None
    for _ in range(repeats):
        start = clock()
        value = function()
        best = min(best, clock() - start)
    return best, value


def exact_sigma_max(closed, w, digits=40):
    """sigma_max(G(jw)) with G(jw) = C (jwI - A)^-1 B + D solved in 40-digit arithmetic (mpmath).

    Referee for ill-conditioned closed loops (a controller with a pole near -1e8 next
    to weight poles at -1e-6), where double-precision norm algorithms can disagree in
    the third digit.  A value attained at one frequency is a lower bound of the norm.
    """
    import mpmath

    mpmath.mp.dps = digits
    A, B, C, D = (np.asarray(M, dtype=float) for M in (closed.A, closed.B, closed.C, closed.D))
    M = mpmath.matrix(A.shape[0], A.shape[0])
    for i, j in np.ndindex(A.shape):
        M[i, j] = (mpmath.mpc(0, w) if i == j else 0) - mpmath.mpf(A[i, j])
    G = np.empty(D.shape, dtype=complex)
    for k in range(B.shape[1]):
        x = mpmath.lu_solve(M, mpmath.matrix([mpmath.mpf(v) for v in B[:, k]]))
        for r in range(C.shape[0]):
            G[r, k] = complex(mpmath.fsum(mpmath.mpf(C[r, i]) * x[i] for i in range(A.shape[0]))) + D[r, k]
    return float(np.linalg.svd(G, compute_uv=False)[0])


def closed_loop_report(P, K, nmeas, ncon, reported_gamma):
    closed = lft_lower(P, K, nmeas, ncon)
    stable = bool(np.max(np.linalg.eigvals(closed.A).real) < 0)
    if not stable:
        return {"gamma": reported_gamma, "achieved": np.inf, "ab13dd": np.inf, "exact": np.inf,
                "stable": False, "honest": False, "order": K.nstates, "cond": np.inf}
    ours, w_ours = hinf_norm(closed)
    ab13dd, w_ab13dd = (float(v) for v in control.linfnorm(closed))
    # exact values at both candidate peak frequencies: the larger is a certified lower bound
    exact = max(exact_sigma_max(closed, w) for w in (w_ours, w_ab13dd) if np.isfinite(w))
    return {"gamma": reported_gamma, "achieved": ours, "ab13dd": ab13dd, "exact": exact,
            "stable": True, "honest": exact <= reported_gamma * (1 + RTOL),
            "order": K.nstates, "cond": float(np.linalg.cond(closed.A))}


def bench_plant(name, P, nmeas, ncon, repeats):
    cpu = time.process_time        # CPU time: preemption on the shared machine does not inflate it
    t_ours, ours = best_time(lambda: hinfsyn(P, nmeas, ncon, rtol=RTOL), 1, cpu)
    t_peer, peer = best_time(lambda: control.hinfsyn(P, nmeas, ncon), 1, cpu)
    if t_peer < 1.0:
        # the machine is shared: alternate the two tools, so that both see the same load
        # phases, and take the best of each
        for _ in range(repeats):
            t_ours = min(t_ours, best_time(lambda: hinfsyn(P, nmeas, ncon, rtol=RTOL), 3, cpu)[0])
            t_peer = min(t_peer, best_time(lambda: control.hinfsyn(P, nmeas, ncon), 1, cpu)[0])
    else:
        t_ours, ours = best_time(lambda: hinfsyn(P, nmeas, ncon, rtol=RTOL), repeats, cpu)
    rows = {
        "robustfdi.hinfsyn": (t_ours, closed_loop_report(P, ours.K, nmeas, ncon, ours.gamma)),
        "control.hinfsyn": (t_peer, closed_loop_report(P, peer[0], nmeas, ncon, float(peer[2]))),
    }
    print(f"\n{name}: {P.nstates} states, {P.ninputs} inputs, {P.noutputs} outputs "
          f"(nmeas={nmeas}, ncon={ncon})")
    print(f"  {'tool':<18} {'time [ms]':>10} {'reported gamma':>15} {'achieved: ours':>15} "
          f"{'ab13dd':>10} {'exact@peak':>11} {'stable':>7} {'honest':>7} {'order':>6} {'cond(A_cl)':>11}")
    for tool, (seconds, r) in rows.items():
        print(f"  {tool:<18} {1e3 * seconds:10.2f} {r['gamma']:15.6f} {r['achieved']:15.6f} "
              f"{r['ab13dd']:10.6f} {r['exact']:11.6f} {str(r['stable']):>7} {str(r['honest']):>7} "
              f"{r['order']:6d} {r['cond']:11.2e}")
    for tool, (_, r) in rows.items():
        if abs(r["achieved"] - r["ab13dd"]) > 1e-6 * r["exact"]:
            print(f"  note: for {tool} the double-precision norms disagree (ours {r['achieved']:.6f}, "
                  f"ab13dd {r['ab13dd']:.6f}; exact at the peak {r['exact']:.6f}): "
                  f"cond(A_cl) = {r['cond']:.1e}")
    print(f"  ours: {ours.iterations} gamma trials, optimum in [{ours.gamma_infeasible:.6f}, "
          f"{ours.achieved_norm:.6f}]")
    print(f"  time ratio control.hinfsyn / robustfdi.hinfsyn = {t_peer / t_ours:.1f}x")
    closed = lft_lower(P, ours.K, nmeas, ncon)
    t_norm, (norm, _) = best_time(lambda: hinf_norm(closed), repeats)
    t_ab13dd, (peer_norm, _) = best_time(lambda: control.linfnorm(closed), repeats)
    print(f"  closed-loop H-inf norm ({closed.nstates} states): norms.hinf_norm {1e3 * t_norm:.2f} ms "
          f"({norm:.9f}), ab13dd {1e3 * t_ab13dd:.2f} ms ({float(peer_norm):.9f}): "
          f"ratio ab13dd / hinf_norm = {t_ab13dd / t_norm:.2f}x")
    return t_peer / t_ours


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10,
                        help="timing repeats of each tool (the peer once if a run takes > 1 s)")
    parser.add_argument("--against", metavar="TREE",
                        help="only time hinfsyn on the paper's plant here and in the source tree TREE (e.g. "
                             "a worktree of main), alternated in two worker processes, and print the pairs")
    parser.add_argument("--rounds", type=int, default=30, help="alternations of --against (default 30)")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--profile-only", action="store_true",
                        help="only the paper plant's ratio and the table of where the time goes")
    args = parser.parse_args()
    if args.worker:
        return timing_worker()
    if args.against:
        return alternate_against(args.against, args.rounds, args.repeats)
    from robustfdi.robust.plant import pitch_axis_plant
    import dkpy

    paper = pitch_axis_plant()
    if args.profile_only:
        bench_plant("Paper's pitch-axis plant (default preset)", paper.P, paper.nmeas, paper.ncon, args.repeats)
        profile_phases("Paper's pitch-axis plant", paper.P, paper.nmeas, paper.ncon, args.repeats)
        return
    distillation = dkpy.example_skogestad2006_p325()
    printed = printed_eq36_plant()
    scaled = dscaled_f16_plant(paper)
    ratios = [
        bench_plant("Paper's pitch-axis plant (default preset)", paper.P, paper.nmeas, paper.ncon, args.repeats),
        bench_plant("Skogestad-Postlethwaite distillation (RP weights)", control.ss(distillation["P"]),
                    distillation["n_y"], distillation["n_u"], args.repeats),
        bench_plant("Printed eq. 36-37 airframe (A[1,3] = 0.0506 misprint kept), paper's weights",
                    printed.P, printed.nmeas, printed.ncon, args.repeats),
        bench_plant("D-scaled F-16 plant (K step of D-K iteration 2, default preset)",
                    scaled, paper.nmeas, paper.ncon, args.repeats),
    ]
    print(f"\nminimum time ratio {min(ratios):.1f}x (aim: >= 40x on the paper's plant)")
    profile_phases("Paper's pitch-axis plant", paper.P, paper.nmeas, paper.ncon, args.repeats)
    bench_freqresp(args.repeats)


def timing_worker():
    """Serve --against: read a count n per line, answer the best CPU time (ms) of n hinfsyn calls
    on the paper's plant with the robustfdi this process imports."""
    import sys
    from robustfdi.robust.plant import pitch_axis_plant

    paper = pitch_axis_plant()
    for _ in range(20):
        hinfsyn(paper.P, paper.nmeas, paper.ncon, rtol=RTOL)
    print("ready", flush=True)
    for line in sys.stdin:
        if line.startswith("outputs "):
            write_outputs(paper, line.split(" ", 1)[1].strip())
            print("written", flush=True)
            continue
        seconds, _ = best_time(lambda: hinfsyn(paper.P, paper.nmeas, paper.ncon, rtol=RTOL), int(line),
                               time.process_time)
        print(f"{1e3 * seconds:.4f}", flush=True)


def write_outputs(paper, path):
    """Pickle to ``path`` what hinfsyn returns on the four plants of this benchmark (gamma,
    achieved norm, peak frequency, gamma_infeasible, spectral abscissa, every trial, K's
    arrays), or the error it raises, for --against's comparison of two trees."""
    import pickle

    import dkpy

    distillation = dkpy.example_skogestad2006_p325()
    plants = {"paper": (paper.P, paper.nmeas, paper.ncon),
              "distillation": (control.ss(distillation["P"]), distillation["n_y"], distillation["n_u"]),
              "printed eq. 36-37": (printed_eq36_plant().P, paper.nmeas, paper.ncon),
              "D-scaled F-16": (dscaled_f16_plant(paper), paper.nmeas, paper.ncon)}
    outputs = {}
    for name, (P, nmeas, ncon) in plants.items():
        try:
            r = hinfsyn(P, nmeas, ncon, rtol=RTOL)
        except Exception as failure:        # the comparison reports it, whatever it is
            outputs[name] = {"error": f"{type(failure).__name__}: {failure}"}
            continue
        outputs[name] = {"gamma": r.gamma, "achieved_norm": r.achieved_norm, "peak_frequency": r.peak_frequency,
                         "gamma_infeasible": r.gamma_infeasible, "abscissa": r.closed_loop_spectral_abscissa,
                         "history": [t.to_dict() for t in r.history],
                         **{name: np.asarray(getattr(r.K, name)) for name in "ABCD"}}
    with open(path, "wb") as stream:
        pickle.dump(outputs, stream)


def different_outputs(old, new):
    """The (plant, item) pairs where two write_outputs results differ (== on arrays, to the bit)."""
    differences = []
    for plant in old:
        if old[plant].keys() != new[plant].keys():
            differences.append((plant, "outcome"))
            continue
        for item, value in old[plant].items():
            same = (np.array_equal(value, new[plant][item]) if isinstance(value, np.ndarray)
                    else value == new[plant][item])
            if not same:
                differences.append((plant, item))
    return differences


def alternate_against(tree, rounds, calls):
    """hinfsyn on the paper's plant in this source tree (new) and in ``tree`` (old), alternated:
    two worker processes (PYTHONPATH=<tree>/src each), which in turn time the best of ``calls``
    calls (CPU), ``rounds`` times, the order swapped every round, so that both see the same
    minutes of a machine whose speed drifts.  Prints the pairs, the best of each and the median
    of the pair ratios new/old; then whether the two trees' outputs on the four plants
    (:func:`write_outputs`) are identical to the bit."""
    import pickle
    import statistics
    import subprocess
    import sys
    import tempfile

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

    def start(root):
        env = dict(os.environ, PYTHONPATH=os.path.join(root, "src"), OPENBLAS_NUM_THREADS="1")
        worker = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--worker"], cwd=root, env=env,
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        if worker.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the timing worker in {root} did not start")
        return worker

    def ask(worker):
        worker.stdin.write(f"{calls}\n")
        worker.stdin.flush()
        return float(worker.stdout.readline())

    old, new = start(os.path.abspath(tree)), start(here)
    pairs = []
    for r in range(rounds):
        if r % 2 == 0:
            t_old = ask(old)
            t_new = ask(new)
        else:
            t_new = ask(new)
            t_old = ask(old)
        pairs.append((t_old, t_new))
    outputs = []
    for worker, label in ((old, "old"), (new, "new")):
        path = os.path.join(tempfile.mkdtemp(prefix="bench_hinf_"), f"{label}.pkl")
        worker.stdin.write(f"outputs {path}\n")
        worker.stdin.flush()
        if worker.stdout.readline().strip() != "written":
            raise RuntimeError(f"the {label} worker did not write its outputs")
        with open(path, "rb") as stream:
            outputs.append(pickle.load(stream))
        worker.stdin.close()
        worker.wait()
    print(f"hinfsyn on the paper's plant, best of {calls} calls (CPU ms), alternated {rounds} times")
    print(f"  old: {os.path.abspath(tree)}\n  new: {here}")
    print(f"  {'old':>8} {'new':>8} {'new/old':>8}")
    for t_old, t_new in pairs:
        print(f"  {t_old:8.3f} {t_new:8.3f} {t_new / t_old:8.3f}")
    olds, news = [a for a, _ in pairs], [b for _, b in pairs]
    print(f"best old {min(olds):.3f} ms, best new {min(news):.3f} ms: ratio of the bests {min(news) / min(olds):.3f}; "
          f"median of the pair ratios {statistics.median(b / a for a, b in pairs):.3f}")
    differences = different_outputs(*outputs)
    print("outputs on the four plants (gamma, achieved norm, peak, gamma_infeasible, abscissa, trials, K): "
          + ("identical to the bit" if not differences else
             "DIFFERENT in " + ", ".join(f"{plant}: {item}" for plant, item in differences)))


def profile_phases(name, P, nmeas, ncon, repeats):
    """Where the time of hinfsyn goes: each phase timed alone (CPU, best of ``repeats``),
    with its share of the whole call."""
    from robustfdi.robust.hinf import _prepare
    from robustfdi.robust.hinf_assumptions import check_assumptions, partition_plant
    from robustfdi.robust.hinf_central import central_controller
    from robustfdi.robust.hinf_feasibility import HamiltonianPair, riccati_options, solve_at
    from robustfdi.robust.hinf_gamma_search import narrow_bracket
    from robustfdi.robust.hinf_normalization import balance, normalize, restore_controller
    from robustfdi.robust.hinf_riccati import stabilizing_solution
    from robustfdi.robust.frequency_response import balanced_realization
    from robustfdi.robust.hinf_lapack import eigvals
    from robustfdi.robust.norms import _checked_peak, _cross_checked_norms, _lft_lower, _lft_lower_response

    result = hinfsyn(P, nmeas, ncon, rtol=RTOL)
    search = _prepare(P, nmeas, ncon, None, 200)
    bracket = search.bracket(None)
    trials_bracket = len(search.history)
    low, high = narrow_bracket(search, *bracket, 0.5 * RTOL, spacing=0.25 * RTOL)     # as hinfsyn calls it
    trials = len(search.history)
    feasible = sum(t.feasible for t in search.history)
    solution = search.attempt(high)
    tol = search.tol
    parts = partition_plant(P, nmeas, ncon)
    A, B1, B2, C1, C2, D11, D12, D21, D22 = parts
    factors = check_assumptions(A, B1, B2, C1, C2, D11, D12, D21, tol.rank_tol, tol.axis_tol)
    Hx, Hy, _, _ = search.hamiltonians.at(high)
    riccati = riccati_options(tol)

    def search_alone():
        fresh = _prepare(P, nmeas, ncon, None, 200)
        return narrow_bracket(fresh, *fresh.bracket(None), 0.5 * RTOL, spacing=0.25 * RTOL)

    def controller():
        AK, BK, CK, DK = restore_controller(search.p, *central_controller(search.p, high, *solution))
        return control.ss(AK, BK, CK, DK)

    # certify works on the arrays of P and K, and hands the stability check's poles on
    plant = tuple(np.asarray(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    gains = tuple(np.asarray(M, dtype=float) for M in (result.K.A, result.K.B, result.K.C, result.K.D))
    arrays = _lft_lower(*plant, *gains, nmeas, ncon)
    closed = lft_lower(P, result.K, nmeas, ncon)
    poles = eigvals(arrays[0])

    def ab13dd():           # the call of norms.cross_checked_hinf_norm
        import slycot
        A_cl, B_cl, C_cl, D_cl = arrays
        n, m, p = A_cl.shape[0], B_cl.shape[1], C_cl.shape[0]
        return slycot.ab13dd("C", "I", "N", "D", n, m, p, A_cl, np.eye(n), B_cl, C_cl, D_cl, tol=1e-8)

    claim = [float(v) for v in ab13dd()]
    balanced = (*balanced_realization(*arrays[:3]), arrays[3])

    def check_peak():
        return _checked_peak(*balanced, *claim, rtol=1e-8, axis_tol=1e-7, agree_tol=1e-6, near_axis_tol=1e-3)

    phases = [
        ("preparation: partition and standing assumptions",
         lambda: check_assumptions(A, B1, B2, C1, C2, D11, D12, D21, tol.rank_tol, tol.axis_tol)),
        ("preparation: normalization and balancing (TB01ID)", lambda: balance(normalize(*parts, factors))),
        ("preparation: the gamma-independent parts of the Hamiltonians", lambda: HamiltonianPair(search.p)),
        (f"gamma search: {trials} trials ({trials_bracket} bracketing, {feasible} feasible), "
         f"with the preparation", search_alone),
        ("  one feasible trial (Hamiltonians, X, Y, rho(XY))",
         lambda: solve_at(search.hamiltonians, high, search.parrott, tol)),
        ("    the two Hamiltonians", lambda: search.hamiltonians.at(high)),
        ("    one Riccati solution (ordered Schur, checks)", lambda: stabilizing_solution(Hx, "X", **riccati)),
        ("central controller and D22 restoration", controller),
        ("certificate: closed loop F_l(P, K) (arrays)", lambda: _lft_lower(*plant, *gains, nmeas, ncon)),
        ("certificate: closed-loop stability (eigenvalues)", lambda: eigvals(arrays[0])),
        (f"certificate: cross-checked H-inf norm ({closed.nstates} states)",
         lambda: _cross_checked_norms(*arrays, 0.0, [(slice(None), slice(None))], poles=poles)),
        ("    of which slycot ab13dd", ab13dd),
        ("    of which the check of its peak (LU there, one Hamiltonian)", check_peak),
        ("certificate: spread at the peak (LFT of P and K responses)",
         lambda: _lft_lower_response(plant, gains, nmeas, ncon, [result.peak_frequency])),
        ("  (grid-guarded hinf_norm, the fallback; not in the total)", lambda: hinf_norm(closed)),
    ]
    del Hy
    total, _ = best_time(lambda: hinfsyn(P, nmeas, ncon, rtol=RTOL), repeats, time.process_time)
    timed = [(label, best_time(function, repeats, time.process_time)[0]) for label, function in phases]
    # the whole call = the search (which includes the preparation), the controller and the
    # certificate's four parts; shares are of their sum, which load spikes disturb less
    # than a separately timed total
    whole = sum(seconds for label, seconds in timed
                if label.startswith(("gamma search", "central", "certificate")))
    print(f"\nWhere the time goes: hinfsyn on the {name} (CPU time, best of {repeats}; the call "
          f"timed whole: {1e3 * total:.2f} ms, its stages: {1e3 * whole:.2f} ms; indented rows are "
          f"parts of the row above; shares of the stages' sum)")
    print(f"  {'stage':<72} {'ms':>7}  {'share':>6}")
    for label, seconds in timed:
        print(f"  {label:<72} {1e3 * seconds:7.2f}  {100 * seconds / whole:5.1f} %")


def bench_freqresp(repeats, n_frequencies=5000):
    """norms.freqresp vs control's frequency_response on random stable 3x3 systems."""
    from robustfdi.robust.norms import freqresp

    w = np.logspace(-3, 3, n_frequencies)
    print(f"\nfreqresp, {n_frequencies} frequencies, 3x3 systems (best of {repeats})")
    print(f"  {'states':>6} {'ours [ms]':>10} {'control [ms]':>13} {'ratio':>6} {'max |ours - LU| / |G|':>22}")
    for n in (13, 30, 60):
        np.random.seed(n)
        sys = control.rss(n, 3, 3)
        t_ours, ours = best_time(lambda: freqresp(sys, w), repeats)
        t_peer, _ = best_time(lambda: sys.frequency_response(w), repeats)
        lu = freqresp(sys, w, method="lu")
        error = np.max(np.abs(ours - lu).max(axis=(1, 2)) / np.abs(lu).max(axis=(1, 2)))
        print(f"  {n:6d} {1e3 * t_ours:10.1f} {1e3 * t_peer:13.1f} {t_peer / t_ours:6.2f} {error:22.1e}")


def printed_eq36_plant():
    """The generalized plant (default preset weights) around the airframe PRINTED in the
    paper's eqs. 36-37 (misprints kept: A[1,3] = 0.0506, A[1,0] = -0.0002; D as the 3x1
    [0, 0, 0.0333]), with the gust input column A[:, alpha] / VT (VT = 502 ft/s), as
    robustfdi.aircraft.linearize(gust=True) builds it."""
    from robustfdi.robust.plant import generalized_plant

    A = np.array([[-0.0193, 8.8157, -32.1700, -0.5749], [-0.0002, -1.0189, 0.0, 0.0506],
                  [0.0, 0.0, 0.0, 1.0], [0.0, 0.8222, 0.0, -1.0774]])
    B = np.column_stack([[0.1737, -0.0021, 0.0, -0.1755], A[:, 1] / 502.0])
    C = np.array([[0.0, 57.2957, 0.0, 0.0], [0.0, 0.0, 0.0, 57.2957], [0.0039, 15.8800, 0.0, 1.4810]])
    D = np.array([[0.0, 0.0], [0.0, 0.0], [0.0333, 0.0]])
    airframe = control.ss(A, B, C, D, inputs=["elevator", "w_gust"], outputs=["alpha", "q", "an"],
                          states=["VT", "alpha", "theta", "q"])
    return generalized_plant(airframe)


def dscaled_f16_plant(plant):
    """D_L P D_R^-1 with the D scales fitted in iteration 2 of dksyn on the default preset
    (the plant of that iteration's K step)."""
    from robustfdi.robust.dk import dksyn
    from robustfdi.robust.dscale import scale_plant

    settings = plant.preset["dk"]
    w = np.geomspace(settings["w_min"], settings["w_max"], settings["n_frequencies"])
    result = dksyn(plant.P, plant.nmeas, plant.ncon, plant.blocks, w=w, max_iter=2,
                   max_dscale_order=settings["max_dscale_order"], tol=0.0, patience=5)
    return scale_plant(plant.P, plant.nmeas, plant.ncon, plant.blocks, list(result.iterations[1].dscales))


if __name__ == "__main__":
    main()
