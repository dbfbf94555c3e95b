"""Which nonlinear terms of the F-16 make a closed-loop signal depart from the linear loop.

Along a nonlinear run (state x(t) = [VT, alpha, theta, q], surface deflection delta(t),
power held at trim) the nonlinear model is *exactly* the linear one plus a known input:

    x' = A dx + B d_delta + e_x(t),        an = an_0 + C_an dx + D_an d_delta + e_an(t),

with the model error e_x = f(x, delta) − f(x_0, delta_0) − A dx − B d_delta (one entry per
state equation; theta' = q is exact) and e_an the same remainder of the normal
acceleration (the alpha and q outputs are linear).  Injecting e(t) into the *linear*
closed loop (airframe, actuator, sensors, controller, filter) therefore reproduces the
nonlinear run: this superposition is the verification (its mismatch is measured, and
above ``superposition_rtol`` of the departure it raises ``VerificationError``).  Split e
into physical terms and run each alone through the linear loop: the parts add up to the
observed departure of every signal, so each term's share is a number, not a guess.

The terms (aircraft.dynamics; Stevens & Lewis's body-axis equations with beta = p = r = 0):

* ``gravity``: the weight's components along the flight path, VT' ∋ −g sin(theta − alpha)
  and alpha' ∋ g cos(theta − alpha)/VT; their remainder is second order in the flight-path
  angle (1 − cos gamma), computed from the analytic Jacobian;
* ``aerodynamics``: everything else: dynamic pressure ∝ VT², the coefficient tables
  CX, CZ, CM (alpha, elevator, q cbar/2VT), thrust, and the an output −qbar S CZ/(m g)
  (the total remainder minus the gravity one).

Each (term, channel) pair is also reported by itself, channel = the state equation
(VT', alpha', theta', q') or the an output it enters.

:func:`elevator_fault_rejection` gives the linear loop's gain from an elevator offset at
the actuator output (the fault) to q and theta at low frequencies and the loop's slowest
pole: how far the controller lets the flight path drift, which sets the size of the
second-order terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from robustfdi.errors import InputError, VerificationError
from robustfdi.sim.closed_loop import EXOGENOUS, controller_side, simulate_lti
from robustfdi.sim.interconnection import connect

#: The inputs by which the model error enters the linear loop: the four state equations
#: (units of VT' ft/s², alpha' rad/s, theta' rad/s, q' rad/s²) and the an output (g).
CHANNELS = ("VT'", "alpha'", "theta'", "q'", "an")
TERMS = ("gravity", "aerodynamics")
_ERROR_INPUTS = tuple(f"model_error_{k}" for k in range(len(CHANNELS)))
_LOOP_OUTPUTS = ("q", "alpha", "an", "elevator", "theta", "VT")


@dataclass(frozen=True)
class ModelErrorDecomposition:
    """The departure of each signal split by nonlinear term.

    For every signal s: ``observed_peak[s]`` = max|NL − lin| and ``peak_time_s[s]`` where
    it occurs; ``term_peak[s][term]`` = max|part| of each term alone and
    ``term_at_peak[s][term]`` its value at ``peak_time_s[s]`` (these add up to the
    observed departure there); ``channel_at_peak[s]["term, channel"]`` the finer split;
    ``linear_peak[s]`` = max|lin| (the check's scale) and ``superposition_mismatch[s]`` =
    max|lin + sum of parts − NL| / max|lin|.
    ``max_error`` is max|e| per term and channel (state-derivative units, an in g).
    ``series[s][term]`` holds the parts' time histories at the run's samples ``t`` (for
    figures; not in :meth:`to_dict`).
    """

    signals: tuple
    observed_peak: dict
    linear_peak: dict
    peak_time_s: dict
    term_peak: dict
    term_at_peak: dict
    channel_at_peak: dict
    superposition_mismatch: dict
    max_error: dict
    t: np.ndarray = field(default=None, repr=False, compare=False)
    series: dict = field(default=None, repr=False, compare=False)

    def dominant_term(self, signal: str) -> str:
        """The term with the largest share of ``signal``'s departure at its peak."""
        shares = self.term_at_peak[signal]
        return max(shares, key=lambda term: abs(shares[term]))

    def to_dict(self) -> dict:
        return {"signals": list(self.signals), "terms": list(TERMS), "channels": list(CHANNELS),
                "observed_peak": dict(self.observed_peak), "linear_peak": dict(self.linear_peak),
                "peak_time_s": dict(self.peak_time_s),
                "term_peak": {s: dict(v) for s, v in self.term_peak.items()},
                "term_at_peak": {s: dict(v) for s, v in self.term_at_peak.items()},
                "channel_at_peak": {s: dict(v) for s, v in self.channel_at_peak.items()},
                "superposition_mismatch": dict(self.superposition_mismatch),
                "max_error": {term: dict(zip(CHANNELS, map(float, v))) for term, v in self.max_error.items()}}


def _elevator_columns(airframe):
    labels = list(getattr(airframe, "input_labels", []))
    k = labels.index("elevator") if "elevator" in labels else 0
    return np.asarray(airframe.B, dtype=float)[:, k], np.asarray(airframe.D, dtype=float)[:, k]


def loop_with_model_error(components) -> ct.StateSpace:
    """The linear closed loop of ``components`` (``sim.LoopComponents``, airframe states
    VT, alpha, theta, q) with the model-error inputs: :data:`robustfdi.sim.closed_loop.EXOGENOUS`
    then one input per :data:`CHANNELS` entry; outputs q, alpha, an, elevator, theta (rad),
    VT (ft/s), then the residuals."""
    af = components.airframe
    A, C = np.asarray(af.A, dtype=float), np.asarray(af.C, dtype=float)
    if A.shape != (4, 4) or C.shape[0] != 3:
        raise InputError(f"the model-error loop needs the 4-state pitch-axis airframe (VT, alpha, theta, q) with "
                         f"outputs alpha, q, an; got {A.shape[0]} states, {C.shape[0]} outputs")
    b, d = _elevator_columns(af)
    B = np.column_stack([b, np.eye(4), np.zeros(4)])
    D = np.column_stack([d, np.zeros((3, 4)), [0.0, 0.0, 1.0]])
    C_ext = np.vstack([C, np.eye(4)[[2, 0]]])
    D_ext = np.vstack([D, np.zeros((2, 6))])
    airframe = ct.ss(A, B, C_ext, D_ext, inputs=["elevator", *_ERROR_INPUTS],
                     outputs=["alpha", "q", "an", "theta", "VT"], name="airframe_with_error")
    actuator = components.actuator
    systems = [controller_side(components),
               ct.ss(actuator.A, actuator.B, actuator.C, actuator.D, inputs=["u"], outputs=["delta_act"],
                     name="actuator"),
               ct.summing_junction(["delta_act", "f_elevator"], "elevator", name="sum_elevator"),
               airframe]
    inputs = [*EXOGENOUS, *_ERROR_INPUTS]
    outputs = [*_LOOP_OUTPUTS, *components.residual_signals]
    return connect(systems, inputs, outputs, name="loop_with_model_error")


def _gravity(g, vt, alpha, theta):
    """(VT', alpha') of the weight: −g sin(gamma), g cos(gamma)/VT, gamma = theta − alpha."""
    gamma = theta - alpha
    return np.array([-g * np.sin(gamma), g * np.cos(gamma) / vt])


def _gravity_jacobian(g, vt, alpha, theta):
    """d(VT', alpha')/d(VT, alpha, theta) of :func:`_gravity` (analytic)."""
    gamma = theta - alpha
    c, s = math.cos(gamma), math.sin(gamma)
    return np.array([[0.0, g * c, -g * c], [-g * c / vt ** 2, g * s / vt, -g * s / vt]])


def model_errors(trim_point, airframe, states, elevator_deg) -> dict:
    """The model error e(t) of every term along a nonlinear run: ``{term: (nt, 5) array}``,
    columns :data:`CHANNELS`.  ``states`` (nt x 5: VT, alpha, theta, q, power) and
    ``elevator_deg`` (absolute surface deflection incl. fault) from ``aircraft.simulate``;
    ``airframe`` the linear model the loop uses (its A, B, C, D about ``trim_point``)."""
    from robustfdi.aircraft.data import f16_data
    from robustfdi.aircraft.dynamics import derivatives_and_an

    data = f16_data()
    tp = trim_point
    A, C = np.asarray(airframe.A, dtype=float), np.asarray(airframe.C, dtype=float)
    b, d = _elevator_columns(airframe)
    states = np.asarray(states, dtype=float)
    elevator_deg = np.asarray(elevator_deg, dtype=float)

    def model(x, power, delta):
        values = derivatives_and_an(data, x[0], x[1], x[2], x[3], power, tp.throttle, delta, tp.altitude_ft, tp.xcg)
        return np.array(values[:4]), values[5]

    x0 = np.asarray(tp.state[:4], dtype=float)
    f0, an0 = model(x0, tp.power, tp.elevator_deg)
    g = data.gravity
    grav0, jacobian = _gravity(g, *x0[:3]), _gravity_jacobian(g, *x0[:3])
    total = np.zeros((len(states), len(CHANNELS)))
    gravity = np.zeros_like(total)
    for k, (row, delta) in enumerate(zip(states, elevator_deg)):
        x = row[:4]
        dx, dd = x - x0, delta - tp.elevator_deg
        f, an = model(x, row[4], delta)
        total[k, :4] = f - f0 - A @ dx - b * dd
        total[k, 4] = an - an0 - C[2] @ dx - d[2] * dd
        gravity[k, :2] = _gravity(g, *x[:3]) - grav0 - jacobian @ dx[:3]
    return {"gravity": gravity, "aerodynamics": total - gravity}


def _loop_response(system, scenario, t, error):
    """Signals of ``system`` (:func:`loop_with_model_error`) for the scenario's command and
    faults (zero-order hold) and the model error (first-order hold between the samples)."""
    deterministic = scenario.deterministic_inputs(t)
    n_exo = len(EXOGENOUS)
    return simulate_lti(system, scenario.dt, deterministic, error, (0, 1, 2),
                        tuple(range(n_exo, n_exo + len(CHANNELS))))


def decompose(components, scenario, trim_point, nonlinear, simulation, *, signals=None,
              superposition_rtol: float = 1e-3) -> ModelErrorDecomposition:
    """Split the departure of each of ``signals`` (default q, alpha, elevator, the
    residuals) of the nonlinear run ``nonlinear`` (``sim.Run``; ``simulation`` its
    ``aircraft.SimulationResult``, for the states) from the linear loop by nonlinear term.

    ``scenario`` must be the noise-free scenario of the run.  ``superposition_rtol``: the
    linear loop with the whole model error injected must reproduce every signal of the
    nonlinear run within this fraction of the signal's linear peak max|lin| (the scale of
    the ``nonlinear_vs_linear`` check, whose limit is 0.1), else VerificationError.
    Measured on the paper's fault run: 2.3e-5 (residual_q_sensor) to 1.5e-4 (q); the largest
    misses sit at the samples just after the elevator fault's step, which the nonlinear
    integrator (``aircraft.simulate``, LSODA) steps over without stopping (4e-4 deg/s).
    """
    if scenario.noise is not None:
        raise InputError(f"scenario {scenario.name!r} has sensor noise: the decomposition needs a noise-free run")
    signals = tuple(signals or ("q", "alpha", "elevator", *components.residual_signals))
    system = loop_with_model_error(components)
    names = list(system.output_labels)
    t = nonlinear.t
    errors = model_errors(trim_point, components.airframe, simulation.states, simulation.elevator_deg)
    none = np.zeros((len(t), len(CHANNELS)))
    rows = [names.index(s) for s in signals]
    linear = _loop_response(system, scenario, t, none)[:, rows]
    whole = _loop_response(system, scenario, t, sum(errors.values()))[:, rows]
    parts = {}
    for term, error in errors.items():
        for k, channel in enumerate(CHANNELS):
            if np.any(error[:, k]):
                only = np.zeros_like(error)
                only[:, k] = error[:, k]
                parts[(term, channel)] = _loop_response(system, scenario, t, only)[:, rows] - linear
    observed, peak_time, term_peak, term_at_peak, channel_at_peak, mismatch, series = {}, {}, {}, {}, {}, {}, {}
    linear_peak = {}
    for i, s in enumerate(signals):
        departure = nonlinear[s] - linear[:, i]
        k = int(np.argmax(np.abs(departure)))
        observed[s], peak_time[s] = float(np.abs(departure[k])), float(t[k])
        linear_peak[s] = float(np.max(np.abs(linear[:, i])))
        mismatch[s] = float(np.max(np.abs(whole[:, i] - nonlinear[s])) / max(linear_peak[s], 1e-300))
        by_term = {term: sum((p[:, i] for (tm, _), p in parts.items() if tm == term), np.zeros(len(t)))
                   for term in TERMS}
        series[s] = {"observed": departure, **by_term}
        term_peak[s] = {term: float(np.max(np.abs(v))) for term, v in by_term.items()}
        term_at_peak[s] = {term: float(v[k]) for term, v in by_term.items()}
        channel_at_peak[s] = {f"{term}, {channel}": float(p[k, i]) for (term, channel), p in parts.items()}
        if mismatch[s] > superposition_rtol:
            raise VerificationError(f"the linear loop with the model error injected misses the nonlinear {s} by "
                                    f"{mismatch[s]:.3g} of its linear peak (> superposition_rtol {superposition_rtol:g})")
    max_error = {term: np.max(np.abs(error), axis=0) for term, error in errors.items()}
    return ModelErrorDecomposition(signals, observed, linear_peak, peak_time, term_peak, term_at_peak, channel_at_peak,
                                   mismatch, max_error, t, series)


def elevator_fault_rejection(components, frequencies=(0.01, 0.03, 0.1)) -> dict:
    """|f_elevator -> q| (deg/s per deg) and |f_elevator -> theta| (deg per deg) of the
    linear closed loop at ``frequencies`` (rad/s), and its slowest pole (1/s)."""
    system = loop_with_model_error(components)
    A, B = np.asarray(system.A, dtype=float), np.asarray(system.B, dtype=float)
    C, D = np.asarray(system.C, dtype=float), np.asarray(system.D, dtype=float)
    j = list(system.input_labels).index("f_elevator")
    outputs = list(system.output_labels)
    q, theta = outputs.index("q"), outputs.index("theta")
    identity = np.eye(A.shape[0])
    gains = [C @ np.linalg.solve(1j * w * identity - A, B[:, j]) + D[:, j] for w in frequencies]
    poles = np.linalg.eigvals(A)
    slowest = poles[np.argmin(np.abs(poles.real))]
    return {"frequencies_rad_s": [float(w) for w in frequencies],
            "q_deg_s_per_deg": [float(abs(g[q])) for g in gains],
            "theta_deg_per_deg": [float(math.degrees(abs(g[theta]))) for g in gains],
            "slowest_pole": [float(slowest.real), float(abs(slowest.imag))]}


def residual_static_rows(components) -> dict:
    """Static gain of every residual from the measurements y_alpha (deg), y_q (deg/s),
    y_an (g): the row the residual applies to a slow measurement offset."""
    R = components.residual_generator
    A, B = np.asarray(R.A, dtype=float), np.asarray(R.B, dtype=float)
    C, D = np.asarray(R.C, dtype=float), np.asarray(R.D, dtype=float)
    static = (C @ np.linalg.solve(-A, B) + D) if A.size else D
    return {name: [float(v) for v in static[i, 1:]] for i, name in enumerate(components.residual_signals)}
