"""Why ``nonlinear_vs_linear`` fails with the mu 1.3594 D-K controller, and why no candidate
fix is legitimate: the numbers of docs/VALIDATION.md, "The nonlinear-vs-linear check".

    PYTHONPATH=src python3 benchmarks/bench_nonlinear_check.py [--design-dir DIR]
        [--evaluations N] [--skip-dk]

``--design-dir``: a ``robustfdi reproduce``/``design`` output holding controller.json (the
D-K controller); without it D-K runs here with the preset's ``[dk]`` settings (~5 s CPU).
Sections:

1. the diagnosis of the study's fault run (robustfdi.study.nonlinear_deviation): the q
   residual's departure split by nonlinear term, the loop's elevator-offset rejection,
   the residuals' static rows;
2. candidate (a), the exact filter's design freedom (robustfdi.fdi.noise_optimal): the
   q residual's static row against every free parameter, then Nelder-Mead over all of
   them (eigenvalues >= 3 rad/s, decoupling 1e-8) *minimizing the q residual's departure
   on this run* (the recorded model error e(t) through the filter's error system);
3. candidate (b), the gravity term as a decoupled nuisance: the invariant zeros of
   (A, [b_elevator, e_alpha'], [C_alpha; C_an]);
4. candidate (c), the controller: mu_RP and the elevator-offset rejection of the D-K
   iterates (the descent 1.524 -> 1.359) (``--skip-dk`` leaves it out); with
   ``--offset-weights c1 c2 ...`` also D-K on the paper's plant plus an actuator-offset
   performance input (entering as the uncertainty input d does, weight c), its
   controller's mu_RP re-analysed on the paper's plant.

Uses private helpers of robustfdi.fdi.noise_optimal (the search's parameter encoding).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import control as ct
import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).parent))
from _pitch_loop import load_statespace  # noqa: E402

from robustfdi.fdi import noise_optimal as no  # noqa: E402
from robustfdi.fdi.faults import as_fault_set, plant_with_dynamics, sensor_fault  # noqa: E402
from robustfdi.fdi.pitch_axis_variants import (ACTUATOR_TF, AN_SENSOR_TF, PAPER_NOISE_OPTIMUM,  # noqa: E402
                                               _canonical, elevator_only)
from robustfdi.sim.closed_loop import simulate_lti, simulate_nonlinear  # noqa: E402
from robustfdi.sim.scenarios import scenarios_from_preset  # noqa: E402
from robustfdi.study.evaluation import loop_components, noise_std  # noqa: E402
from robustfdi.study.model_error import elevator_fault_rejection, model_errors  # noqa: E402
from robustfdi.study.nonlinear_deviation import diagnose  # noqa: E402


def study_objects(design_dir):
    from robustfdi.preset import load_preset
    from robustfdi.robust.plant import pitch_axis_plant
    from robustfdi.study.pitch_axis import study_filters

    preset = load_preset("paper")
    plant = pitch_axis_plant(preset)
    if design_dir is not None:
        K = load_statespace(Path(design_dir) / "controller.json")
    else:
        from robustfdi.robust.dk import dksyn
        s = preset["dk"]
        K = dksyn(plant.P, plant.nmeas, plant.ncon, [list(b) for b in plant.blocks], max_iter=s["max_iter"],
                  max_dscale_order=s["max_dscale_order"], tol=s["tol"], patience=s["patience"],
                  w=np.geomspace(s["w_min"], s["w_max"], s["n_frequencies"])).K
    filters, main, model = study_filters(plant, preset)
    return preset, plant, K, filters, main, model


def section_diagnosis(preset, plant, K, filters, main):
    components = loop_components(plant, K, filters[main])
    scenario = scenarios_from_preset(preset["scenario"], noise_std(plant))["faults"]
    started = time.process_time()
    diagnosis, _ = diagnose(components, scenario, plant.trim_point)
    print(f"1. diagnosis ({time.process_time() - started:.1f} s CPU): {diagnosis.cause}")
    d = diagnosis.decomposition
    for signal in d.signals:
        channels = ", ".join(f"{k} {v:+.4f}" for k, v in d.channel_at_peak[signal].items())
        print(f"   {signal}: departure {d.observed_peak[signal]:.4f} at {d.peak_time_s[signal]:.2f} s "
              f"(superposition miss {d.superposition_mismatch[signal]:.1e} of the linear peak); {channels}")
    print(f"   elevator-offset rejection: {diagnosis.elevator_fault_rejection}")
    print(f"   residual static rows (y_alpha, y_q, y_an): {diagnosis.residual_static_rows}")
    return components, scenario


def _design_problem(plant, model):
    airframe = plant.airframe
    actuator, an_sensor = _canonical(plant.actuator, ACTUATOR_TF), _canonical(plant.sensors["an"], AN_SENSOR_TF)
    aug = plant_with_dynamics(elevator_only(airframe), {"elevator": actuator}, {"an": an_sensor})
    faults = [aug.actuator_output_fault("elevator", "elevator"), sensor_fault("q_sensor", "q")]
    problem = no._Problem(aug.plant, as_fault_set(faults), model, 3.0, {"decoupling_tol": 1e-8})
    problem.set_dimensions(problem.design(PAPER_NOISE_OPTIMUM, screen=True))
    return aug, problem


def _static_q_row(detection):
    A, C = np.asarray(detection.plant.A), np.asarray(detection.plant.C)
    M = np.eye(C.shape[0]) + C @ np.linalg.solve(A - detection.D @ C, detection.D)
    return (detection.T @ M)[1]


def section_filter(plant, components, scenario, model, evaluations):
    from robustfdi.aircraft import simulate

    aug, problem = _design_problem(plant, model)
    x0 = problem.encode(PAPER_NOISE_OPTIMUM)
    base = _static_q_row(problem.design(problem.decode(x0), screen=False))
    worst = 0.0
    for k in range(x0.size):
        x = x0.copy()
        x[k] += 1e-3
        try:
            worst = max(worst, float(np.max(np.abs(_static_q_row(problem.design(problem.decode(x), screen=False))
                                                   - base)) / 1e-3))
        except no._CANDIDATE_ERRORS:
            pass
    print(f"2. (a) q residual's static row {np.round(base, 5).tolist()}; largest derivative over the "
          f"{x0.size} free parameters: {worst:.2e} per unit")
    kept = {}

    def recording(*args, **kwargs):
        kept["run"] = simulate(*args, **kwargs)
        return kept["run"]

    simulate_nonlinear(components, scenario, plant.trim_point, simulate=recording, hold_altitude=True)
    errors = model_errors(plant.trim_point, components.airframe, kept["run"].states, kept["run"].elevator_deg)
    channels = sum(errors.values())
    A7, C_af = np.asarray(aug.plant.A), np.asarray(plant.airframe.C)
    j = int(np.argmax(np.abs(C_af[2])))
    directions = np.zeros((7, 5))
    directions[:4, :4] = np.eye(4)
    directions[5:7, 4] = A7[5:7, j] / C_af[2, j]   # the an error enters through the an sensor
    nt = channels.shape[0]

    def departure(x):
        params = problem.decode(x)
        try:
            filt = problem.design(params, screen=True)
        except no._CANDIDATE_ERRORS:
            return 1e3
        generator = no._post_filtered_generator(filt, params.post_filter_bandwidths)
        if not filt.decoupling.decoupled or no._slowest_decay_violated(generator, 3.0):
            return 1e3
        err = no.post_filtered_error_system(filt, params.post_filter_bandwidths)
        B = np.zeros((err.nstates, 5))
        B[:7] = directions
        system = ct.ss(err.A, B, np.asarray(err.C)[[1]], np.zeros((1, 5)))
        return float(np.max(np.abs(simulate_lti(system, scenario.dt, np.zeros((nt, 0)), channels, (),
                                                range(5)))))

    start = departure(x0)
    started = time.process_time()
    result = minimize(departure, x0, method="Nelder-Mead",
                      options={"maxfev": evaluations, "adaptive": True, "xatol": 1e-4, "fatol": 1e-7,
                               "initial_simplex": problem.initial_simplex(x0)})
    print(f"   departure of the q residual (deg/s; fault 0.2): the study's filter {start:.5f}; minimized over the "
          f"design freedom ({result.nfev} evaluations, {time.process_time() - started:.0f} s CPU): {result.fun:.5f} "
          f"= {result.fun / 0.2:.4f} of the fault (limit 0.1)")
    return aug


def section_nuisance(aug):
    A, C = np.asarray(aug.plant.A), np.asarray(aug.plant.C)
    b, d = aug.input_directions[:, 0], aug.input_feedthrough[:, 0]
    e_alpha = np.eye(A.shape[0])[1]
    system = ct.ss(A, np.column_stack([b, e_alpha]), C[[0, 2]], np.column_stack([d[[0, 2]], [0.0, 0.0]]))
    zeros = np.sort_complex(ct.zeros(system))
    print(f"3. (b) invariant zeros of (A, [b_elevator, e_alpha'], [C_alpha; C_an]): "
          f"{[complex(round(z.real, 4), round(z.imag, 4)) for z in zeros]}")


def section_controller(plant, filters, main):
    from robustfdi.robust.dk import dksyn

    w = np.geomspace(1e-6, 1e3, 181)
    print("4. (c) D-K iterates (dscale order 4, preset grid): mu_RP, |f_elevator -> q| (deg/s per deg) at "
          "0.01/0.03/0.1 rad/s")
    for iterations in range(3, 9):
        dk = dksyn(plant.P, plant.nmeas, plant.ncon, [list(b) for b in plant.blocks], max_iter=iterations,
                   max_dscale_order=4, tol=0.0, patience=99, w=w)
        rejection = elevator_fault_rejection(loop_components(plant, dk.K, filters[main]))
        print(f"   {iterations} iterations: mu_RP {dk.mu_peak:.4f}, "
              f"{[round(g, 4) for g in rejection['q_deg_s_per_deg']]}, slowest pole {rejection['slowest_pole']}")


def section_offset_channel(plant, filters, main, weights):
    from robustfdi.robust.dk import dksyn
    from robustfdi.robust.mu import mu_analysis
    from robustfdi.robust.norms import lft_lower

    P = plant.P
    A, B, C, D = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    d = list(P.input_labels).index("d")
    performance = [plant.blocks[1][0] + 1, plant.blocks[1][1]]
    for weight in weights:
        # the offset input goes last among the exogenous ones (just before the control input)
        at = P.ninputs - plant.ncon
        extended = ct.ss(A, np.insert(B, at, weight * B[:, d], axis=1), C, np.insert(D, at, weight * D[:, d], axis=1))
        dk = dksyn(extended, plant.nmeas, plant.ncon, [list(plant.blocks[0]), performance], max_iter=15,
                   max_dscale_order=4, tol=0.0, patience=1, w=np.geomspace(1e-6, 1e3, 181))
        rp = mu_analysis(lft_lower(P, dk.K, plant.nmeas, plant.ncon), [list(b) for b in plant.blocks]).rp_peak
        rejection = elevator_fault_rejection(loop_components(plant, dk.K, filters[main]))
        print(f"   offset weight {weight:g}: {rp.lower:.4f} <= mu_RP (paper's plant) <= {rp.upper:.4f}, "
              f"|f_elevator -> q| {[round(g, 4) for g in rejection['q_deg_s_per_deg']]}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design-dir", default=None)
    parser.add_argument("--evaluations", type=int, default=400)
    parser.add_argument("--skip-dk", action="store_true")
    parser.add_argument("--offset-weights", type=float, nargs="*", default=())
    args = parser.parse_args()
    preset, plant, K, filters, main_filter, model = study_objects(args.design_dir)
    components, scenario = section_diagnosis(preset, plant, K, filters, main_filter)
    aug = section_filter(plant, components, scenario, model, args.evaluations)
    section_nuisance(aug)
    if not args.skip_dk:
        section_controller(plant, filters, main_filter)
        section_offset_channel(plant, filters, main_filter, args.offset_weights)


if __name__ == "__main__":
    main()
