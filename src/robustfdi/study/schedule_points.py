"""One design point of the gain schedule, as a pure function of a task dict.

:func:`design_point` trims the F-16 at the task's Mach and altitude, linearizes, builds
the generalized plant with the preset's weights (eq. 11) and designs there

* the H-infinity controller: the certified optimum gamma_opt of the alpha-shifted
  plant P(s - alpha) (:func:`robustfdi.robust.hinf.hinfsyn`), then the central
  controller at ``[hinf] suboptimality`` x gamma_opt in observer form
  (:func:`robustfdi.study.schedule_design.observer_form_controller`).  Robust
  stability comes first: the performance outputs (z_e, z_u) are scaled by 1/beta, beta
  the first of ``performance_scales`` for which ||M11||_inf <= ``rs_design_target``
  (M11 = e_delta <- d of the unscaled loop, eq. 18); the scaled problem's gamma bounds
  ||M11|| and beta x gamma bounds ||M22||.  The closed loop F_l(P, K) of the unscaled
  plant is certified (stable left of -alpha, its H-infinity norm, ||M11||, ||M22||
  measured independently);
* the paper's 4-state Beard-Jones detection filter (eqs. 50-54, the preset's
  ``[fdi]`` poles): an observer x_hat' = (A - D C) x_hat + (B - D D_p) u + D y,
  r = T (y - C x_hat - D_p u) on the airframe states VT, alpha, theta, q, stored as
  (A, B, C, D_p, D, T) so that it can be interpolated in these physical coordinates;
  each residual row of T is signed so that its own fault's static gain is positive
  (the design leaves the sign of a projection free);
* the trim: elevator, alpha, theta, throttle and the airframe outputs at trim
  (alpha, q, an) read from a one-sample nonlinear run, as ``sim.closed_loop`` does; and
  the same trim values over a grid of flight-path angles (``climb_trim``,
  :mod:`robustfdi.study.schedule_trim`), the operating point in a climb or descent.

The task (with the runner's ``common``) holds ``mach``, ``altitude_ft``, the validated ``preset`` and ``options``
(``spectral_shift``, ``rs_design_target``, ``performance_scales``).  Records are JSON-safe, so a campaign runner can map the tasks
in worker processes and store one line per point.
"""

from __future__ import annotations

import time
from typing import Mapping

import numpy as np

from robustfdi.errors import InputError
from robustfdi.study.report import json_safe

__all__ = ["design_point", "FILTER_VARIANT"]

#: The filter variant scheduled: the paper's (designed on the 4-state airframe).
FILTER_VARIANT = "four_state"


def _filter_record(detection) -> dict:
    plant = detection.plant
    signs = np.sign(np.diag(detection.decoupling.static_gains))
    signs[signs == 0] = 1.0
    return {"A": np.asarray(plant.A).tolist(), "B": np.asarray(plant.B).tolist(),
            "C": np.asarray(plant.C).tolist(), "D_p": np.asarray(plant.D).tolist(),
            "gain": np.asarray(detection.D).tolist(), "T": (signs[:, None] * np.asarray(detection.T)).tolist(),
            "states": list(plant.state_labels), "fault_names": list(detection.fault_names),
            "max_cross_ratio": float(detection.decoupling.max_cross_ratio),
            "eigenvalues": [[float(z.real), float(z.imag)] for z in np.asarray(detection.eigenvalues)]}


def point_plant(mach: float, altitude_ft: float, preset: Mapping):
    """Trim point and generalized plant (eq. 11) at (mach, altitude) with the preset's weights."""
    from robustfdi.aircraft import linearize, trim
    from robustfdi.robust.plant import generalized_plant

    flight = preset["trim"]
    tp = trim(mach=mach, altitude_ft=altitude_ft, xcg=flight["xcg"], gamma_deg=flight["gamma_deg"])
    airframe = linearize(tp, gust=True, gust_output_feedthrough=preset["plant"]["gust_output_feedthrough"])
    return tp, airframe, generalized_plant(airframe, preset["plant"], trim_point=tp, preset=preset)


def point_task(task: Mapping, common: Mapping | None = None):
    """A design-point task merged with the campaign runner's ``common`` (the task winning):
    ``(task, spectral shift, (trim point, airframe, plant))``, the last by :func:`point_plant`."""
    task = {**(common or {}), **task}
    return task, float(task["options"]["spectral_shift"]), point_plant(task["mach"], task["altitude_ft"], task["preset"])


def design_point(task: Mapping, common: Mapping | None = None) -> dict:
    """The schedule's record at one design point (module docstring); raises robustfdi errors.

    ``task`` and ``common`` (the campaign runner's shared data) are merged, the task winning."""
    import control as ct

    from robustfdi.robust.hinf import hinfsyn
    from robustfdi.robust.norms import hinf_norm, lft_lower
    from robustfdi.study.envelope_point import design_filters
    from robustfdi.study.schedule_design import certify_controller, observer_form_controller
    from robustfdi.study.schedule_trim import climb_trim_table, operating_point_record

    started = time.perf_counter()
    task, shift, (tp, airframe, plant) = point_task(task, common)
    preset, options = task["preset"], task["options"]
    P = plant.P
    if any(label.startswith("x[") for label in P.state_labels):
        raise InputError(f"generalized plant at Mach {task['mach']}, {task['altitude_ft']} ft lost its state names "
                         "(a numerical cancellation was removed): its states cannot be scheduled")
    settings = preset["hinf"]
    first = plant.n_uncertainty_outputs
    performance = slice(first, first + plant.n_performance_outputs)
    for beta in options["performance_scales"]:
        # robust stability first: the performance outputs scaled by 1/beta bound ||M11|| by the
        # scaled problem's gamma and ||M22|| by beta x gamma (no new states: still observer form)
        scale = np.ones(P.noutputs)
        scale[performance] = 1.0 / beta
        scaled = ct.ss(P.A, P.B, scale[:, None] * np.asarray(P.C), scale[:, None] * np.asarray(P.D),
                       inputs=list(P.input_labels), outputs=list(P.output_labels), states=list(P.state_labels))
        shifted = ct.ss(scaled.A + shift * np.eye(P.nstates), scaled.B, scaled.C, scaled.D)
        optimum = hinfsyn(shifted, plant.nmeas, plant.ncon, rtol=settings["rtol"])
        gamma = settings["suboptimality"] * optimum.gamma
        pieces, scaled_certificate = observer_form_controller(scaled, plant.nmeas, plant.ncon, gamma,
                                                              spectral_shift=shift)
        certificate = certify_controller(P, pieces.K, plant.nmeas, plant.ncon, spectral_shift=shift)
        closed = lft_lower(P, pieces.K, plant.nmeas, plant.ncon)
        m11 = hinf_norm(closed[:first, :plant.n_uncertainty_inputs])[0]
        m22 = hinf_norm(closed[first:, plant.n_uncertainty_inputs:])[0]
        if m11 <= options["rs_design_target"]:
            break
    hinf = {**certificate, "gamma": gamma, "performance_scale": beta, "m11_hinf_norm": float(m11),
            "m22_hinf_norm": float(m22), "rs_design_target_met": bool(m11 <= options["rs_design_target"]),
            "scaled_achieved_norm": scaled_certificate["achieved_norm"],
            "gamma_optimal_shifted": optimum.gamma, "gamma_infeasible_shifted": optimum.gamma_infeasible,
            "suboptimality": settings["suboptimality"]}
    detection = design_filters(airframe, plant, preset["fdi"])[FILTER_VARIANT]
    record = {"mach": float(task["mach"]), "altitude_ft": float(task["altitude_ft"]), "trim": operating_point_record(tp),
              "climb_trim": climb_trim_table(task["mach"], task["altitude_ft"], preset["trim"]["xcg"],
                                             level_gamma_deg=preset["trim"]["gamma_deg"]),
              "hinf": hinf,
              "controller": pieces.to_dict(), "filter": _filter_record(detection),
              "seconds": round(time.perf_counter() - started, 3)}
    return json_safe(record)
