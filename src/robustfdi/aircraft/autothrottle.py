"""Airspeed-hold autothrottle: a PI law from the true-airspeed error to the throttle command.

    e = VT_ref(t) - VT,   raw = throttle_trim + kp e + ki xi,   throttle = clip(raw, 0, 1),
    xi' = e + (throttle - raw) / (ki T_t)

with back-calculation (tracking) anti-windup: while the command is saturated the
integral relaxes with time constant T_t towards the value that holds raw at the limit
(Astrom & Hagglund 1995, *PID Controllers*, sec. 3.5; with ki = 0 the plain P law,
xi' = e).  The tracking term matters numerically as well: conditional integration
(xi' = 0 in saturation) makes xi a state no derivative depends on, an exactly zero
Jacobian column, and scipy's BDF finite-difference Jacobian multiplies the step of such
a column by 10 at every re-evaluation without bound until y + h overflows (the 200-s
transition climb with the throttle at military power stopped with a non-finite state
at t = 134 s that way).  The command goes through the
engine's gearing and power lag (:mod:`robustfdi.aircraft.engine`, TGEAR and PDOT), so
the loop is PI -> first-order lag (1 s for small power errors) -> thrust -> VT'.

Default gains: the thrust slope at sea level is ~1.2e4 lbf per unit throttle below
military power (idle to military thrust over TGEAR's 64.94 %/unit), i.e. ~18 ft/s^2
per unit throttle for the 20500 lb aircraft; kp = 0.05 per ft/s then closes the speed
loop at ~0.9 rad/s, below the engine lag's 1 rad/s, and ki = 0.01 per ft removes the
steady error within ~10 s.  They are a sensible hold over the tables' envelope, not
an optimized design.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from robustfdi.aircraft import envelope
from robustfdi.errors import InputError

THROTTLE_LIMITS = (0.0, 1.0)


@dataclass(frozen=True)
class Autothrottle:
    """Airspeed hold for :func:`robustfdi.aircraft.simulate` (``autothrottle=Autothrottle()``).

    ``kp`` (throttle per ft/s) and ``ki`` (throttle per ft) are the PI gains;
    ``tracking_time_s`` the anti-windup time constant T_t (s; default 2.5 = half the
    integral time kp/ki, inside the range T_d < T_t < T_i Astrom & Hagglund recommend);
    ``vt_ref`` is the held speed: None holds the trim VT, a number (ft/s) a constant,
    a function of time t (s) a schedule.
    """

    kp: float = 0.05
    ki: float = 0.01
    tracking_time_s: float = 2.5
    vt_ref: float | Callable[[float], float] | None = None

    def __post_init__(self):
        for name in ("kp", "ki"):
            if envelope.finite_float(f"autothrottle {name}", getattr(self, name)) < 0.0:
                raise InputError(f"autothrottle {name} must be non-negative, got {getattr(self, name)}")
        if not envelope.finite_float("autothrottle tracking_time_s", self.tracking_time_s) > 0.0:
            raise InputError(f"autothrottle tracking_time_s must be positive, got {self.tracking_time_s}")
        if self.vt_ref is not None and not callable(self.vt_ref):
            envelope.check_speed(self.vt_ref)

    def reference(self, t: float, trim_vt: float) -> float:
        """The held true airspeed (ft/s) at time t."""
        if self.vt_ref is None:
            return trim_vt
        return float(self.vt_ref(t)) if callable(self.vt_ref) else float(self.vt_ref)

    def throttle_and_rate(self, t: float, vt: float, integral: float, trim_vt: float,
                          trim_throttle: float) -> tuple[float, float]:
        """(throttle command in [0, 1], d(integral)/dt) at airspeed ``vt`` and integrator state ``integral``."""
        error = self.reference(t, trim_vt) - vt
        raw = trim_throttle + self.kp * error + self.ki * integral
        low, high = THROTTLE_LIMITS
        throttle = min(max(raw, low), high)
        if self.ki == 0.0:
            return throttle, error
        return throttle, error + (throttle - raw) / (self.ki * self.tracking_time_s)

    def to_dict(self) -> dict:
        reference = None if self.vt_ref is None else ("function of t" if callable(self.vt_ref) else float(self.vt_ref))
        return {"kp": float(self.kp), "ki": float(self.ki), "tracking_time_s": float(self.tracking_time_s),
                "vt_ref": reference}
