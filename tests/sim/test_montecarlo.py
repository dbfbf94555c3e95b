"""Monte Carlo calibration and evaluation on the hand-built loop (tests/sim/conftest.py)."""

import math

import control as ct
import numpy as np
import pytest

from robustfdi.errors import InputError, InsufficientRunsError
from robustfdi.fdi.decision import DecisionLogic
from robustfdi.sim.closed_loop import LoopComponents, simulate_linear
from robustfdi.sim.montecarlo import (FaultCase, FdiMonteCarlo, calibrate, clopper_pearson_upper, evaluate,
                                      fdi_loop)
from robustfdi.sim.scenarios import Scenario, SensorNoise, step, zero_signal

W_DIST = ct.ss(ct.tf([0.975, 0.25], [1.0, 0.88, 0.19]))
W_R = ct.ss(ct.tf([2.0, 4.0], [1.0, 20.0]))


@pytest.fixture(scope="module")
def setup(loop):
    gust = np.array([[0.01], [0.001], [0.0], [0.0]])           # a gust column for the 4-state airframe
    airframe = ct.ss(loop.airframe.A, np.hstack([loop.airframe.B, gust]), loop.airframe.C,
                     np.hstack([loop.airframe.D, np.zeros((3, 1))]))
    components = LoopComponents(airframe, loop.actuator, loop.sensors, loop.controller,
                                loop.residual_generator, loop.residual_names)
    return components, FdiMonteCarlo(fdi_loop(components, W_DIST, W_R), 10.0, 0.01, (0.1, 0.1, 0.01), 0.0)


def test_batched_runs_equal_the_single_run_simulator(loop, setup):
    components, mc = setup
    noise = SensorNoise(sample_time=0.01, seed=4)
    scenario = Scenario("s", 10.0, 0.01, elevator_fault=step(1.0, 2.0), noise=noise)
    single = simulate_linear(loop, scenario)
    # same noise samples through the batched path: the rng draws (runs, channel, nt) standard normals
    class Replay:
        def standard_normal(self, *, out):
            out[...] = 0.0
            out[0, :3] = (scenario.noise_inputs() / np.array(noise.std)).T
            return out
    r, u = mc.runs(1, Replay(), elevator_fault=step(1.0, 2.0))
    np.testing.assert_allclose(u[0], single["u"], rtol=0, atol=1e-12 * np.abs(single["u"]).max())
    np.testing.assert_allclose(r[0, 1], single["residual_r_yq"], rtol=0,
                               atol=1e-12 * np.abs(single["residual_r_yq"]).max())


def test_seeded_runs_do_not_depend_on_the_chunk_size(setup):
    _, mc = setup
    r, u = mc.runs(9, np.random.default_rng(5), elevator_fault=step(0.5, 3.0))
    scale = np.abs(r).max()
    for chunk in (1, 4, 100):
        r_c, u_c = mc.runs(9, np.random.default_rng(5), elevator_fault=step(0.5, 3.0), chunk_runs=chunk)
        assert np.abs(r_c - r).max() <= 1e-13 * scale and np.abs(u_c - u).max() <= 1e-13 * np.abs(u).max()
    # the noise of run k is the k-th draw: a shorter campaign is a prefix
    r_2, _ = mc.runs(2, np.random.default_rng(5), elevator_fault=step(0.5, 3.0))
    assert np.abs(r_2 - r[:2]).max() <= 1e-13 * scale


def test_scenario_batch_equals_one_call_per_scenario(setup):
    _, mc = setup
    scenarios = [(step(1.0, 1.0), zero_signal(), zero_signal()), (zero_signal(), step(1.0, 2.0), zero_signal()),
                 (step(1.0, 1.0), zero_signal(), zero_signal()), (zero_signal(), zero_signal(), step(0.2, 4.0))]
    r, u = mc.scenario_runs(scenarios, np.random.default_rng(2))
    rng = np.random.default_rng(2)
    for k, (command, elevator, q) in enumerate(scenarios):
        r_k, u_k = mc.runs(1, rng, command=command, elevator_fault=elevator, q_fault=q)
        np.testing.assert_allclose(r[k], r_k[0], rtol=0, atol=1e-13 * np.abs(r_k).max())
        np.testing.assert_allclose(u[k], u_k[0], rtol=0, atol=1e-13 * np.abs(u_k).max())


def test_false_alarm_rate_matches_its_target_within_binomial_bounds(setup):
    _, mc = setup
    logic = DecisionLogic(("r_u", "r_yq"), 0.01, 0.5, (0.005, 0.03), (1.0, 1.0))
    # 20 alarms per hour on 10-s runs: p = 1 - exp(-20/360) = 0.054 per run (Bonferroni 0.027 each)
    calibrated = calibrate(mc, logic, alarms_per_hour=0.99, n_runs=400, seed=0, tail_count=20)
    target = calibrated.calibration["per_run_probability"]
    assert target == pytest.approx(-math.expm1(-0.99 * 10 / 3600), rel=1e-12)
    result = evaluate(mc, calibrated, [], n_runs=3000, seed=1)
    # per-run probability <= target (Bonferroni is conservative), within a 99.9 % binomial band
    sd = math.sqrt(target * (1 - target) / 3000)
    assert result.false_alarm_rate <= target + 3.3 * sd
    assert result.false_alarm_rate >= 0.5 * target - 3.3 * sd
    assert clopper_pearson_upper(0, 1000) == pytest.approx(1 - 0.05 ** (1 / 1000), rel=1e-9)


def test_drifts_follow_the_noise_when_asked(setup):
    _, mc = setup
    logic = DecisionLogic(("r_u", "r_yq"), 0.01, 0.5, (1.0, 0.01), (1.0, 1.0))
    calibrated = calibrate(mc, logic, alarms_per_hour=0.99, n_runs=200, seed=3, tail_count=20, drift_sigmas=2.0)
    r, _ = mc.runs(200, np.random.default_rng(3))
    sigma = logic.post_filter(r).std(axis=(0, 2))
    assert calibrated.drift[0] == pytest.approx(2.0 * sigma[0], rel=1e-12)     # the cap 1.0 does not bind
    assert calibrated.drift[1] == 0.01 < 2.0 * sigma[1]                         # the cap binds


def test_bad_campaign_input_is_named(setup):
    _, mc = setup
    logic = DecisionLogic(("r_u", "r_yq"), 0.01, 0.5, (0.005, 0.03), (1.0, 1.0))
    with pytest.raises(InputError, match="noise intensities.*-0.1"):
        FdiMonteCarlo(mc.system, 10.0, 0.01, (-0.1, 0.1, 0.01))
    with pytest.raises(InputError, match="noise intensities.*nan"):
        FdiMonteCarlo(mc.system, 10.0, 0.01, (0.1, 0.1, 0.01), float("nan"))
    with pytest.raises(InputError, match=r"in \(0, 1\).*1.5"):
        calibrate(mc, logic, alarms_per_hour=1.5, n_runs=100)
    with pytest.raises(InputError, match="exactly one"):
        calibrate(mc, logic, alarms_per_hour=0.5, probability=0.01, n_runs=100)
    with pytest.raises(InputError, match=r"probability must be in \(0, 1\).*1.2"):
        calibrate(mc, logic, probability=1.2, n_runs=100)
    with pytest.raises(InputError, match="chunk_runs"):
        mc.runs(3, np.random.default_rng(0), chunk_runs=0)
    with pytest.raises(InputError, match="positive integer, got 0"):
        mc.runs(0, np.random.default_rng(0))
    with pytest.raises(InputError, match="triple"):
        mc.scenario_runs([], np.random.default_rng(0))
    with pytest.raises(InsufficientRunsError, match="30 fault-free runs"):
        calibrate(mc, logic, alarms_per_hour=0.01, n_runs=30)
