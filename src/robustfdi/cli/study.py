"""``robustfdi reproduce`` and ``robustfdi design``: the pitch-axis study from a preset.

``reproduce`` runs the whole study (design, closed-loop scenarios, figures, report) and
prints progress and a closing summary table; ``design`` stops after the detection filter
(controller.json, filter.json, results.json, report.html).  ``--sample-rate HZ`` adds the
discrete-time controllers and filter to those files.  Exit status: 0 when the study
completes (failed checks are reported in the table, results.json and report.html; with
``--strict`` a failed check exits 1), 2 on a bad preset (via the dispatcher: the message
names the key and the problem), 130 when interrupted (results.json keeps what was
finished).
"""

from __future__ import annotations

import contextlib
import gc
import sys


def register(subparsers) -> None:
    """Add the ``reproduce`` and ``design`` subcommands."""
    reproduce = subparsers.add_parser(
        "reproduce", help="run the paper's study end to end (default preset: paper)",
        description="Trim, linearize, H-infinity, mu, D-K, detection filter, closed-loop scenarios, "
                    "figures and report.html, from a preset.")
    _add_common(reproduce, default_preset="paper")
    reproduce.add_argument("--strict", action="store_true", help="exit with status 1 if any check fails")
    reproduce.set_defaults(func=_run_reproduce)
    design = subparsers.add_parser(
        "design", help="design controller and detection filter for your own preset",
        description="The design steps of the study (no simulation) for a preset TOML "
                    "(start from the paper's with base = \"paper\").")
    _add_common(design, default_preset=None)
    design.set_defaults(func=_run_design)


def _add_common(parser, *, default_preset):
    parser.add_argument("--preset", default=default_preset, required=default_preset is None,
                        help="a bundled preset name (paper) or a TOML file path")
    parser.add_argument("--out", default="robustfdi-out", help="output folder (default: robustfdi-out)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines, only the summary")
    parser.add_argument("--background", choices=("auto", "on", "off"), default="auto",
                        help="draw the figures in a second process while the study computes (same files); "
                             "auto (default): when a second CPU is usable and idle")
    add_sampling_options(parser)


def add_sampling_options(parser) -> None:
    """``--sample-rate HZ`` and ``--discretization {tustin,zoh}`` (also used by ``evaluate``)."""
    parser.add_argument("--sample-rate", type=float, metavar="HZ", default=None,
                        help="also write the controllers and the filter in discrete time at this rate "
                             "(Tustin prewarped at the loop's gain crossover, or unwarped if that fits better; "
                             "--discretization zoh for zero-order hold)")
    parser.add_argument("--discretization", choices=("tustin", "zoh"), default="tustin",
                        help="discretization method with --sample-rate (default: tustin)")


def _progress(args):
    if args.quiet:
        return None
    return lambda message: print(message, file=sys.stderr, flush=True)


@contextlib.contextmanager
def _imports_frozen():
    """Inside, every object alive on entry sits in the collector's permanent generation
    (:func:`gc.freeze`; back on exit, for a caller of ``main`` in its own process): entered
    once the study's modules are imported, whose ~1500 modules hold objects that live until
    the process ends and that each full collection of the run would traverse again (three
    took 0.23-0.41 s in all, measured; 0.08-0.23 s frozen), as would the forked worker's."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _run_reproduce(args) -> int:
    from robustfdi.study.pitch_axis import run_study

    with _imports_frozen():
        result = run_study(args.preset, args.out, progress=_progress(args), **_study_options(args))
    print(summary_table(result.results))
    print(f"\nwrote {len(result.files)} files to {result.out_dir}/ (open report.html)")
    return 1 if args.strict and not result.all_checks_passed else 0


def _run_design(args) -> int:
    from robustfdi.study.pitch_axis import run_study

    with _imports_frozen():
        result = run_study(args.preset, args.out, progress=_progress(args), simulate=False,
                           **_study_options(args))
    print(summary_table(result.results))
    print(f"\nwrote {len(result.files)} files to {result.out_dir}/ (controller.json, filter.json, report.html)")
    return 0


def _study_options(args) -> dict:
    return {"sample_rate_hz": args.sample_rate, "discretization": args.discretization,
            "background": {"auto": None, "on": True, "off": False}[args.background]}


def _value(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.5g}"
    return str(value)


def summary_table(results: dict) -> str:
    """The closing table: the paper's values beside ours, then the checks."""
    rows = [("quantity", "paper", "ours")]
    rows += [(r["quantity"], _value(r["paper"]), _value(r["ours"])) for r in results.get("comparison", [])]
    widths = [max(len(row[i]) for row in rows) for i in range(3)]
    lines = ["  ".join(cell.ljust(widths[i]) for i, cell in enumerate(row)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    if len(rows) == 1:  # nothing to compare with the paper (robustfdi evaluate)
        lines = []
    if "dk" in results and results["dk"].get("table_text"):
        lines += ["", "D-K iteration (paper's Table 1 in brackets where given):", results["dk"]["table_text"]]
    for name, check in results.get("discretization", {}).items():
        lines.append(f"{name}: {check['method']} at {check['sample_rate_hz']:g} Hz"
                     + (f" (prewarp {check['prewarp_rad_s']:.4g} rad/s)" if check.get("prewarp_rad_s") else "")
                     + f": max relative error {check['max_relative_error']:.3g} up to {check['up_to_rad_s']:.4g} "
                       f"rad/s ({'pass' if check['passed'] else 'FAIL'}, tolerance {check['tolerance']:g})")
    checks = results.get("checks", [])
    if checks:
        lines += ["", "checks:"]
        for check in checks:
            verdict = "pass" if check["passed"] else "FAIL"
            lines.append(f"  [{verdict}] {check['name']}: {_value(check['value'])} {check['unit']} "
                         f"(limit {check['limit']})")
    return "\n".join(lines)
