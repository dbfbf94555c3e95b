"""Delta samples, uncertain loops, the Delta campaign and guaranteed fault sizes (small seeded cases)."""

import math

import control as ct
import numpy as np
import pytest

from robustfdi.errors import InputError, UnstableUncertaintyError
from robustfdi.fdi.decision import DecisionLogic
from robustfdi.fdi.detection_filter import pitch_axis_filters
from robustfdi.fdi.guaranteed import DeltaBound
from robustfdi.robust.norms import freqresp, hinf_norm
from robustfdi.sim.closed_loop import LoopComponents
from robustfdi.sim.lti import simulate_batch
from robustfdi.sim.montecarlo import FaultCase, FdiMonteCarlo, calibrate, fdi_loop, uncertainty_maps
from robustfdi.sim.scenarios import doublet, step, zero_signal
from robustfdi.sim.uncertainty import (check_delta, delta_campaign, guaranteed_fault_size, random_delta,
                                       uncertain_loop, uncertainty_gain, worst_case_delta)

W_DIST = ct.ss(ct.tf([0.975, 0.25], [1.0, 0.88, 0.19]))
W_R = ct.ss(ct.tf([2.0, 4.0], [1.0, 20.0]))
DT, T_FINAL, TAU = 0.01, 12.0, 0.5


@pytest.fixture(scope="module")
def campaign(loop):
    """The hand-built loop (conftest) with the exact (augmented) pitch-axis filter and a gust column."""
    airframe = ct.ss(loop.airframe.A, loop.airframe.B, loop.airframe.C, loop.airframe.D,
                     inputs=["elevator"], outputs=["alpha", "q", "an"])
    detection = pitch_axis_filters(airframe, actuator=ct.tf([25.0], [1.0, 25.0]),
                                   an_sensor=ct.tf([39.27 ** 2], [1, 2 * 0.7 * 39.27, 39.27 ** 2])).augmented
    gust = np.array([[0.01], [0.001], [0.0], [0.0]])
    with_gust = ct.ss(loop.airframe.A, np.hstack([loop.airframe.B, gust]), loop.airframe.C,
                      np.hstack([loop.airframe.D, np.zeros((3, 1))]))
    components = LoopComponents(with_gust, loop.actuator, loop.sensors, loop.controller,
                                detection.residual_generator, tuple(detection.fault_names))
    setup = FdiMonteCarlo(fdi_loop(components, W_DIST, W_R), T_FINAL, DT, (0.1, 0.1, 0.01), 1.0,
                          doublet(1.0, 1.0, 3.0, 5.0))
    residual_map, uncertainty_input = uncertainty_maps(components, W_R)
    bound = DeltaBound.from_systems(residual_map, uncertainty_input, DT, math.exp(-DT / TAU))
    logic = DecisionLogic(tuple(detection.fault_names), DT, TAU, (0.3, 0.1), (1.0, 1.0), bound)
    logic = calibrate(setup, logic, alarms_per_hour=0.9, n_runs=300, seed=0, tail_count=20)
    return setup, logic


def test_random_deltas_are_stable_with_unit_norm():
    rng = np.random.default_rng(2)
    for _ in range(15):
        delta = random_delta(rng)
        assert check_delta(delta) == pytest.approx(1.0, rel=1e-6)


def test_bad_deltas_are_named():
    with pytest.raises(UnstableUncertaintyError, match=r"not stable.*\+0\.5"):
        check_delta(ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]]))
    with pytest.raises(UnstableUncertaintyError, match="= 2 > 1"):
        check_delta(ct.ss(ct.tf([2.0], [1.0, 1.0])))
    with pytest.raises(InputError, match="SISO"):
        check_delta(ct.ss([], [], [], [[1.0, 0.0]]))


def test_worst_case_delta_aligns_the_loop_gain_at_the_mu_peak(campaign):
    setup, _ = campaign
    gain, w0 = uncertainty_gain(setup.system)
    delta = worst_case_delta(setup.system)
    w = np.logspace(-2, 3, 200)
    np.testing.assert_allclose(np.abs(freqresp(delta, w)[:, 0, 0]), 1.0, rtol=1e-9)      # all-pass
    T = uncertain_loop(setup.system, ct.ss([], [], [], [[0.0]]))                            # Delta = 0
    i, o = list(setup.system.input_labels).index("d"), list(setup.system.output_labels).index("v")
    T_vd = ct.ss(setup.system.A, setup.system.B[:, [i]], setup.system.C[[o]], setup.system.D[[o]][:, [i]])
    loop_gain = complex(freqresp(T_vd, np.array([w0]))[0, 0, 0] * freqresp(delta, np.array([w0]))[0, 0, 0])
    assert loop_gain.real == pytest.approx(gain, rel=1e-6) and abs(loop_gain.imag) < 1e-6 * gain
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(T.A)),
                               np.sort_complex(np.linalg.eigvals(setup.system.A)), rtol=1e-9, atol=1e-12)


def test_constant_delta_closes_the_loop_algebraically(campaign):
    setup, _ = campaign
    A, B, C, D = (np.asarray(M) for M in (setup.system.A, setup.system.B, setup.system.C, setup.system.D))
    i, o = list(setup.system.input_labels).index("d"), list(setup.system.output_labels).index("v")
    assert D[o, i] == 0.0
    expected = A + 0.7 * np.outer(B[:, i], C[o])
    closed = uncertain_loop(setup.system, ct.ss([], [], [], [[0.7]]))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(closed.A)),
                               np.sort_complex(np.linalg.eigvals(expected)), rtol=1e-8, atol=1e-10)


def test_batched_delta_runs_equal_a_per_run_simulation_of_the_interconnected_loop(campaign):
    """A fault run and a command run under a random Delta: the batch (uncertain_loop, block
    method, deterministic part added) against one step-by-step run of each on the loop that
    control.interconnect closes around Delta, with the same noise samples."""
    setup, _ = campaign
    draws = np.random.default_rng(12)
    delta = random_delta(draws)
    while delta.nstates == 0:                           # a dynamic Delta
        delta = random_delta(draws)
    named_delta = ct.ss(delta.A, delta.B, delta.C, delta.D, inputs=["v"], outputs=["d"], name="Delta")
    system = ct.ss(setup.system.A, setup.system.B, setup.system.C, setup.system.D, name="loop",
                   inputs=list(setup.system.input_labels), outputs=list(setup.system.output_labels))
    labels = [name for name in setup.system.input_labels if name != "d"]
    outputs = list(setup.system.output_labels)
    reference_loop = ct.interconnect([system, named_delta], inplist=labels, outlist=outputs, inputs=labels,
                                     outputs=outputs, check_unused=False)
    scenarios = [(setup.command, step(1.0, 6.0), zero_signal()), (doublet(5.0, 1.0, 3.0, 5.0), zero_signal(),
                                                                  zero_signal())]
    r, u = setup.scenario_runs(scenarios, np.random.default_rng(9), system=uncertain_loop(setup.system, delta))
    rng = np.random.default_rng(9)
    t = setup.time
    std = np.array([*setup.noise_std, setup.gust_std])[:, None]
    for k, scenario in enumerate(scenarios):
        noise = rng.standard_normal((4, t.size)) * std
        inputs = np.vstack([[signal(t) for signal in scenario], noise])
        y = simulate_batch(reference_loop, DT, inputs, foh_inputs=range(3, 7), method="step")
        np.testing.assert_allclose(r[k], y[:2], rtol=0, atol=1e-12 * np.abs(y[:2]).max())
        np.testing.assert_allclose(u[k], y[2], rtol=0, atol=1e-12 * np.abs(y[2]).max())


def test_no_admissible_delta_raises_an_alarm_and_faults_are_still_found(campaign):
    setup, logic = campaign
    assert uncertainty_gain(setup.system)[0] < 1
    commands = {"doublet 1": doublet(1.0, 1.0, 3.0, 5.0), "doublet 5": doublet(5.0, 1.0, 3.0, 5.0)}
    faults = [FaultCase("elevator", 0, 6.0, elevator_fault=step(1.0, 6.0))]
    result = delta_campaign(setup, logic, n_deltas=6, commands=commands, faults=faults, seed=4)
    assert result.n_deltas == 7 and result.unstable_loops == 0
    assert result.fault_free_runs == 14 and result.false_alarms == 0
    assert result.detection["elevator"]["detection_rate"] == 1.0
    assert result.detection["elevator"]["isolation_rate"] == 1.0


def test_guaranteed_fault_sizes(campaign):
    setup, logic = campaign
    # q-sensor: the uncertainty does not reach the q residual (gain ~ 0), so a finite size exists
    assert logic.delta_bound.gains[1] < 1e-6 * logic.delta_bound.gains[0]
    make_q = lambda a: FaultCase("q", 1, 6.0, q_fault=step(a, 6.0))  # noqa: E731
    size = guaranteed_fault_size(setup, logic, make_q, name="q", unit="deg/s", residual=1, onset=6.0,
                                 n_noise_runs=40, rtol=2e-2)
    assert 0.01 < size.amplitude < 1.0 and size.asymptotic_margin > 0.5
    assert size.detection_delay <= T_FINAL - 6.0
    # that size is detected, noise free, under the worst-case and random Delta
    quiet = FdiMonteCarlo(setup.system, T_FINAL, DT, (0.0, 0.0, 0.0), 0.0, setup.command)
    rng = np.random.default_rng(0)
    for delta in [worst_case_delta(setup.system)] + [random_delta(rng) for _ in range(4)]:
        r, u = quiet.runs(1, rng, q_fault=step(size.amplitude, 6.0), system=uncertain_loop(setup.system, delta))
        index, decided = logic.decide(r, u, start=600)
        assert index[0] >= 600 and decided[0] == 1
    # elevator: the bound grows with the fault's own command, so a size exists only for a positive margin
    make_e = lambda a: FaultCase("e", 0, 6.0, elevator_fault=step(a, 6.0))  # noqa: E731
    elevator = guaranteed_fault_size(setup, logic, make_e, name="e", unit="deg", residual=0, onset=6.0,
                                     n_noise_runs=40, rtol=2e-2)
    assert (elevator.asymptotic_margin > 0) == math.isfinite(elevator.amplitude)


def test_thresholds_hold_against_the_worst_admissible_uncertainty_residual(campaign):
    """calibrate fits the peaks of the statistic without the dead zone, the one the dead-zoned
    statistic is pathwise below under any |r_delta| <= b.  The worst such r_delta, b sign(n),
    makes the dead-zoned statistic equal to it exactly, so the false-alarm rate under it is the
    target's (binomial band).  The dead-zoned noise-only peaks (the former fit) give thresholds
    that this r_delta exceeds far more often than the target: they do not bound the Delta case."""
    setup, logic = campaign
    p = 0.05                                            # per run, empirical quantile (400 x 0.025 >= 10)
    calibrated = calibrate(setup, logic, probability=p, n_runs=400, seed=5, tail_count=10)
    without = DecisionLogic(logic.residuals, DT, TAU, calibrated.drift, (1.0, 1.0))
    assert calibrated.thresholds == calibrate(setup, without, probability=p, n_runs=400, seed=5,
                                              tail_count=10).thresholds
    r, u = setup.runs(2000, np.random.default_rng(11))
    z = logic.post_filter(r)
    b = logic.bound(u)
    worst = calibrated.statistic(z + b * np.sign(z), u, filtered=True)
    np.testing.assert_allclose(worst, without.statistic(z, filtered=True), rtol=0, atol=1e-12)
    h = np.asarray(calibrated.thresholds)
    rate = np.mean((worst / h[None, :, None]).max(axis=(1, 2)) > 1)
    sd = math.sqrt(p * (1 - p) / 2000)
    assert 0.5 * p - 3.3 * sd <= rate <= p + 3.3 * sd
    r0, u0 = setup.runs(400, np.random.default_rng(5))
    dead_zoned = calibrated.statistic(r0, u0).max(axis=2)
    former = np.maximum(np.quantile(dead_zoned, 1 - p / 2, axis=0), 1e-12)
    assert np.mean((worst / former[None, :, None]).max(axis=(1, 2)) > 1) > 2 * p
