"""Verification of a gain schedule between its design points.

:func:`fine_grid` puts ``factor`` points into every design interval, at the fractions
(k + 1/2)/factor, so that no verification point is a design point and every one lies
between design points.  :func:`verify_point` (a pure function of a task dict, for a
campaign runner) trims and linearizes the F-16 there, builds the generalized plant
with the schedule's own preset (eq. 11) and closes it with the *scheduled* controller
(:meth:`robustfdi.study.schedule.Schedule.at`, interpolated in observer form):

* nominal stability and the spectral abscissa of F_l(P, K) (eq. 13);
* robust stability, nominal and robust performance as certified mu bounds
  (lower <= upper; eqs. 18-21), cross-checked against independent H-infinity norms
  (the checks of :mod:`robustfdi.study.envelope`);
* the scheduled filter in that loop: fault -> residual H-infinity gains, their largest
  cross ratio ||f_j -> r_i|| / ||f_j -> r_j|| and the pilot-command leakage
  ||r -> residual_i||.

:func:`verify_schedule` runs the grid and summarizes it against the targets
(nominally stable at 100 % of the points, mu_RS upper bound < 1 at >= 95 %).
"""

from __future__ import annotations

import time
from typing import Callable, Mapping

import numpy as np

from robustfdi.errors import InputError, RobustFDIError
from robustfdi.study.report import json_safe, statespace_dict

__all__ = ["fine_grid", "verify_point", "verify_schedule", "summarize_verification"]

#: Targets of issue 10, item 3.
STABLE_TARGET = 1.0
RS_TARGET = 0.95


def fine_grid(axis, factor: int = 4) -> tuple[float, ...]:
    """``factor`` points inside each interval of ``axis``, at (k + 1/2)/factor of it."""
    if isinstance(factor, bool) or not isinstance(factor, int) or factor < 1:
        raise InputError(f"factor must be a positive integer, got {factor!r}")
    axis = [float(v) for v in axis]
    return tuple(round(a + (k + 0.5) / factor * (b - a), 10) for a, b in zip(axis, axis[1:]) for k in range(factor))


def verify_point(task: Mapping, common: Mapping | None = None) -> dict:
    """One verification point: ``mach``, ``altitude_ft``, ``schedule`` (the schedule's data),
    ``options`` (``stability_margin``, ``check_rtol``), from ``task`` merged with the
    campaign runner's ``common``.  Errors of a step are recorded
    under ``errors`` (the point then counts as failed), never dropped."""
    import control as ct

    from robustfdi.study.envelope_point import _filter_in_loop
    from robustfdi.study.envelope_robustness import fixed_design
    from robustfdi.study.schedule import Schedule
    from robustfdi.study.schedule_points import point_plant

    started = time.perf_counter()
    task = {**(common or {}), **task}
    schedule = Schedule(task["schedule"])
    preset, options = task["schedule"]["preset"], task["options"]
    record = {"mach": float(task["mach"]), "altitude_ft": float(task["altitude_ft"]), "errors": {}}
    try:
        _, _, plant = point_plant(task["mach"], task["altitude_ft"], preset)
        scheduled = schedule.at(task["mach"], task["altitude_ft"])
        K = scheduled.controller
        K = ct.ss(K.A, K.B, K.C, K.D, inputs=list(plant.P.output_labels[-plant.nmeas:]),
                  outputs=list(plant.P.input_labels[-plant.ncon:]))
        record["loop"] = fixed_design(plant, K, stability_margin=options["stability_margin"],
                                       check_rtol=options["check_rtol"])
        record["filter"] = _filter_in_loop(plant, K, {**statespace_dict(scheduled.filter),
                                                      "fault_names": list(schedule.fault_names)},
                                           stability_margin=options["stability_margin"])
    except (RobustFDIError, np.linalg.LinAlgError) as exc:
        record["errors"]["point"] = f"{type(exc).__name__}: {exc}"
    record["seconds"] = round(time.perf_counter() - started, 3)
    return json_safe(record)


def _fraction(flags) -> float | None:
    return float(np.mean(flags)) if flags else None


def summarize_verification(points: list[dict]) -> dict:
    """Fractions against the targets and the worst values over the verification grid."""
    loops = [p.get("loop") or {} for p in points]
    stable = [bool(l.get("closed_loop_stable")) for l in loops]
    rs = [bool(l.get("RS", {}).get("upper", np.inf) < 1.0) for l in loops]
    rp = [l["RP"]["upper"] for l in loops if "RP" in l]
    abscissa = [l["spectral_abscissa"] for l in loops if "spectral_abscissa" in l]
    filters = [p.get("filter") or {} for p in points]
    cross = [f["max_cross_ratio"] for f in filters if "max_cross_ratio" in f]
    leakage = [max(f["command_leakage"]) for f in filters if "command_leakage" in f]
    summary = {"points": len(points), "with_errors": [p for p in points if p["errors"]],
               "stable_fraction": _fraction(stable), "stable_target": STABLE_TARGET,
               "rs_below_one_fraction": _fraction(rs), "rs_target": RS_TARGET,
               "rp_met_fraction": _fraction([v < 1.0 for v in rp]) if rp else None,
               "rp_upper_max": max(rp) if rp else None, "rp_upper_min": min(rp) if rp else None,
               "spectral_abscissa_max": max(abscissa) if abscissa else None,
               "max_cross_ratio_max": max(cross) if cross else None,
               "max_cross_ratio_median": float(np.median(cross)) if cross else None,
               "command_leakage_max": max(leakage) if leakage else None}
    summary["targets_met"] = bool(summary["stable_fraction"] == STABLE_TARGET and
                                  (summary["rs_below_one_fraction"] or 0.0) >= RS_TARGET)
    return summary


def verify_schedule(schedule, *, factor: int = 4, machs=None, altitudes_ft=None, workers: int | None = None,
                    scheduler=None, out_path=None, progress: Callable[[str], None] | None = None,
                    stability_margin: float = 1e-9, check_rtol: float = 1e-6) -> dict:
    """Verify ``schedule`` on the grid ``factor`` times finer than its design grid (or on the
    given ``machs`` x ``altitudes_ft``); returns ``{"grid", "points", "summary"}``.

    ``stability_margin``: a pole with real part >= -margin max(1, |p|) counts as
    unstable; ``check_rtol``: relative tolerance of the mu-versus-norm cross-checks.
    The points run on the Dask campaign runner (``workers``, ``scheduler``); with
    ``out_path`` each finished point goes to that JSONL file and a rerun resumes.
    """
    from robustfdi.study.schedule import point_tasks, run_tasks

    explicit = None if machs is None and altitudes_ft is None else (machs, altitudes_ft)
    machs = fine_grid(schedule.machs, factor) if machs is None else tuple(float(m) for m in machs)
    altitudes_ft = fine_grid(schedule.altitudes_ft, factor) if altitudes_ft is None else tuple(
        float(h) for h in altitudes_ft)
    options = {"stability_margin": stability_margin, "check_rtol": check_rtol}
    common = {"schedule": schedule.to_dict(), "options": options}

    def label(record):
        loop = record.get("loop") or {}
        where = f"Mach {record['mach']:.4f}, {record['altitude_ft']:.0f} ft"
        if record["errors"]:
            return f"{where}: {record['errors']}"
        if not loop.get("closed_loop_stable"):
            return f"{where}: UNSTABLE (abscissa {loop.get('spectral_abscissa', float('nan')):+.4f})"
        return (f"{where}: abscissa {loop['spectral_abscissa']:+.4f}, RS {loop['RS']['upper']:.3f}, "
                f"RP {loop['RP']['upper']:.3f}, cross {record['filter'].get('max_cross_ratio', float('nan')):.3f} "
                f"({record['seconds']:.1f} s)")

    points = run_tasks(verify_point, point_tasks(machs, altitudes_ft), common=common, workers=workers,
                       scheduler=scheduler, out_path=out_path, progress=progress, label=label)
    return {"grid": {"mach": list(machs), "altitude_ft": list(altitudes_ft),
                     "factor": factor if explicit is None else None},
            "points": points, "summary": summarize_verification(points)}
