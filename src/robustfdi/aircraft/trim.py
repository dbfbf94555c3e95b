"""Steady straight flight trim of the F-16 (level for gamma = 0, steady climb otherwise).

Unknowns throttle, elevator (deg) and alpha (rad); theta = alpha + gamma,
q = 0, power = TGEAR(throttle) (engine in equilibrium).  The three remaining
equations VT' = alpha' = q' = 0 of the equations of motion
(:mod:`robustfdi.aircraft.dynamics`) are solved by a damped Newton method from a
fixed start (throttle 0.3, elevator 0, alpha 3 deg: about 1 ms); where that does not
reach the residual tolerance, by bounded least squares from several alpha guesses,
polished by the same Newton method.  Reference: Stevens & Lewis, Table 3.6-3 (the trim
at VT = 502 ft/s, h = 0 used in the paper, eq. 36).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import least_squares

from robustfdi.aircraft import atmosphere, engine, envelope
from robustfdi.aircraft.data import F16Data, f16_data
from robustfdi.aircraft.dynamics import derivatives_and_an
from robustfdi.errors import InputError, TrimError

PAPER_VT_FT_S = 502.0
THROTTLE_LIMITS = (0.0, 1.0)
ELEVATOR_LIMIT_DEG = 25.0
#: alpha starts (deg) of the least-squares fallback; the first also starts the Newton method
_ALPHA_GUESSES_DEG = (3.0, 12.0, 25.0, 40.0)


@dataclass(frozen=True)
class TrimPoint:
    """An equilibrium of the longitudinal F-16 model.

    ``residual`` is the 2-norm of (VT', alpha', q') at the returned values
    (theta' = q = 0 and power' = 0 hold exactly by construction).
    """

    vt: float  # ft/s
    mach: float
    altitude_ft: float
    xcg: float
    gamma_deg: float
    alpha_rad: float
    theta_rad: float
    throttle: float
    elevator_deg: float
    power: float  # percent
    residual: float

    def to_dict(self) -> dict:
        return {key: float(value) for key, value in asdict(self).items()}

    @property
    def state(self) -> np.ndarray:
        """Trim state [VT, alpha, theta, q, power]."""
        return np.array([self.vt, self.alpha_rad, self.theta_rad, 0.0, self.power])


def _trim_residual(data: F16Data, z, vt, altitude_ft, xcg, gamma_rad) -> np.ndarray:
    throttle, elevator_deg, alpha = z
    vt_dot, alpha_dot, _, q_dot, _, _ = derivatives_and_an(
        data, vt, alpha, alpha + gamma_rad, 0.0, engine.commanded_power(throttle),
        throttle, elevator_deg, altitude_ft, xcg,
    )
    return np.array([vt_dot, alpha_dot, q_dot])


def _newton(fun, z, lower, upper, *, tol, max_iter, step, max_halvings=10):
    """Damped Newton iterations with a central-difference Jacobian, kept inside the bounds.

    A step that does not lower the residual norm is halved (at most ``max_halvings``
    times, Armijo-style backtracking on ||f||); iterations stop at ||f|| <= ``tol``, after
    ``max_iter`` steps or when no halved step lowers ||f||.  Returns the best point and
    its residual vector.
    """
    best_z, best_f = z, fun(z)
    best_norm = np.linalg.norm(best_f)
    for _ in range(max_iter):
        if best_norm <= tol:
            break
        jac = np.empty((3, 3))
        for j in range(3):
            h = step * max(1.0, abs(best_z[j]))
            dz = np.zeros(3)
            dz[j] = h
            jac[:, j] = (fun(best_z + dz) - fun(best_z - dz)) / (2.0 * h)
        try:
            delta = np.linalg.solve(jac, -best_f)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(delta)):
            break
        for _ in range(max_halvings + 1):
            candidate = np.clip(best_z + delta, lower, upper)
            f_candidate = fun(candidate)
            candidate_norm = np.linalg.norm(f_candidate)
            if candidate_norm < best_norm:
                break
            delta = 0.5 * delta
        else:
            break
        best_z, best_f, best_norm = candidate, f_candidate, candidate_norm
    return best_z, best_f


def trim(
    vt: float | None = None,
    mach: float | None = None,
    altitude_ft: float = 0.0,
    xcg: float = 0.35,
    gamma_deg: float = 0.0,
    *,
    residual_tol: float = 1e-10,
    newton_step: float = 1e-7,
    max_newton_iter: int = 30,
) -> TrimPoint:
    """Trim the F-16 at true airspeed ``vt`` (ft/s) or ``mach``, altitude, c.g. and flight-path angle.

    With neither ``vt`` nor ``mach`` the paper's VT = 502 ft/s is used.  Limits:
    throttle in [0, 1], elevator within +-25 deg, alpha inside the aerodynamic
    tables (-10 to 45 deg).  ``residual_tol`` bounds the residual of the
    returned point; ``newton_step`` is the relative central-difference step of
    the Newton Jacobian, ``max_newton_iter`` its iteration limit.

    Raises InputError / OutOfEnvelopeError for bad arguments and TrimError,
    with the best residual found, when no equilibrium within the limits exists.
    """
    data = f16_data()
    altitude = envelope.check_altitude(data, altitude_ft)
    if vt is not None and mach is not None:
        raise InputError(f"give either vt or mach, not both (got vt={vt!r}, mach={mach!r})")
    if mach is not None:
        mach_number = envelope.check_mach(data, mach)
        speed = mach_number * atmosphere.speed_of_sound(altitude)
    else:
        speed = envelope.check_speed(PAPER_VT_FT_S if vt is None else vt)
        mach_number = envelope.check_mach(
            data, atmosphere.mach(speed, altitude), what=f"Mach number of vt={speed} ft/s at {altitude} ft"
        )
    cg = envelope.check_xcg(xcg)
    gamma = envelope.check_flight_path_angle(gamma_deg)
    gamma_rad = math.radians(gamma)

    alpha_low, alpha_high = (math.radians(a) for a in data.alpha_range_deg)
    lower = np.array([THROTTLE_LIMITS[0], -ELEVATOR_LIMIT_DEG, alpha_low])
    upper = np.array([THROTTLE_LIMITS[1], ELEVATOR_LIMIT_DEG, alpha_high])

    def fun(z):
        return _trim_residual(data, z, speed, altitude, cg, gamma_rad)

    newton = dict(tol=residual_tol * 1e-2, max_iter=max_newton_iter, step=newton_step)
    best_z, best_f = _newton(fun, np.array([0.3, 0.0, math.radians(_ALPHA_GUESSES_DEG[0])]), lower, upper,
                             **newton)
    for alpha_guess_deg in _ALPHA_GUESSES_DEG if np.linalg.norm(best_f) > residual_tol else ():
        start = np.array([0.3, 0.0, math.radians(alpha_guess_deg)])
        solution = least_squares(fun, start, bounds=(lower, upper), x_scale=[0.1, 1.0, 0.05],
                                 xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
        z, f = _newton(fun, solution.x, lower, upper, **newton)
        if np.linalg.norm(f) < np.linalg.norm(best_f):
            best_z, best_f = z, f
        if np.linalg.norm(best_f) <= residual_tol:
            break

    residual = float(np.linalg.norm(best_f))
    throttle, elevator_deg, alpha = (float(v) for v in best_z)
    if residual > residual_tol:
        at_limits = [
            name for name, value, lo, hi in (
                ("throttle", throttle, *THROTTLE_LIMITS),
                ("elevator", elevator_deg, -ELEVATOR_LIMIT_DEG, ELEVATOR_LIMIT_DEG),
                ("alpha", alpha, alpha_low, alpha_high),
            ) if math.isclose(value, lo, abs_tol=1e-9) or math.isclose(value, hi, abs_tol=1e-9)
        ]
        limits = f"; at its limit: {', '.join(at_limits)}" if at_limits else ""
        raise TrimError(
            f"no trim at vt={speed:.6g} ft/s (Mach {mach_number:.4f}), altitude {altitude:g} ft, "
            f"xcg {cg:g}, gamma {gamma:g} deg within throttle [0, 1], elevator +-25 deg, "
            f"alpha [{data.alpha_range_deg[0]:g}, {data.alpha_range_deg[1]:g}] deg: best residual "
            f"{residual:.3e} > {residual_tol:.1e} at throttle {throttle:.4f}, elevator {elevator_deg:.4f} deg, "
            f"alpha {math.degrees(alpha):.4f} deg{limits}"
        )
    return TrimPoint(
        vt=speed, mach=mach_number, altitude_ft=altitude, xcg=cg, gamma_deg=gamma,
        alpha_rad=alpha, theta_rad=alpha + gamma_rad, throttle=throttle, elevator_deg=elevator_deg,
        power=engine.commanded_power(throttle), residual=residual,
    )
