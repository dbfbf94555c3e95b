"""Closed-loop evaluation of the study: scenario runs, metrics, checks, Figs. 5-7.

:func:`evaluate` runs the preset's scenarios (``sim.scenarios_from_preset``) on the linear
loop, the noise-free fault scenario also on the nonlinear F-16, and both detection-filter
variants side by side; it returns the metrics, the :class:`Check` records and the
figures.  The checks and their limits:

* ``closed_loop_stable``: spectral abscissa of the full linear loop (airframe, actuator,
  sensors, controller, filter) < 0;
* ``settling_time``: largest ``settling_band`` settling time of q over the edges of the
  command doublet <= ``settling_limit_s`` (the paper: "a settling time of 2 sec");
* ``elevator_limit``: largest |elevator deflection| incl. trim over all runs (linear,
  noisy, nonlinear) <= ``elevator_limit_deg`` (section 5, eq. 46);
* ``residual_<fault>[<variant>]``: for the variant the study runs and every variant that
  is exact in the closed loop (``checked``), max |residual - fault| / fault amplitude on
  the noise-free fault run, ``residual_transient_s`` after each fault switch excluded,
  <= ``residual_rel_tol`` ("exact estimation", Fig. 7); the other variants (the paper's
  4-state filter) are reported in ``filter_variants``, not checked;
* ``residual_noise_closed_loop``: for a filter with a noise report (the noise-optimal
  one), the low-passed residual noise std computed on the closed loop equals the
  design's (exact filters: the loop does not change the error system), relative
  difference <= ``noise_match_rtol``;
* ``nonlinear_vs_linear``: max over q, alpha, elevator and the residuals of
  max|nonlinear - linear| / max|linear| on the fault run <= ``nonlinear_rel_tol``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robustfdi.errors import InputError
from robustfdi.sim.closed_loop import (LoopComponents, closed_loop, simulate_linear, simulate_lti,
                                       simulate_nonlinear)
from robustfdi.sim.metrics import edge_responses, estimation_error
from robustfdi.sim.scenarios import scenarios_from_preset
from robustfdi.study import figures as figs
from robustfdi.study.fdi_statistics import fdi_statistics
from robustfdi.study.nonlinear_deviation import relative_deviation, require_run_like

#: Default check limits (keyword arguments of ``run_study``).
DEFAULT_LIMITS = {
    "settling_limit_s": 2.5,       # "about 2 s" (section 5): 2 s + 25 %
    "settling_band": 0.05,         # 5 % settling time
    "elevator_limit_deg": 25.0,    # +-25 deg deflection limit (eq. 46)
    "residual_rel_tol": 0.10,      # residual reproduces its fault within 10 % of its amplitude
    "residual_transient_s": 2.0,   # filter transient after each fault switch, excluded
    "nonlinear_rel_tol": 0.10,     # nonlinear within 10 % of the linear peak
    # closed-loop residual noise = the exact filter's design value; measured 5e-7 (Lyapunov
    # accuracy on the ~30-state loop with a -0.0023 1/s mode), a leak like the 4-state
    # filter's changes it by > 1e-2
    "noise_match_rtol": 1e-5,
}


@dataclass(frozen=True)
class Check:
    """One verified claim of the study: ``value`` against ``limit`` (``relation`` "<=" or "<")."""

    name: str
    value: float
    limit: float
    relation: str
    unit: str
    description: str

    @property
    def passed(self) -> bool:
        if self.value is None or not math.isfinite(self.value):
            return False
        return self.value <= self.limit if self.relation == "<=" else self.value < self.limit

    def to_dict(self) -> dict:
        return {"name": self.name, "value": self.value, "limit": f"{self.relation} {self.limit:g}",
                "limit_value": self.limit, "passed": self.passed, "unit": self.unit,
                "description": self.description}


def loop_components(plant, controller, detection) -> LoopComponents:
    """The simulation loop of a generalized plant's pieces, a controller and a filter."""
    return LoopComponents(plant.airframe, plant.actuator, tuple(plant.sensors[n] for n in ("alpha", "q", "an")),
                          controller, detection.residual_generator, tuple(detection.fault_names))


def _peak(x) -> float:
    return float(np.max(np.abs(x)))


def _residual_errors(run, residuals, fault_signal, switches, transient) -> dict:
    return {residual: estimation_error(run.t, run[residual], run[fault_signal[residual]],
                                       switches[fault_signal[residual]], transient=transient).to_dict()
            for residual in residuals}


def noise_std(plant) -> tuple[float, float, float]:
    """The static sensor-noise weights W_n (eqs. 47-49) of the plant: alpha, q, an."""
    values = []
    for name in ("W_n_alpha", "W_n_q", "W_n_an"):
        weight = plant.weights[name]
        if weight.nstates:
            raise InputError(f"[plant.weights] {name} is dynamic ({weight.nstates} states): the simulated sensor "
                             "noise needs a static W_n (a gain)")
        values.append(abs(float(np.squeeze(weight.D))))
    return tuple(values)


def closed_loop_residual_noise(system, residuals, model) -> list[float]:
    """Stationary std of each residual of a closed loop through the model's low-pass,
    driven by the sensor noises ``n_alpha, n_q, n_an`` of intensity ``W_n^2 dt``
    (:class:`robustfdi.fdi.noise.ResidualNoiseModel`)."""
    from robustfdi.fdi.noise import lowpassed_std

    inputs, outputs = list(system.input_labels), list(system.output_labels)
    columns = [inputs.index(n) for n in ("n_alpha", "n_q", "n_an")]
    rows = [outputs.index(r) for r in residuals]
    scale = np.sqrt(model.intensities)
    B = np.asarray(system.B, dtype=float)[:, columns] * scale
    D = np.asarray(system.D, dtype=float)[np.ix_(rows, columns)] * scale
    return lowpassed_std(system.A, B, np.asarray(system.C, dtype=float)[rows], D, model.lowpass_time_constant).tolist()


def evaluate(plant, controller, filters: dict, main: str, preset: dict, limits: dict, out_dir: Path, *,
             checked=None, noise_model=None, keep_runs: dict | None = None, nonlinear=None):
    """Run the scenarios; returns ``(metrics, closed_loop_info, checks, figures)``.

    ``filters`` maps variant names to detection filters; ``main`` names the one the
    checks and figures use; ``checked`` the variants whose residual errors are checks
    (default all; ``main`` always); ``noise_model`` (ResidualNoiseModel) adds each
    variant's closed-loop residual noise; ``preset`` supplies ``[scenario]`` and
    ``[fdi]``.  Figures are written into ``out_dir``.  ``keep_runs`` (a dict), if given,
    receives the main loop's ``components`` and its ``system``, the noise-free fault ``scenario`` and its
    ``linear`` and ``nonlinear`` runs (altitude held), for a diagnosis of the
    ``nonlinear_vs_linear`` check without simulating them again
    (:func:`robustfdi.study.nonlinear_deviation.diagnose`).  ``nonlinear``: the main loop's
    nonlinear run of the noise-free fault scenario (altitude held) if already made, or a
    function returning it (a run made in a background process meanwhile,
    :class:`robustfdi.study.nonlinear_runs.NonlinearRuns`); None: it is made here.
    """
    checked = set(filters if checked is None else checked) | {main}
    noise = noise_std(plant)
    scenarios = scenarios_from_preset(preset["scenario"], noise)
    components = loop_components(plant, controller, filters[main])
    system = closed_loop(components)
    abscissa = float(np.max(np.linalg.eigvals(np.asarray(system.A, dtype=float)).real))
    runs = {name: simulate_linear(components, scenario, system) for name, scenario in scenarios.items()}
    elevator_trim = plant.trim_point.elevator_deg
    residuals = components.residual_signals  # residual_<fault name>, in fault order
    fault_signal = dict(zip(residuals, ("f_elevator", "f_q")))
    switches = {"f_elevator": scenarios["faults"].elevator_fault.times,
                "f_q": scenarios["faults"].q_sensor_fault.times}
    transient = limits["residual_transient_s"]
    # The linear work first, the nonlinear run last: one flown in a background process
    # (``nonlinear`` a function) gets the most time to finish.
    # Both filter variants side by side: the 4-state design sees the actuator and sensor
    # dynamics as a model mismatch, which leaks pilot commands into its residuals.
    variants, variant_runs = {}, {}
    for name, detection in filters.items():
        loop = loop_components(plant, controller, detection)
        variant_system = system if name == main else closed_loop(loop)
        pilot_only = simulate_linear(loop, scenarios["doublet"], variant_system)
        faulty = variant_runs[name] = simulate_linear(loop, scenarios["faults"], variant_system)
        variants[name] = {"order": int(detection.residual_generator.nstates), "checked": name in checked,
                          **{f"command_leakage_{r}_peak": _peak(pilot_only[r]) for r in residuals},
                          **_residual_errors(faulty, residuals, fault_signal, switches, transient)}
        if noise_model is not None:
            variants[name]["noise_std_lowpassed"] = closed_loop_residual_noise(variant_system, residuals,
                                                                                noise_model)
    # The decision logic's uncertainty bound needs a filter that decouples the command
    # exactly (fdi.guaranteed): the main filter, unless that is the paper's 4-state one.
    fdi_variant = "augmented" if main == "four_state" and "augmented" in filters else main
    fdi_record, fdi_figures = fdi_statistics(plant, loop_components(plant, controller, filters[fdi_variant]),
                                             scenarios, noise, preset["fdi"], out_dir)
    # altitude held at the trim's, as in the linear model (the paper's 4-state airframe):
    # the check measures the nonlinearity, not that modelling assumption (docs/VALIDATION.md)
    if nonlinear is None:
        nonlinear = simulate_nonlinear(components, scenarios["faults"], plant.trim_point, hold_altitude=True)
    else:
        nonlinear = nonlinear() if callable(nonlinear) else nonlinear
        require_run_like("nonlinear", nonlinear, runs["faults"])
    if keep_runs is not None:
        keep_runs.update(components=components, system=system, scenario=scenarios["faults"],
                         linear=runs["faults"], nonlinear=nonlinear)

    command = scenarios["doublet"].command
    edges = edge_responses(runs["doublet"].t, runs["doublet"]["q"], command.times, command.levels,
                           band=limits["settling_band"])
    metrics = {"doublet": {"edges": [e.to_dict() for e in edges],
                           "settling_time_s": max(e.settling_time for e in edges),
                           "overshoot_percent": max(e.overshoot_percent for e in edges)}}
    for name, run in {**runs, "faults_nonlinear": nonlinear}.items():
        entry = metrics.setdefault(name, {})
        entry["peak_elevator_deflection_deg"] = _peak(run["elevator"])
        entry["peak_elevator_absolute_deg"] = _peak(run["elevator"] + elevator_trim)
        entry["peak_q_deg_s"] = _peak(run["q"])
        if name == "doublet":
            entry.update({f"command_leakage_{r}_peak": _peak(run[r]) for r in residuals})
        else:
            entry.update(_residual_errors(run, residuals, fault_signal, switches, transient))
    deviation = relative_deviation(nonlinear, runs["faults"], ("q", "alpha", "elevator", *residuals))
    metrics["nonlinear_vs_linear"] = {"relative_max_deviation": deviation}
    metrics["filter_variants"] = variants
    metrics["fdi_statistics"] = {"filter_variant": fdi_variant, **fdi_record}

    peak_elevator = max(entry["peak_elevator_absolute_deg"] for entry in metrics.values()
                        if "peak_elevator_absolute_deg" in entry)
    checks = [
        Check("closed_loop_stable", abscissa, 0.0, "<", "1/s",
              "largest real part of the closed-loop poles (airframe, actuator, sensors, controller, filter)"),
        Check("settling_time", metrics["doublet"]["settling_time_s"], limits["settling_limit_s"], "<=", "s",
              f"largest {100 * limits['settling_band']:g} % settling time of q over the doublet edges (paper: 2 s)"),
        Check("elevator_limit", peak_elevator, limits["elevator_limit_deg"], "<=", "deg",
              "largest |elevator deflection| incl. trim over all runs (linear, noisy, nonlinear)"),
    ]
    checks += [Check(f"{r}[{name}]", variants[name][r]["relative_max"], limits["residual_rel_tol"], "<=", "-",
                     f"max |{r} - its fault| / fault amplitude, noise-free fault run, {transient:g} s after each "
                     f"fault switch excluded (Fig. 7), {name} filter" + (" (used in the study)" if name == main else ""))
               for name in filters if name in checked for r in residuals]
    design_noise = getattr(filters[main], "noise", None)
    if noise_model is not None and design_noise is not None:
        measured = variants[main]["noise_std_lowpassed"]
        mismatch = max(abs(m - d) / d for m, d in zip(measured, design_noise.sensor))
        checks.append(Check("residual_noise_closed_loop", mismatch, limits["noise_match_rtol"], "<=", "-",
                            f"max relative difference between the low-passed residual noise std in the closed "
                            f"loop {[round(m, 6) for m in measured]} and the {main} filter's design value "
                            f"{[round(d, 6) for d in design_noise.sensor]} (exact filter: the loop must not "
                            f"change it)"))
    checks.append(Check("nonlinear_vs_linear", max(deviation.values()), limits["nonlinear_rel_tol"], "<=", "-",
                        "max over q, alpha, elevator, residuals of max|nonlinear - linear| / max|linear|, fault run"))
    figures = _figures(plant, runs, nonlinear, residuals, fault_signal, scenarios["faults"].dt, out_dir,
                       {name: run for name, run in variant_runs.items() if name != main}, main)
    figures.update(fdi_figures)
    return metrics, {"states": int(system.nstates), "spectral_abscissa": abscissa}, checks, figures


def _figures(plant, runs, nonlinear, residuals, fault_signal, dt, out_dir, other_filters, main) -> dict:
    faults = runs["faults"]
    t = faults.t
    ideal = simulate_lti(plant.weights["T_id"], dt, faults["r"][:, None], np.zeros((len(t), 0)), (0,), ())[:, 0]
    fig5 = figs.plot_time_histories(t, [
        ("q (deg/s)", "pitch rate", [(faults["r"], "k--", "command r"), (ideal, "k:", "ideal T_id r"),
                                     (faults["q"], "-", "q, linear"), (nonlinear["q"], "--", "q, nonlinear F-16")]),
        ("an (g)", "normal acceleration", [(faults["an"], "-", "linear"), (nonlinear["an"], "--", "nonlinear")]),
    ], out_dir / "fig5_pitch_rate.png", title="Fig. 5: 1 deg/s doublet command in pitch rate, with both faults")
    fig6 = figs.plot_time_histories(t, [
        ("elevator (deg)", "deflection from trim (actuator output incl. fault)",
         [(faults["elevator"], "-", "linear"), (nonlinear["elevator"], "--", "nonlinear"),
          (faults["u"], ":", "command u")]),
    ], out_dir / "fig6_elevator.png", title="Fig. 6: elevator deflection")
    noisy = runs.get("faults_noise")
    panels = []
    for residual in residuals:
        traces = [] if noisy is None else [(noisy[residual], {"color": "0.78", "linewidth": 0.5},
                                            "with sensor noise (W_n)")]
        traces += [(faults[fault_signal[residual]], "k--", f"fault {fault_signal[residual]}"),
                   (faults[residual], "C0-", f"noise free, {main} filter")]
        traces += [(run[residual], f"C{k + 1}-", f"noise free, {name} filter")
                   for k, (name, run) in enumerate(other_filters.items())]
        panels.append((residual, residual.replace("_", " "), traces))
    fig7 = figs.plot_time_histories(t, panels, out_dir / "fig7_residuals.png",
                                    title="Fig. 7: 1 deg elevator step fault, 0.2 deg/s q-sensor doublet")
    return {"fig5": (fig5, "Fig. 5: pitch-rate doublet response with the elevator and q-sensor faults"),
            "fig6": (fig6, "Fig. 6: elevator deflection"),
            "fig7": (fig7, "Fig. 7: residuals under the elevator and q-sensor faults")}
