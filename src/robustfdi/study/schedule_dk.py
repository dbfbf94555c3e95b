"""D-K point designs at the schedule's design points (evaluated there, not scheduled).

A D-K controller is the central controller of a plant wrapped in fitted dynamic
D-scales: its states include the scales' states, which have no physical meaning and
whose number and fit change from point to point, so there is no common realization in
which two points' controllers could be interpolated (unlike the observer form of
:mod:`robustfdi.study.schedule_design`).  :func:`dk_point` therefore designs one at a
design point, for comparison with the scheduled H-infinity controller there: D-K
iteration (:func:`robustfdi.robust.dk.dksyn`, the preset's ``[dk]`` settings) on the
alpha-shifted plant P(s - alpha) (the same spectral margin as the schedule), the
controller shifted back (A_K - alpha I), and the true loop F_l(P, K) analysed with
certified mu bounds (RS, NP, RP; :func:`robustfdi.study.envelope_robustness.fixed_design`).
"""

from __future__ import annotations

import time
from typing import Mapping

import numpy as np

from robustfdi.study.report import json_safe

__all__ = ["dk_point"]


def dk_point(task: Mapping, common: Mapping | None = None) -> dict:
    """D-K at one design point; ``task`` merged with ``common`` holds ``mach``, ``altitude_ft``,
    the validated ``preset`` and ``options`` (``spectral_shift``, ``stability_margin``, ``check_rtol``)."""
    import control as ct

    from robustfdi.robust.dk import dksyn
    from robustfdi.study.envelope_robustness import fixed_design
    from robustfdi.study.schedule_points import point_task

    started = time.perf_counter()
    task, shift, (_, _, plant) = point_task(task, common)
    preset, options = task["preset"], task["options"]
    P = plant.P
    shifted = ct.ss(P.A + shift * np.eye(P.nstates), P.B, P.C, P.D)
    d = preset["dk"]
    result = dksyn(shifted, plant.nmeas, plant.ncon, [list(b) for b in plant.blocks], max_iter=d["max_iter"],
                   max_dscale_order=d["max_dscale_order"], tol=d["tol"],
                   w=np.geomspace(d["w_min"], d["w_max"], d["n_frequencies"]))
    Ks = result.K
    K = ct.ss(np.asarray(Ks.A) - shift * np.eye(Ks.nstates), Ks.B, Ks.C, Ks.D,
              inputs=list(P.output_labels[-plant.nmeas:]), outputs=list(P.input_labels[-plant.ncon:]))
    loop = fixed_design(plant, K, stability_margin=options["stability_margin"], check_rtol=options["check_rtol"])
    return json_safe({"mach": float(task["mach"]), "altitude_ft": float(task["altitude_ft"]),
                      "order": int(K.nstates), "mu_peak_shifted": result.mu_peak,
                      "mu_peak_lower_shifted": result.mu_peak_lower, "best_iteration": result.best_iteration,
                      "iterations": len(result.iterations), "stop_reason": result.stop_reason, "loop": loop,
                      "seconds": round(time.perf_counter() - started, 3)})
