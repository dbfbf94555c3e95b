"""Why the nonlinear F-16 departs from the linear loop: the study's diagnosis of the
``nonlinear_vs_linear`` check (docs/VALIDATION.md).

The check compares, on the noise-free fault run, each signal's max|nonlinear − linear|
with its linear peak.  A departure has few possible causes, and each leaves its own mark:

* the actuator's **rate or position limit** (the nonlinear actuator has them, the linear
  one not) can act only where the commanded rate 25 (u − δ) exceeds 60 deg/s or |δ|
  exceeds 25 deg: both are read off the nonlinear run itself (the rate as the larger of
  the actuator law at the samples and the deflection's slope between them);
* **sensor noise** cannot: the check's run is noise free by construction;
* the **altitude** is held at the trim's in the check's run, as in the linear model
  (the paper's 4-state airframe); the altitude the motion would lose is integrated here
  from the run, h' = VT sin(θ − α), and reported (a sea-level trim that loses more than
  the engine tables' 100 ft margin cannot be simulated with the altitude free);
* the **nonlinear aerodynamics and kinematics** (dynamic pressure ∝ VT², sin θ,
  table interpolation) give a departure that is second order in the motion: with every
  exogenous amplitude (command, both faults) scaled by ``s`` the relative departure
  scales by ``s`` (exponent 1), while a mismatch of the linear model itself (a wrong
  linearization, a missing state) would not scale (exponent 0).

:func:`diagnose` runs the loop (linear and nonlinear) at amplitude scale ``s``
(default 0.5), takes the full-amplitude pair from the caller (the study's check made it)
or runs it, measures the
limits' activity, the scaling exponent of each signal's relative departure and the
flight-path excursion (VT, θ) that drives it, splits every signal's departure by
nonlinear term (gravity, aerodynamics; :mod:`robustfdi.study.model_error`, verified by
superposition through the linear loop), reports how strongly the loop rejects an
elevator offset at low frequency (the drift's size) and the residuals' static rows (what
a residual reads a slow measurement offset as), and draws the evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from robustfdi.errors import InputError, VerificationError
from robustfdi.sim.closed_loop import closed_loop, simulate_linear, simulate_nonlinear
from robustfdi.sim.scenarios import PiecewiseConstant
from robustfdi.study import figures as figs
from robustfdi.study.model_error import (ModelErrorDecomposition, decompose, elevator_fault_rejection,
                                         residual_static_rows)


@dataclass(frozen=True)
class NonlinearDeviation:
    """The diagnosis of one nonlinear-vs-linear comparison.

    ``relative_deviation[signal]`` is max|NL − lin| / max|lin| at full amplitude and
    ``relative_deviation_scaled`` the same at amplitude ``scale``; ``exponent[signal]``
    is log(full / scaled) / log(1 / scale) (≈ 1: second-order nonlinearity, ≈ 0: a
    linear-model mismatch).  ``max_actuator_rate_deg_s`` / ``rate_limit_deg_s`` and
    ``max_elevator_abs_deg`` / ``position_limit_deg`` say whether the limits ever acted;
    ``max_speed_change_ft_s``, ``max_pitch_change_deg`` the nonlinear run's largest
    excursions of VT and θ from trim, ``min_altitude_change_ft`` the lowest altitude
    relative to trim that its flight path implies (altitude held in the run itself);
    ``noise_free`` that the run had no sensor noise;
    ``decomposition`` the departure of every signal split by nonlinear term
    (:class:`robustfdi.study.model_error.ModelErrorDecomposition`), or None where the
    split fails its superposition check (it covers the airframe's terms only, not e.g. an
    acting actuator limit): ``cause`` then says by how much it missed;
    ``elevator_fault_rejection`` the loop's low-frequency gains from an elevator offset to
    q and θ and its slowest pole; ``residual_static_rows`` each residual's static gain from
    y_alpha, y_q, y_an; ``cause`` the conclusion in words.
    """

    scale: float
    relative_deviation: dict
    relative_deviation_scaled: dict
    exponent: dict
    max_actuator_rate_deg_s: float
    rate_limit_deg_s: float
    max_elevator_abs_deg: float
    position_limit_deg: float
    max_speed_change_ft_s: float
    max_pitch_change_deg: float
    min_altitude_change_ft: float
    noise_free: bool
    decomposition: ModelErrorDecomposition | None
    elevator_fault_rejection: dict
    residual_static_rows: dict
    cause: str

    def to_dict(self) -> dict:
        return {"scale": self.scale, "relative_deviation": dict(self.relative_deviation),
                "relative_deviation_scaled": dict(self.relative_deviation_scaled),
                "exponent": dict(self.exponent), "max_actuator_rate_deg_s": self.max_actuator_rate_deg_s,
                "rate_limit_deg_s": self.rate_limit_deg_s, "max_elevator_abs_deg": self.max_elevator_abs_deg,
                "position_limit_deg": self.position_limit_deg, "max_speed_change_ft_s": self.max_speed_change_ft_s,
                "max_pitch_change_deg": self.max_pitch_change_deg,
                "min_altitude_change_ft": self.min_altitude_change_ft, "noise_free": self.noise_free,
                "decomposition": None if self.decomposition is None else self.decomposition.to_dict(),
                "elevator_fault_rejection": dict(self.elevator_fault_rejection),
                "residual_static_rows": dict(self.residual_static_rows), "cause": self.cause}


#: The amplitude factor of the diagnosis's second pair of runs (``diagnose(scale=...)``).
DIAGNOSIS_SCALE = 0.5


def _scaled(signal: PiecewiseConstant, scale: float) -> PiecewiseConstant:
    return PiecewiseConstant(signal.times, tuple(scale * level for level in signal.levels))


def scaled_scenario(scenario, scale: float = DIAGNOSIS_SCALE):
    """``scenario`` with every exogenous amplitude (command, both faults) times ``scale``:
    the scenario of the diagnosis's second pair of runs."""
    return replace(scenario, command=_scaled(scenario.command, scale),
                   elevator_fault=_scaled(scenario.elevator_fault, scale),
                   q_sensor_fault=_scaled(scenario.q_sensor_fault, scale))


def _require_run(label, run, scenario):
    if run.scenario != scenario.name or len(run.t) != len(scenario.time):
        raise InputError(f"{label}: a run of scenario {run.scenario!r} with {len(run.t)} samples, expected "
                         f"{scenario.name!r} with {len(scenario.time)}")


def require_run_like(label, run, reference):
    """A run made elsewhere (e.g. by the background worker, :mod:`robustfdi.study.nonlinear_runs`)
    must be one of ``reference``'s scenario: the same scenario name, samples, command and
    faults (``r``, ``f_elevator``, ``f_q`` equal to the bit); else InputError."""
    if run.scenario != reference.scenario or not np.array_equal(run.t, reference.t) or not all(
            np.array_equal(run[s], reference[s]) for s in ("r", "f_elevator", "f_q")):
        raise InputError(f"{label}: a run of scenario {run.scenario!r} with {len(run.t)} samples, expected one of "
                         f"{reference.scenario!r} with {len(reference.t)} (same samples, command and faults)")


def relative_deviation(nonlinear, linear, signals) -> dict:
    """max|nonlinear − linear| / max|linear| of each of ``signals`` (two ``sim.Run`` of one
    scenario): the measure of the study's ``nonlinear_vs_linear`` check."""
    return {s: float(np.max(np.abs(nonlinear[s] - linear[s])) / max(float(np.max(np.abs(linear[s]))), 1e-300))
            for s in signals}


def flight_path_excursion(simulation, trim_point) -> dict:
    """The largest |VT − VT0| (ft/s) and |θ − θ0| (deg) of a nonlinear run
    (``aircraft.SimulationResult``) and the lowest altitude relative to trim (ft) its flight
    path implies, h' = VT sin(θ − α) integrated by the trapezoidal rule on its samples
    (the altitude may be held in the run itself); ``altitude_ft`` the whole history."""
    states = np.asarray(simulation.states)
    t = np.asarray(simulation.t)
    climb = states[:, 0] * np.sin(states[:, 2] - states[:, 1])
    altitude = np.concatenate([[0.0], np.cumsum(0.5 * (climb[1:] + climb[:-1]) * np.diff(t))])
    return {"max_speed_change_ft_s": float(np.max(np.abs(states[:, 0] - trim_point.state[0]))),
            "max_pitch_change_deg": float(np.degrees(np.max(np.abs(states[:, 2] - trim_point.state[2])))),
            "min_altitude_change_ft": float(altitude.min()), "altitude_ft": altitude}


def diagnose(components, scenario, trim_point, *, scale: float = DIAGNOSIS_SCALE, exponent_tol: float = 0.25,
             superposition_rtol: float = 1e-3, path=None, linear=None, nonlinear=None,
             system=None, nonlinear_scaled=None) -> tuple[NonlinearDeviation, object]:
    """Diagnose the nonlinear-vs-linear departure of ``scenario`` (noise free) for the loop
    ``components`` (``sim.LoopComponents``) at ``trim_point``.

    ``linear`` and ``nonlinear``: the full-amplitude runs of this loop and scenario if
    already made (``sim.simulate_linear`` and ``sim.simulate_nonlinear`` with the
    altitude held, as the study's check runs them); the nonlinear one must carry its
    ``simulation`` (the states).  Given, they are used as they are, and only the
    ``scale`` pair is simulated; None: both are simulated here.  ``system``: the loop's
    ``sim.closed_loop(components)`` if already built.  ``nonlinear_scaled``: the nonlinear
    run of :func:`scaled_scenario` ``(scenario, scale)`` (altitude held) if already made,
    or a function returning it (e.g. a run made in a background process meanwhile).

    ``scale`` in (0, 1): the amplitude factor of the second pair of runs.
    ``exponent_tol``: a signal's departure counts as second order when its exponent is
    within this of 1 (and as a linear-model mismatch when within it of 0).
    ``superposition_rtol``: the term decomposition's verification
    (:func:`robustfdi.study.model_error.decompose`).  ``path``:
    where to write the figure (None: no figure).  Returns (diagnosis, figure path or None).
    """
    from robustfdi.aircraft.simulate import (ACTUATOR_BANDWIDTH_RAD_S, ELEVATOR_LIMIT_DEG,
                                             ELEVATOR_RATE_LIMIT_DEG_S)

    if not 0.0 < scale < 1.0:
        raise InputError(f"scale must be in (0, 1), got {scale!r}")
    if scenario.noise is not None:
        raise InputError(f"scenario {scenario.name!r} has sensor noise: the diagnosis needs a noise-free run")
    signals = ("q", "alpha", "elevator", *components.residual_signals)
    small = scaled_scenario(scenario, scale)
    system = closed_loop(components) if system is None else system
    linear = simulate_linear(components, scenario, system) if linear is None else linear
    if nonlinear is None:
        nonlinear = simulate_nonlinear(components, scenario, trim_point, hold_altitude=True)
    _require_run("linear", linear, scenario)
    _require_run("nonlinear", nonlinear, scenario)
    simulation = nonlinear.simulation
    if simulation is None or not simulation.solver.get("hold_altitude", False):
        raise InputError("nonlinear: expected a run of sim.simulate_nonlinear with hold_altitude=True (its "
                         "simulation with the states), got "
                         + ("no simulation" if simulation is None else "a run with the altitude free"))
    states = np.asarray(simulation.states)
    full = relative_deviation(nonlinear, linear, signals)
    deflection = nonlinear["elevator"] - nonlinear["f_elevator"]
    # the actuator law at the samples, and the mean slope between them (the controller's
    # fast modes can peak between samples)
    rate = float(max(np.max(np.abs(ACTUATOR_BANDWIDTH_RAD_S * (nonlinear["u"] - deflection))),
                     np.max(np.abs(np.diff(deflection) / np.diff(nonlinear.t)))))
    position = float(np.max(np.abs(nonlinear["elevator"] + trim_point.elevator_deg)))
    excursion = flight_path_excursion(simulation, trim_point)
    speed, pitch = excursion["max_speed_change_ft_s"], excursion["max_pitch_change_deg"]
    altitude = excursion["altitude_ft"]
    worst = max(full, key=full.get)
    try:
        decomposition = decompose(components, scenario, trim_point, nonlinear, simulation, signals=signals,
                                  superposition_rtol=superposition_rtol)
    except VerificationError as failure:
        decomposition, split_failure = None, str(failure)
    rejection = elevator_fault_rejection(components)
    # the scaled pair last: a nonlinear run flown in a background process (``nonlinear_scaled``
    # a function) gets the most time to finish
    linear_small = simulate_linear(components, small, system)
    if nonlinear_scaled is None:
        nonlinear_small = simulate_nonlinear(components, small, trim_point, hold_altitude=True)
    else:
        nonlinear_small = nonlinear_scaled() if callable(nonlinear_scaled) else nonlinear_scaled
        require_run_like("nonlinear_scaled", nonlinear_small, linear_small)
    reduced = relative_deviation(nonlinear_small, linear_small, signals)
    exponent = {s: float(math.log(full[s] / reduced[s]) / math.log(1.0 / scale))
                if full[s] > 0 and reduced[s] > 0 else float("nan") for s in signals}
    limits_idle = rate < ELEVATOR_RATE_LIMIT_DEG_S and position < ELEVATOR_LIMIT_DEG
    second_order = limits_idle and abs(exponent[worst] - 1.0) <= exponent_tol
    if second_order:
        if decomposition is None:
            split = f"its split by nonlinear term is not verified ({split_failure})"
        else:
            split = ("at its peak it is " + ", ".join(f"{term} {value:+.3g}" for term, value
                                                      in decomposition.term_at_peak[worst].items())
                     + f" (of {decomposition.observed_peak[worst]:.3g}, by superposition through the linear loop)")
        cause = (f"nonlinear flight dynamics: the largest departure ({worst}, {full[worst]:.3g}) is second order in "
                 f"the amplitude (exponent {exponent[worst]:.2f}); {split}; the "
                 f"motion reaches VT {speed:.1f} ft/s and theta {pitch:.1f} deg from trim (altitude "
                 f"{float(altitude.min()):+.0f} ft): the loop passes an elevator offset to q with "
                 f"{rejection['q_deg_s_per_deg'][-1]:.3g} deg/s per deg at {rejection['frequencies_rad_s'][-1]:g} "
                 f"rad/s; the actuator limits never act (rate {rate:.3g} of "
                 f"{ELEVATOR_RATE_LIMIT_DEG_S:g} deg/s, |elevator| {position:.3g} of {ELEVATOR_LIMIT_DEG:g} deg) "
                 "and the run is noise free")
    elif limits_idle and abs(exponent[worst]) <= exponent_tol:
        cause = (f"a mismatch of the linear model: the largest departure ({worst}, {full[worst]:.3g}) does not "
                 f"shrink with the amplitude (exponent {exponent[worst]:.2f}); the actuator limits never act")
    elif not limits_idle:
        cause = (f"the actuator limits act (rate {rate:.3g} of {ELEVATOR_RATE_LIMIT_DEG_S:g} deg/s, |elevator| "
                 f"{position:.3g} of {ELEVATOR_LIMIT_DEG:g} deg)")
    else:
        cause = f"undetermined: exponent {exponent[worst]:.2f} of the largest departure ({worst}) is neither 0 nor 1"
    if decomposition is None and not second_order:
        cause += f"; the split by nonlinear term is not verified ({split_failure})"
    diagnosis = NonlinearDeviation(scale, full, reduced, exponent, rate, ELEVATOR_RATE_LIMIT_DEG_S, position,
                                   ELEVATOR_LIMIT_DEG, speed, pitch, float(altitude.min()), True, decomposition,
                                   rejection, residual_static_rows(components), cause)
    figure = None if path is None else _figure(linear, nonlinear, linear_small, nonlinear_small, states, altitude,
                                               trim_point, worst, diagnosis, path)
    return diagnosis, figure


def _figure(linear, nonlinear, linear_small, nonlinear_small, states, altitude, trim_point, worst, diagnosis, path):
    t = linear.t
    s = diagnosis.scale
    figure, axes = figs.new_figure(4, 1, height=2.6, margins=figs.SINGLE_COLUMN_MARGINS)
    ax = axes[0, 0]
    ax.plot(t, linear[worst], label=f"{worst}, linear")
    ax.plot(t, nonlinear[worst], "--", label=f"{worst}, nonlinear F-16")
    ax.set_ylabel(worst.replace("_", " "))
    ax.set_title(f"largest departure: {worst}, {diagnosis.relative_deviation[worst]:.2f} of its linear peak")
    ax = axes[1, 0]
    ax.plot(t, nonlinear[worst] - linear[worst], label="NL − linear, full amplitude")
    ax.plot(t, (nonlinear_small[worst] - linear_small[worst]) / s**2, "--",
            label=f"NL − linear at amplitude x{s:g}, divided by {s:g}²")
    ax.set_ylabel("departure")
    ax.set_title(f"scaling with the amplitude: exponent {diagnosis.exponent[worst]:.2f} (1 = quadratic)")
    ax = axes[2, 0]
    ax.plot(t, states[:, 0] - trim_point.state[0], label="VT − VT0 (ft/s)")
    ax.plot(t, np.degrees(states[:, 2] - trim_point.state[2]), label="θ − θ0 (deg)")
    ax.plot(t, altitude / 10.0, label="altitude change / 10 (ft), implied")
    ax.set_ylabel("nonlinear excursion")
    ax.set_title(f"nonlinear excursion; rate {diagnosis.max_actuator_rate_deg_s:.3g} of "
                 f"{diagnosis.rate_limit_deg_s:g} deg/s, |elevator| {diagnosis.max_elevator_abs_deg:.3g} deg")
    ax = axes[3, 0]
    ax.plot(t, nonlinear[worst] - linear[worst], "k-", linewidth=2, label="NL − linear (observed)")
    if diagnosis.decomposition is not None:
        for term, values in diagnosis.decomposition.series[worst].items():
            if term != "observed":
                ax.plot(t, values, "--", label=f"{term} term alone (linear loop)")
    ax.set_ylabel("departure")
    ax.set_xlabel("time (s)")
    ax.set_title(f"{worst}: split by nonlinear term " + ("(the parts add up)" if diagnosis.decomposition is not None
                                                        else "not verified (see the cause)"))
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return figs.save_figure(figure, path)
