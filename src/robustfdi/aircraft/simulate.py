"""Nonlinear time simulation of the F-16 pitch axis from a trim point.

The airframe is :mod:`robustfdi.aircraft.dynamics` (state VT, alpha, theta, q,
power) with the altitude as a sixth state, h' = VT sin(theta - alpha), so density,
Mach and thrust follow the climb (``hold_altitude=True`` freezes it at the trim
altitude, the paper's 4-state assumption).  The throttle stays at trim, follows
``throttle(t)`` (0-1), or is set by an airspeed-hold ``autothrottle``
(:class:`robustfdi.aircraft.autothrottle.Autothrottle`, a PI law on the VT error
through the engine's power lag).  The elevator is driven either by
an absolute command ``elevator(t)`` (deg) or by a ``controller`` object with

- ``x0``: initial controller state (1-D array, may be empty),
- ``derivative(t, xc, y) -> dxc`` and ``command(t, xc, y) -> deg``,

where ``y = [alpha_deg, q_deg_s, an_g]`` are the absolute airframe outputs.  A
controller with the attribute ``uses_air_data = True`` (e.g. a gain-scheduled one)
gets a fourth argument ``air = (mach, altitude_ft, climb_rate_ft_s)``, the air data of
the current state (Mach from VT and altitude through :mod:`robustfdi.aircraft.atmosphere`;
the vertical speed h' = VT sin(theta - alpha), also with ``hold_altitude``, where it is the
flight path's, not the held altitude's): ``derivative(t, xc, y, air)`` and
``command(t, xc, y, air)``.  The air data are exact (no sensor model or noise).
With ``actuator=True`` the command passes the elevator actuator of the paper,
25/(s+25), with the command limited to +-25 deg and the rate to 60 deg/s (so
the deflection stays within +-25 deg); ``elevator_fault(t)`` (deg) is added at
the actuator output.  ``gust(t)`` is the vertical gust velocity (ft/s), entering
as alpha_g = w_gust/VT in the aerodynamics, so the an of ``y`` contains its
direct gust term (``linearize(..., gust_output_feedthrough=True)``), while the
alpha of ``y`` is the state alpha without alpha_g.  Integration: scipy's solvers stepped by
:func:`robustfdi.aircraft.integrate.integrate_piecewise` (every step ending on the given
``breakpoints``), LSODA by default because synthesized controllers often have poles far faster
than the airframe (a 25-state controller with poles to -1000 rad/s: 30 s of
closed loop in ~0.4 s with LSODA, ~1.8 s with RK45).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robustfdi.aircraft import atmosphere, envelope
from robustfdi.aircraft.autothrottle import Autothrottle
from robustfdi.aircraft.data import f16_data
from robustfdi.aircraft.dynamics import altitude_rate, derivatives_and_an, normal_acceleration
from robustfdi.aircraft.integrate import integrate_piecewise
from robustfdi.aircraft.trim import TrimPoint
from robustfdi.errors import InputError, SimulationError

ACTUATOR_BANDWIDTH_RAD_S = 25.0
ELEVATOR_LIMIT_DEG = 25.0
ELEVATOR_RATE_LIMIT_DEG_S = 60.0
STATE_NAMES = ("VT", "alpha", "theta", "q", "power")
OUTPUT_NAMES = ("alpha_deg", "q_deg_s", "an_g")
_RAD_TO_DEG = math.degrees(1.0)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time history of a nonlinear run, sampled at ``t`` (s).

    ``states`` (nt x 5: VT ft/s, alpha rad, theta rad, q rad/s, power %),
    ``elevator_deg`` the surface deflection (actuator output plus fault),
    ``elevator_command_deg`` the command before the actuator, ``an_g`` the
    normal acceleration, ``outputs`` (nt x 3: alpha deg, q deg/s, an g),
    ``controller_states`` (nt x n_c), ``gust_ft_s`` the gust velocity,
    ``altitude_ft`` the altitude (constant with ``hold_altitude``), ``throttle``
    the throttle (0-1) the engine is commanded with.
    """

    t: np.ndarray
    states: np.ndarray
    elevator_deg: np.ndarray
    elevator_command_deg: np.ndarray
    an_g: np.ndarray
    outputs: np.ndarray
    controller_states: np.ndarray
    gust_ft_s: np.ndarray
    altitude_ft: np.ndarray
    throttle: np.ndarray
    trim_point: TrimPoint
    solver: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        arrays = {name: getattr(self, name).tolist() for name in (
            "t", "states", "elevator_deg", "elevator_command_deg", "an_g", "outputs", "controller_states", "gust_ft_s", "altitude_ft", "throttle")}
        return {**arrays, "state_names": list(STATE_NAMES), "output_names": list(OUTPUT_NAMES),
                "trim_point": self.trim_point.to_dict(), "solver": dict(self.solver)}


def _check_callable(name, value):
    if value is not None and not callable(value):
        raise InputError(f"{name} must be a function of time t (s), got {type(value).__name__}")


def _controller_initial_state(controller) -> np.ndarray:
    missing = [attr for attr in ("x0", "derivative", "command") if not hasattr(controller, attr)]
    if missing:
        raise InputError(f"controller lacks {', '.join(missing)}: it needs x0, derivative(t, xc, y), command(t, xc, y)")
    x0 = np.asarray(controller.x0, dtype=float)
    if x0.ndim != 1 or not np.all(np.isfinite(x0)):
        raise InputError(f"controller.x0 must be a finite 1-D array, got shape {x0.shape}")
    return x0


def _check_first_evaluation(evaluate, z0: np.ndarray, n_controller: int) -> None:
    """InputError if the user's functions fail or return the wrong shape at t = 0 (before integrating)."""
    try:
        dz = evaluate(0.0, z0)[0]
    except (TypeError, ValueError, IndexError) as exc:
        raise InputError(f"the elevator/gust/fault functions or the controller failed at t=0: {exc}") from exc
    if dz.shape != z0.shape:  # only controller.derivative can change the length
        got = dz.size - (z0.size - n_controller)
        raise InputError(f"controller.derivative must return {n_controller} values (the size of x0), got {got}")


def _sample_times(t_end: float, dt: float, *, snap: float = 1e-9) -> np.ndarray:
    """k*dt for k = 0..n with n*dt <= t_end (within snap*dt), plus t_end when it is not on the grid."""
    n = int(math.floor(t_end / dt + snap))
    t = dt * np.arange(n + 1)
    if t_end - t[-1] > snap * dt:
        return np.append(t, t_end)
    t[-1] = t_end
    return t


def _rate_limited_actuator(command_deg: float, deflection_deg: float) -> float:
    """d(deflection)/dt of 25/(s+25) with position and rate limits."""
    limited = min(max(command_deg, -ELEVATOR_LIMIT_DEG), ELEVATOR_LIMIT_DEG)
    rate = ACTUATOR_BANDWIDTH_RAD_S * (limited - deflection_deg)
    return min(max(rate, -ELEVATOR_RATE_LIMIT_DEG_S), ELEVATOR_RATE_LIMIT_DEG_S)


def simulate(
    trim_point: TrimPoint,
    t_final: float,
    *,
    elevator=None,
    controller=None,
    gust=None,
    elevator_fault=None,
    throttle=None,
    autothrottle: Autothrottle | None = None,
    hold_altitude: bool = False,
    altitude_tolerance_ft: float = 100.0,
    actuator: bool = True,
    dt: float = 0.01,
    max_step: float = 0.01,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    method: str = "LSODA",
    loop_tol: float = 1e-12,
    max_loop_iter: int = 50,
    initial_state=None,
    breakpoints=(),
    jacobian_step: float | None = 1.5e-8,
) -> SimulationResult:
    """Integrate the nonlinear F-16 from ``trim_point`` over [0, t_final] s.

    The altitude starts at the trim's and integrates h' = VT sin(theta - alpha)
    unless ``hold_altitude`` (then it stays at the trim's, as in the linear model).
    Give at most one of ``throttle`` (a function of t, 0-1; default the trim
    throttle) and ``autothrottle`` (an :class:`Autothrottle`, airspeed hold).
    The engine tables end at 0 and 50000 ft; beyond them the thrust is extrapolated
    linearly (the book's table rule) by at most ``altitude_tolerance_ft``, so a
    sea-level trim may dip below 0 ft, and a SimulationError names the altitude past that.

    Give at most one of ``elevator`` (absolute command, deg) and ``controller``;
    with neither the command stays at the trim elevator.  Samples every ``dt``
    s; ``max_step``, ``rtol``, ``atol``, ``method`` go to ``solve_ivp``.  With
    ``actuator=False`` the command is the deflection (no limits), and a
    controller whose command depends directly on an closes an algebraic loop
    through the an feedthrough; it is solved by fixed-point iteration to
    ``loop_tol`` (deg) within ``max_loop_iter`` iterations.  ``initial_state``
    starts the run elsewhere than at trim (e.g. to continue a previous run from its
    last sample): the plant part of the integrator state, [VT, alpha, theta, q,
    power], then the altitude (ft) unless ``hold_altitude``, the actuator deflection
    (deg) with ``actuator=True`` and the autothrottle integral with an ``autothrottle``.

    ``breakpoints``: times (s) where a signal of the run jumps or has a kink (the
    switching times of the command and the faults, the noise sample times); every solver
    step ends on them (:func:`robustfdi.aircraft.integrate.integrate_piecewise`), so no
    step straddles a non-smooth right-hand side.  With the actuator, the implicit
    methods (Radau, BDF, LSODA) get the Jacobian by columns (:func:`_structured_jacobian`):
    forward differences over the few plant states (step ``jacobian_step`` relative to
    max(|z_j|, 1)) and the controller's own state Jacobian for its states;
    ``jacobian_step=None`` leaves the Jacobian to the solver's own differences of all states.

    Raises InputError for bad arguments and SimulationError when the
    integrator fails or the state leaves the model's tables (alpha, Mach).
    """
    if not isinstance(trim_point, TrimPoint):
        raise InputError(f"trim_point must be a TrimPoint, got {type(trim_point).__name__}")
    t_end = envelope.finite_float("t_final", t_final)
    if t_end <= 0.0:
        raise InputError(f"t_final must be positive, got {t_end} s")
    if not envelope.finite_float("dt", dt) > 0.0:
        raise InputError(f"dt must be positive, got {dt}")
    try:
        step_limit = float(max_step)
    except (TypeError, ValueError):
        step_limit = math.nan
    if isinstance(max_step, bool) or not step_limit > 0.0:  # inf: no limit
        raise InputError(f"max_step must be positive (inf for no limit), got {max_step!r}")
    if elevator is not None and controller is not None:
        raise InputError("give either an elevator command function or a controller, not both")
    if throttle is not None and autothrottle is not None:
        raise InputError("give either a throttle function or an autothrottle, not both")
    if autothrottle is not None and not isinstance(autothrottle, Autothrottle):
        raise InputError(f"autothrottle must be an Autothrottle, got {type(autothrottle).__name__}")
    for name, value in (("elevator", elevator), ("gust", gust), ("elevator_fault", elevator_fault),
                        ("throttle", throttle)):
        _check_callable(name, value)
    xc0 = _controller_initial_state(controller) if controller is not None else np.zeros(0)

    data = f16_data()
    tp = trim_point
    # z = [VT, alpha, theta, q, power, (h), (deflection), (autothrottle integral), controller states]
    i_altitude = None if hold_altitude else 5
    i_actuator = 5 + (not hold_altitude) if actuator else None
    i_autothrottle = 5 + (not hold_altitude) + bool(actuator) if autothrottle is not None else None
    n_plant = 5 + (not hold_altitude) + bool(actuator) + (autothrottle is not None)

    def throttle_at(t, z):
        """(throttle, d(integral)/dt or None)."""
        if autothrottle is not None:
            return autothrottle.throttle_and_rate(t, z[0], z[i_autothrottle], tp.vt, tp.throttle)
        if throttle is None:
            return tp.throttle, None
        value = float(throttle(t))
        if not 0.0 <= value <= 1.0:
            raise InputError(f"throttle(t) must lie in [0, 1], got {value} at t={t:.4f} s")
        return value, None

    wants_air_data = controller is not None and bool(getattr(controller, "uses_air_data", False))

    def controller_args(t, xc, y, air):
        return (t, xc, y, air) if wants_air_data else (t, xc, y)

    def command(t, xc, y, air):
        if controller is not None:
            return float(controller.command(*controller_args(t, xc, y, air)))
        return float(elevator(t)) if elevator is not None else tp.elevator_deg

    def evaluate(t, z, derivatives=True):
        """(dz, surface deflection, command, y, gust, altitude, throttle, air data) at time t and
        state z; ``derivatives=False``: the same but dz (None), for the samples of the run
        (the airframe's normal acceleration alone, :func:`dynamics.normal_acceleration`, the
        same numbers to the bit)."""
        vt, alpha, theta, q, power = z[:5].tolist()
        if not np.isfinite(z).all():
            # the integrator probes a diverged state before it gives up; name it here
            raise SimulationError(
                f"the state diverged (non-finite) at t={t:.4f} s: VT={vt:.6g} ft/s, alpha={np.degrees(alpha):.6g} deg, "
                f"q={np.degrees(q):.6g} deg/s; an open-loop run of the unstable airframe (xcg 0.35) leaves the model")
        if not vt > 0.0:
            raise SimulationError(f"true airspeed left the model's domain at t={t:.4f} s: VT={vt} ft/s")
        xc = z[n_plant:]
        w_gust = float(gust(t)) if gust is not None else 0.0
        fault = float(elevator_fault(t)) if elevator_fault is not None else 0.0
        altitude = tp.altitude_ft if hold_altitude else z[i_altitude]
        throttle_now, integral_rate = throttle_at(t, z)

        def airframe(surface):
            if not derivatives:
                an = normal_acceleration(data, vt, alpha, q, surface, altitude, w_gust)
                return None, np.array([_RAD_TO_DEG * alpha, _RAD_TO_DEG * q, an])
            derivs = derivatives_and_an(data, vt, alpha, theta, q, power, throttle_now, surface,
                                        altitude, tp.xcg, w_gust)
            return derivs, np.array([_RAD_TO_DEG * alpha, _RAD_TO_DEG * q, derivs[5]])

        climb_rate = altitude_rate(vt, alpha, theta)
        air = (atmosphere.mach(vt, altitude), altitude, climb_rate) if wants_air_data else None
        if actuator:
            surface = z[i_actuator] + fault
            derivs, y = airframe(surface)
            cmd = command(t, xc, y, air)
        else:
            cmd = command(t, xc, airframe(tp.elevator_deg + fault)[1], air)
            for _ in range(max_loop_iter):
                derivs, y = airframe(cmd + fault)
                new_cmd = command(t, xc, y, air)
                converged = abs(new_cmd - cmd) <= loop_tol * max(1.0, abs(cmd))
                cmd = new_cmd
                if converged:
                    break
            else:
                raise SimulationError(f"the algebraic loop through the an feedthrough did not converge at t={t:.4f} s")
            surface = cmd + fault
            derivs, y = airframe(surface)
        if not derivatives:
            return None, surface, cmd, y, w_gust, altitude, throttle_now, air
        extra = [] if hold_altitude else [climb_rate]
        if actuator:
            extra.append(_rate_limited_actuator(cmd, z[i_actuator]))
        if integral_rate is not None:
            extra.append(integral_rate)
        dxc = controller.derivative(*controller_args(t, xc, y, air)) if controller is not None else ()
        dz = np.concatenate((derivs[:5], extra, np.asarray(dxc, dtype=float).ravel()))
        return dz, surface, cmd, y, w_gust, altitude, throttle_now, air

    domain_events = _domain_events(data, tp.altitude_ft, i_altitude, altitude_tolerance_ft)
    z0 = np.concatenate((tp.state, [] if hold_altitude else [tp.altitude_ft], [tp.elevator_deg] if actuator else [],
                         [0.0] if autothrottle is not None else [], xc0))
    if initial_state is not None:
        start = np.asarray(initial_state, dtype=float).ravel()
        if start.shape != (n_plant,) or not np.all(np.isfinite(start)):
            layout = ["VT", "alpha", "theta", "q", "power"] + ([] if hold_altitude else ["altitude"]) + (
                ["actuator deflection"] if actuator else []) + (["autothrottle integral"] if autothrottle else [])
            raise InputError(f"initial_state must hold {n_plant} finite values ({', '.join(layout)}), "
                             f"got {start.tolist()}")
        z0[:n_plant] = start
    _check_first_evaluation(evaluate, z0, xc0.size)
    t_eval = _sample_times(t_end, dt)
    calls = [0]

    def rhs(t, z):
        calls[0] += 1
        return evaluate(t, z)[0]

    jacobian = None
    if actuator and jacobian_step is not None and method in ("Radau", "BDF", "LSODA"):
        state_jacobian = _controller_state_jacobian(controller, controller_args, jacobian_step) \
            if controller is not None else None
        jacobian = _structured_jacobian(rhs, evaluate, state_jacobian, n_plant, i_actuator, jacobian_step)
    try:
        solution = integrate_piecewise(rhs, t_end, z0, t_eval=t_eval, breakpoints=breakpoints, method=method,
                                       max_step=max_step, rtol=rtol, atol=atol, jac=jacobian, events=domain_events)
    except InputError:
        raise
    except (ValueError, ArithmeticError) as exc:
        raise SimulationError(f"the integrator failed: {exc}") from exc
    if solution.status == 1:
        index, t_hit, z_hit = solution.event
        raise SimulationError(domain_events[index].describe(t_hit, z_hit))
    if not solution.success:
        raise SimulationError(f"the integrator stopped at t={solution.t[-1]:.4f} s: {solution.message}")

    samples = [evaluate(t, z, derivatives=False) for t, z in zip(solution.t, solution.y.T)]
    states = solution.y[:5].T
    result = SimulationResult(
        t=solution.t,
        states=states,
        elevator_deg=np.array([s[1] for s in samples]),
        elevator_command_deg=np.array([s[2] for s in samples]),
        an_g=np.array([s[3][2] for s in samples]),
        outputs=np.array([s[3] for s in samples]),
        controller_states=solution.y[n_plant:].T,
        gust_ft_s=np.array([s[4] for s in samples]),
        altitude_ft=np.array([s[5] for s in samples]),
        throttle=np.array([s[6] for s in samples]),
        trim_point=tp,
        solver={"method": method, "nfev": calls[0], "steps": solution.steps, "jacobians": solution.njev, "rtol": rtol, "atol": atol, "max_step": max_step,
                "hold_altitude": bool(hold_altitude),
                "autothrottle": None if autothrottle is None else autothrottle.to_dict()},
    )
    return result


def _domain_events(data, altitude_ft: float, i_altitude: int | None, altitude_tolerance_ft: float) -> list:
    """Terminal solve_ivp events where alpha, Mach or altitude leaves its tables (the model is undefined there).

    Stopping at the crossing, rather than checking the samples afterwards, keeps the
    integrator from extrapolating a diverging open-loop run until it overflows.
    ``i_altitude``: index of the altitude in the state (None: held at ``altitude_ft``);
    the altitude may leave the engine tables by ``altitude_tolerance_ft`` (see :func:`simulate`).
    """
    def altitude(z):
        return altitude_ft if i_altitude is None else z[i_altitude]

    domains = (
        ("alpha", "aerodynamic tables", lambda z: np.degrees(z[1]), data.alpha_range_deg, " deg"),
        ("Mach", "engine tables", lambda z: atmosphere.mach(z[0], altitude(z)), data.mach_range, ""),
    )
    if i_altitude is not None:
        low, high = data.altitude_range_ft
        domains += (("altitude", f"engine tables (extrapolated by {altitude_tolerance_ft:g} ft)", altitude,
                     (low - altitude_tolerance_ft, high + altitude_tolerance_ft), " ft"),)
    events = []
    for name, tables, value, (low, high), unit in domains:
        def margin(t, z, value=value, low=low, high=high):
            v = value(z)
            return min(v - low, high - v)
        margin.terminal, margin.direction = True, -1
        margin.describe = lambda t, z, name=name, tables=tables, value=value, low=low, high=high, unit=unit: (
            f"{name} left the {tables} [{low:g}, {high:g}]{unit} at t={t:.3f} s: {value(z):.4g}{unit}")
        events.append(margin)
    return events


def _actuator_command_gain(command_deg: float, deflection_deg: float) -> float:
    """d(deflection rate)/d(command) of :func:`_rate_limited_actuator`: the bandwidth where
    neither limit acts, 0 where one does."""
    if abs(command_deg) >= ELEVATOR_LIMIT_DEG:
        return 0.0
    rate = ACTUATOR_BANDWIDTH_RAD_S * (command_deg - deflection_deg)
    return ACTUATOR_BANDWIDTH_RAD_S if abs(rate) < ELEVATOR_RATE_LIMIT_DEG_S else 0.0


def _controller_state_jacobian(controller, controller_args, step: float):
    """(t, xc, y, air) -> (d derivative/d xc, d command/d xc) at fixed airframe outputs y: the
    controller's ``state_jacobian`` if it has one (same arguments as ``derivative``), else
    forward differences of its two callbacks (step ``step`` relative to max(|xc_j|, 1))."""
    if hasattr(controller, "state_jacobian"):
        def given(t, xc, y, air):
            d_derivative, d_command = controller.state_jacobian(*controller_args(t, xc, y, air))
            return np.asarray(d_derivative, dtype=float), np.asarray(d_command, dtype=float).ravel()
        return given

    def differenced(t, xc, y, air):
        derivative0 = np.asarray(controller.derivative(*controller_args(t, xc, y, air)), dtype=float).ravel()
        command0 = float(controller.command(*controller_args(t, xc, y, air)))
        d_derivative, d_command = np.empty((xc.size, xc.size)), np.empty(xc.size)
        for j in range(xc.size):
            shifted = xc.copy()
            shifted[j] += step * max(abs(xc[j]), 1.0)
            h = shifted[j] - xc[j]
            d_derivative[:, j] = (np.asarray(controller.derivative(*controller_args(t, shifted, y, air)),
                                             dtype=float).ravel() - derivative0) / h
            d_command[j] = (float(controller.command(*controller_args(t, shifted, y, air))) - command0) / h
        return d_derivative, d_command
    return differenced


def _structured_jacobian(rhs, evaluate, state_jacobian, n_plant: int, i_actuator: int, step: float):
    """The Jacobian of the closed loop's right-hand side (actuator in the loop), by columns.

    Plant columns (airframe, altitude, actuator, autothrottle): forward differences of the
    whole right-hand side, step ``step`` * max(|z_j|, 1).  Controller columns: with the
    actuator the surface is a state, so the controller states reach the plant only through
    the command in the actuator law: d(plant')/d(xc) is zero but for the actuator row,
    gain * d(command)/d(xc); d(xc')/d(xc) is the controller's own state Jacobian at the
    current outputs.  n_plant + 1 right-hand side evaluations instead of n + 1.
    """
    def jacobian(t, z):
        f0, _, command, y, *_, air = evaluate(t, z)
        J = np.zeros((z.size, z.size))
        for j in range(n_plant):
            shifted = z.copy()
            shifted[j] += step * max(abs(z[j]), 1.0)
            J[:, j] = (rhs(t, shifted) - f0) / (shifted[j] - z[j])
        if state_jacobian is not None and z.size > n_plant:
            d_derivative, d_command = state_jacobian(t, z[n_plant:], y, air)
            J[n_plant:, n_plant:] = d_derivative
            J[i_actuator, n_plant:] = _actuator_command_gain(command, z[i_actuator]) * d_command
        return J
    return jacobian
