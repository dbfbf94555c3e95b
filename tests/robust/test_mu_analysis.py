"""Tests of robustfdi.robust.mu_analysis: RS / NP / RP curves and refined peaks.

References: the rank-one case μ(g u vᵀ) = |g| Σ|u_i v_i| for scalar blocks (Packard &
Doyle 1993, sec. 3); Skogestad & Postlethwaite (2nd ed.), sec. 8.12: the distillation
column with the inverse-based controller and input uncertainty, peak μ_RP ≈ 5.77
while RS and NP hold.
"""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from robustfdi.errors import InputError
from robustfdi.robust.mu import mu_analysis, mussv
from robustfdi.robust.mu_lower import spectral_lower_bound, structured_unitary
from robustfdi.robust.mu_structure import BlockStructure
from robustfdi.robust.norms import freqresp

ZETA, OMEGA0 = 0.02, 3.0
U, V = np.array([1.5, -0.8]), np.array([0.7, 2.0])


def _rank_one_loop():
    """M(s) = g(s) u vᵀ with g = ω0²/(s² + 2ζω0 s + ω0²), a lightly damped resonance."""
    A = np.array([[0.0, 1.0], [-OMEGA0**2, -2 * ZETA * OMEGA0]])
    B = np.array([[0.0], [1.0]]) @ V[None, :]
    C = U[:, None] @ np.array([[OMEGA0**2, 0.0]])
    return ct.ss(A, B, C, np.zeros((2, 2)))


def test_rank_one_loop_curves_and_peaks_are_analytic():
    coarse = np.logspace(-1, 2, 15)                      # no grid point near the resonance
    r = mu_analysis(_rank_one_loop(), [[1, 1], [1, 1]], w=coarse)
    g = np.abs(OMEGA0**2 / (OMEGA0**2 - r.w**2 + 2j * ZETA * OMEGA0 * r.w))
    assert r.rs_upper == pytest.approx(abs(U[0] * V[0]) * g, rel=1e-9)
    assert r.np_upper == pytest.approx(abs(U[1] * V[1]) * g, rel=1e-9)
    assert r.rp_upper == pytest.approx(np.sum(np.abs(U * V)) * g, rel=1e-7)
    assert r.rp_lower == pytest.approx(r.rp_upper, rel=1e-7)
    g_peak = 1.0 / (2 * ZETA * np.sqrt(1 - ZETA**2))
    w_peak = OMEGA0 * np.sqrt(1 - 2 * ZETA**2)
    for peak, gain in ((r.rs_peak, abs(U[0] * V[0])), (r.np_peak, abs(U[1] * V[1])),
                       (r.rp_peak, np.sum(np.abs(U * V)))):
        assert peak.upper == pytest.approx(gain * g_peak, rel=1e-9)
        assert peak.frequency == pytest.approx(w_peak, rel=1e-5)
        assert peak.lower <= peak.upper
    assert not r.robust_performance
    json.dumps(r.to_dict())


def _tf_diag(f):
    num, den = f.num[0][0], f.den[0][0]
    return ct.ss(ct.tf([[num, [0]], [[0], num]], [[den, [1]], [[1], den]]))


def _distillation_closed_loop(eps=1e-5):
    """S&P's distillation column, K = 0.7/s G⁻¹ (integrators shifted to -eps), input
    uncertainty w_I = (s+0.2)/(0.5s+1), performance w_P = (s/2+0.05)/s; inputs
    [w_Δ, r], outputs [z_Δ, z]."""
    s = ct.tf("s")
    G0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    G = ct.ss(ct.tf([[[g] for g in row] for row in G0], [[[75, 1]] * 2] * 2))
    k = 0.7 * (75 * s + 1) / (s + eps)
    Ki = np.linalg.inv(G0)
    K = ct.ss(ct.tf([[(k * Ki[i, j]).num[0][0] for j in range(2)] for i in range(2)],
                    [[(k * Ki[i, j]).den[0][0] for j in range(2)] for i in range(2)]))
    WI, WP = _tf_diag((s + 0.2) / (0.5 * s + 1)), _tf_diag((s / 2 + 0.05) / (s + eps))
    for sys, name, inp, out in ((G, "G", "up", "y"), (K, "K", "v", "u"), (WI, "WI", "u", "zd"), (WP, "WP", "e", "z")):
        sys.name = name
        sys.input_labels = [f"{inp}[{i}]" for i in range(2)]
        sys.output_labels = [f"{out}[{i}]" for i in range(2)]
    sums = [ct.summing_junction(["u", "wd"], "up", dimension=2, name="su"),
            ct.summing_junction(["y", "-r"], "e", dimension=2, name="se"),
            ct.summing_junction(["r", "-y"], "v", dimension=2, name="sv")]
    N = ct.interconnect([G, K, WI, WP] + sums, inplist=["wd[0]", "wd[1]", "r[0]", "r[1]"],
                        outlist=["zd[0]", "zd[1]", "z[0]", "z[1]"])
    return ct.minreal(N, verbose=False), eps


def test_distillation_inverse_based_controller_sp_section_8_12():
    N, eps = _distillation_closed_loop()
    r = mu_analysis(N, [[1, 1], [1, 1], [2, 2]])
    # RP fails badly (S&P: peak 5.77) although RS and NP hold
    assert 5.75 <= r.rp_peak.upper <= 5.80
    assert r.rp_peak.lower == pytest.approx(r.rp_peak.upper, rel=1e-6)   # 3 full blocks: bound exact
    assert r.robustly_stable and r.nominal_performance and not r.robust_performance
    # RS: M11 = -w_I T_I with T_I = 0.7/(s + 0.7 + eps) I, so μ_RS = |w_I t|: maximize it directly
    def rs(logw):
        s = 1j * 10.0**logw
        return -abs((s + 0.2) / (0.5 * s + 1) * 0.7 / (s + 0.7 + eps))
    best = minimize_scalar(rs, bounds=(-1, 1), method="bounded", options={"xatol": 1e-10})
    assert r.rs_peak.upper == pytest.approx(-best.fun, rel=1e-9)
    assert r.rs_peak.frequency == pytest.approx(10.0**best.x, rel=1e-4)
    assert r.np_peak.upper == pytest.approx(0.5, rel=1e-9)            # |w_P S| → 1/2 as ω → ∞: grid extended


def test_bad_closed_loops_are_rejected():
    unstable = ct.ss([[0.1]], [[1.0, 1.0]], [[1.0], [1.0]], np.zeros((2, 2)))
    with pytest.raises(InputError, match="not stable"):
        mu_analysis(unstable, [[1, 1], [1, 1]])
    with pytest.raises(InputError, match="needs"):
        mu_analysis(_rank_one_loop(), [[1, 1], [2, 2]])
    with pytest.raises(InputError, match="performance_blocks"):
        mu_analysis(_rank_one_loop(), [[1, 1], [1, 1]], performance_blocks=2)
    with pytest.raises(InputError, match="positive"):
        mu_analysis(_rank_one_loop(), [[1, 1], [1, 1]], w=[0.0, 1.0])


def test_paper_plant_hinf_loop_bounds_are_ordered():
    """On the paper's plant with its H-inf controller: NP, RS ≤ RP ≤ ‖M‖∞ (σ̄ bounds μ)."""
    from robustfdi.robust.hinf import hinfsyn
    from robustfdi.robust.norms import freqresp, hinf_norm, lft_lower
    from robustfdi.robust.plant import pitch_axis_plant

    plant = pitch_axis_plant()
    K = hinfsyn(plant.P, plant.nmeas, plant.ncon).K
    M = lft_lower(plant.P, K, plant.nmeas, plant.ncon)
    r = mu_analysis(M, [list(b) for b in plant.blocks])
    norm, _ = hinf_norm(M)
    assert r.np_peak.upper <= r.rp_peak.upper * (1 + 1e-9)
    assert r.rs_peak.upper <= r.rp_peak.upper * (1 + 1e-9)
    assert r.rp_peak.upper <= norm * (1 + 1e-8)
    assert r.rp_peak.lower == pytest.approx(r.rp_peak.upper, rel=1e-6)    # two full blocks: μ = bound
    # NP of one full performance block is σ̄(M22) itself
    M22 = freqresp(M, [r.np_peak.frequency])[0, 1:, 1:]
    assert r.np_peak.upper == pytest.approx(np.linalg.norm(M22, 2), rel=1e-12)


def test_double_sigma_max_lower_bound_in_closed_form():
    # The inverse-based loop makes sigma_max double at the optimal scalings at every
    # frequency (L = l(s) I); the top singular pair alone then misses mu, while the
    # closed form on the 2-dimensional singular subspace (Bloch-sphere cut) attains it:
    # no power iteration needed (lower_iterations=0) for a gap below 1e-10.
    N, _ = _distillation_closed_loop()
    M = freqresp(N, np.logspace(-3, 2, 200))
    blocks = [[1, 1], [1, 1], [2, 2]]
    b = mussv(M, blocks, lower_iterations=0)
    s = np.linalg.svd(b.D @ M @ np.linalg.inv(b.D_right), compute_uv=False)
    assert np.median(s[:, 1] / s[:, 0]) > 1 - 1e-9
    U, _, Vh = np.linalg.svd(b.D @ M @ np.linalg.inv(b.D_right))
    top_pair, _ = spectral_lower_bound(M, structured_unitary(BlockStructure(blocks), U[:, :, 0], np.conj(Vh[:, 0])))
    assert np.max(1 - top_pair / b.upper) > 1e-3
    assert np.all(b.upper - b.lower <= 1e-10 * b.upper) and not np.any(b.lower_fallback)
    for k in range(0, 200, 40):
        n = M.shape[1]
        assert np.isclose(np.linalg.norm(b.Delta[k], 2) * b.lower[k], 1.0, rtol=1e-8)
        assert np.linalg.svd(np.eye(n) - M[k] @ b.Delta[k], compute_uv=False)[-1] < 1e-8
    # the certified early stop of the scaling optimization loses nothing
    full = mussv(M, blocks, gap_rtol=None)
    assert np.all(b.upper <= full.upper * (1 + 1e-11))


def test_curves_on_the_refined_grid_are_the_bounds_evaluated_there():
    """Each curve's values at the refinement points (its own ones taken from its refinement,
    the other curves' ones evaluated) equal mussv of the loop's response at the returned
    grid, evaluated in one batch: to the rounding of the response in different batches."""
    N, _ = _distillation_closed_loop()
    blocks = [[1, 1], [1, 1], [2, 2]]
    r = mu_analysis(N, blocks)
    assert r.w.size > 200 and np.all(np.diff(r.w) > 0)            # the refined points are in
    G = freqresp(N, r.w)
    for upper, lower, rows, cols, structure in ((r.rs_upper, r.rs_lower, [0, 1], [0, 1], blocks[:2]),
                                                (r.np_upper, r.np_lower, [2, 3], [2, 3], blocks[2:]),
                                                (r.rp_upper, r.rp_lower, [0, 1, 2, 3], [0, 1, 2, 3], blocks)):
        fresh = mussv(G[:, rows][:, :, cols], structure, lower_iterations=60)
        np.testing.assert_allclose(upper, fresh.upper, rtol=1e-12)
        # the power iteration's lower bound may stop on another iterate, never above the upper bound
        assert np.all(lower <= upper * (1 + 1e-12))
    peak = int(np.argmax(r.rp_upper))
    assert r.rp_peak.upper == r.rp_upper[peak] and r.rp_peak.frequency == r.w[peak]
