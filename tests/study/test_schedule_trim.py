"""The schedule's trim offsets on the flight-path angle (study/schedule_trim.py): the climb-trim
table against the steady-flight kinematics, its feasible range, the interpolation, and gamma
from the air data."""

import math

import numpy as np
import pytest

from robustfdi.aircraft import atmosphere, trim
from robustfdi.errors import InputError
from robustfdi.study.schedule_trim import TRIM_OUTPUTS, climb_trim_table, flight_path_deg, trim_offsets


@pytest.fixture(scope="module")
def table():
    return climb_trim_table(0.5, 10000.0, 0.35)


def test_climb_trims_satisfy_steady_straight_flight(table):
    """In steady straight flight the accelerometer reads the reaction to gravity only:
    an = cos(theta) = cos(alpha + gamma) g, and q = 0 (independent of the aerodynamics)."""
    gammas = np.array(table["gamma_deg"])
    assert 0.0 in gammas and gammas.min() <= -6.0 and gammas.max() >= 24.0
    alpha, q, an = (np.array(table[k]) for k in ("y_alpha_deg", "y_q_deg_s", "y_an_g"))
    np.testing.assert_allclose(an, np.cos(np.radians(alpha + gammas)), atol=1e-6)
    np.testing.assert_allclose(q, 0.0, atol=1e-9)
    # lift ~ W cos(gamma): the trim alpha falls as the climb steepens
    level = list(gammas).index(0.0)
    assert np.all(np.diff(alpha[level:]) < 0)


def test_climb_trim_range_stops_where_the_engine_cannot_trim():
    """Mach 0.3 at 30000 ft needs 94 % throttle in level flight: the table ends at the last
    angle that trims; the next angle of the grid does not (military power is not enough)."""
    from robustfdi.errors import TrimError
    from robustfdi.study.schedule_trim import CLIMB_ANGLES_DEG

    slow_high = climb_trim_table(0.3, 30000.0, 0.35)
    last = slow_high["gamma_deg"][-1]
    assert 0.0 <= last < CLIMB_ANGLES_DEG[-1]
    with pytest.raises(TrimError, match="within throttle"):
        trim(mach=0.3, altitude_ft=30000.0, xcg=0.35, gamma_deg=last + 3.0)


def test_trim_offsets_interpolate_in_gamma_and_hold_the_ends(table):
    grid = table["gamma_deg"]
    exact = np.array([[table[k][i] for k in TRIM_OUTPUTS] for i in range(len(grid))])
    for i, gamma in enumerate(grid):
        np.testing.assert_array_equal(trim_offsets(table, gamma), exact[i])
    np.testing.assert_allclose(trim_offsets(table, 0.5 * (grid[2] + grid[3])), 0.5 * (exact[2] + exact[3]), rtol=1e-12)
    np.testing.assert_array_equal(trim_offsets(table, grid[-1] + 20.0), exact[-1])
    # between the 3-deg angles the linear interpolation is close to the exact trim
    tp = trim(mach=0.5, altitude_ft=10000.0, xcg=0.35, gamma_deg=10.0)
    assert trim_offsets(table, 10.0)[3] == pytest.approx(tp.elevator_deg, abs=2e-3)


def test_flight_path_angle_from_air_data():
    vt = 0.6 * atmosphere.speed_of_sound(15000.0)
    assert flight_path_deg(0.6, 15000.0, vt * math.sin(math.radians(7.5))) == pytest.approx(7.5, rel=1e-12)
    assert flight_path_deg(0.6, 15000.0, -2 * vt) == -90.0
    with pytest.raises(InputError, match="no airspeed"):
        flight_path_deg(0.0, 15000.0, 10.0)
