"""Trim of the F-16 against the book's Table 3.6-3 and the equations of motion."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robustfdi.aircraft import trim
from robustfdi.aircraft.data import f16_data, read_raw_data
from robustfdi.aircraft.dynamics import derivatives_and_an
from robustfdi.aircraft.engine import commanded_power
from robustfdi.errors import TrimError

REFERENCE_CASES = read_raw_data()["reference_trim"]["cases"]


def printed_half_ulp(value: float) -> float:
    """Half a unit in the last printed digit of a table entry (e.g. 0.03691 -> 5e-6)."""
    text = repr(value)
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 0.5 * 10.0 ** (-decimals)


@pytest.mark.parametrize("case", REFERENCE_CASES, ids=lambda c: f"xcg={c['xcg']}")
def test_trim_reproduces_book_table_3_6_3_to_printed_digits(case):
    point = trim(vt=502.0, altitude_ft=0.0, xcg=case["xcg"])
    for field in ("throttle", "elevator_deg", "alpha_rad"):
        printed = case[field]
        assert abs(getattr(point, field) - printed) <= printed_half_ulp(printed), (field, getattr(point, field), printed)
    assert point.theta_rad == point.alpha_rad
    assert point.residual < 1e-10


def test_reported_residual_is_the_equations_of_motion_at_the_trim():
    point = trim(vt=502.0, xcg=0.35)
    derivs = derivatives_and_an(
        f16_data(), point.vt, point.alpha_rad, point.theta_rad, 0.0, point.power,
        point.throttle, point.elevator_deg, point.altitude_ft, point.xcg,
    )
    assert np.linalg.norm(derivs[:5]) < 1e-10
    assert math.isclose(np.linalg.norm([derivs[0], derivs[1], derivs[3]]), point.residual, abs_tol=1e-15)
    assert point.power == commanded_power(point.throttle)
    # level flight: 1 g normal acceleration up to the thrust and drag components (alpha ~ 2 deg)
    assert abs(derivs[5] - 1.0) < 1e-3


def test_mach_and_vt_give_the_same_trim():
    by_mach = trim(mach=0.6, altitude_ft=20000.0)
    by_vt = trim(vt=by_mach.vt, altitude_ft=20000.0)
    assert math.isclose(by_mach.mach, 0.6, rel_tol=1e-14)
    assert math.isclose(by_vt.alpha_rad, by_mach.alpha_rad, rel_tol=1e-9)
    assert by_mach.residual < 1e-10


def test_steady_climb_has_theta_alpha_plus_gamma_and_needs_more_throttle():
    level = trim(vt=502.0)
    climb = trim(vt=502.0, gamma_deg=5.0)
    assert math.isclose(climb.theta_rad, climb.alpha_rad + math.radians(5.0), rel_tol=1e-14)
    assert climb.residual < 1e-10
    # the extra thrust balances W sin(gamma): T_climb - T_level ~ 20500 lbf * sin 5 deg / cos(alpha) terms
    assert climb.throttle > level.throttle + 0.05


def test_to_dict_is_json_safe_and_complete():
    import json

    d = trim().to_dict()
    assert set(d) == {"vt", "mach", "altitude_ft", "xcg", "gamma_deg", "alpha_rad", "theta_rad",
                      "throttle", "elevator_deg", "power", "residual"}
    assert json.loads(json.dumps(d)) == d
    assert d["vt"] == 502.0


@settings(max_examples=40, deadline=None)
@given(mach=st.floats(0.1, 1.0), altitude=st.floats(0.0, 50000.0), xcg=st.floats(0.0, 1.0),
       gamma=st.floats(-30.0, 30.0))
def test_trim_either_converges_within_limits_or_raises_trim_error(mach, altitude, xcg, gamma):
    # (an offline check of 188 such TrimErrors with 30 random least-squares starts each found no missed trim)
    try:
        point = trim(mach=mach, altitude_ft=altitude, xcg=xcg, gamma_deg=gamma)
    except TrimError as error:
        assert "best residual" in str(error)
        return
    assert point.residual < 1e-10
    assert 0.0 <= point.throttle <= 1.0 and abs(point.elevator_deg) <= 25.0
    assert math.isclose(point.theta_rad, point.alpha_rad + math.radians(gamma), rel_tol=1e-12, abs_tol=1e-15)


@pytest.mark.parametrize("mach, altitude_ft, xcg, gamma_deg", [(0.3, 0.0, 0.35, 0.0), (0.3, 30000.0, 0.35, 0.0),
                                                              (0.8, 0.0, 0.25, 0.0), (0.55, 20000.0, 0.40, 5.0)])
def test_newton_trim_equals_bounded_least_squares(mach, altitude_ft, xcg, gamma_deg):
    """The damped Newton path from the fixed start lands on the equilibrium that scipy's bounded
    least squares (trust-region reflective, an independent solver) finds from the same start."""
    from scipy.optimize import least_squares

    from robustfdi.aircraft.atmosphere import speed_of_sound

    point = trim(mach=mach, altitude_ft=altitude_ft, xcg=xcg, gamma_deg=gamma_deg)
    vt, gamma = mach * speed_of_sound(altitude_ft), math.radians(gamma_deg)

    def residual(z):
        d = derivatives_and_an(f16_data(), vt, z[2], z[2] + gamma, 0.0, commanded_power(z[0]), z[0], z[1],
                               altitude_ft, xcg)
        return [d[0], d[1], d[3]]

    alpha_low, alpha_high = (math.radians(a) for a in f16_data().alpha_range_deg)
    reference = least_squares(residual, [0.3, 0.0, math.radians(3.0)], bounds=([0, -25, alpha_low], [1, 25, alpha_high]),
                              x_scale=[0.1, 1.0, 0.05], xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
    assert np.linalg.norm(reference.fun) < 1e-9
    np.testing.assert_allclose([point.throttle, point.elevator_deg, point.alpha_rad], reference.x, rtol=1e-7,
                               atol=1e-9)
    assert point.residual < 1e-10


def test_trim_at_the_throttle_gear_kink():
    # throttle 0.774, just past TGEAR's kink at 0.77 (power 50 %): the least-squares search of
    # the first release stalled there and reported no trim; the residual is met and in limits
    point = trim(mach=0.504348, altitude_ft=32000.0, xcg=0.35, gamma_deg=5.0)
    assert point.residual < 1e-10 and 0.77 < point.throttle < 0.78 and abs(point.elevator_deg) < 25.0
