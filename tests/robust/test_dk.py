"""D-K iteration (robustfdi.robust.dk) on the Skogestad & Postlethwaite distillation column.

Skogestad & Postlethwaite, *Multivariable Feedback Control* (2nd ed.), Table 8.1 plant and
the robust-performance setup of their D-K example (sec. 8.12.4): G = 1/(75s+1) G0,
input uncertainty W_I = (s+0.2)/(0.5s+1) I (two scalar blocks), performance
W_P = (s/2+0.05)/s I, shifted to (s/2+0.05)/(s+1e-5).  Published: first H∞ step
γ ≈ 1.18, D-K reaches peak μ ≈ 1.02 (S&P); dkpy's published run reaches 1.036.
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

from robustfdi.errors import InputError
from robustfdi.robust.dk import DKResult, default_frequency_grid, dksyn
from robustfdi.robust.dscale import invert_biproper, scale_plant
from robustfdi.robust.mu import mussv
from robustfdi.robust.norms import freqresp, hinf_norm, lft_lower

BLOCKS = [[1, 1], [1, 1], [2, 2]]
GRID = np.logspace(-3, 3, 61)  # the grid of S&P's and dkpy's example


def sp_distillation_rp():
    """Generalized plant, inputs [u_Δ (2), w (2), u (2)], outputs [W_I u, W_P e, −e],
    e = G (u + u_Δ) + w; 6 states."""
    G0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    s = control.tf("s")
    lag = control.ss(1 / (75 * s + 1))
    G = control.append(lag, lag) * control.ss([], [], [], G0)
    Wi = control.ss((s + 0.2) / (0.5 * s + 1))
    Wp = control.ss((s / 2 + 0.05) / (s + 1e-5))
    I2, Z2 = np.eye(2), np.zeros((2, 2))
    e_map = G * control.ss([], [], [], np.hstack([I2, Z2, I2])) + control.ss([], [], [], np.hstack([Z2, I2, Z2]))
    rows = control.append(control.append(Wi, Wi) * control.ss([], [], [], np.hstack([Z2, Z2, I2])),
                          control.append(Wp, Wp) * e_map, -e_map)
    return control.minreal(rows * control.ss([], [], [], np.vstack([np.eye(6)] * 3)), verbose=False)


@pytest.fixture(scope="module")
def distillation():
    return sp_distillation_rp()


@pytest.fixture(scope="module")
def dk_result(distillation) -> DKResult:
    return dksyn(distillation, 2, 2, BLOCKS, w=GRID, max_dscale_order=4, max_iter=8)


def test_plant_reproduces_sp_inverse_based_controller_mu(distillation):
    # S&P: the inverse-based controller K = 0.7 (75s+1)/s G0^-1 has peak mu_RP ≈ 5.77
    G0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    k = control.ss(control.tf([0.7 * 75, 0.7], [1, 1e-5]))
    K = control.append(k, k) * control.ss([], [], [], np.linalg.inv(G0))
    assert distillation.nstates == 6
    peak = float(np.max(mussv(freqresp(lft_lower(distillation, K, 2, 2), GRID), BLOCKS).upper))
    assert peak == pytest.approx(5.77, abs=0.01)


@pytest.mark.slow
def test_distillation_dk_reaches_the_published_mu(distillation, dk_result):
    first = dk_result.iterations[0]
    assert first.dscale_order == 0 and first.controller_order == 6
    assert first.gamma == pytest.approx(1.18, abs=0.005)  # S&P's first H-inf step
    assert dk_result.mu_peak <= 1.03                      # S&P: about 1.02
    assert "failed" not in dk_result.stop_reason          # every K step succeeds
    # at the default tolerance, or at a backed-off one that hinfsyn certified in its place
    assert all(r.hinf_rtol in (1e-3, 1e-2, 1e-1) for r in dk_result.iterations)
    assert dk_result.mu_peak_lower <= dk_result.mu_peak
    # the kept iterate is the best one, and its verified (dense-grid) peak agrees with
    # the iteration grid's to the grid resolution (the dense grid can only find more)
    best = dk_result.iterations[dk_result.best_iteration - 1]
    assert best.mu_upper == min(r.mu_upper for r in dk_result.iterations)
    assert dk_result.mu_peak >= best.mu_upper * (1 - 1e-6)
    assert dk_result.mu_peak <= best.mu_upper * 1.005
    # K is that iterate's controller and stabilizes P; its order is P's plus the scalings'
    assert dk_result.K is best.K
    N = lft_lower(distillation, dk_result.K, 2, 2)
    assert np.max(np.real(np.linalg.eigvals(N.A))) < 0
    assert dk_result.K.nstates == distillation.nstates + best.dscale_order


@pytest.mark.slow
def test_k_step_backs_off_where_no_controller_at_the_optimum_is_representable(distillation, dk_result):
    # S&P distillation, iteration 7: every central controller within 1e-3 of the optimum
    # overshoots its gamma (1.0162 -> 1.088) in double precision; without the back-off the
    # loop ends there, with it the iteration is certified at 1e-2 and the loop goes on
    backed_off = [r.iteration for r in dk_result.iterations if r.hinf_rtol > 1e-3]
    assert backed_off and len(dk_result.iterations) == 8
    without = dksyn(distillation, 2, 2, BLOCKS, w=GRID, max_dscale_order=4, max_iter=backed_off[0],
                    hinf_backoff=())
    assert f"iteration {backed_off[0]} failed: no central controller" in without.stop_reason
    assert [r.mu_upper for r in without.iterations] == [r.mu_upper for r in dk_result.iterations[:backed_off[0] - 1]]


@pytest.mark.slow
def test_each_iteration_respects_mu_le_scaled_norm_eq_gamma(distillation, dk_result):
    # mu(N(jw)) <= sigma_max(D N D^-1)(jw) <= ||D N D^-1||_inf = gamma for any admissible D:
    # an inequality between the mu step and the certified K step of the same iteration.
    for r in dk_result.iterations:
        assert r.mu_lower <= r.mu_upper <= r.gamma * (1 + 1e-6)
        if r.iteration > 1:
            # gamma is the norm of the scaled closed loop F_l(D_L P D_R^-1, K) with the
            # recorded scalings, and equals D_L F_l(P, K) D_R^-1 on a dense grid (to the
            # eps·cond(A) ~ 1e-6 accuracy of frequency responses of loops with poles from
            # 1e-5 (W_P) to ~1e3 rad/s)
            scaled_plant = scale_plant(distillation, 2, 2, BLOCKS, list(r.dscales))
            assert hinf_norm(lft_lower(scaled_plant, r.K, 2, 2))[0] == pytest.approx(r.gamma, rel=1e-6)
            dense = np.logspace(-3, 3, 500)
            np.testing.assert_allclose(freqresp(_scaled_closed_loop(distillation, r), dense),
                                       freqresp(lft_lower(scaled_plant, r.K, 2, 2), dense), rtol=1e-5, atol=1e-5)


def _scaled_closed_loop(P, record):
    d1, d2, d3 = record.dscales
    left = control.append(d1, d2, d3, d3)
    right = control.append(*(invert_biproper(d) for d in (d1, d2, d3, d3)))
    return left * lft_lower(P, record.K, 2, 2) * right


def test_table_and_json(dk_result):
    table = dk_result.table(reference={"Peak mu value": [1.18, 1.02]})
    lines = table.splitlines()
    assert lines[0].split()[0] == "Iteration" and len(lines[0].split()) == len(dk_result.iterations) + 1
    assert "Controller order" in table and "Gamma achieved" in table and "(1.18)" in table
    data = json.loads(json.dumps(dk_result.to_dict()))
    assert data["mu_peak"] == dk_result.mu_peak
    assert len(data["iterations"]) == len(dk_result.iterations)
    assert np.asarray(data["controller"]["A"]).shape == (dk_result.K.nstates,) * 2


def test_records_timings_grid_curve_and_the_verifying_analysis(distillation, dk_result):
    # the per-step timings add up to (at most) the iteration's wall time; the stored
    # grid curve is the curve whose peak the record reports (recomputed here by mussv);
    # the analysis handed on is the one that produced mu_peak
    for record in dk_result.iterations:
        steps = record.seconds_d_step + record.seconds_k_step + record.seconds_mu_step
        assert 0 < steps <= record.seconds * (1 + 1e-9)
        assert len(record.mu_upper_grid) == GRID.size
        assert max(record.mu_upper_grid) == record.mu_upper
    last = dk_result.iterations[-1]
    again = mussv(freqresp(lft_lower(distillation, last.K, 2, 2), GRID), BLOCKS).upper
    np.testing.assert_allclose(last.mu_upper_grid, again, rtol=1e-6)
    assert dk_result.analysis.rp_peak.upper == dk_result.mu_peak
    assert dk_result.analysis.rp_peak.lower == dk_result.mu_peak_lower


def test_progress_reports_and_interrupt_keeps_finished_iterations(distillation):
    seen = []

    def progress(record):
        seen.append(record.iteration)
        if record.iteration == 2:
            raise KeyboardInterrupt

    result = dksyn(distillation, 2, 2, BLOCKS, w=GRID, max_dscale_order=2, max_iter=6, progress=progress)
    assert seen == [1, 2]
    assert result.interrupted and "interrupted" in result.stop_reason
    assert [r.iteration for r in result.iterations] == [1, 2]
    assert result.mu_peak < result.iterations[0].mu_upper  # iteration 2 improved and was kept


def test_interrupt_in_the_first_report_returns_the_first_iterate(distillation):
    def progress(record):
        raise KeyboardInterrupt

    result = dksyn(distillation, 2, 2, BLOCKS, w=GRID, max_dscale_order=1, max_iter=3, progress=progress)
    assert result.interrupted and len(result.iterations) == 1 and result.best_iteration == 1
    assert result.K.nstates == distillation.nstates


def test_bad_input(distillation):
    with pytest.raises(InputError, match="outputs"):
        dksyn(distillation, 2, 2, [[1, 1], [2, 2]])
    with pytest.raises(InputError, match="full complex blocks only"):
        dksyn(distillation, 2, 2, [[-1, 0], [1, 1], [2, 2]])
    with pytest.raises(InputError, match="max_iter"):
        dksyn(distillation, 2, 2, BLOCKS, max_iter=0)
    with pytest.raises(InputError, match="gamma_factor"):
        dksyn(distillation, 2, 2, BLOCKS, gamma_factor=0.9)
    with pytest.raises(InputError, match="increasing"):
        dksyn(distillation, 2, 2, BLOCKS, w=[1.0, 0.5])
    with pytest.raises(InputError, match="initial_dscales"):
        dksyn(distillation, 2, 2, BLOCKS, initial_dscales=[control.ss([], [], [], [[1.0]])])
    with pytest.raises(InputError, match="hinf_backoff"):
        dksyn(distillation, 2, 2, BLOCKS, hinf_backoff=(0.5,))
    grid = default_frequency_grid()
    assert grid.size == 181 and grid[0] == pytest.approx(1e-6) and grid[-1] == pytest.approx(1e3)


def test_initial_dscales_set_the_first_k_step(distillation):
    # iteration 1 is then the H-inf design of the constant-D-scaled plant, and its mu
    # (unscaled loop) is bounded by that design's certified gamma
    from robustfdi.robust.hinf import hinfsyn

    const = [control.ss([], [], [], [[d]]) for d in (0.5, 2.0, 1.0)]
    result = dksyn(distillation, 2, 2, BLOCKS, w=GRID, max_iter=1, initial_dscales=const)
    expected = hinfsyn(scale_plant(distillation, 2, 2, BLOCKS, const), 2, 2).achieved_norm
    first = result.iterations[0]
    assert first.gamma == pytest.approx(expected, rel=1e-9)
    assert first.mu_upper <= first.gamma * (1 + 1e-6)
    assert first.gamma > 1.1803 * (1 + 1e-3)  # the scaling moved the design off the plain optimum


@pytest.mark.slow
def test_paper_dk_step_nominal_bound_and_scaled_preset():
    # the paper's Table 1 ends at mu = 0.974; with the printed weights the best nominal
    # performance alone is > 1, and mu_RP >= mu_NP-optimum for every controller, so that
    # value is unreachable; the documented paper_scaled_we preset (W_e x 0.6) reaches mu < 1.
    # With the defaults (grid 1e-6..1e3, tol 0, order_rtol 1e-4) D-K leaves the former
    # stall at 1.524 (paper) / 0.914 (paper_scaled_we): measured 1.3593 / 0.8758, and
    # 1.3591-1.3628 / 0.8750-0.8773 over grid, fit-order, weight and gamma_factor variants;
    # the bounds below are the largest of those measured values
    from robustfdi.robust.hinf import hinfsyn
    from robustfdi.robust.plant import performance_plant, pitch_axis_plant

    cases = (("paper", 1.094, 1.709, 1.3628), ("paper_scaled_we", 0.718, 1.247, 0.8773))
    for preset, np_expected, first_gamma, mu_reached in cases:
        plant = pitch_axis_plant(preset)
        nominal = hinfsyn(performance_plant(plant), plant.nmeas, plant.ncon).achieved_norm
        assert nominal == pytest.approx(np_expected, abs=2e-3)
        result = dksyn(plant.P, plant.nmeas, plant.ncon, plant.blocks)
        assert result.iterations[0].gamma == pytest.approx(first_gamma, abs=2e-3)
        assert result.mu_peak >= nominal * (1 - 1e-6)   # the NP optimum bounds mu_RP from below
        assert result.mu_peak_lower <= result.mu_peak <= mu_reached
        assert (result.mu_peak < 1.0) == (preset == "paper_scaled_we")


def test_suboptimal_gamma_factor(distillation):
    result = dksyn(distillation, 2, 2, BLOCKS, w=GRID, max_dscale_order=2, max_iter=2, gamma_factor=1.05)
    first = result.iterations[0]
    # the K step is the central controller at 1.05 x the optimum (1.1803, S&P 1.18)
    assert first.gamma <= 1.05 * 1.1803 * (1 + 1e-3) and first.gamma > 1.1803
    assert first.mu_upper <= first.gamma * (1 + 1e-6)
    assert result.iterations[1].mu_upper < first.mu_upper


def test_on_candidate_sees_the_iterate_about_to_be_verified(distillation):
    seen = []
    result = dksyn(distillation, 2, 2, BLOCKS, w=GRID, max_dscale_order=1, max_iter=3, on_candidate=seen.append)
    assert len(seen) == 1 and seen[0].K is result.K
    assert seen[0].mu_upper == min(r.mu_upper for r in result.iterations)


def test_on_candidate_sees_the_next_iterate_when_verification_fails(distillation, monkeypatch):
    """The best grid iterate fails its dense-grid analysis: the caller hears of the next best
    before it is verified, and that one is returned."""
    import robustfdi.robust.dk as dk_module
    from robustfdi.errors import VerificationError

    seen, analysed = [], []
    real_analysis = dk_module.mu_analysis

    def failing_first(*args, **kwargs):
        analysed.append(len(seen))
        if len(analysed) == 1:
            raise VerificationError("dense grid: test failure")
        return real_analysis(*args, **kwargs)

    monkeypatch.setattr(dk_module, "mu_analysis", failing_first)
    result = dksyn(distillation, 2, 2, BLOCKS, w=GRID, max_dscale_order=1, max_iter=3, on_candidate=seen.append)
    assert analysed == [1, 2]  # each analysis comes after its candidate was announced
    ranked = sorted(result.iterations, key=lambda r: r.mu_upper)
    assert [r.iteration for r in seen] == [r.iteration for r in ranked[:2]]
    assert result.K is seen[1].K and "dense-grid analysis failed" in result.stop_reason
