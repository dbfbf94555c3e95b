"""The nonlinear-vs-linear diagnosis (robustfdi.study.nonlinear_deviation), on a short
version of the paper's fault run with the paper's H-infinity controller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robustfdi.errors import InputError
from robustfdi.fdi.detection_filter import pitch_axis_filters
from robustfdi.sim.scenarios import paper_scenarios
from robustfdi.study.evaluation import loop_components
from robustfdi.study.nonlinear_deviation import diagnose, scaled_scenario


@pytest.fixture(scope="module")
def loop(hinf_four_state_loop):
    return hinf_four_state_loop


def _short(elevator_fault=1.0, **noise):
    # both faults and the doublet within 12 s; 3 s of the elevator fault's aftermath
    runs = paper_scenarios(t_final=12.0, command_times=(1.0, 2.0, 3.0), elevator_fault=(elevator_fault, 9.0),
                           q_fault=(0.2, (4.0, 6.0, 8.0)), **noise)
    return runs["faults_noise" if noise else "faults"]


@pytest.fixture(scope="module")
def diagnosed(loop, tmp_path_factory):
    plant, components = loop
    return diagnose(components, _short(), plant.trim_point, scale=0.5,
                    path=tmp_path_factory.mktemp("diagnosis") / "d.png")


def test_departure_of_the_smooth_nonlinearity_is_second_order(loop, diagnosed):
    # with the actuator limits idle, a smooth nonlinearity's departure from the
    # linearization is quadratic in the amplitude (Taylor): relative departure ~ amplitude,
    # exponent 1; measured 0.93-1.07 on every signal at full length (docs/VALIDATION.md)
    _, components = loop
    diagnosis, path = diagnosed
    assert path.exists() and path.stat().st_size > 10_000
    assert diagnosis.noise_free
    assert diagnosis.max_actuator_rate_deg_s < diagnosis.rate_limit_deg_s
    assert diagnosis.max_elevator_abs_deg < diagnosis.position_limit_deg
    for signal, exponent in diagnosis.exponent.items():
        assert exponent == pytest.approx(1.0, abs=0.25), signal
        assert diagnosis.relative_deviation_scaled[signal] < diagnosis.relative_deviation[signal]
    assert diagnosis.cause.startswith("nonlinear flight dynamics")
    data = diagnosis.to_dict()
    assert set(data["exponent"]) == {"q", "alpha", "elevator", *components.residual_signals}


def test_limits_reported_idle_really_are_idle(loop, diagnosed, monkeypatch):
    # independent of the diagnosis' rate estimate: with the actuator's rate and position
    # limits removed the nonlinear run is the same, so they cannot cause the departure
    from robustfdi.aircraft import simulate as simulate_module
    from robustfdi.sim.closed_loop import simulate_nonlinear

    plant, components = loop
    diagnosis, _ = diagnosed
    assert diagnosis.max_actuator_rate_deg_s < diagnosis.rate_limit_deg_s
    limited = simulate_nonlinear(components, _short(), plant.trim_point, hold_altitude=True)
    module = __import__("importlib").import_module(simulate_module.__module__)
    monkeypatch.setattr(module, "ELEVATOR_RATE_LIMIT_DEG_S", 1e9)
    monkeypatch.setattr(module, "ELEVATOR_LIMIT_DEG", 1e9)
    free = simulate_nonlinear(components, _short(), plant.trim_point, hold_altitude=True)
    for signal in ("q", "elevator", *components.residual_signals):
        np.testing.assert_allclose(free[signal], limited[signal], rtol=0, atol=1e-9)


def test_runs_handed_in_give_the_same_diagnosis(loop, diagnosed):
    # the study hands the check's full-amplitude runs to the diagnosis instead of having
    # them simulated again: the record must be the one diagnose computes on its own
    from robustfdi.sim.closed_loop import closed_loop, simulate_linear, simulate_nonlinear

    plant, components = loop
    scenario = _short()
    system = closed_loop(components)
    linear = simulate_linear(components, scenario, system)
    nonlinear = simulate_nonlinear(components, scenario, plant.trim_point, hold_altitude=True)
    reused, path = diagnose(components, scenario, plant.trim_point, scale=0.5, linear=linear, nonlinear=nonlinear,
                            system=system)
    assert path is None
    assert reused.to_dict() == diagnosed[0].to_dict()
    with pytest.raises(InputError, match="hold_altitude"):
        diagnose(components, scenario, plant.trim_point, nonlinear=linear)
    free = simulate_nonlinear(components, scenario, plant.trim_point, hold_altitude=False)
    with pytest.raises(InputError, match="altitude free"):
        diagnose(components, scenario, plant.trim_point, nonlinear=free)
    shorter = paper_scenarios(t_final=6.0)["faults"]
    with pytest.raises(InputError, match="samples"):
        diagnose(components, scenario, plant.trim_point, linear=simulate_linear(components, shorter, system))
    # the half-amplitude nonlinear run made elsewhere (the study's background worker), as a
    # function: the same record; a run of another amplitude is refused
    scaled = simulate_nonlinear(components, scaled_scenario(scenario, 0.5), plant.trim_point, hold_altitude=True)
    handed, _ = diagnose(components, scenario, plant.trim_point, scale=0.5, linear=linear, nonlinear=nonlinear,
                         system=system, nonlinear_scaled=lambda: scaled)
    assert handed.to_dict() == diagnosed[0].to_dict()
    with pytest.raises(InputError, match="same samples, command and faults"):
        diagnose(components, scenario, plant.trim_point, scale=0.5, linear=linear, nonlinear=nonlinear,
                 system=system, nonlinear_scaled=nonlinear)


def test_bad_input(loop):
    plant, components = loop
    with pytest.raises(InputError, match="scale"):
        diagnose(components, _short(), plant.trim_point, scale=1.5)
    with pytest.raises(InputError, match="noise"):
        diagnose(components, _short(noise_std=(0.1, 0.1, 0.01)), plant.trim_point)


def test_term_decomposition_adds_up_to_the_observed_departure(loop, diagnosed):
    # the nonlinear run is the linear loop plus the model error e(t) as an input: injected
    # into the linear loop, e reproduces every signal of the nonlinear run, and the parts
    # of the terms add up to the observed departure at its peak
    _, components = loop
    diagnosis, _ = diagnosed
    parts = diagnosis.decomposition
    assert set(parts.signals) == {"q", "alpha", "elevator", *components.residual_signals}
    for signal in parts.signals:
        observed, scale = parts.observed_peak[signal], parts.linear_peak[signal]
        # the same departure as the check's (relative to the same linear peak)
        assert observed / scale == pytest.approx(diagnosis.relative_deviation[signal], rel=1e-6)
        assert parts.superposition_mismatch[signal] < 1e-3, signal
        total = sum(parts.term_at_peak[signal].values())
        assert abs(abs(total) - observed) <= parts.superposition_mismatch[signal] * scale + 1e-12, signal
        finer = sum(v for k, v in parts.channel_at_peak[signal].items())
        assert finer == pytest.approx(total, rel=1e-9, abs=1e-15), signal
        assert parts.dominant_term(signal) in ("gravity", "aerodynamics")
    data = diagnosis.to_dict()["decomposition"]
    assert set(data["term_peak"]["q"]) == {"gravity", "aerodynamics"}


def test_elevator_fault_rejection_matches_the_study_loop(loop, diagnosed):
    # independent construction: the study's closed loop (sim.closed_loop) at the same
    # frequencies, from f_elevator to q
    from robustfdi.sim.closed_loop import closed_loop

    _, components = loop
    diagnosis, _ = diagnosed
    rejection = diagnosis.elevator_fault_rejection
    system = closed_loop(components)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (system.A, system.B, system.C, system.D))
    j, i = list(system.input_labels).index("f_elevator"), list(system.output_labels).index("q")
    for w, gain in zip(rejection["frequencies_rad_s"], rejection["q_deg_s_per_deg"]):
        reference = abs(C[i] @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B[:, j]) + D[i, j])
        assert gain == pytest.approx(reference, rel=1e-8)
    # q = theta' on the airframe: |theta| = |q| / w (both from the loop with model-error inputs)
    for w, q, theta in zip(rejection["frequencies_rad_s"], rejection["q_deg_s_per_deg"],
                           rejection["theta_deg_per_deg"]):
        assert theta == pytest.approx(q / w, rel=1e-8)
    poles = np.linalg.eigvals(A)
    assert rejection["slowest_pole"][0] == pytest.approx(poles.real[np.argmin(np.abs(poles.real))], rel=1e-8)


def test_exact_q_residual_reads_slow_offsets_by_the_flight_path_kinematics(loop):
    # an exact filter's q residual must be blind to the elevator fault, also statically:
    # its static row h has h_q = 1 and h . G_el(0) = 0; what it makes of a slow an offset
    # is, to leading order, the wings-level kinematics q = gamma' = (g / VT)(an - cos gamma):
    # -57.3 g/VT = -3.672 deg/s per g.  Measured: -3.611 (this 7-state design), -3.655 (the
    # noise-optimal one, docs/VALIDATION.md, "The nonlinear-vs-linear check"); the rest is the linear model's thrust and
    # drag terms in its low-frequency q-an relation, which the kinematics leaves out.
    import control as ct

    from robustfdi.aircraft.data import f16_data
    from robustfdi.study.model_error import residual_static_rows

    plant, components = loop
    af = plant.airframe
    G = ct.ss(af.A, af.B[:, [0]], af.C, af.D[:, [0]], states=list(af.state_labels), inputs=["elevator"],
              outputs=list(af.output_labels))
    augmented = pitch_axis_filters(G, actuator=plant.actuator, an_sensor=plant.sensors["an"]).augmented
    rows = residual_static_rows(loop_components(plant, components.controller, augmented))
    h = np.asarray(rows["residual_q_sensor"])
    static_elevator = np.asarray(af.C) @ np.linalg.solve(-np.asarray(af.A), np.asarray(af.B)[:, 0]) + np.asarray(af.D)[:, 0]
    assert h[1] == pytest.approx(1.0, abs=1e-9)
    assert abs(h @ static_elevator) < 1e-9 * np.abs(h).max() * np.abs(static_elevator).max()
    kinematics = -math.degrees(f16_data().gravity / plant.trim_point.vt)
    assert h[2] == pytest.approx(kinematics, rel=0.02)
