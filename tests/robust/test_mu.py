"""Tests of the structured singular value bounds (robustfdi.robust.mu).

References: Skogestad & Postlethwaite, *Multivariable Feedback Control* (2nd ed.),
Example 8.5; the SLICOT AB13MD documentation example; theory (Packard & Doyle 1993):
ρ(M) ≤ μ ≤ σ̄(M) for complex structures, μ equals its D-scaled bound for ≤ 3 full
blocks, μ(αM) = |α|μ(M), invariance under structured unitary and D scalings.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import minimize_scalar

from robustfdi.errors import InputError
from robustfdi.robust.mu import mussv

SP_EXAMPLE_8_5 = np.array([[2.0, 2.0], [-1.0, -1.0]])


def _sizes(blocks):
    n_in = sum(abs(r) if c == 0 else c for r, c in blocks)
    n_out = sum(abs(r) for r, c in blocks)
    return n_in, n_out


def _random_complex(rng, shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def _random_case(blocks, seed):
    """(blocks, rng, M) with M a random complex matrix of the structure's shape."""
    rng = np.random.default_rng(seed)
    return blocks, rng, _random_complex(rng, _sizes(blocks))


def _assert_delta_certificate(M, bounds):
    """Delta is structured-consistent, σ̄(Δ) = 1/lower and I − MΔ is singular."""
    Delta = bounds.Delta
    assert np.isclose(np.linalg.norm(Delta, 2) * bounds.lower, 1.0, rtol=1e-8)
    n = M.shape[0]
    assert np.linalg.svd(np.eye(n) - M @ Delta, compute_uv=False)[-1] < 1e-8 * max(1.0, np.linalg.norm(M @ Delta, 2))


# -- published and analytic cases ---------------------------------------------------------


def test_sp_example_8_5_full_block_is_sigma_max():
    b = mussv(SP_EXAMPLE_8_5, [[2, 2]])
    assert b.upper == pytest.approx(np.sqrt(10.0), rel=1e-12)     # 3.162
    assert b.lower == pytest.approx(np.sqrt(10.0), rel=1e-10)
    _assert_delta_certificate(SP_EXAMPLE_8_5, b)


def test_sp_example_8_5_two_complex_scalars():
    b = mussv(SP_EXAMPLE_8_5, [[1, 1], [1, 1]])
    assert b.upper == pytest.approx(3.0, rel=1e-9)
    assert b.lower == pytest.approx(3.0, rel=1e-9)
    _assert_delta_certificate(SP_EXAMPLE_8_5, b)
    d1, d2 = b.D_blocks
    assert d2 == 1.0
    # the returned scaling is the certificate: upper = σ̄(D M D_R^-1)
    assert np.linalg.norm(b.D @ SP_EXAMPLE_8_5 @ np.linalg.inv(b.D_right), 2) == pytest.approx(b.upper, rel=1e-12)


def test_repeated_complex_scalar_is_spectral_radius():
    rng = np.random.default_rng(3)
    M = _random_complex(rng, (4, 4))
    b = mussv(M, [[4, 0]])
    rho = np.max(np.abs(np.linalg.eigvals(M)))
    assert b.lower == pytest.approx(rho, rel=1e-10)
    assert b.upper == pytest.approx(rho, rel=1e-6)
    _assert_delta_certificate(M, b)


def _brute_force_two_full_blocks(M, blocks):
    """Independent bounds for two full blocks: a 1-D search over d and sampled Q."""
    (r1, c1), (r2, c2) = blocks

    def scaled(logd):
        D = np.diag(np.r_[np.full(c1, np.exp(logd)), np.ones(c2)])
        Dr = np.diag(np.r_[np.full(r1, np.exp(-logd)), np.ones(r2)])
        return np.linalg.norm(D @ M @ Dr, 2)

    upper = minimize_scalar(scaled, bracket=(-3.0, 3.0), tol=1e-12).fun
    rng = np.random.default_rng(11)
    lower = 0.0
    for _ in range(3000):
        q1 = _random_complex(rng, (r1, 1)) @ _random_complex(rng, (1, c1))
        q2 = _random_complex(rng, (r2, 1)) @ _random_complex(rng, (1, c2))
        Q = np.zeros((r1 + r2, c1 + c2), dtype=complex)
        Q[:r1, :c1] = q1 / np.linalg.norm(q1, 2)
        Q[r1:, c1:] = q2 / np.linalg.norm(q2, 2)
        lower = max(lower, np.max(np.abs(np.linalg.eigvals(M @ Q))))
    return upper, lower


@pytest.mark.parametrize("blocks", [[[1, 1], [1, 1]], [[2, 2], [1, 1]], [[2, 1], [1, 3]]])
def test_two_full_blocks_bound_is_exact_and_matches_brute_force(blocks):
    rng = np.random.default_rng(5)
    n_in, n_out = _sizes(blocks)
    for _ in range(3):
        M = _random_complex(rng, (n_in, n_out))
        b = mussv(M, blocks)
        brute_upper, brute_lower = _brute_force_two_full_blocks(M, blocks)
        assert b.upper == pytest.approx(brute_upper, rel=1e-7)
        assert b.lower == pytest.approx(b.upper, rel=1e-6)
        assert b.lower >= brute_lower * (1 - 1e-12)
        _assert_delta_certificate(M, b)


def test_batch_equals_single_and_shapes():
    rng = np.random.default_rng(8)
    blocks = [[1, 1], [2, 2], [1, 0]]
    M = _random_complex(rng, (6, 4, 4))
    batch = mussv(M, blocks)
    assert batch.upper.shape == (6,) and batch.Delta.shape == (6, 4, 4) and batch.D.shape == (6, 4, 4)
    for k in (0, 5):
        single = mussv(M[k], blocks)
        assert single.upper == pytest.approx(batch.upper[k], rel=1e-6)
    d = batch.to_dict()
    assert len(d["upper"]) == 6 and set(d["D"]) == {"real", "imag"}


@pytest.mark.parametrize("blocks", [[[1, 1], [1, 1]], [[2, 0]], [[-1, 0], [1, 1]], [[-2, 0]]])
def test_degenerate_matrices(blocks):
    # zero, nilpotent (μ = 0, infimum of the D bound not attained) and badly scaled M
    zero = mussv(np.zeros((2, 2)), blocks)
    assert zero.upper == 0.0 and zero.lower == 0.0 and not np.any(zero.Delta)
    nilpotent = mussv(np.array([[0.0, 1.0], [0.0, 0.0]]), blocks)
    assert nilpotent.lower == 0.0 and 0.0 <= nilpotent.upper < 1e-20
    M = np.array([[1.0, 2.0], [-0.5, 1.5j]])
    reference = mussv(M, blocks)
    for s in (1e-200, 1e200):
        scaled = mussv(s * M, blocks)
        assert scaled.upper == pytest.approx(s * reference.upper, rel=1e-9)
        assert scaled.lower == pytest.approx(s * reference.lower, rel=1e-9)


def test_bad_input_names_the_problem():
    with pytest.raises(InputError, match="sum C, sum R"):
        mussv(np.eye(3), [[1, 1], [1, 1]])
    with pytest.raises(InputError, match="block row 1"):
        mussv(np.eye(2), [[1, 1], [0, 1]])
    with pytest.raises(InputError, match="non-finite"):
        mussv(np.array([[np.nan, 0], [0, 1]]), [[1, 1], [1, 1]])


# -- properties on random matrices ---------------------------------------------------------

COMPLEX_STRUCTURES = [
    [[1, 1], [1, 1], [1, 1]],
    [[2, 1], [1, 2]],
    [[2, 0], [1, 1]],
    [[1, 1], [2, 2], [1, 1], [1, 1]],
    [[3, 0]],
]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), which=st.integers(0, len(COMPLEX_STRUCTURES) - 1),
       alpha=st.complex_numbers(min_magnitude=0.1, max_magnitude=10.0))
def test_complex_properties(seed, which, alpha):
    blocks, rng, M = _random_case(COMPLEX_STRUCTURES[which], seed)
    n_in, n_out = M.shape
    b = mussv(M, blocks)
    assert b.lower <= b.upper
    assert b.upper <= np.linalg.norm(M, 2) * (1 + 1e-9)
    if all(c == 0 or r == c for r, c in blocks):     # δI is in the structure: ρ(M) ≤ μ
        assert b.upper >= np.max(np.abs(np.linalg.eigvals(M))) * (1 - 1e-9)
    _assert_delta_certificate(M, b)
    # homogeneity and invariance under block-diagonal unitary / D scalings commuting with Δ
    scaled = mussv(alpha * M, blocks)
    assert scaled.upper == pytest.approx(abs(alpha) * b.upper, rel=1e-5)
    U_left, U_right, D_left, D_right = [np.zeros((n, n), dtype=complex) for n in (n_in, n_out, n_in, n_out)]
    r0 = c0 = 0
    for r, c in blocks:
        rr, cc = (abs(r), abs(r)) if c == 0 else (r, c)
        d = np.exp(rng.uniform(-1, 1))
        if c == 0:    # a repeated scalar commutes with any N×N matrix: use one unitary on both sides
            q, _ = np.linalg.qr(_random_complex(rng, (rr, rr)))
            U_left[c0:c0 + cc, c0:c0 + cc] = q
            U_right[r0:r0 + rr, r0:r0 + rr] = q
        else:
            U_left[c0:c0 + cc, c0:c0 + cc] = np.linalg.qr(_random_complex(rng, (cc, cc)))[0]
            U_right[r0:r0 + rr, r0:r0 + rr] = np.linalg.qr(_random_complex(rng, (rr, rr)))[0]
        D_left[c0:c0 + cc, c0:c0 + cc] = d * np.eye(cc)
        D_right[r0:r0 + rr, r0:r0 + rr] = d * np.eye(rr)
        r0, c0 = r0 + rr, c0 + cc
    transformed = mussv(U_left @ D_left @ M @ np.linalg.inv(D_right) @ U_right.conj().T, blocks)
    assert transformed.upper == pytest.approx(b.upper, rel=1e-5)


# -- mixed real / complex ------------------------------------------------------------------

_AB13MD_ROWS = [[-1 + 6j, 2 - 3j, 3 + 8j, 3 + 8j, -5 - 9j, -6 + 2j],
                [4 + 2j, -2 + 5j, -6 - 7j, -4 + 11j, 8 - 7j, 12 - 1j],
                [5 - 4j, -4 - 8j, 1 - 3j, -6 + 14j, 2 - 5j, 4 + 16j]]
AB13MD_Z = np.array(_AB13MD_ROWS + _AB13MD_ROWS)
AB13MD_BLOCKS = [[-1, 0], [-1, 0], [2, 2], [1, 1], [1, 1]]


def _inverse_quarter_root(G):
    # (I + G²)^-¼ from the eigenvalues of the Hermitian G itself (G² would lose the small ones)
    lam, V = np.linalg.eigh(G)
    return (V * (1.0 + lam ** 2) ** -0.25) @ V.conj().T


def _assert_dg_certificate(M, b):
    """The returned D, G satisfy the Young–Newlin–Doyle condition at beta = upper."""
    scaled = b.D @ M @ np.linalg.inv(b.D_right) / b.upper - 1j * b.G_middle
    value = np.linalg.norm(_inverse_quarter_root(b.G_left) @ scaled @ _inverse_quarter_root(b.G_right), 2)
    assert value <= 1.0 + 1e-9


def _assert_real_blocks_real(b, blocks):
    r0 = c0 = 0
    for r, c in blocks:
        n_out, n_in = (abs(r), abs(r)) if c == 0 else (r, c)
        block = b.Delta[r0:r0 + n_out, c0:c0 + n_in]
        if r < 0:
            assert np.allclose(block.imag, 0.0, atol=0) and np.allclose(block, block[0, 0] * np.eye(n_out))
        r0, c0 = r0 + n_out, c0 + n_in


def test_slicot_ab13md_example():
    from slycot import ab13md

    b = mussv(AB13MD_Z, AB13MD_BLOCKS)
    assert b.upper <= 41.7476                      # published: 41.74753408
    assert b.upper >= 41.7475                      # cannot beat the lower bound it certifies
    assert b.lower <= b.upper and b.lower >= 0.9999 * b.upper
    slycot_bound = ab13md(AB13MD_Z, np.array([1, 1, 2, 1, 1]), np.array([1, 1, 2, 2, 2]))[0]
    assert b.upper <= slycot_bound * (1 + 1e-9)
    _assert_dg_certificate(AB13MD_Z, b)
    _assert_delta_certificate(AB13MD_Z, b)
    _assert_real_blocks_real(b, AB13MD_BLOCKS)
    # real blocks make mu smaller than the all-complex structure allows
    complex_b = mussv(AB13MD_Z, [[1, 1], [1, 1], [2, 2], [1, 1], [1, 1]])
    assert b.upper < complex_b.lower


def _brute_force_one_real_two_complex(M, upper):
    """μ for blocks [[-1,0],[1,1],[1,1]]: min over real δ of max(|δ|, 1/μ_c(F(δ))).

    μ_c of the two complex scalars left after closing the real loop is exact (the D bound
    with two blocks); δ is scanned on a grid, refined once around the minimum.
    """
    def sizes(ds):
        F = np.array([M[1:, 1:] + M[1:, :1] * d / (1 - M[0, 0] * d) @ M[:1, 1:] for d in ds])
        return np.maximum(np.abs(ds), 1.0 / mussv(F, [[1, 1], [1, 1]]).upper)

    grid = np.linspace(-2.0 / upper, 2.0 / upper, 401)
    k = int(np.argmin(sizes(grid)))
    fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, 400)], 201)
    return 1.0 / np.min(sizes(fine))


def test_mixed_lower_bound_reaches_brute_force_mu():
    rng = np.random.default_rng(2)
    M = _random_complex(rng, (4, 3, 3))
    blocks = [[-1, 0], [1, 1], [1, 1]]
    bounds = mussv(M, blocks)
    for k in range(M.shape[0]):
        brute = _brute_force_one_real_two_complex(M[k], bounds.upper[k])
        assert bounds.upper[k] >= brute * (1 - 1e-12)
        # the grid minimum overestimates min g slightly, so brute is itself a lower bound
        assert bounds.lower[k] >= brute * (1 - 1e-5)


def test_repeated_real_scalar_is_real_spectral_radius():
    rng = np.random.default_rng(4)
    for _ in range(5):
        M = rng.standard_normal((3, 3))
        eig = np.linalg.eigvals(M)
        rho_real = np.max(np.abs(eig[np.abs(eig.imag) < 1e-12]))
        b = mussv(M, [[-3, 0]])
        assert b.lower == pytest.approx(rho_real, rel=1e-12)
        assert b.upper == pytest.approx(rho_real, rel=1e-6)
        _assert_dg_certificate(M, b)


def test_purely_imaginary_scalar_has_zero_real_mu():
    b = mussv(np.array([[2.0j]]), [[-1, 0]])
    assert b.upper == 0.0 and b.lower == 0.0


MIXED_STRUCTURES = [
    [[-1, 0], [1, 1], [1, 1]],
    [[-1, 0], [-1, 0], [2, 2]],
    [[-2, 0], [1, 1]],
    [[-1, 0], [2, 0], [1, 2]],
]


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), which=st.integers(0, len(MIXED_STRUCTURES) - 1),
       alpha=st.floats(min_value=-10.0, max_value=10.0).filter(lambda a: abs(a) > 0.1))
def test_mixed_properties(seed, which, alpha):
    blocks, _, M = _random_case(MIXED_STRUCTURES[which], seed)
    b = mussv(M, blocks)
    complex_b = mussv(M, [[abs(r), c] for r, c in blocks])
    assert b.lower <= b.upper <= complex_b.upper * (1 + 1e-9)
    _assert_dg_certificate(M, b)
    _assert_delta_certificate(M, b)
    _assert_real_blocks_real(b, blocks)
    scaled = mussv(alpha * M, blocks)       # real alpha keeps real perturbations real
    assert scaled.upper == pytest.approx(abs(alpha) * b.upper, rel=1e-4)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), which=st.integers(0, 2))
def test_real_structures_bracket_real_spectral_radius(seed, which):
    blocks = [[[-1, 0], [-1, 0], [-1, 0]], [[-2, 0], [-1, 0]], [[-1, 0], [-1, 0], [1, 1]]][which]
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((3, 3))
    b = mussv(M, blocks)
    eig = np.linalg.eigvals(M)
    real_eigs = np.abs(eig[np.abs(eig.imag) < 1e-12])
    rho_real = np.max(real_eigs) if real_eigs.size else 0.0
    assert rho_real * (1 - 1e-12) <= b.lower <= b.upper <= np.linalg.norm(M, 2) * (1 + 1e-9)
    _assert_dg_certificate(M, b)
    _assert_real_blocks_real(b, blocks)


def test_mixed_bound_does_not_stall_on_a_repeated_real_block():
    # hypothesis found it (seed 746): one D-G continuation pass stopped 1.5e-4 above mu at
    # M and 1e-4 at 8.75 M; the restarts where the gap to the certified lower bound
    # exceeds 1e-6 bring both to within 1e-7 of it, so mu(aM) = a mu(M) holds again
    blocks, _, M = _random_case([[-2, 0], [1, 1]], 746)
    b, scaled = mussv(M, blocks), mussv(8.75 * M, blocks)
    for r, a in ((b, 1.0), (scaled, 8.75)):
        assert r.lower <= r.upper <= r.lower * (1 + 1e-7)
        _assert_dg_certificate(a * M, r)
    assert scaled.upper == pytest.approx(8.75 * b.upper, rel=1e-7)
    # seed 7455: a restart from multipliers beyond the sinh cap once reported the bound of
    # its unclipped start, and its certificate (1.00002 > 1) sank the call
    blocks, _, M = _random_case([[-2, 0], [1, 1]], 7455)
    r = mussv(M, blocks)
    assert r.lower <= r.upper <= r.lower * (1 + 1e-5)
    _assert_dg_certificate(M, r)


def test_corrupted_certificates_are_rejected():
    from robustfdi.robust.mu_lower_certificate import delta_defects as _delta_defects
    from robustfdi.robust.mu_structure import BlockStructure

    blocks = [[-1, 0], [1, 1], [1, 1]]
    rng = np.random.default_rng(9)
    M = _random_complex(rng, (3, 3))
    b = mussv(M, blocks)
    st_ = BlockStructure(blocks)
    assert np.all(_delta_defects(st_, M[None], b.Delta[None], np.array([b.lower])) <= 1e-8)  # genuine
    off_block = b.Delta.copy()
    off_block[0, 1] = 1e-3
    complex_real_block = b.Delta.copy()
    complex_real_block[0, 0] *= 1j
    for bad, lower in ((off_block, b.lower), (complex_real_block, b.lower), (1.01 * b.Delta, b.lower / 1.01)):
        assert np.max(_delta_defects(st_, M[None], bad[None], np.array([lower]))) > 1e-8


# -- issue 4: the lower bound certifies itself and never sinks the call -----------------------


def _distillation_open_loop_at(index):
    """P11(jω) of the S&P distillation plant at GRID[index]: the closed loop of the order-0
    balanced truncation of a D-K controller (K = D = 0).  Its uncertainty rows carry only
    realization rounding (~1e-19) and only from the uncertainty columns."""
    from test_dk import GRID, sp_distillation_rp

    from robustfdi.robust.norms import freqresp

    return freqresp(sp_distillation_rp()[:4, :4], GRID[index:index + 1])[0]


def test_weakly_coupled_blocks_keep_a_certified_lower_bound():
    # Reported: mussv raised "sigma_max(Delta) * lower = 1.00037 != 1" for the whole call on
    # this matrix.  The power iteration multiplies the uncertainty components by ~1e-18 per
    # step; the Q check met them near 1e-160, whose squares are subnormal, and the "unit"
    # blocks lost 4 digits.  Scaling the weak corner moves that crossing through the
    # window; before the fix 3 of these scalings raised (0.0040, 0.0055, 0.0085).
    M = _distillation_open_loop_at(55)
    assert np.max(np.abs(M[:2])) < 1e-17
    # the uncertainty rows get nothing from the performance columns: exact zeros in the
    # realization, ~1e-24 after freqresp's rounding on some machines; zeroed so that M is
    # exactly block-triangular as the reference value below needs
    M[:2, 2:] = 0.0
    # block-triangular: det(I − MΔ) = det(I − M11 Δ_u) det(I − M22 Δ_P), so μ = σ̄(M22)
    mu = np.linalg.norm(M[2:, 2:], 2)
    for s in np.geomspace(0.002, 0.02, 60):
        Ms = M.copy()
        Ms[:2, :2] *= s
        b = mussv(Ms, [[1, 1], [1, 1], [2, 2]])
        assert b.lower == pytest.approx(mu, rel=1e-12)
        assert b.lower <= b.upper <= mu * (1 + 1e-8)
        _assert_delta_certificate(Ms, b)
        assert not b.lower_fallback      # the search's own Δ passed: nothing fell back


def test_unit_blocks_of_tiny_vectors_stay_unit():
    from robustfdi.robust.mu_lower import structured_unitary
    from robustfdi.robust.mu_structure import BlockStructure

    st_ = BlockStructure([[2, 2], [1, 1]])
    rng = np.random.default_rng(4)
    for scale in (1e-150, 1e-158, 1e-160, 1e-165, 1e-300):
        b, w = _random_complex(rng, (1, 3)), _random_complex(rng, (1, 3))
        b[:, :2] *= scale
        w[:, :2] *= scale
        Q = structured_unitary(st_, b, w)[0]
        assert np.linalg.norm(Q[:2, :2], 2) == pytest.approx(1.0, abs=1e-15)


def test_a_failed_candidate_falls_back_without_sinking_the_call(monkeypatch):
    from robustfdi.robust import mu_bounds

    blocks = [[1, 1], [1, 1], [2, 2]]
    rng = np.random.default_rng(11)
    M = _random_complex(rng, (5, 4, 4))
    good = mussv(M, blocks)
    original = mu_bounds._subspace_lower

    def corrupted(*args):
        (val, Q, lam, b, w), sigma_max = original(*args)
        Q = Q.copy()
        Q[:1, 0, 3] = 0.5          # off the block structure at the first frequency
        return (val, Q, lam, b, w), sigma_max

    monkeypatch.setattr(mu_bounds, "_subspace_lower", corrupted)
    b = mussv(M, blocks)
    assert b.lower_fallback.tolist() == [True, False, False, False, False]
    np.testing.assert_allclose(b.lower[1:], good.lower[1:], rtol=1e-12)
    # the fallback: the structured identity rotation, Δ = I/λ with λ the eigenvalue of M of
    # largest modulus, so lower = ρ(M) ≤ μ, and it is certified
    assert b.lower[0] == pytest.approx(np.max(np.abs(np.linalg.eigvals(M[0]))), rel=1e-12)
    assert b.lower[0] <= b.upper[0]
    for k in range(5):
        _assert_delta_certificate(M[k], SimpleNamespace(Delta=b.Delta[k], lower=float(b.lower[k])))
    json.dumps(b.to_dict())


def _exact_two_real_scalars(m):
    """μ for two real scalars on a complex 2×2 M, in closed form.

    det(I − M diag(d1, d2)) = 0 gives d2 = (1 − m11 d1)/(m22 − det(M) d1); d2 is real
    exactly where Im((1 − m11 d1) conj(m22 − det(M) d1)) = 0, a quadratic in the real d1.
    """
    m11, m22, det = m[0, 0], m[1, 1], np.linalg.det(m)
    roots = np.roots([np.imag(m11 * np.conj(det)), -np.imag(m11 * np.conj(m22) + np.conj(det)),
                      np.imag(np.conj(m22))])
    sizes = [max(abs(d1), abs(((1 - m11 * d1) / (m22 - det * d1)).real))
             for d1 in roots.real[np.abs(roots.imag) < 1e-12]]
    return 1.0 / min(sizes) if sizes else 0.0


def test_two_real_scalars_on_complex_matrices_match_closed_form():
    rng = np.random.default_rng(7)
    M = _random_complex(rng, (40, 2, 2))
    b = mussv(M, [[-1, 0], [-1, 0]])
    exact = np.array([_exact_two_real_scalars(m) for m in M])
    assert np.count_nonzero(exact) >= 10               # both μ = 0 and μ > 0 cases occur
    assert b.lower == pytest.approx(exact, rel=1e-9, abs=1e-300)
    assert np.all(b.upper >= exact * (1 - 1e-9))
    for k in np.flatnonzero(exact > 0)[:3]:
        _assert_delta_certificate(M[k], mussv(M[k], [[-1, 0], [-1, 0]]))


@pytest.mark.xfail(strict=True, reason="known: on this repeated real block the D-G search stalls at points that "
                                       "depend on the scale of M by up to 4e-4 (both bounds certified)")
def test_mixed_bound_scale_invariance_on_a_stalling_repeated_real_block():
    # hypothesis found it in the sixth round (seed 337, alpha 0.75); main failed it before
    # that round's changes too.  The gap to the lower bound is 3.5e-3 here, so the restarts
    # run, but the upper bound of 0.75 M is 4e-4 below 0.75 times that of M: at M the search
    # stops above the D-G optimum.  An upper bound it stays (the certificate is checked).
    blocks, _, M = _random_case([[-2, 0], [1, 1]], 337)
    b, scaled = mussv(M, blocks), mussv(0.75 * M, blocks)
    _assert_dg_certificate(M, b)
    _assert_dg_certificate(0.75 * M, scaled)
    assert scaled.upper == pytest.approx(0.75 * b.upper, rel=1e-4)
