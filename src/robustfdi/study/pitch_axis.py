"""The pitch-axis study of Szászi & Kulcsár (2002), top to bottom, in the paper's order.

    trim -> linearize (eqs. 36-37) -> generalized plant (eq. 11) -> H-infinity (gamma
    iteration) -> mu analysis (eqs. 18-21, Fig. 4a) -> D-K iteration (eq. 24, Table 1,
    Fig. 4b) -> controller reduction -> detection filters (eqs. 50-54) -> closed-loop
    scenarios (Figs. 5-7, linear and nonlinear) with metrics and checks

:func:`run_study` writes into ``out_dir``: ``results.json`` (rewritten after every step
and every D-K iteration, with ``status`` "running", then "complete", "interrupted" or
"failed", so an interrupted or failed run keeps what was finished), ``controller.json``
and ``.mat`` (the D-K controller, u = K y, inputs y_r, y_alpha, y_q, y_an),
``controller_hinf``, ``controller_reduced``, ``filter`` (the residual generator, inputs
u_elevator, y_alpha, y_q, y_an) in the same two formats, the figures and
``report.html``.  The checks are those of :mod:`robustfdi.study.evaluation`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import control as ct
import numpy as np

import robustfdi
from robustfdi.errors import InputError, RobustFDIError, WeightError
from robustfdi.preset import load_preset, validate_preset
from robustfdi.study import figures as figs
from robustfdi.study.evaluation import DEFAULT_LIMITS, evaluate
from robustfdi.study.paper import DEVIATIONS, PAPER_VALUES, TABLE1_ROWS, comparison
from robustfdi.study import discretization as sampling
from robustfdi.study.background import import_modules
from robustfdi.study import files as sysfiles
from robustfdi.study.report import json_safe, render_html, statespace_dict, write_json

STEPS = ("trim", "linearize", "plant", "hinf", "mu_hinf", "dk", "reduce", "fdi", "scenarios")
#: ``robustfdi design``: everything but the closed-loop scenarios.
DESIGN_STEPS = STEPS[:-1]


@dataclass(frozen=True)
class StudyResult:
    """What :func:`run_study` produced: the results (as in results.json) and the files."""

    out_dir: Path
    results: dict
    files: tuple[Path, ...]

    @property
    def checks(self) -> list[dict]:
        return self.results.get("checks", [])

    @property
    def all_checks_passed(self) -> bool:
        return all(c["passed"] for c in self.checks)

    def to_dict(self) -> dict:
        return {"out_dir": str(self.out_dir), "files": [str(f) for f in self.files], **self.results}


@dataclass
class _Study:
    """The running study: settings, the objects each step hands on, and the output on disk."""

    preset: dict
    out_dir: Path
    limits: dict
    progress: Callable[[str], None]
    steps: tuple[str, ...]
    sampling: dict = field(default_factory=dict)  # {"sample_rate_hz", "method"} or empty: continuous only
    results: dict = field(default_factory=dict)
    files: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)  # key -> (png path, caption)
    objects: dict = field(default_factory=dict)  # trim_point, plant, hinf, dk, ... for later steps
    _started: float = 0.0

    def begin(self, step: str, what: str):
        self._started = time.perf_counter()
        self.progress(f"[{self.steps.index(step) + 1}/{len(self.steps)}] {what} ...")

    def done(self, step: str, summary: str, *, seconds: float | None = None, label: str = ""):
        """Record ``step`` as completed; ``seconds`` (default: since :meth:`begin`) and
        ``label`` (naming the step in the progress line) for a step finished after a later
        one began (``mu_hinf``, computed in the background beside D-K)."""
        seconds = time.perf_counter() - self._started if seconds is None else seconds
        self.results["timings_s"][step] = round(seconds, 3)
        self.results["completed_steps"].append(step)
        self.progress(f"      {label + ' ' if label else ''}done in {seconds:.1f} s: {summary}")
        self.save()

    def save(self):
        self.results["comparison"] = comparison(self.results)
        write_json(self.out_dir / "results.json", self.results)

    def export(self, sys, name: str, description: str, *, decision=None, **extra):
        """Write a controller (u = K y) or the filter with named signals, units, the trim
        point and, with a sample rate, the discrete version (:mod:`robustfdi.study.files`)."""
        kind = "filter" if name.startswith("filter") else "controller"
        named = (sysfiles.filter_signals(sys, sys.output_labels) if kind == "filter"
                 else sysfiles.controller_signals(sys))
        discrete = None
        if self.sampling:
            # the filter runs beside the D-K controller: it is prewarped at that loop's crossover
            prewarp = (sampling.loop_crossover(self.objects["plant"], sys) if kind == "controller"
                       else self.objects.get("prewarp_rad_s"))
            if name == "controller":
                self.objects["prewarp_rad_s"] = prewarp
            if self.sampling["method"] == "tustin":
                discrete = sampling.discretize_tustin_best(named, self.sampling["sample_rate_hz"], (prewarp, None))
            else:
                discrete = sampling.discretize(named, self.sampling["sample_rate_hz"], method="zoh")
            self.results.setdefault("discretization", {})[name] = discrete.to_dict()["check"] | {
                "method": discrete.method, "sample_rate_hz": discrete.sample_rate_hz,
                "prewarp_rad_s": discrete.prewarp_rad_s}
        self.files.extend(sysfiles.write_system_file(
            self.out_dir / f"{name}.json", named, kind=kind, trim=self._trim_record(), description=description,
            discrete=discrete, decision=decision, extra=extra))

    def _trim_record(self) -> dict:
        if "trim_record" not in self.objects:
            tp = self.objects.get("trim_point")
            if tp is None:
                self.objects["trim_record"] = self.objects["airframe_file"].trim or sysfiles.trim_record(None, None)
            else:
                from robustfdi.aircraft import simulate
                self.objects["trim_record"] = sysfiles.trim_record(tp, simulate(tp, 0.01, dt=0.01).outputs[0])
        return self.objects["trim_record"]

    def finish(self, renderer=None):
        """Write results.json and report.html from whatever is finished (after waiting
        for ``renderer``'s figures: those that failed are left out)."""
        if renderer is not None:
            written = set(renderer.wait(strict=False))
            self.figures = {key: entry for key, entry in self.figures.items() if Path(entry[0]) in written}
        self.results["figures"] = {key: Path(path).name for key, (path, _) in self.figures.items()}
        self.files.extend(path for path, _ in self.figures.values())
        self.save()
        self.files.extend([self.out_dir / "results.json",
                           render_html(self.results, self.figures, self.out_dir / "report.html")])


def run_study(preset: str | Path | Mapping = "paper", out_dir: str | Path = "robustfdi-out", *,
              progress: Callable[[str], None] | None = None, simulate: bool = True,
              sample_rate_hz: float | None = None, discretization: str = "tustin", background: bool | None = None,
              **limits: float) -> StudyResult:
    """Run the study for ``preset`` (bundled name, TOML path or preset dict) into ``out_dir``.

    ``progress`` receives one line of text at each step's start and end and after each
    D-K iteration.  ``simulate=False`` stops after the detection filters (``robustfdi
    design``).  ``sample_rate_hz`` adds the discrete-time version of every exported
    controller and filter (``discretization`` "tustin", prewarped at the loop's gain
    crossover unless plain Tustin fits better, or "zoh"), with its frequency-response check
    (:func:`robustfdi.study.discretization.discretize`).  ``limits`` override the check limits of
    :data:`robustfdi.study.evaluation.DEFAULT_LIMITS` (e.g. ``settling_limit_s=2.0``).
    ``background``: draw the figures in a second process while the study computes (same
    files); None (default) does so when a second CPU is usable and idle (:func:`figures.rendering`).
    Bad presets raise ``PresetError``/``WeightError`` naming the key, unreachable trims
    ``TrimError``; once the preset is loaded, results.json records ``status = "failed"``
    and the error.  ``KeyboardInterrupt`` records ``status = "interrupted"`` with every
    finished step (a D-K iteration interrupted keeps its best finished controller in
    controller.json) and is re-raised.
    """
    unknown = sorted(set(limits) - set(DEFAULT_LIMITS))
    if unknown:
        raise TypeError(f"run_study: unknown check limit {unknown[0]!r}; known: {', '.join(DEFAULT_LIMITS)}")
    preset = validate_preset(dict(preset)) if isinstance(preset, Mapping) else load_preset(preset or "paper")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    study = _Study(preset, out_dir, {**DEFAULT_LIMITS, **limits}, progress or (lambda message: None),
                   STEPS if simulate else DESIGN_STEPS)
    if sample_rate_hz is not None:
        sampling.discretize(ct.ss([], [], [], [[1.0]]), sample_rate_hz, method=discretization)  # validates both
        study.sampling = {"sample_rate_hz": float(sample_rate_hz), "method": discretization}
    study.results = {"robustfdi_version": robustfdi.__version__, "status": "running", "completed_steps": [],
                     "preset": preset, "paper": PAPER_VALUES, "check_limits": study.limits, "timings_s": {},
                     "checks": [], "comparison": [], "deviations": list(DEVIATIONS)}
    with figs.rendering(background) as renderer:
        study.objects["background"] = None if renderer is None else renderer.background
        if renderer is not None and "scenarios" in study.steps:
            # the worker imports what its nonlinear runs need while this process designs
            renderer.background.submit(import_modules, ("robustfdi.study.nonlinear_runs",))
        try:
            for step in study.steps:
                _STEP_FUNCTIONS[step](study)
            if renderer is not None:
                renderer.wait()  # a figure that failed fails the study, as it does drawn inline
            study.results["status"] = "complete"
        except KeyboardInterrupt:
            study.results["status"] = "interrupted"
            _finish_mu_hinf(study, quietly=True)
            study.finish(renderer)
            raise
        except Exception as exc:
            study.results["status"] = "failed"
            study.results["error"] = f"{type(exc).__name__}: {exc}"
            _finish_mu_hinf(study, quietly=True)
            study.finish(renderer)
            raise
    study.finish()
    return StudyResult(out_dir, json_safe(study.results), tuple(study.files))


# --------------------------------------------------------------------------- the steps


def _step_trim(study: _Study):
    from robustfdi.aircraft import trim

    airframe_file = study.preset["plant"]["airframe_file"]
    if airframe_file is not None:
        from robustfdi.study.airframe_file import load_airframe

        study.begin("trim", f"airframe file {airframe_file} (no F-16 trim)")
        loaded = load_airframe(airframe_file, sensors=tuple(study.preset["plant"]["sensors"]))
        study.objects.update(trim_point=None, airframe_file=loaded)
        study.results["trim"] = {"airframe_file": str(loaded.path), **loaded.trim}
        study.done("trim", f"{loaded.system.nstates} states, gust input: {'yes' if loaded.has_gust else 'no'}")
        return
    study.begin("trim", "trim (straight and level flight)")
    flight = study.preset["trim"]
    speed = {"mach": flight["mach"]} if flight["mach"] is not None else {"vt": flight["vt"]}
    try:
        tp = trim(**speed, altitude_ft=flight["altitude_ft"], xcg=flight["xcg"], gamma_deg=flight["gamma_deg"])
    except RobustFDIError as exc:
        settings = ", ".join(f"{key} = {value}" for key, value in flight.items() if value is not None)
        raise type(exc)(f"preset {study.preset['name']!r} [trim] {settings}: {exc}") from exc
    study.objects["trim_point"] = tp
    study.results["trim"] = tp.to_dict()
    study.done("trim", f"alpha = {math.degrees(tp.alpha_rad):.4f} deg, elevator = {tp.elevator_deg:.4f} deg, "
                       f"throttle = {tp.throttle:.4f}")


def _step_linearize(study: _Study):
    from robustfdi.aircraft import linearize

    study.begin("linearize", "linearize (eqs. 36-37)")
    if study.objects["trim_point"] is None:
        airframe = study.objects["airframe_file"].system
    else:
        airframe = linearize(study.objects["trim_point"], gust=True,
                             gust_output_feedthrough=study.preset["plant"]["gust_output_feedthrough"])
    study.objects["airframe"] = airframe
    elevator = ct.ss(airframe.A, airframe.B[:, [0]], airframe.C, airframe.D[:, [0]],
                     states=list(airframe.state_labels), inputs=["elevator"], outputs=list(airframe.output_labels))
    poles = np.linalg.eigvals(np.asarray(airframe.A, dtype=float))
    study.results["airframe"] = {**statespace_dict(elevator), "poles": [complex(p) for p in poles]}
    note = ("" if study.objects["trim_point"] is None else
            f"A[alpha, q] = {airframe.A[1, 3]:.4f} (printed 0.0506 in eq. 36, a misprint); ")
    study.done("linearize", f"{note}largest pole real part {poles.real.max():+.4f}")


def _step_plant(study: _Study):
    from robustfdi.robust.plant import generalized_plant

    study.begin("plant", "generalized plant (eq. 11)")
    try:
        plant = generalized_plant(study.objects["airframe"], study.preset["plant"],
                                  trim_point=study.objects["trim_point"], preset=study.preset)
    except WeightError as exc:
        raise WeightError(f"preset {study.preset['name']!r} [plant]: {exc}") from exc
    study.objects["plant"] = plant
    P = plant.P
    study.results["plant"] = {"states": int(P.nstates), "inputs": list(P.input_labels),
                              "outputs": list(P.output_labels), "nmeas": plant.nmeas, "ncon": plant.ncon,
                              "blocks": [list(b) for b in plant.blocks], "readings": dict(plant.readings)}
    study.figures["fig3"] = (_figure_weights(plant, study.out_dir / "fig3_weights.png"),
                             "Fig. 3: robust (W_r, dashed) and tracking performance (W_e, solid) weights")
    study.done("plant", f"{P.nstates} states, mu structure {[list(b) for b in plant.blocks]}")


def _step_hinf(study: _Study):
    from robustfdi.robust.hinf import hinf_controller, hinfsyn
    from robustfdi.robust.plant import performance_plant

    study.begin("hinf", "H-infinity synthesis (gamma iteration)")
    plant, settings = study.objects["plant"], study.preset["hinf"]
    options = {"rtol": settings["rtol"]}
    if settings["gamma_min"] is not None or settings["gamma_max"] is not None:
        options["gamma_range"] = (settings["gamma_min"] or 0.0, settings["gamma_max"])
    optimal = hinfsyn(plant.P, plant.nmeas, plant.ncon, **options)
    suboptimality = settings["suboptimality"]
    # Downstream: the central controller at suboptimality x the optimum (at the optimum
    # itself the central controller can lose robust stability, PAPER_NOTES / README).
    hinf = optimal if suboptimality == 1.0 else hinf_controller(
        plant.P, plant.nmeas, plant.ncon, suboptimality * optimal.gamma, rtol=settings["rtol"])
    nominal = hinfsyn(performance_plant(plant), plant.nmeas, plant.ncon, rtol=settings["rtol"])
    study.objects["hinf"] = hinf
    study.results["hinf"] = {
        "gamma_optimal": optimal.gamma, "gamma_optimal_achieved_norm": optimal.achieved_norm,
        "gamma_infeasible": optimal.gamma_infeasible, "gammas_tested": optimal.iterations,
        "suboptimality": suboptimality, "gamma": hinf.gamma, "achieved_norm": hinf.achieved_norm,
        "peak_frequency": hinf.peak_frequency, "closed_loop_spectral_abscissa": hinf.closed_loop_spectral_abscissa,
        "controller_order": int(hinf.K.nstates)}
    study.results["nominal_performance_bound"] = {
        "gamma": nominal.gamma, "achieved_norm": nominal.achieved_norm, "gamma_infeasible": nominal.gamma_infeasible,
        "meaning": "H-infinity optimum of the performance channels alone; every controller has mu_RP >= it"}
    study.export(hinf.K, "controller_hinf", "H-infinity controller, u = K y", gamma=hinf.gamma)
    # Printed: closed-loop norms a controller achieves (upper ends) and the largest gamma
    # found infeasible (the certified lower end), never a design gamma.
    study.done("hinf", f"optimal gamma {optimal.achieved_norm:.4f} (paper 1.709; optimum >= "
                       f"{optimal.gamma_infeasible:.4f}); controller at {suboptimality:g} x: "
                       f"||F_l(P,K)|| = {hinf.achieved_norm:.4f}, order {hinf.K.nstates}; best achievable "
                       f"NP >= {nominal.gamma_infeasible:.4f}")


def mu_summary(analysis) -> dict:
    """Peaks (upper, lower, frequency) of RS, NP and RP from a ``MuAnalysis``."""
    return {name: peak.to_dict() for name, peak in
            (("RS", analysis.rs_peak), ("NP", analysis.np_peak), ("RP", analysis.rp_peak))}


def _step_mu_hinf(study: _Study):
    """With a background worker and D-K next, the worker computes the analysis while D-K
    runs here (:mod:`robustfdi.study.mu_ahead`); :func:`_finish_mu_hinf` completes the step."""
    from robustfdi.robust.norms import lft_lower
    from robustfdi.study.mu_ahead import MuAnalysisAhead

    study.begin("mu_hinf", "mu analysis of the H-infinity loop (RS, NP, RP; Fig. 4a)")
    plant = study.objects["plant"]
    # collected once dksyn returns (_step_dk), so only handed on when D-K follows
    ahead = MuAnalysisAhead(lft_lower(plant.P, study.objects["hinf"].K, plant.nmeas, plant.ncon), plant.blocks,
                            study.objects.get("background") if "dk" in study.steps else None)
    study.objects["mu_hinf_ahead"] = ahead
    if ahead.in_background:
        study.progress("      in the background, beside the D-K iteration")
    else:
        _finish_mu_hinf(study)


def _finish_mu_hinf(study: _Study, *, quietly: bool = False):
    """Collect the H-infinity loop's mu analysis (waiting for the worker if it has it) and
    complete the ``mu_hinf`` step; nothing if it is complete or was never begun.
    ``quietly``: on the way out of an interrupted or failed study, an error here is dropped
    (the step is then left incomplete) so that the original one goes on."""
    ahead = study.objects.pop("mu_hinf_ahead", None)
    if ahead is None:
        return
    try:
        analysis, seconds = ahead.result()
    except Exception:
        if quietly:
            return
        raise
    study.objects["mu_hinf"] = analysis
    s = study.results["mu_hinf"] = mu_summary(analysis)
    study.done("mu_hinf", f"RS {s['RS']['upper']:.4f}, NP {s['NP']['upper']:.4f}, RP {s['RP']['upper']:.4f}",
               seconds=seconds, label="mu analysis of the H-infinity loop" if ahead.in_background else "")


def _step_dk(study: _Study):
    from robustfdi.robust.dk import dksyn

    study.begin("dk", "D-K iteration (eq. 24, Table 1)")
    plant, settings = study.objects["plant"], study.preset["dk"]
    blocks = [list(b) for b in plant.blocks]
    w = np.geomspace(settings["w_min"], settings["w_max"], settings["n_frequencies"])
    table: list[dict] = []

    def on_iteration(record):
        table.append(record.to_dict())
        study.results["dk"] = {"table": table, "status": "running"}
        study.save()
        study.progress(f"      D-K #{record.iteration}: controller order {record.controller_order}, D-scale order "
                       f"{record.dscale_order}, gamma {record.gamma:.3f}, peak mu {record.mu_upper:.3f} "
                       f"({record.seconds:.1f} s)")

    dk = dksyn(plant.P, plant.nmeas, plant.ncon, blocks, max_iter=settings["max_iter"],
               max_dscale_order=settings["max_dscale_order"], tol=settings["tol"], patience=settings["patience"],
               w=w, progress=on_iteration, on_candidate=lambda candidate: _start_nonlinear_runs(study, candidate.K))
    _finish_mu_hinf(study)  # computed in the background meanwhile
    study.objects.update(dk=dk, w_dk=w)
    study.results["dk"] = {"table": [r.to_dict() for r in dk.iterations], "mu_peak": dk.mu_peak,
                           "mu_peak_lower": dk.mu_peak_lower, "mu_peak_frequency": dk.mu_peak_frequency,
                           "best_iteration": dk.best_iteration, "controller_order": int(dk.K.nstates),
                           "stop_reason": dk.stop_reason, "interrupted": dk.interrupted,
                           "table_text": dk.table(reference=TABLE1_ROWS)}
    study.export(dk.K, "controller", "D-K (mu) controller, u = K y", mu_peak=dk.mu_peak,
                 best_iteration=dk.best_iteration)
    if dk.interrupted:
        study.save()
        raise KeyboardInterrupt
    _start_nonlinear_runs(study, dk.K)  # if the verified iterate is not the one flying (before this step's figures)
    analysis = dk.analysis  # the dense-grid analysis that verified dk.mu_peak
    study.results["mu_dk"] = mu_summary(analysis)
    study.figures["fig4"] = (_figure_mu([("(a) H-infinity controller", study.objects["mu_hinf"]),
                                         ("(b) D-K controller", analysis)], study.out_dir / "fig4_mu.png"),
                             "Fig. 4: RS, NP and RP versus frequency, (a) H-infinity, (b) D-K")
    study.figures["dk"] = (_figure_dk_iterations(dk, w, study.out_dir / "dk_mu.png"),
                           "RP mu upper bound versus frequency for each D-K iteration")
    study.done("dk", f"best iteration {dk.best_iteration}: {dk.mu_peak_lower:.4f} <= mu_RP <= {dk.mu_peak:.4f}, "
                     f"controller order {dk.K.nstates} ({dk.stop_reason})")


def _step_reduce(study: _Study):
    from robustfdi.robust.reduce import reduce_controller

    study.begin("reduce", "controller reduction (balanced truncation, mu re-checked)")
    plant, dk = study.objects["plant"], study.objects["dk"]
    reduction = reduce_controller(plant.P, dk.K, plant.nmeas, plant.ncon, [list(b) for b in plant.blocks],
                                  w=study.objects["w_dk"], full_analysis=dk.analysis)
    study.results["reduction"] = {k: v for k, v in reduction.to_dict().items() if k != "controller"}
    study.export(reduction.K, "controller_reduced", f"reduced D-K controller (order {reduction.order}), u = K y",
                 mu_peak=reduction.mu_peak)
    study.done("reduce", f"order {reduction.full_order} -> {reduction.order}, mu_RP {reduction.full_mu_peak:.4f} "
                         f"-> {reduction.mu_peak:.4f}")


#: ``[fdi] design_model`` -> the filter variant the study runs.
FILTER_VARIANTS = {"noise_optimal": "noise_optimal", "airframe_actuator_sensors": "augmented",
                   "airframe": "four_state"}

#: Why the paper's 4-state filter is not exact in our closed loop (shown beside its numbers).
FOUR_STATE_DEVIATION = (
    "the paper's variant: designed on the 4-state airframe with the elevator fault's direct term in an ignored "
    "(eq. 50) and without the actuator and an-sensor dynamics; in the closed loop these leak the elevator fault "
    "into the q residual and the pilot command into both residuals, so its residual errors are reported, not "
    "checked (the study runs the best filter that is exact in the closed loop)")


def study_filters(plant, preset: dict, airframe=None) -> tuple[dict, str, object]:
    """The study's detection filters for ``plant`` (a ``GeneralizedPlant``) and ``airframe``
    (with its gust input; default ``plant.airframe``): ``({"noise_optimal", "augmented",
    "four_state"}, main variant name, noise model)``, the main one chosen by ``[fdi]
    design_model``.  Also used by ``robustfdi evaluate``."""
    from robustfdi.fdi.pitch_axis_variants import (pitch_axis_filters, pitch_axis_noise_model,
                                                  pitch_axis_noise_optimal_filter)
    from robustfdi.study.evaluation import noise_std

    settings = preset["fdi"]
    airframe = plant.airframe if airframe is None else airframe
    G = ct.ss(airframe.A, airframe.B[:, [0]], airframe.C, airframe.D[:, [0]], states=list(airframe.state_labels),
              inputs=["elevator"], outputs=list(airframe.output_labels))
    main = FILTER_VARIANTS[settings["design_model"]]
    poles = {} if main == "noise_optimal" else {f"poles_{main}": settings["poles"]}
    designed = pitch_axis_filters(G, actuator=plant.actuator, an_sensor=plant.sensors["an"], **poles)
    # the noise of the study's scenarios: W_n per sample of the scenario grid, gust W_dist
    model = pitch_axis_noise_model(airframe, actuator=plant.actuator, an_sensor=plant.sensors["an"],
                                   noise_std=noise_std(plant), sample_time=preset["scenario"]["dt"],
                                   gust_weight=plant.weights["W_dist"])
    optimal = pitch_axis_noise_optimal_filter(airframe, actuator=plant.actuator, an_sensor=plant.sensors["an"],
                                              model=model)
    return {"noise_optimal": optimal, "augmented": designed.augmented, "four_state": designed.four_state}, main, model


def _start_nonlinear_runs(study: _Study, K):
    """With a background worker, once the D-K controller ``K`` is known (the iterate D-K
    verifies, while it does): design the detection filters now (the fdi step reports them)
    and hand the scenario stage's nonlinear runs (the check's and the diagnosis's,
    :mod:`robustfdi.study.nonlinear_runs`) to the worker, which flies them while this
    process verifies D-K, reduces the controller and runs the linear scenarios.  Runs of
    another controller (an iterate that failed its verification) are dropped first;
    runs of ``K`` already handed over are kept."""
    from robustfdi.sim.scenarios import scenarios_from_preset
    from robustfdi.study.evaluation import loop_components, noise_std
    from robustfdi.study.nonlinear_deviation import scaled_scenario
    from robustfdi.study.nonlinear_runs import NonlinearRuns

    worker = study.objects.get("background")
    if worker is None or "scenarios" not in study.steps or study.objects["trim_point"] is None:
        return
    flying = study.objects.get("nonlinear_runs")
    if flying is not None:
        if flying.controller is K:
            return
        flying.discard()
    plant = study.objects["plant"]
    if "designed_filters" not in study.objects:
        study.objects["designed_filters"] = study_filters(plant, study.preset, study.objects["airframe"])
    filters, main, _ = study.objects["designed_filters"]
    faults = scenarios_from_preset(study.preset["scenario"], noise_std(plant))["faults"]
    study.objects["nonlinear_runs"] = NonlinearRuns(
        loop_components(plant, K, filters[main]), plant.trim_point,
        {"faults": faults, "faults_scaled": scaled_scenario(faults)}, worker)


def _step_fdi(study: _Study):
    study.begin("fdi", "detection filters (eqs. 50-54): noise-optimal exact, 4-state (paper), 7-state")
    designed = study.objects.pop("designed_filters", None)
    filters, main, model = designed or study_filters(study.objects["plant"], study.preset, study.objects["airframe"])
    settings = study.preset["fdi"]
    optimal = filters["noise_optimal"]
    study.objects.update(filters=filters, main_filter=main, noise_model=model)
    detection = filters[main]
    variants = {name: {"order": int(f.residual_generator.nstates),
                       "max_cross_ratio": f.decoupling.max_cross_ratio,
                       "exact_in_closed_loop": name != "four_state"} for name, f in filters.items()}
    variants["four_state"]["deviation"] = FOUR_STATE_DEVIATION
    variants["noise_optimal"]["noise"] = optimal.noise.to_dict()
    variants["noise_optimal"]["parameters"] = optimal.parameters.to_dict()
    study.results["fdi"] = {
        "design_model": settings["design_model"], "variant": main,
        "order": int(detection.residual_generator.nstates), **json_safe(detection.to_dict()),
        "variants": json_safe(variants)}
    _export_filter(study)
    noise = optimal.noise
    study.done("fdi", f"{main} filter of order {detection.residual_generator.nstates}, cross-coupling "
                      f"{detection.decoupling.max_cross_ratio:.2e} of the direct gains; noise-optimal residual std "
                      f"after the 1-s low-pass {noise.sensor[0]:.4f} deg, {noise.sensor[1]:.4f} deg/s (W_n), "
                      f"{noise.total[0]:.4f}, {noise.total[1]:.4f} with the gust: {noise.ratio[0]:.1f}x, "
                      f"{noise.ratio[1]:.1f}x the Kalman bound")


def _export_filter(study: _Study, decision=None):
    """filter.json/.mat: the main filter's residual generator, with the decision logic
    (post-filter, CUSUM, thresholds, adaptive bound, isolation rule) once it is calibrated."""
    main = study.objects["main_filter"]
    detection = study.objects["filters"][main]
    study.export(detection.residual_generator, "filter",
                 f"detection filter residual generator ({main} design), u = elevator command",
                 decision=decision, observer_gain=detection.D, projection=detection.T)


def _step_scenarios(study: _Study):
    if study.objects["trim_point"] is None:
        raise InputError(f"preset {study.preset['name']!r}: the closed-loop scenarios fly the nonlinear F-16, which "
                         "a linear airframe file does not have; run 'robustfdi design' for an airframe_file preset")
    study.begin("scenarios", "closed-loop scenarios, linear and nonlinear (Figs. 5-7)")
    objects = study.objects
    exact = [name for name, info in study.results["fdi"]["variants"].items() if info["exact_in_closed_loop"]]
    runs = {}
    ahead = objects.get("nonlinear_runs")  # flown by the background worker meanwhile, or None
    metrics, loop, checks, figures = evaluate(objects["plant"], objects["dk"].K, objects["filters"],
                                              objects["main_filter"], study.preset, study.limits,
                                              study.out_dir, checked=exact, noise_model=objects["noise_model"],
                                              keep_runs=runs, nonlinear=ahead and ahead.getter("faults"))
    study.results.update(scenarios=metrics, closed_loop=loop, checks=[c.to_dict() for c in checks])
    statistics = metrics["fdi_statistics"]
    if statistics["filter_variant"] == objects["main_filter"] and "decision_logic" in statistics:
        _export_filter(study, decision=statistics["decision_logic"])
    study.figures.update(figures)
    failed = [c.name for c in checks if not c.passed]
    if "nonlinear_vs_linear" in failed:
        _diagnose_nonlinear_deviation(study, runs, ahead and ahead.getter("faults_scaled"))
    if ahead is not None:
        ahead.discard()
    study.done("scenarios", f"settling {metrics['doublet']['settling_time_s']:.2f} s; checks failed: "
                            f"{', '.join(failed) or 'none'}")


def _diagnose_nonlinear_deviation(study: _Study, runs: dict, nonlinear_scaled=None):
    """Why the nonlinear run departs from the linear one (``study.nonlinear_deviation``):
    run only when the check fails.  ``runs``: the check's loop, scenario and runs
    (``evaluate(keep_runs=...)``), so only the half-amplitude pair is simulated anew
    (its nonlinear run by ``nonlinear_scaled()`` if given: flown in the background)."""
    from robustfdi.study.nonlinear_deviation import diagnose

    diagnosis, path = diagnose(runs["components"], runs["scenario"], study.objects["plant"].trim_point,
                               path=study.out_dir / "nonlinear_deviation.png", linear=runs["linear"],
                               nonlinear=runs["nonlinear"], system=runs["system"],
                               nonlinear_scaled=nonlinear_scaled)
    study.results["nonlinear_deviation"] = diagnosis.to_dict()
    study.figures["nonlinear_deviation"] = (path, "Why the nonlinear_vs_linear check fails: " + diagnosis.cause)
    study.progress(f"      nonlinear_vs_linear diagnosed: {diagnosis.cause}")


_STEP_FUNCTIONS = {"trim": _step_trim, "linearize": _step_linearize, "plant": _step_plant, "hinf": _step_hinf,
                   "mu_hinf": _step_mu_hinf, "dk": _step_dk, "reduce": _step_reduce, "fdi": _step_fdi,
                   "scenarios": _step_scenarios}


# --------------------------------------------------------------------------- design figures


def _figure_weights(plant, path) -> Path:
    from robustfdi.robust.norms import freqresp

    w = np.logspace(-3, 3, 400)
    magnitude = {name: np.abs(freqresp(plant.weights[name], w)[:, 0, 0]) for name in ("W_r", "W_e", "T_id")}
    return figs.plot_weights(w, {"W_r (eq. 41)": (magnitude["W_r"], "--"), "W_e (eq. 43)": (magnitude["W_e"], "-"),
                                 "T_id (eq. 44)": (magnitude["T_id"], ":")}, path)


def _figure_mu(analyses, path) -> Path:
    panels = [(title, np.asarray(a.w), {"RS": (np.asarray(a.rs_upper), np.asarray(a.rs_lower)),
                                        "NP": (np.asarray(a.np_upper), None),
                                        "RP": (np.asarray(a.rp_upper), np.asarray(a.rp_lower))})
              for title, a in analyses]
    return figs.plot_mu_panels(panels, path)


def _figure_dk_iterations(dk, w, path) -> Path:
    curves = [(f"#{record.iteration} (order {record.controller_order}, peak {record.mu_upper:.3f})", w,
               np.asarray(record.mu_upper_grid)) for record in dk.iterations]
    return figs.plot_dk_iterations(curves, path)
