"""Longitudinal equations of motion of the F-16 (paper eqs. 1-7; Stevens & Lewis subroutine F).

State ``[VT ft/s, alpha rad, theta rad, q rad/s, power %]``, inputs throttle
(0-1) and elevator (deg), plus a vertical gust velocity ``w_gust`` (ft/s).
Altitude is an argument of :func:`derivatives_and_an` (the paper's 4-state model
holds it constant); :func:`altitude_rate` gives its kinematics,
h' = VT sin(theta - alpha) (the navigation equation h' = u sin(theta) - v sin(phi)
cos(theta) - w cos(phi) cos(theta) of Stevens & Lewis with v = phi = 0), for a
simulation that carries it as a state.

The forces are the book's body-axis form of eqs. 1-7 with sideslip, roll and
yaw rates zero: with u = VT cos(alpha), w = VT sin(alpha)

    u' = -q w - g sin(theta) + (qbar S CX + T)/m
    w' =  q u + g cos(theta) + qbar S CZ / m
    VT' = (u u' + w w')/VT,  alpha' = (u w' - w u')/VT^2,  theta' = q,
    q' = qbar S cbar CM / Iyy,  power' = PDOT(power, TGEAR(throttle)),

CX = CX(alpha, el) + CXq cbar q/(2VT), CZ = CZ(alpha) - 0.19 el/25 + CZq cbar q/(2VT),
CM = CM(alpha, el) + Cmq cbar q/(2VT) + CZ (xcg_ref - xcg).  The gust enters as
an angle-of-attack perturbation alpha_g = w_gust/VT in the aerodynamic
coefficients only (PAPER_NOTES).  The normal acceleration at the c.g. is
an = -qbar S CZ / (m g) in g (positive up, 1 g in level flight).
"""

from __future__ import annotations

import math

from robustfdi.aircraft import atmosphere, engine
from robustfdi.aircraft.data import F16Data

_DAMPING_ROWS = (0, 1, 2)  # CXq, CZq, Cmq in F16Data.damping


def derivatives_and_an(
    data: F16Data,
    vt: float,
    alpha: float,
    theta: float,
    q: float,
    power: float,
    throttle: float,
    elevator_deg: float,
    altitude_ft: float,
    xcg: float,
    w_gust: float = 0.0,
) -> tuple[float, float, float, float, float, float]:
    """(VT', alpha', theta', q', power', an_g) at one state; all scalars, units as in the module doc."""
    # Python floats: the same IEEE arithmetic as numpy scalars (the solver's state entries)
    # at half the cost per operation
    vt, alpha, theta, q, power = float(vt), float(alpha), float(theta), float(q), float(power)
    qbar, alpha_aero_deg, (cxq, _, cmq), rate_term, cz = _z_force(data, vt, alpha, q, elevator_deg, altitude_ft,
                                                                   w_gust)
    mach = atmosphere.mach(vt, altitude_ft)
    cx = data.cx(alpha_aero_deg, elevator_deg) + rate_term * cxq
    cm = data.cm(alpha_aero_deg, elevator_deg) + rate_term * cmq + cz * (data.xcg_ref - xcg)

    qs = qbar * data.wing_area_ft2
    thrust = engine.thrust(data, power, altitude_ft, mach)
    power_dot = engine.power_rate(power, engine.commanded_power(throttle))

    ca, sa = math.cos(alpha), math.sin(alpha)
    u, w = vt * ca, vt * sa
    g = data.gravity
    accel_z = data.inverse_mass * qs * cz
    u_dot = -q * w - g * math.sin(theta) + data.inverse_mass * (qs * cx + thrust)
    w_dot = q * u + g * math.cos(theta) + accel_z
    vt_dot = u_dot * ca + w_dot * sa
    alpha_dot = (u * w_dot - w * u_dot) / (vt * vt)
    q_dot = data.inverse_iyy * qs * data.chord_ft * cm
    an_g = -accel_z / g
    return vt_dot, alpha_dot, q, q_dot, power_dot, an_g


def _z_force(data: F16Data, vt: float, alpha: float, q: float, elevator_deg: float, altitude_ft: float,
             w_gust: float):
    """(qbar, aerodynamic alpha in deg, damping derivatives (CXq, CZq, Cmq), cbar q / (2 VT), CZ)
    at one state (Python floats): the part of :func:`derivatives_and_an` that the normal
    acceleration needs."""
    qbar = atmosphere.dynamic_pressure(vt, altitude_ft)
    alpha_aero_deg = math.degrees(alpha + w_gust / vt)
    damping = data.damping.lookup_rows(alpha_aero_deg, _DAMPING_ROWS)
    rate_term = data.chord_ft * q * 0.5 / vt
    cz = data.cz(alpha_aero_deg) + data.cz_elevator_per_deg * elevator_deg + rate_term * damping[1]
    return qbar, alpha_aero_deg, damping, rate_term, cz


def normal_acceleration(data: F16Data, vt: float, alpha: float, q: float, elevator_deg: float,
                        altitude_ft: float, w_gust: float = 0.0) -> float:
    """an (g) at one state: the last value of :func:`derivatives_and_an`, to the bit (the same
    operations), without the other forces, the moment and the engine."""
    vt, alpha, q = float(vt), float(alpha), float(q)
    qbar, _, _, _, cz = _z_force(data, vt, alpha, q, elevator_deg, altitude_ft, w_gust)
    return -(data.inverse_mass * (qbar * data.wing_area_ft2) * cz) / data.gravity


def altitude_rate(vt: float, alpha: float, theta: float) -> float:
    """h' (ft/s) = VT sin(theta - alpha): the vertical speed of wings-level flight, gamma = theta - alpha."""
    return vt * math.sin(theta - alpha)
