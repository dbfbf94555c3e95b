"""Closed-loop runs of airframe + actuator + sensors + controller + detection filter.

The loop (paper section 5, Figs. 5-7), all signals deviations from trim::

    u      = K [r; y_alpha; y_q; y_an]                  controller, u = K y (eq. 13 sign)
    delta  = G_act u + f_elevator                       fault added at the actuator output
    [alpha, q, an] = G_airframe delta
    y_alpha = S_alpha alpha + n_alpha
    y_q     = S_q q + n_q + f_q                         fault added to the q measurement
    y_an    = S_an an + n_an
    residuals = R [u; y_alpha; y_q; y_an]               detection filter (inputs: plant
                                                        inputs then plant outputs)

:func:`controller_side` is everything the flight computer holds (sensor models, sums,
K, R) as one ``control.StateSpace``; :func:`closed_loop` closes it around the actuator
and the linear airframe.  :func:`simulate_linear` integrates the closed loop exactly on
the scenario grid with :func:`robustfdi.sim.lti.simulate_batch` (zero-order hold for
the piecewise-constant command and faults, first-order hold for the piecewise-linear
noise).
:func:`simulate_nonlinear` runs the same controller side on the nonlinear F-16 through
``robustfdi.aircraft.simulate`` via :class:`ControllerSideWrapper`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from robustfdi.errors import InputError, SimulationError
from robustfdi.sim.interconnection import connect
from robustfdi.sim.lti import simulate_batch
from robustfdi.sim.scenarios import Scenario

#: Exogenous inputs of the closed loop, in this order.
EXOGENOUS = ("r", "f_elevator", "f_q", "n_alpha", "n_q", "n_an")
#: Measurements seen by the controller and the filter.
MEASUREMENTS = ("y_alpha", "y_q", "y_an")
AIRFRAME_OUTPUTS = ("alpha", "q", "an")


@dataclass(frozen=True)
class LoopComponents:
    """The LTI pieces of the pitch-axis loop (units: deg, deg/s, g).

    ``airframe``: input elevator deg (its input named ``"elevator"`` if present, else the
    first input; a gust input is left out), outputs alpha, q, an.  ``actuator``: SISO.
    ``sensors``: SISO models of the alpha, q and an sensors.  ``controller``: inputs
    r, y_alpha, y_q, y_an; output u (elevator command deg).  ``residual_generator``:
    inputs u, y_alpha, y_q, y_an; one output per residual (``residual_names``, e.g. the
    fault names), or None.  In the simulated systems residual ``name`` is the signal
    ``residual_<name>`` (:attr:`residual_signals`), apart from the loop's own signals.
    ``pilot``: inputs r (the scenario's command) and the airframe's true q; output the
    command q_cmd the controller then gets in place of r (e.g.
    :meth:`robustfdi.sim.pilot.AttitudePilot.system`), or None: the controller gets r.
    """

    airframe: ct.StateSpace
    actuator: ct.StateSpace
    sensors: tuple[ct.StateSpace, ct.StateSpace, ct.StateSpace]
    controller: ct.StateSpace
    residual_generator: ct.StateSpace | None = None
    residual_names: tuple[str, ...] = ()
    pilot: ct.StateSpace | None = None

    def __post_init__(self):
        _require_shape("actuator", self.actuator, 1, 1)
        if len(self.sensors) != 3:
            raise InputError(f"sensors: expected 3 models (alpha, q, an), got {len(self.sensors)}")
        for name, sensor in zip(AIRFRAME_OUTPUTS, self.sensors):
            _require_shape(f"sensor {name}", sensor, 1, 1)
        if self.airframe.noutputs != 3:
            raise InputError(f"airframe: expected 3 outputs (alpha, q, an), got {self.airframe.noutputs}")
        _require_shape("controller", self.controller, 4, 1)
        if self.residual_generator is not None:
            if self.residual_generator.ninputs != 4:
                raise InputError(
                    "residual_generator: expected 4 inputs (u, y_alpha, y_q, y_an), "
                    f"got {self.residual_generator.ninputs}")
            names = tuple(self.residual_names) or tuple(
                f"residual_{i}" for i in range(self.residual_generator.noutputs))
            if len(names) != self.residual_generator.noutputs:
                raise InputError(f"residual_names {names} do not match the "
                                 f"{self.residual_generator.noutputs} residual outputs")
            object.__setattr__(self, "residual_names", names)
        if self.pilot is not None:
            _require_shape("pilot", self.pilot, 2, 1)

    @property
    def residual_signals(self) -> tuple[str, ...]:
        return tuple(f"residual_{name}" for name in self.residual_names)

    @property
    def elevator_airframe(self) -> ct.StateSpace:
        """The airframe restricted to its elevator input."""
        labels = list(getattr(self.airframe, "input_labels", []))
        index = labels.index("elevator") if "elevator" in labels else 0
        return ct.ss(self.airframe.A, self.airframe.B[:, [index]], self.airframe.C, self.airframe.D[:, [index]])


def _require_shape(label, sys, ninputs, noutputs):
    if not isinstance(sys, ct.StateSpace):
        raise InputError(f"{label}: expected a control.StateSpace, got {type(sys).__name__}")
    if (sys.ninputs, sys.noutputs) != (ninputs, noutputs):
        raise InputError(f"{label}: expected {ninputs} input(s) and {noutputs} output(s), "
                         f"got {sys.ninputs} and {sys.noutputs}")
    if sys.isdtime(strict=True):
        raise InputError(f"{label}: expected a continuous-time system")


def _renamed(sys: ct.StateSpace, inputs, outputs, name) -> ct.StateSpace:
    return ct.ss(sys.A, sys.B, sys.C, sys.D, inputs=list(inputs), outputs=list(outputs), name=name)


def controller_side(components: LoopComponents) -> ct.StateSpace:
    """Sensors, noise and q-fault sums, controller and filter as one system.

    Inputs ``r, f_q, n_alpha, n_q, n_an, alpha, q, an`` (airframe outputs as deviations);
    outputs ``u, y_alpha, y_q, y_an`` then the residuals, then ``q_cmd`` with a pilot.
    """
    c = components
    systems = [
        _renamed(c.sensors[0], ["alpha"], ["s_alpha"], "S_alpha"),
        _renamed(c.sensors[1], ["q"], ["s_q"], "S_q"),
        _renamed(c.sensors[2], ["an"], ["s_an"], "S_an"),
        ct.summing_junction(["s_alpha", "n_alpha"], "y_alpha", name="sum_alpha"),
        ct.summing_junction(["s_q", "n_q", "f_q"], "y_q", name="sum_q"),
        ct.summing_junction(["s_an", "n_an"], "y_an", name="sum_an"),
        _renamed(c.controller, ["r" if c.pilot is None else "q_cmd", *MEASUREMENTS], ["u"], "K"),
    ]
    outputs = ["u", *MEASUREMENTS]
    if c.residual_generator is not None:
        systems.append(_renamed(c.residual_generator, ["u", *MEASUREMENTS], c.residual_signals, "R"))
        outputs += list(c.residual_signals)
    if c.pilot is not None:
        systems.append(_renamed(c.pilot, ["r", "q"], ["q_cmd"], "pilot"))
        outputs.append("q_cmd")
    inputs = ["r", "f_q", "n_alpha", "n_q", "n_an", *AIRFRAME_OUTPUTS]
    return connect(systems, inputs, outputs, name="controller_side")


def closed_loop(components: LoopComponents) -> ct.StateSpace:
    """The linear closed loop: inputs :data:`EXOGENOUS`; outputs q, alpha, an, elevator
    (actuator output including the fault), u, y_alpha, y_q, y_an, then the residuals, then
    q_cmd with a pilot."""
    c = components
    systems = [
        controller_side(c),
        _renamed(c.actuator, ["u"], ["delta_act"], "actuator"),
        ct.summing_junction(["delta_act", "f_elevator"], "elevator", name="sum_elevator"),
        _renamed(c.elevator_airframe, ["elevator"], list(AIRFRAME_OUTPUTS), "airframe"),
    ]
    outputs = ["q", "alpha", "an", "elevator", "u", *MEASUREMENTS, *c.residual_signals,
               *(["q_cmd"] if c.pilot is not None else [])]
    return connect(systems, EXOGENOUS, outputs, name="closed_loop")


def simulate_lti(sys: ct.StateSpace, dt: float, u_zoh: np.ndarray, u_foh: np.ndarray,
                 zoh_inputs, foh_inputs, x0=None) -> np.ndarray:
    """Exact response of ``sys`` on the grid k*dt, k = 0..nt-1 (one run of
    :func:`robustfdi.sim.lti.simulate_batch`).

    ``u_zoh`` (nt, len(zoh_inputs)) holds inputs constant on [t_k, t_{k+1});
    ``u_foh`` (nt, len(foh_inputs)) are linear between samples; inputs of ``sys`` in
    neither list are zero.  Returns (nt, ny) outputs.
    """
    zoh_inputs, foh_inputs = list(zoh_inputs), list(foh_inputs)
    u_zoh, u_foh = np.asarray(u_zoh, dtype=float), np.asarray(u_foh, dtype=float)
    u = np.zeros((sys.ninputs, u_zoh.shape[0]))
    u[zoh_inputs] = u_zoh.T
    u[foh_inputs] = u_foh.T
    return simulate_batch(sys, dt, u, foh_inputs=foh_inputs, x0=x0, method="step").T


@dataclass(frozen=True)
class Run:
    """Time histories of one closed-loop run: ``signals[name]`` sampled at ``t``;
    ``simulation`` the nonlinear run's ``aircraft.SimulationResult`` (its states, e.g.
    VT and theta; None for a linear run; not in :meth:`to_dict`)."""

    scenario: str
    t: np.ndarray
    signals: dict
    simulation: object = field(default=None, repr=False, compare=False)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "t": self.t.tolist(),
                "signals": {name: np.asarray(values).tolist() for name, values in self.signals.items()}}


def simulate_linear(components: LoopComponents, scenario: Scenario,
                    system: ct.StateSpace | None = None) -> Run:
    """Exact linear closed-loop response to ``scenario`` (pass ``system`` = the result of
    :func:`closed_loop` to reuse it across scenarios)."""
    system = closed_loop(components) if system is None else system
    t = scenario.time
    deterministic = scenario.deterministic_inputs(t)  # r, f_elevator, f_q: ZOH
    noise = scenario.noise_inputs(t)                   # n_alpha, n_q, n_an: FOH
    y = simulate_lti(system, scenario.dt, deterministic, noise, (0, 1, 2), (3, 4, 5))
    if not np.all(np.isfinite(y)):
        raise SimulationError(f"linear closed loop diverged in scenario {scenario.name!r}")
    signals = dict(zip(system.output_labels, y.T))
    signals.update(zip(EXOGENOUS, np.column_stack([deterministic, noise]).T))
    return Run(scenario.name, t, signals)


class ControllerSideWrapper:
    """The controller protocol of ``robustfdi.aircraft.simulate`` for the controller side.

    Holds sensor, controller and filter states; ``y`` is the absolute airframe output
    [alpha deg, q deg/s, an g], made a deviation with ``y_trim``; the command returned is
    the absolute elevator ``elevator_trim + u``.  Noise and the q-sensor fault enter here.
    """

    def __init__(self, components: LoopComponents, scenario: Scenario, y_trim, elevator_trim: float):
        self.system = controller_side(components)
        self._A, self._B, self._C, self._D = (np.asarray(m, dtype=float) for m in
                                              (self.system.A, self.system.B, self.system.C, self.system.D))
        self.scenario = scenario
        self._noise = None if scenario.noise is None else scenario.noise.realize(scenario.t_final)
        self.y_trim = np.asarray(y_trim, dtype=float)
        self.elevator_trim = float(elevator_trim)
        self.x0 = np.zeros(self._A.shape[0])
        # the solver calls command and then derivative at the same (t, y): the input
        # vector is built once per instant, in a buffer reused from call to call
        self._u = np.zeros(self._B.shape[1])
        self._u_at = None

    def _inputs(self, t, y):
        y = np.asarray(y, dtype=float)
        key = (t, *y.tolist())
        if key != self._u_at:
            u = self._u
            u[0] = self.scenario.command(t)
            u[1] = self.scenario.q_sensor_fault(t)
            if self._noise is not None:
                u[2:5] = self._noise(t)
            np.subtract(y, self.y_trim, out=u[5:])
            self._u_at = key
        return self._u

    def derivative(self, t, xc, y):
        return self._A @ xc + self._B @ self._inputs(t, y)

    def outputs(self, t, xc, y):
        """u, y_alpha, y_q, y_an, residuals at one instant."""
        return self._C @ xc + self._D @ self._inputs(t, y)

    def sampled_outputs(self, xc, y, deterministic, noise) -> np.ndarray:
        """:meth:`outputs` at every sample of a run at once: ``xc`` (nt, nx), ``y`` (nt, 3),
        and the scenario's ``deterministic_inputs`` (r, f_elevator, f_q) and ``noise_inputs``
        at those samples; C xc + D [r, f_q, noise, y - y_trim], the inputs in :meth:`_inputs`'s order."""
        inputs = np.column_stack([deterministic[:, [0, 2]], noise, np.asarray(y, dtype=float) - self.y_trim])
        return np.asarray(xc, dtype=float) @ self._C.T + inputs @ self._D.T

    def command(self, t, xc, y):
        return self.elevator_trim + float(self.outputs(t, xc, y)[0])

    def state_jacobian(self, t, xc, y):
        """(d derivative/d xc, d command/d xc) = (A, first row of C): the side is linear."""
        return self._A, self._C[0]


#: Integrator settings of :func:`simulate_nonlinear` (``aircraft.simulate`` options): LSODA
#: without a step limit, every step ending on the scenario's switching times
#: (:func:`scenario_breakpoints`), at a tolerance 100x tighter than ``simulate``'s default;
#: benchmarks/bench_nonlinear_sim.py measures cost and error against a 1e-11 reference.
NONLINEAR_INTEGRATION = {"method": "LSODA", "max_step": np.inf, "rtol": 1e-8, "atol": 1e-10}


def scenario_breakpoints(scenario: Scenario) -> list:
    """The times where ``scenario``'s inputs are not smooth: the switching times of the
    command and the faults, and the noise sample times (linear in between) if it has noise."""
    times = set(scenario.command.times) | set(scenario.elevator_fault.times) | set(scenario.q_sensor_fault.times)
    if scenario.noise is not None:
        times |= set(scenario.noise.realize(scenario.t_final).sample_times.tolist())
    return sorted(times)


def simulate_nonlinear(components: LoopComponents, scenario: Scenario, trim_point, *,
                       y_trim=None, simulate=None, **simulate_options) -> Run:
    """The same loop on the nonlinear F-16 (``robustfdi.aircraft.simulate``).

    ``y_trim``: the airframe outputs [alpha deg, q deg/s, an g] at trim (default: read
    from a one-sample open-loop run at the trim elevator).  The elevator fault is handed
    to ``simulate`` (added at its actuator output); the nonlinear actuator has the limits
    +-25 deg and 60 deg/s.  Signals are deviations from trim sampled every ``dt`` of the
    scenario, named as in :func:`simulate_linear`; ``simulate_options`` (e.g. ``rtol``)
    go to ``simulate``; the altitude is held at the trim's (``hold_altitude=True``, the
    4-state model the loop was designed on) and the integration is :data:`NONLINEAR_INTEGRATION`
    with the steps ending on :func:`scenario_breakpoints`, unless they say otherwise.  The run's
    ``simulation`` is the ``SimulationResult`` of ``simulate`` (the airframe states).
    """
    if simulate is None:
        from robustfdi.aircraft import simulate
        simulate_options.setdefault("hold_altitude", True)
        for option, value in NONLINEAR_INTEGRATION.items():
            simulate_options.setdefault(option, value)
        simulate_options.setdefault("breakpoints", scenario_breakpoints(scenario))
    if y_trim is None:
        y_trim = np.asarray(simulate(trim_point, scenario.dt, dt=scenario.dt).outputs)[0]
    wrapper = ControllerSideWrapper(components, scenario, y_trim, trim_point.elevator_deg)
    result = simulate(trim_point, scenario.t_final, controller=wrapper,
                      elevator_fault=scenario.elevator_fault, actuator=True,
                      dt=scenario.dt, **simulate_options)
    t = np.asarray(result.t)
    outputs = np.asarray(result.outputs)
    xc = np.asarray(result.controller_states)
    deterministic, noise = scenario.deterministic_inputs(t), scenario.noise_inputs(t)
    signals = dict(zip(AIRFRAME_OUTPUTS, (outputs - wrapper.y_trim).T))
    signals["elevator"] = np.asarray(result.elevator_deg) - wrapper.elevator_trim
    signals.update(zip(wrapper.system.output_labels, wrapper.sampled_outputs(xc, outputs, deterministic, noise).T))
    signals.update(zip(EXOGENOUS, np.column_stack([deterministic, noise]).T))
    return Run(scenario.name, t, signals, result)
