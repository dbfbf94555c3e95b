"""One envelope point: trim -> linearize -> generalized plant -> fixed-controller mu analysis,
point design and detection filters, as one JSON-safe record (see :mod:`robustfdi.study.envelope`)."""

from __future__ import annotations

import math
import time
from typing import Mapping

import control as ct
import numpy as np

from robustfdi.errors import InputError, OutOfEnvelopeError, RobustFDIError, TrimError
from robustfdi.study.envelope_robustness import MU_OPTIONS, fixed_design
from robustfdi.study.report import json_safe

__all__ = ["MU_OPTIONS", "RECORD_FORMAT", "longitudinal_modes", "design_filters", "evaluate_point", "ss_from_dict", "trim_at"]

#: Bumped when the record layout changes, so old jsonl lines are not reused.
RECORD_FORMAT = 3
_FAULT_INPUTS = ("f_elevator", "f_q")


def _complex_pairs(values) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(values, dtype=complex).ravel()]


def longitudinal_modes(A, *, imag_tol: float = 1e-9) -> dict:
    """Short period, phugoid and unstable poles of the 4-state airframe (VT, alpha, theta, q).

    The poles form two pairs: a complex-conjugate pair stays together (a pole counts as
    complex when |Im| > ``imag_tol``·max(1, |p|)), real poles pair by magnitude.  The
    pair holding the pole of largest magnitude is the short period, the other the
    phugoid; at the aft c.g. of the paper's case (xcg 0.35) the short period splits into
    two real poles, one unstable (Stevens & Lewis), and the "phugoid" is the coupled
    oscillation that is left.  Each pair's quadratic s^2 + 2 zeta wn s + wn^2 gives
    ``wn_rad_s`` and ``zeta`` (None when p1 p2 <= 0: one pole unstable or at the origin).
    """
    poles = np.linalg.eigvals(np.asarray(A, dtype=float))
    if poles.size != 4:
        raise InputError(f"longitudinal_modes needs the 4-state airframe, got {poles.size} poles")
    complex_mask = np.abs(poles.imag) > imag_tol * np.maximum(1.0, np.abs(poles))
    upper = poles[complex_mask & (poles.imag > 0)]
    reals = np.sort_complex(poles[~complex_mask].real.astype(complex))
    reals = reals[np.argsort(-np.abs(reals), kind="stable")]
    pairs = [np.array([p, np.conj(p)]) for p in upper] + [reals[k:k + 2] for k in range(0, reals.size, 2)]
    pairs.sort(key=lambda pair: -np.max(np.abs(pair)))

    def describe(pair):
        product, total = float((pair[0] * pair[1]).real), float((pair[0] + pair[1]).real)
        wn = math.sqrt(product) if product > 0 else None
        return {"poles": _complex_pairs(pair), "oscillatory": bool(abs(pair[0].imag) > 0),
                "wn_rad_s": wn, "zeta": (-total / (2 * wn)) if wn else None}

    unstable = poles[poles.real >= 0]
    return {"poles": _complex_pairs(poles), "short_period": describe(pairs[0]), "phugoid": describe(pairs[1]),
            "unstable_poles": _complex_pairs(unstable), "stable": bool(unstable.size == 0)}


def ss_from_dict(matrices: Mapping) -> ct.StateSpace:
    """A StateSpace from the A, B, C, D nested lists of ``design.json`` (a static gain when A is empty)."""
    D = np.atleast_2d(np.asarray(matrices["D"], dtype=float))
    if len(matrices["A"]) == 0:
        return ct.ss(D)
    return ct.ss(*(np.asarray(matrices[key], dtype=float) for key in "ABC"), D)


def _point_design(plant, rtol) -> dict:
    from robustfdi.robust.hinf import hinfsyn
    from robustfdi.robust.plant import performance_plant

    def summary(result):
        return {"gamma": result.gamma, "achieved_norm": result.achieved_norm,
                "gamma_infeasible": result.gamma_infeasible, "controller_order": int(result.K.nstates)}

    return {"hinf": summary(hinfsyn(plant.P, plant.nmeas, plant.ncon, rtol=rtol)),
            "np_bound": summary(hinfsyn(performance_plant(plant), plant.nmeas, plant.ncon, rtol=rtol))}


def _elevator_airframe(airframe) -> ct.StateSpace:
    return ct.ss(airframe.A, airframe.B[:, [0]], airframe.C, airframe.D[:, [0]], states=list(airframe.state_labels),
                 inputs=["elevator"], outputs=list(airframe.output_labels))


def _filter_summary(detection) -> dict:
    fixed = np.concatenate([np.asarray(s.fixed_modes, dtype=complex).ravel() for s in detection.spaces]
                           + [np.asarray(detection.complement_fixed_modes, dtype=complex).ravel()])
    return {"order": int(detection.residual_generator.nstates),
            "max_cross_ratio": float(detection.decoupling.max_cross_ratio),
            "direct_gains": np.diag(detection.decoupling.gains).tolist(),
            "fixed_modes": _complex_pairs(fixed),
            "fixed_modes_stable": bool(np.all(fixed.real < 0)),
            "max_eigenvalue_real": float(np.max(np.asarray(detection.eigenvalues).real))}


def design_filters(airframe, plant, fdi_settings) -> dict:
    """Both pitch-axis filter variants on ``airframe`` (the preset's poles on its design model)."""
    from robustfdi.fdi.detection_filter import pitch_axis_filters

    main = "four_state" if fdi_settings["design_model"] == "airframe" else "augmented"
    designed = pitch_axis_filters(_elevator_airframe(airframe), actuator=plant.actuator,
                                  an_sensor=plant.sensors["an"], **{f"poles_{main}": fdi_settings["poles"]})
    return {"four_state": designed.four_state, "augmented": designed.augmented}


def _filter_in_loop(plant, K, filt: dict, *, stability_margin) -> dict:
    """The design-point filter ``filt`` on this point's loop closed by K: fault -> residual gains."""
    from robustfdi.robust.norms import hinf_norm
    from robustfdi.sim.closed_loop import LoopComponents, closed_loop

    names = tuple(filt["fault_names"])
    loop = closed_loop(LoopComponents(plant.airframe, plant.actuator,
                                      tuple(plant.sensors[n] for n in ("alpha", "q", "an")), K,
                                      ss_from_dict(filt), names))
    poles = np.linalg.eigvals(np.asarray(loop.A, dtype=float))
    if not np.all(poles.real < -stability_margin * np.maximum(1.0, np.abs(poles))):
        return {"closed_loop_stable": False, "spectral_abscissa": float(poles.real.max())}
    inputs, outputs = list(loop.input_labels), list(loop.output_labels)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (loop.A, loop.B, loop.C, loop.D))

    def gain(source, residual):
        j, i = inputs.index(source), outputs.index(f"residual_{residual}")
        return float(hinf_norm(ct.ss(A, B[:, [j]], C[[i]], D[[i]][:, [j]]))[0])

    gains = np.array([[gain(f, r) for f in _FAULT_INPUTS] for r in names])
    cross = max(gains[i, j] / gains[j, j] for i in range(len(names)) for j in range(len(names)) if i != j)
    return {"closed_loop_stable": True, "spectral_abscissa": float(poles.real.max()),
            "fault_names": list(names), "gains": gains.tolist(), "max_cross_ratio": float(cross),
            "command_leakage": [gain("r", r) for r in names]}


def trim_at(flight: Mapping):
    from robustfdi.aircraft import trim

    speed = {"mach": flight["mach"]} if flight.get("mach") is not None else {"vt": flight["vt"]}
    return trim(**speed, altitude_ft=flight["altitude_ft"], xcg=flight["xcg"], gamma_deg=flight["gamma_deg"])


def evaluate_point(task: Mapping, common: Mapping | None = None) -> dict:
    """One grid point (runs in a worker process); returns its JSON-safe record.

    ``task`` (merged over ``common``, the part shared by all points) holds ``flight``
    (``mach`` or ``vt``, ``altitude_ft``, ``xcg``, ``gamma_deg``), ``key``,
    ``preset_hash``, the validated ``preset``, the design-point ``controllers`` and
    ``filters`` (matrices as in ``design.json``) and the ``options``
    (``stability_margin``, ``check_rtol``, ``mu`` (settings of the μ peaks, default
    :data:`MU_OPTIONS`), and ``point_design`` / ``fdi``, default True, which switch those
    steps off).  ``timings_s`` holds the wall seconds of the steps that may fail,
    ``cpu_s`` the CPU seconds (``time.process_time``) of every step and of the fixed
    design's stages, ``seconds`` / ``cpu_seconds`` the whole point's.  A point without trim is recorded with
    ``status = "no_trim"`` and the message; an error of a later step (a robustfdi error
    or a singular matrix) is recorded under ``errors[step]`` and the other steps still
    run (``status = "errors"``).  Everything reported is verified as in the module
    docstring.
    """
    from robustfdi.aircraft import linearize
    from robustfdi.robust.plant import generalized_plant

    started, started_cpu = time.perf_counter(), time.process_time()
    task = {**(common or {}), **task}
    preset, options, flight = task["preset"], task["options"], dict(task["flight"])
    record = {"key": task["key"], "preset_hash": task["preset_hash"], "format": RECORD_FORMAT,
              **{k: flight.get(k) for k in ("mach", "altitude_ft", "xcg")},
              "status": "ok", "errors": {}, "timings_s": {}, "cpu_s": {}}

    def timed(name, function):
        t0 = time.process_time()
        try:
            return function()
        finally:
            record["cpu_s"][name] = round(time.process_time() - t0, 6)

    def step(name, function):
        t0 = time.perf_counter()
        try:
            return timed(name, function)
        except (RobustFDIError, np.linalg.LinAlgError) as exc:
            record["errors"][name] = f"{type(exc).__name__}: {exc}"
            return None
        finally:
            record["timings_s"][name] = round(time.perf_counter() - t0, 4)

    def finish():
        record["seconds"] = round(time.perf_counter() - started, 4)
        t0 = time.process_time()
        safe = json_safe(record)
        safe["cpu_s"]["record"] = round(time.process_time() - t0, 6)
        safe["cpu_seconds"] = round(time.process_time() - started_cpu, 6)
        return safe

    try:
        tp = timed("trim", lambda: trim_at(flight))
    except (TrimError, OutOfEnvelopeError) as exc:
        record.update(status="no_trim", trim=None, trim_error=str(exc))
        return finish()
    record["trim"] = tp.to_dict()
    record["mach"] = flight.get("mach") or tp.mach   # the grid's value; a vt-specified design point gets its Mach
    airframe = timed("linearize", lambda: linearize(
        tp, gust=True, gust_output_feedthrough=preset["plant"]["gust_output_feedthrough"]))
    record["open_loop"] = timed("open_loop", lambda: longitudinal_modes(airframe.A))
    plant = step("plant", lambda: generalized_plant(airframe, preset["plant"], trim_point=tp, preset=preset))
    controllers = {name: ss_from_dict(m) for name, m in task["controllers"].items()}
    margin, check_rtol = options["stability_margin"], options["check_rtol"]
    if plant is not None:
        record["fixed_design"] = {}
        for name, K in controllers.items():
            stages = {}
            record["fixed_design"][name] = step(f"fixed_design.{name}", lambda K=K, stages=stages: fixed_design(
                plant, K, stability_margin=margin, check_rtol=check_rtol, mu_options=options.get("mu"),
                timings=stages))
            record["cpu_s"].update({f"fixed_design.{name}.{stage}": seconds for stage, seconds in stages.items()})
        if options.get("point_design", True):
            record["point_design"] = step("point_design", lambda: _point_design(plant, preset["hinf"]["rtol"]))
    if options.get("fdi", True):
        record["fdi"] = _fdi(plant, airframe, controllers["hinf"], task["filters"], preset["fdi"], step,
                             stability_margin=margin)
    if record["errors"]:
        record["status"] = "errors"
    return finish()


def _fdi(plant, airframe, K, design_point_filters, fdi_settings, step, *, stability_margin) -> dict:
    """Filters designed at the point and the design-point filters run in this point's loop."""
    filters = step("fdi.point_filters", lambda: design_filters(airframe, plant, fdi_settings)) if plant else None
    return {
        "point_filters": None if filters is None else {name: _filter_summary(f) for name, f in filters.items()},
        "design_filters_in_loop": None if plant is None else {
            name: step(f"fdi.design_filters_in_loop.{name}",
                       lambda f=f: _filter_in_loop(plant, K, f, stability_margin=stability_margin))
            for name, f in design_point_filters.items()}}
