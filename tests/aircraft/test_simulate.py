"""Nonlinear simulation: agreement with the linearization, actuator limits, controller protocol."""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from robustfdi.aircraft import linearize, simulate, trim
from robustfdi.aircraft.simulate import ELEVATOR_RATE_LIMIT_DEG_S
from robustfdi.errors import InputError


@pytest.fixture(scope="module")
def paper_trim():
    return trim(vt=502.0, altitude_ft=0.0, xcg=0.35)


def doublet(amplitude, start=1.0, width=1.0):
    def u(t):
        if start <= t < start + width:
            return amplitude
        if start + width <= t < start + 2 * width:
            return -amplitude
        return 0.0
    return u


def linear_vs_nonlinear(tp, amplitude, t_final=10.0, tol=1e-9, hold_altitude=True):
    """Max |y_nonlinear - y_linear| per output and the peak linear output excursion, doublet input.

    ``hold_altitude=True`` simulates the model the 4-state linearization describes (altitude fixed)."""
    sys = linearize(tp)
    u = doublet(amplitude)
    run = simulate(tp, t_final, elevator=lambda t: tp.elevator_deg + u(t), actuator=False,
                   rtol=tol, atol=tol * 1e-2, hold_altitude=hold_altitude)
    lin = solve_ivp(lambda t, x: sys.A @ x + sys.B[:, 0] * u(t), (0.0, t_final), np.zeros(4),
                    t_eval=run.t, max_step=0.01, rtol=tol, atol=tol * 1e-2)
    y_lin = (sys.C @ lin.y).T + np.outer([u(t) for t in run.t], sys.D[:, 0])
    error = np.abs(run.outputs - run.outputs[0] - y_lin).max(axis=0)
    return error, np.abs(y_lin).max(axis=0)


def test_half_degree_doublet_matches_linear_model_over_10_s(paper_trim):
    error, peak = linear_vs_nonlinear(paper_trim, 0.5)
    # alpha, q, an within 1.5 % of their peak excursion (measured: 0.77 %, 0.33 %, 0.53 %)
    assert np.all(error < 0.015 * peak), (error, peak)
    # the mismatch is second order: halving the doublet divides it by ~4
    error_quarter, _ = linear_vs_nonlinear(paper_trim, 0.25)
    assert np.all((3.5 < error / error_quarter) & (error / error_quarter < 4.5)), error / error_quarter


def test_altitude_state_keeps_the_doublet_close_to_the_linear_model(paper_trim):
    """With h as a state the density follows the (few-ft) altitude excursion: a first-order effect the
    4-state model leaves out, small here (measured 0.51 %, 0.34 %, 0.50 % of the peak at 0.5 deg)."""
    error, peak = linear_vs_nonlinear(paper_trim, 0.5, hold_altitude=False)
    assert np.all(error < 0.015 * peak), (error, peak)
    held, _ = linear_vs_nonlinear(paper_trim, 0.5)
    assert not np.allclose(error, held, rtol=1e-3)  # the altitude state is really in the loop


def test_trim_is_an_equilibrium_of_the_simulation(paper_trim):
    run = simulate(paper_trim, 5.0)
    np.testing.assert_allclose(run.states, np.tile(paper_trim.state, (run.t.size, 1)), atol=1e-9)
    np.testing.assert_allclose(run.elevator_deg, paper_trim.elevator_deg, atol=1e-12)
    assert run.states.shape == (501, 5) and run.outputs.shape == (501, 3)


def test_actuator_rate_and_position_limits(paper_trim):
    run = simulate(paper_trim, 0.8, elevator=lambda t: -40.0, dt=0.005)
    # 25 (-25 - deflection) exceeds 60 deg/s in size until the deflection is -25 + 60/25 = -22.6 deg
    early = run.t <= 0.3
    slope = np.diff(run.elevator_deg[early]) / np.diff(run.t[early])
    np.testing.assert_allclose(slope, -ELEVATOR_RATE_LIMIT_DEG_S, rtol=1e-4)
    assert run.elevator_deg.min() >= -25.0 - 1e-9
    assert run.elevator_deg[-1] < -24.9
    np.testing.assert_array_equal(run.elevator_command_deg, -40.0)


def test_fault_is_added_at_actuator_output(paper_trim):
    fault = lambda t: 1.0 if t >= 0.5 else 0.0  # noqa: E731
    with_actuator = simulate(paper_trim, 2.0, elevator_fault=fault, rtol=1e-10, atol=1e-12)
    direct = simulate(paper_trim, 2.0, elevator=lambda t: paper_trim.elevator_deg + fault(t), actuator=False,
                      rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(with_actuator.states, direct.states, rtol=1e-7, atol=1e-9)
    after = with_actuator.t >= 0.5
    np.testing.assert_allclose(with_actuator.elevator_deg[after], paper_trim.elevator_deg + 1.0, atol=1e-12)


def test_gust_matches_linear_gust_model(paper_trim):
    sys = linearize(paper_trim, gust=True, gust_output_feedthrough=True)
    gust = doublet(2.0)  # ft/s, i.e. 0.23 deg of alpha_g
    run = simulate(paper_trim, 5.0, gust=gust, actuator=False, rtol=1e-9, atol=1e-11)
    lin = solve_ivp(lambda t, x: sys.A @ x + sys.B[:, 1] * gust(t), (0.0, 5.0), np.zeros(4), t_eval=run.t,
                    max_step=0.01, rtol=1e-9, atol=1e-11)
    y_lin = (sys.C @ lin.y).T + np.outer([gust(t) for t in run.t], sys.D[:, 1])
    peak = np.abs(y_lin).max(axis=0)
    assert np.all(np.abs(run.outputs - run.outputs[0] - y_lin).max(axis=0) < 0.02 * peak)
    np.testing.assert_allclose(run.gust_ft_s, [gust(t) for t in run.t])


class StateSpaceController:
    """u = u_trim + Ck xc + Dk (y - y_trim), xc' = Ak xc + Bk (y - y_trim) (the controller protocol)."""

    def __init__(self, k: control.StateSpace, y_trim, u_trim):
        self.k, self.y_trim, self.u_trim = k, np.asarray(y_trim), u_trim
        self.x0 = np.zeros(k.nstates)

    def derivative(self, t, xc, y):
        return self.k.A @ xc + self.k.B @ (y - self.y_trim)

    def command(self, t, xc, y):
        return self.u_trim + float((self.k.C @ xc + self.k.D @ (y - self.y_trim))[0])


def test_controller_loop_matches_linear_closed_loop(paper_trim):
    """Pitch-rate PI feedback through the actuator; a small gust; nonlinear vs linear closed loop."""
    tp = paper_trim
    plant = linearize(tp, gust=True, gust_output_feedthrough=True)
    actuator = control.ss([[-25.0]], [[25.0]], [[1.0]], [[0.0]], inputs=["u"], outputs=["elevator"])
    # q-feedback with integral action on alpha: stabilizes the +0.0976 pole
    k = control.ss([[0.0]], [[1.0, 0.0, 0.0]], [[1.0]], [[1.5, 0.6, 0.0]], inputs=["alpha", "q", "an"], outputs=["u"])
    loop = control.interconnect([plant, actuator, k], inplist=["w_gust"], outlist=["alpha", "q", "an"])
    assert np.all(loop.poles().real < 0)
    y_trim = simulate(tp, 0.01).outputs[0]
    gust = doublet(2.0)
    run = simulate(tp, 8.0, controller=StateSpaceController(k, y_trim, tp.elevator_deg), gust=gust,
                   rtol=1e-9, atol=1e-11)
    lin = solve_ivp(lambda t, x: loop.A @ x + loop.B[:, 0] * gust(t), (0.0, 8.0), np.zeros(loop.nstates),
                    t_eval=run.t, max_step=0.01, rtol=1e-10, atol=1e-12)
    y_lin = (loop.C @ lin.y).T + np.outer([gust(t) for t in run.t], loop.D[:, 0])
    peak = np.abs(y_lin).max(axis=0)
    error = np.abs(run.outputs - y_trim - y_lin).max(axis=0)
    # measured 0.03 % of the peak for a 2 ft/s gust doublet (second order in the gust size)
    assert np.all(error < 2e-3 * peak), (error, peak)
    assert run.controller_states.shape == (run.t.size, 1)


def test_direct_feedthrough_loop_without_actuator_is_solved(paper_trim):
    tp = paper_trim
    y_trim = simulate(tp, 0.01).outputs[0]
    k = control.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((1, 0)), [[0.0, 0.5, 2.0]])
    run = simulate(tp, 2.0, controller=StateSpaceController(k, y_trim, tp.elevator_deg),
                   gust=lambda t: 3.0 if t > 0.5 else 0.0, actuator=False)
    # the deflection satisfies the loop equation u = u_trim + Dk (y(u) - y_trim) at every sample
    implied = tp.elevator_deg + (run.outputs - y_trim) @ np.array([0.0, 0.5, 2.0])
    np.testing.assert_allclose(run.elevator_deg, implied, atol=1e-9)
    assert math.isclose(run.elevator_deg[0], tp.elevator_deg, abs_tol=1e-12)


@pytest.mark.parametrize("t_final, dt, expected", [(0.3, 0.1, 4), (0.07, 0.01, 8), (1.05, 0.1, 12), (30.0, 0.01, 3001)])
def test_samples_every_dt_and_ends_at_t_final(paper_trim, t_final, dt, expected):
    run = simulate(paper_trim, t_final, dt=dt)
    assert run.t.size == expected and run.t[-1] == t_final and np.all(np.diff(run.t) > 0)
    np.testing.assert_allclose(run.t[:-1], dt * np.arange(expected - 1), atol=1e-12)


# --------------------------------------------------------------------------- altitude, throttle, autothrottle


@pytest.fixture(scope="module")
def stable_trim():
    """A statically stable c.g. (0.25), so open-loop pulls settle into a climb instead of diverging."""
    return trim(mach=0.5, altitude_ft=10000.0, xcg=0.25)


def pull_up(tp, step_deg=0.3, start=1.0):
    return lambda t: tp.elevator_deg - (step_deg if t >= start else 0.0)


def test_altitude_follows_the_flight_path_kinematics(stable_trim):
    """h(t) equals h0 + the integral of VT sin(theta - alpha) over the sampled states (trapezoid rule)."""
    tp = stable_trim
    run = simulate(tp, 10.0, elevator=pull_up(tp), rtol=1e-10, atol=1e-10, dt=0.005, max_step=0.005)
    vt, alpha, theta = run.states[:, 0], run.states[:, 1], run.states[:, 2]
    climb_rate = vt * np.sin(theta - alpha)
    predicted = tp.altitude_ft + np.concatenate(([0.0], np.cumsum(0.5 * (climb_rate[1:] + climb_rate[:-1])
                                                                    * np.diff(run.t))))
    assert run.altitude_ft[-1] - tp.altitude_ft > 100.0  # it really climbs
    np.testing.assert_allclose(run.altitude_ft, predicted, atol=2e-3)
    held = simulate(tp, 10.0, elevator=pull_up(tp), hold_altitude=True)
    np.testing.assert_array_equal(held.altitude_ft, tp.altitude_ft)
    # the density falls with the climb: less lift, so the free-altitude run has a lower flight path
    assert held.states[-1, 2] - held.states[-1, 1] > theta[-1] - alpha[-1]


def test_climb_trim_climbs_at_its_flight_path_angle():
    """A 3-degree climb trim: h' = VT sin(gamma) at t = 0; later the thinner air bends the path down
    slowly (measured: 0.49 ft below the straight line after 281 ft of climb in 5 s)."""
    tp = trim(mach=0.5, altitude_ft=10000.0, xcg=0.25, gamma_deg=3.0)
    run = simulate(tp, 5.0, rtol=1e-10, atol=1e-10)
    climb_rate = tp.vt * math.sin(math.radians(3.0))
    assert math.isclose((run.altitude_ft[1] - tp.altitude_ft) / run.t[1], climb_rate, rel_tol=1e-6)
    straight = tp.altitude_ft + climb_rate * run.t
    deviation = run.altitude_ft - straight
    assert np.all(deviation <= 1e-6) and -deviation[-1] < 0.005 * (straight[-1] - tp.altitude_ft)
    held = simulate(tp, 5.0, hold_altitude=True)
    np.testing.assert_allclose(held.states, np.tile(tp.state, (held.t.size, 1)), atol=1e-8)


def test_trim_altitude_stays_in_level_flight(paper_trim):
    run = simulate(paper_trim, 5.0)
    np.testing.assert_allclose(run.altitude_ft, paper_trim.altitude_ft, atol=1e-9)
    np.testing.assert_array_equal(run.throttle, paper_trim.throttle)


def test_throttle_step_drives_the_engine_lag(stable_trim):
    """Below military power and for errors under 25 %, PDOT is a 1 s lag: P(t) = Pc + (P0 - Pc) e^-(t - t0)."""
    tp = stable_trim
    step = tp.throttle + 0.1
    run = simulate(tp, 4.0, throttle=lambda t: step if t >= 1.0 else tp.throttle, rtol=1e-10, atol=1e-10)
    commanded = 64.94 * step
    after = run.t >= 1.0
    expected = commanded + (tp.power - commanded) * np.exp(-(run.t[after] - 1.0))
    np.testing.assert_allclose(run.states[after, 4], expected, atol=1e-5)
    assert run.states[-1, 0] > tp.vt + 1.0  # more thrust: it accelerates
    np.testing.assert_allclose(run.throttle[after], step)


def test_autothrottle_holds_airspeed_in_a_climb(stable_trim):
    """A 0.3-degree pull-up: the speed falls 30 ft/s in 20 s on a fixed throttle, and stays within
    2 ft/s of the trim speed with the autothrottle (measured 29.9 and 0.99 ft/s)."""
    from robustfdi.aircraft.autothrottle import Autothrottle

    tp = stable_trim
    fixed = simulate(tp, 20.0, elevator=pull_up(tp))
    held = simulate(tp, 20.0, elevator=pull_up(tp), autothrottle=Autothrottle())
    assert np.abs(fixed.states[:, 0] - tp.vt).max() > 20.0
    assert np.abs(held.states[:, 0] - tp.vt).max() < 2.0
    assert held.altitude_ft[-1] > fixed.altitude_ft[-1] + 100.0    # the thrust goes into the climb
    assert held.throttle.max() > tp.throttle + 0.1 and np.all((held.throttle >= 0) & (held.throttle <= 1))
    # a new reference: the loop accelerates to it (within 2 ft/s after 25 s)
    faster = simulate(tp, 25.0, autothrottle=Autothrottle(vt_ref=tp.vt + 20.0))
    assert abs(faster.states[-1, 0] - (tp.vt + 20.0)) < 2.0


def test_throttle_and_autothrottle_bad_input(stable_trim):
    from robustfdi.aircraft.autothrottle import Autothrottle
    from robustfdi.errors import InputError, SimulationError

    tp = stable_trim
    with pytest.raises(InputError, match="either a throttle function or an autothrottle"):
        simulate(tp, 1.0, throttle=lambda t: 0.5, autothrottle=Autothrottle())
    with pytest.raises(InputError, match=r"throttle\(t\) must lie in \[0, 1\], got 1.5"):
        simulate(tp, 1.0, throttle=lambda t: 1.5)
    with pytest.raises(InputError, match="autothrottle kp must be non-negative, got -1"):
        Autothrottle(kp=-1.0)
    with pytest.raises(InputError, match="autothrottle must be an Autothrottle, got dict"):
        simulate(tp, 1.0, autothrottle={"kp": 0.1})
    low = trim(mach=0.4, altitude_ft=0.0, xcg=0.25)
    with pytest.raises(SimulationError, match=r"altitude left the engine tables .* \[-100, 50100\] ft at t="):
        simulate(low, 30.0, elevator=lambda t: low.elevator_deg + 1.0)  # a push-over at sea level


def test_saturated_autothrottle_integral_tracks_back_with_its_time_constant():
    """Back-calculation anti-windup (Astrom & Hagglund sec. 3.5): at the limit d(xi')/d(xi) = -1/T_t,
    never 0 (a zero Jacobian column drove scipy BDF's finite-difference step to overflow: the 200-s
    transition climb stopped at t = 134 s), and xi' = 0 where raw = limit + ki T_t e; unsaturated, xi' = e."""
    from robustfdi.aircraft.autothrottle import Autothrottle

    law = Autothrottle(kp=0.05, ki=0.01, tracking_time_s=2.5, vt_ref=600.0)
    vt, trim_throttle = 500.0, 0.5          # e = 100 ft/s: raw = 0.5 + 5 + 0.01 xi, far above 1
    for xi in (-50.0, 0.0, 80.0):
        throttle, rate = law.throttle_and_rate(0.0, vt, xi, 450.0, trim_throttle)
        step = 1e-3
        slope = (law.throttle_and_rate(0.0, vt, xi + step, 450.0, trim_throttle)[1] - rate) / step
        assert throttle == 1.0
        assert slope == pytest.approx(-1.0 / 2.5, rel=1e-9)
    # the tracking equilibrium: raw = 1 + ki T_t e
    xi_star = (1.0 + 0.01 * 2.5 * 100.0 - trim_throttle - 0.05 * 100.0) / 0.01
    assert law.throttle_and_rate(0.0, vt, xi_star, 450.0, trim_throttle)[1] == pytest.approx(0.0, abs=1e-9)
    throttle, rate = law.throttle_and_rate(0.0, 598.0, 3.0, 450.0, trim_throttle)   # unsaturated
    assert throttle == pytest.approx(0.5 + 0.05 * 2.0 + 0.01 * 3.0) and rate == pytest.approx(2.0)
    with pytest.raises(InputError, match="tracking_time_s must be positive, got 0"):
        Autothrottle(tracking_time_s=0.0)


@settings(max_examples=60, deadline=None)
@given(vt=st.floats(300.0, 900.0), alpha=st.floats(-0.15, 0.6), q=st.floats(-1.0, 1.0),
       elevator=st.floats(-25.0, 25.0), altitude=st.floats(0.0, 40000.0), w_gust=st.floats(-20.0, 20.0))
def test_normal_acceleration_is_the_last_value_of_the_equations_of_motion_to_the_bit(vt, alpha, q, elevator,
                                                                                      altitude, w_gust):
    # the samples of a run take an from normal_acceleration, the integration from derivatives_and_an
    from robustfdi.aircraft.data import f16_data
    from robustfdi.aircraft.dynamics import derivatives_and_an, normal_acceleration

    data = f16_data()
    full = derivatives_and_an(data, vt, alpha, 0.1, q, 50.0, 0.5, elevator, altitude, 0.3, w_gust)
    assert normal_acceleration(data, vt, alpha, q, elevator, altitude, w_gust) == full[5]


def test_sampled_outputs_are_those_of_the_right_hand_side(paper_trim):
    # the samples (an, outputs) come from normal_acceleration: they equal the equations of
    # motion at the sampled state and surface deflection (actuator in the loop, fault on)
    from robustfdi.aircraft.data import f16_data
    from robustfdi.aircraft.dynamics import derivatives_and_an
    from robustfdi.aircraft.simulate import _RAD_TO_DEG

    run = simulate(paper_trim, 2.0, elevator=lambda t: paper_trim.elevator_deg + (1.0 if t >= 0.3 else 0.0),
                   actuator=True, dt=0.05, elevator_fault=lambda t: 0.5 if t >= 1.0 else 0.0)
    data = f16_data()
    for k in (0, 10, 25, len(run.t) - 1):
        vt, alpha, theta, q, power = run.states[k]
        full = derivatives_and_an(data, vt, alpha, theta, q, power, paper_trim.throttle, run.elevator_deg[k],
                                  run.altitude_ft[k], paper_trim.xcg)
        assert run.an_g[k] == full[5]
        assert run.outputs[k].tolist() == [_RAD_TO_DEG * alpha, _RAD_TO_DEG * q, full[5]]
