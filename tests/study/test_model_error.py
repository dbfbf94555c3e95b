"""The F-16's model error along a state history, split by term (robustfdi.study.model_error),
against closed forms of the gravity terms and Taylor's second-order law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robustfdi.aircraft import linearize, trim
from robustfdi.aircraft.data import f16_data
from robustfdi.study.model_error import CHANNELS, model_errors


@pytest.fixture(scope="module")
def level():
    point = trim(vt=502.0, altitude_ft=0.0, xcg=0.35)
    return point, linearize(point, gust=True)


def _states(point, deltas):
    """Trim state plus each row of ``deltas`` (VT, alpha, theta, q), power at trim."""
    base = np.append(np.asarray(point.state[:4], dtype=float), point.power)
    return np.array([base + np.append(d, 0.0) for d in deltas])


def test_a_pitch_attitude_change_alone_is_pure_gravity(level):
    # theta enters the equations only through the weight (the aerodynamics see VT, alpha,
    # q): the whole remainder of a theta-only change is gravity's, in closed form at level
    # trim (gamma_0 = 0): VT' -g (sin dtheta - dtheta), alpha' (g/VT)(cos dtheta - 1)
    point, airframe = level
    assert abs(point.theta_rad - point.alpha_rad) < 1e-9  # level flight
    g = f16_data().gravity
    dtheta = np.radians([-15.0, -5.0, 2.0, 10.0])
    errors = model_errors(point, airframe, _states(point, [[0, 0, d, 0] for d in dtheta]),
                          np.full(dtheta.size, point.elevator_deg))
    gravity, aero = errors["gravity"], errors["aerodynamics"]
    np.testing.assert_allclose(gravity[:, 0], -g * (np.sin(dtheta) - dtheta), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(gravity[:, 1], g / point.vt * (np.cos(dtheta) - 1.0), rtol=1e-9, atol=1e-14)
    assert np.all(gravity[:, 2:] == 0.0)
    # what is left is the difference between the analytic gravity Jacobian and the
    # central-difference A of linearize: rounding level
    assert np.max(np.abs(aero[:, :2] / np.abs(gravity[:, :2]).max(axis=0))) < 1e-6
    assert np.max(np.abs(aero[:, 2:])) < 1e-10
    # 15 deg of dive: (g/VT)(1 - cos 15 deg) = 0.0641 rad/s x 0.0341 = 0.1251 deg/s in alpha'
    assert gravity[0, 1] * 180 / math.pi == pytest.approx(-0.1251, abs=1e-4)


# (an alpha-only change is left out: its alpha' remainders of gravity and of the lift's
# cos alpha cancel to 2e-6 rad/s, where the rest is table-cell noise, not a clean s^2)
@pytest.mark.parametrize("direction", [[30.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.05], [20.0, -0.02, -0.1, 0.02]])
def test_remainder_is_second_order_in_the_excursion(level, direction):
    # Taylor: f(x0 + s d) - f(x0) - J s d = O(s^2) for the smooth model (inside one table
    # cell): halving the excursion quarters every channel's remainder
    point, airframe = level
    d = np.asarray(direction)
    errors = model_errors(point, airframe, _states(point, [d, 0.5 * d]), np.full(2, point.elevator_deg))
    total = errors["gravity"] + errors["aerodynamics"]
    for k, channel in enumerate(CHANNELS):
        if abs(total[0, k]) > 1e-9:
            assert total[0, k] / total[1, k] == pytest.approx(4.0, rel=0.15), channel
