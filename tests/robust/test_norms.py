"""Tests of robustfdi.robust.norms against analytic cases and independent references.

References: python-control's frequency response (slycot tb05ad), slycot ab13dd through
control.linfnorm for the H-infinity norm, and the transfer-function formula of the LFT.
"""

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from robustfdi.errors import InputError
from robustfdi.robust.norms import (cross_checked_hinf_norm, cross_checked_hinf_norms, freqresp, hinf_norm, lft_lower, lft_lower_response,
                                    linf_norm)
from robustfdi.robust.frequency_response import PreparedResponse, balanced_realization
from robustfdi.robust.norms import _checked_peak


def random_stable_system(seed, n, ny, nu):
    rng = np.random.default_rng(seed)
    sys = control.rss(n, ny, nu, strictly_proper=False)
    # rss draws from numpy's global generator; rescale with our own to vary conditioning
    scale = 10.0 ** rng.uniform(-1, 1)
    return control.ss(sys.A * scale, sys.B, sys.C, sys.D)


def agreement_tolerance(sys):
    """Relative agreement expected of two backward-stable evaluations: 1e-9 + eps cond(A).

    rss draws near-defective pole pairs: on one with cond(A) = 4e9, 40-digit arithmetic
    put the Schur and LU evaluations 3e-8 and python-control 4e-9 from the true value.
    """
    return 1e-9 + np.finfo(float).eps * np.linalg.cond(sys.A)


def reference_response(sys, w):
    return np.moveaxis(sys(1j * w, squeeze=False), -1, 0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 15), ny=st.integers(1, 3), nu=st.integers(1, 3),
       method=st.sampled_from(["auto", "schur", "lu"]))
def test_freqresp_matches_python_control(seed, n, ny, nu, method):
    np.random.seed(seed)
    sys = random_stable_system(seed, n, ny, nu)
    w = np.logspace(-3, 3, 57)
    G = freqresp(sys, w, method=method)
    ref = reference_response(sys, w)
    assert G.shape == (57, ny, nu)
    assert np.max(np.abs(G - ref)) <= agreement_tolerance(sys) * max(1.0, np.max(np.abs(ref)))



@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 15), split=st.sampled_from([0.0, 1e-10, 1e-4]),
       method=st.sampled_from(["auto", "schur"]))
def test_prepared_response_equals_freqresp_to_the_bit_batch_after_batch(seed, n, split, method):
    # the decompositions kept from the first batches serve the later ones; with a (nearly)
    # defective pair appended the modal form is refused or partly rejected, so the kept
    # Schur form serves those frequencies
    np.random.seed(seed)
    sys = random_stable_system(seed, n, 2, 2)
    if split or seed % 2:
        A = np.block([[sys.A, np.zeros((n, 2))], [np.zeros((2, n)), np.array([[-1.0, 1.0], [0.0, -1.0 - split]])]])
        sys = control.ss(A, np.vstack([sys.B, np.ones((2, 2))]), np.hstack([sys.C, np.ones((2, 2))]), sys.D)
    prepared = PreparedResponse(sys, method=method)
    rng = np.random.default_rng(seed)
    for size in (200, 9, 1, 36, 9):
        w = 10.0 ** rng.uniform(-3, 3, size)
        assert np.array_equal(prepared(w), freqresp(sys, w, method=method))

def test_freqresp_rejects_unknown_method():
    with pytest.raises(InputError, match="method"):
        freqresp(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), [1.0], method="hessenberg")


def test_freqresp_first_order_analytic():
    sys = control.ss([[-2.0]], [[3.0]], [[1.0]], [[0.5]])
    w = np.array([0.0, 1.0, 2.0, 100.0])
    expected = 3.0 / (1j * w + 2.0) + 0.5
    np.testing.assert_allclose(freqresp(sys, w)[:, 0, 0], expected, rtol=1e-14)


def test_freqresp_discrete_time_uses_unit_circle():
    sys = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.1)
    w = np.array([0.0, 3.0, 10.0])
    z = np.exp(1j * w * 0.1)
    np.testing.assert_allclose(freqresp(sys, w)[:, 0, 0], 1.0 / (z - 0.5), rtol=1e-14)


def test_freqresp_static_gain():
    sys = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)), np.arange(6.0).reshape(3, 2))
    G = freqresp(sys, [1.0, 2.0])
    np.testing.assert_array_equal(G[1].real, np.arange(6.0).reshape(3, 2))


@pytest.mark.parametrize("zeta", [0.05, 0.2, 0.5])
def test_hinf_norm_second_order_resonance(zeta):
    wn = 3.0
    sys = control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2]))
    peak, w_peak = hinf_norm(sys)
    assert peak == pytest.approx(1.0 / (2 * zeta * np.sqrt(1 - zeta**2)), rel=1e-8)
    assert w_peak == pytest.approx(wn * np.sqrt(1 - 2 * zeta**2), rel=1e-3)


def test_hinf_norm_lowpass_peak_at_dc_and_static_peak_at_infinity():
    assert hinf_norm(control.ss([[-1.0]], [[1.0]], [[2.0]], [[0.0]])) == pytest.approx((2.0, 0.0))
    # 2 - 1/(s + 1) = (2s + 1)/(s + 1) rises from 1 at w = 0 to its feedthrough 2 at w = inf
    peak, w_peak = hinf_norm(control.ss([[-1.0]], [[1.0]], [[-1.0]], [[2.0]]))
    assert peak == pytest.approx(2.0, rel=1e-12) and w_peak == np.inf


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 20), ny=st.integers(1, 4), nu=st.integers(1, 4))
def test_hinf_norm_matches_slycot_ab13dd(seed, n, ny, nu):
    np.random.seed(seed)
    sys = random_stable_system(seed, n, ny, nu)
    peak, w_peak = hinf_norm(sys, rtol=1e-10)
    reference, _ = control.linfnorm(sys, tol=1e-10)
    tolerance = max(1e-7, agreement_tolerance(sys))
    # ab13dd can miss the global peak (seed 2130: 2.5393 at 22.2 rad/s; sigma_max is
    # 3.0113 at 28.0 rad/s, by LU and on a 20000-point grid): never below its value, and
    # above it only at a frequency that really attains the returned peak
    assert peak >= reference * (1 - tolerance)
    if np.isfinite(w_peak):
        attained = np.linalg.svd(freqresp(sys, [w_peak], method="lu")[0], compute_uv=False)[0]
        assert attained == pytest.approx(peak, rel=1e-12)
    else:
        assert peak <= reference * (1 + tolerance)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 20), ny=st.integers(1, 4), nu=st.integers(1, 4))
def test_cross_checked_hinf_norm_equals_the_grid_guarded_one(seed, n, ny, nu):
    np.random.seed(seed)
    sys = random_stable_system(seed, n, ny, nu)
    peak, w_peak = cross_checked_hinf_norm(sys)
    reference, _ = hinf_norm(sys)
    assert peak == pytest.approx(reference, rel=max(1e-7, agreement_tolerance(sys)))
    if np.isfinite(w_peak):
        attained = np.linalg.svd(freqresp(sys, [w_peak], method="lu")[0], compute_uv=False)[0]
        assert attained == pytest.approx(peak, rel=1e-12)


def test_cross_checked_hinf_norm_hands_ill_conditioned_loops_to_the_grid_guard():
    # poles at -1e-6 and -1e4 and a resonance at 1 rad/s: cond(A) = 1e10 > max_cond in any
    # diagonal scaling
    sys = (control.ss(control.tf([1e-6], [1.0, 1e-6])) + control.ss(control.tf([1e4], [1.0, 1e4]))
           + control.ss(control.tf([0.1], [1.0, 0.02, 1.0])))
    assert cross_checked_hinf_norm(sys) == hinf_norm(sys)
    assert cross_checked_hinf_norm(sys, max_cond=1e15)[0] == pytest.approx(hinf_norm(sys)[0], rel=1e-7)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 12), ny=st.integers(2, 4), nu=st.integers(2, 4))
def test_cross_checked_norms_of_subsystems_equal_one_call_each(seed, n, ny, nu):
    """The shared poles and balancing give exactly the values of separate calls on the subsystems."""
    np.random.seed(seed)
    sys = random_stable_system(seed, n, ny, nu)
    channels = [(slice(None), slice(None)), (slice(0, 1), slice(0, 1)), (slice(1, None), slice(1, None)),
                ([ny - 1, 0], [0])]
    shared = cross_checked_hinf_norms(sys, channels)
    separate = [cross_checked_hinf_norm(sys[rows, columns]) for rows, columns in channels]
    assert shared == separate
    assert shared[0][0] >= max(value for value, _ in shared[1:]) * (1 - 1e-12)   # a sub-block's norm is smaller


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 12))
def test_cross_checked_hinf_norm_with_the_callers_poles_equals_the_recomputed_one(seed, n):
    """Poles handed in (as hinfsyn's certificate does) give exactly the value computed without them."""
    np.random.seed(seed)
    sys = random_stable_system(seed, n, 2, 3)
    assert cross_checked_hinf_norm(sys, poles=np.linalg.eigvals(sys.A)) == cross_checked_hinf_norm(sys)
    with pytest.raises(InputError, match="eigenvalues of A"):
        cross_checked_hinf_norm(sys, poles=np.linalg.eigvals(sys.A)[1:])


PEAK_CHECK = dict(rtol=1e-8, axis_tol=1e-7, agree_tol=1e-6, near_axis_tol=1e-3)


def balanced_arrays(sys):
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    return (*balanced_realization(A, B, C), D)


def test_checked_peak_rejects_a_claim_below_the_norm_and_one_its_frequency_does_not_attain():
    """The certificate's two sides: a value attained away from the peak fails the upper-bound
    (Hamiltonian) test; a value its frequency does not attain fails the lower-bound (LU) test."""
    # resonances at 1 rad/s (peak 25) and 10 rad/s (peak 5)
    sys = control.ss(control.tf([1.0], [1.0, 0.04, 1.0]) + control.tf([10.0], [1.0, 0.4, 100.0]))
    A, B, C, D = balanced_arrays(sys)
    norm, w_norm = hinf_norm(sys)
    accepted = _checked_peak(A, B, C, D, norm, w_norm, **PEAK_CHECK)
    assert accepted is not None and accepted[0] == pytest.approx(norm, rel=1e-8)
    w_low = 10.0        # sigma_max there, ~5, is attained but far below the norm, ~25
    local = float(np.linalg.svd(freqresp(sys, [w_low], method="lu")[0], compute_uv=False)[0])
    assert local < 0.5 * norm
    assert _checked_peak(A, B, C, D, local, w_low, **PEAK_CHECK) is None
    assert _checked_peak(A, B, C, D, norm * (1 + 1e-4), w_norm, **PEAK_CHECK) is None
    assert _checked_peak(A, B, C, D, norm, float("inf"), **PEAK_CHECK) is None


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 16), ny=st.integers(1, 3), nu=st.integers(1, 3),
       fraction=st.floats(0.0, 1.0))
def test_checked_peak_accepts_only_claims_at_the_norm(seed, n, ny, nu, fraction):
    """Whatever frequency a claim is made at (its attained value, as ab13dd's would be), an
    accepted claim is the grid-guarded norm: the upper-bound test never passes a low claim."""
    np.random.seed(seed)
    sys = random_stable_system(seed, n, ny, nu)
    norm, w_norm = hinf_norm(sys)
    poles = np.linalg.eigvals(sys.A)
    w_claim = fraction * 2.0 * np.max(np.abs(poles))
    claim = float(np.linalg.svd(freqresp(sys, [w_claim], method="lu")[0], compute_uv=False)[0])
    accepted = _checked_peak(*balanced_arrays(sys), claim, w_claim, **PEAK_CHECK)
    if accepted is not None:
        assert accepted[0] == pytest.approx(norm, rel=max(1e-7, agreement_tolerance(sys)))
    if np.isfinite(w_norm):
        assert _checked_peak(*balanced_arrays(sys), norm, w_norm, **PEAK_CHECK) is not None


def test_cross_checked_norms_fall_back_per_subsystem():
    # ill-conditioned A (as above) hands every subsystem to hinf_norm; an unstable one is infinite
    slow_fast = (control.ss(control.tf([1e-6], [1.0, 1e-6])) + control.ss(control.tf([1e4], [1.0, 1e4]))
                 + control.ss(control.tf([0.1], [1.0, 0.02, 1.0])))
    sys = control.append(slow_fast, control.ss(control.tf([1.0], [1.0, 2.0])))
    channels = [(slice(0, 1), slice(0, 1)), (slice(1, 2), slice(1, 2))]
    assert cross_checked_hinf_norms(sys, channels) == [hinf_norm(sys[0, 0]), hinf_norm(sys[1, 1])]
    unstable = control.ss([[1.0]], [[1.0, 0.0]], [[1.0], [0.0]], np.zeros((2, 2)))
    assert cross_checked_hinf_norms(unstable, [(slice(None), slice(None))])[0][0] == float("inf")


def test_hinf_norm_not_below_dense_grid():
    np.random.seed(7)
    sys = random_stable_system(7, 12, 2, 3)
    peak, _ = hinf_norm(sys)
    grid = np.linalg.svd(freqresp(sys, np.logspace(-4, 4, 20_000)), compute_uv=False)[:, 0]
    assert grid.max() <= peak * (1 + 2e-8)
    assert grid.max() >= peak * (1 - 1e-3)


def test_hinf_norm_unstable_is_infinite_but_linf_is_finite():
    sys = control.ss([[1.0]], [[1.0]], [[1.0]], [[0.0]])
    assert hinf_norm(sys)[0] == np.inf
    assert linf_norm(sys)[0] == pytest.approx(1.0, rel=1e-10)  # |1/(jw - 1)| peaks at w = 0


def test_hinf_norm_pole_on_imaginary_axis_is_infinite():
    integrator = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])
    assert linf_norm(integrator)[0] == np.inf


def test_hinf_norm_rejects_discrete_time_and_non_statespace():
    with pytest.raises(InputError, match="continuous-time"):
        hinf_norm(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.1))
    with pytest.raises(InputError, match="StateSpace"):
        hinf_norm(control.tf([1], [1, 1]))
    with pytest.raises(InputError, match="non-finite"):
        freqresp(control.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]]), [1.0])


def lft_by_transfer_functions(P, K, nmeas, ncon, w):
    """F_l(P, K) = P11 + P12 K (I - P22 K)^-1 P21, frequency by frequency."""
    Pw, Kw = freqresp(P, w), freqresp(K, w)
    nz, nw = P.noutputs - nmeas, P.ninputs - ncon
    out = []
    for Pf, Kf in zip(Pw, Kw):
        P11, P12, P21, P22 = Pf[:nz, :nw], Pf[:nz, nw:], Pf[nz:, :nw], Pf[nz:, nw:]
        out.append(P11 + P12 @ Kf @ np.linalg.solve(np.eye(nmeas) - P22 @ Kf, P21))
    return np.array(out)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_lft_lower_matches_transfer_function_formula(seed):
    np.random.seed(seed)
    P = control.rss(5, 4, 5, strictly_proper=False)        # z: 2, y: 2; w: 3, u: 2
    K = control.rss(3, 2, 2, strictly_proper=False)
    P = control.ss(P.A, P.B, P.C, 0.3 * P.D)                # keep I - DK D22 well conditioned
    w = np.array([0.0, 0.3, 2.0, 15.0])
    closed = lft_lower(P, K, nmeas=2, ncon=2)
    assert closed.nstates == 8 and closed.ninputs == 3 and closed.noutputs == 2
    np.testing.assert_allclose(freqresp(closed, w), lft_by_transfer_functions(P, K, 2, 2, w),
                               rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_lft_lower_response_matches_transfer_function_formula(seed):
    np.random.seed(seed)
    P = control.rss(5, 4, 5, strictly_proper=False)
    K = control.rss(3, 2, 2, strictly_proper=False)
    P = control.ss(P.A, P.B, P.C, 0.3 * P.D)
    w = np.array([0.0, 0.3, 2.0, 15.0])
    np.testing.assert_allclose(lft_lower_response(P, K, 2, 2, w), lft_by_transfer_functions(P, K, 2, 2, w),
                               rtol=1e-9, atol=1e-10)


def test_lft_lower_positive_feedback_convention():
    # P: z = u, y = w + u  ->  with u = k y: u = k w / (1 - k), z = k/(1-k) w
    P = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[0.0, 1.0], [1.0, 1.0]])
    K = control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.5]])
    assert lft_lower(P, K, 1, 1).D[0, 0] == pytest.approx(1.0)


def test_lft_lower_rejects_ill_posed_loop_and_wrong_sizes():
    P = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[0.0, 1.0], [1.0, 1.0]])
    K = control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]])
    with pytest.raises(InputError, match="ill posed"):
        lft_lower(P, K, 1, 1)
    with pytest.raises(InputError, match="controller has"):
        lft_lower(P, control.ss([], [], [], np.ones((2, 2))), 1, 1)


# ---------------------------------------------------------------- badly scaled realizations

def block_similar(k, seed=0):
    """(original, similar) with the similar realization exactly T^-1 A0 T in floating point.

    A0 is block upper triangular with dyadic entries (poles -2^-12 ... -2^9 rad/s) and
    T = [[I, 2^k P], [0, I]] with an integer block P, so T^-1 = [[I, -2^k P], [0, I]] and
    every product is exact: the two realizations have the same transfer function, while
    ||T^-1 A0 T|| ~ 2^k ||A0|| (1.2e10 for k = 22).
    """
    rng = np.random.default_rng(seed)
    n1 = n2 = 4
    n = n1 + n2
    dyadic = lambda *shape: np.round(rng.uniform(-2, 2, shape) * 2**6) / 2**6  # noqa: E731
    A0 = np.diag(-2.0 ** np.array([-12, -3, 1, 6, -6, -1, 3, 9])) + np.triu(dyadic(n, n), 1)
    B0, C0 = dyadic(n, 2), dyadic(2, n)
    T, Ti = np.eye(n), np.eye(n)
    block = np.round(rng.uniform(-3, 3, (n1, n2)))
    T[:n1, n1:], Ti[:n1, n1:] = 2.0**k * block, -(2.0**k) * block
    A, B, C = Ti @ A0 @ T, Ti @ B0, C0 @ T
    assert np.array_equal(T @ Ti, np.eye(n)) and np.array_equal(T @ A @ Ti, A0)   # exact similarity
    return control.ss(A0, B0, C0, np.zeros((2, 2))), control.ss(A, B, C, np.zeros((2, 2)))


@pytest.mark.parametrize("method", ["auto", "schur", "lu"])
def test_freqresp_ill_conditioned_similarity_matches_the_original(method):
    original, similar = block_similar(22)
    assert np.linalg.norm(similar.A, 2) > 1e10
    w = np.logspace(-4, 4, 300)
    exact = freqresp(original, w, method="lu")
    error = np.abs(freqresp(similar, w, method=method) - exact).max(axis=(1, 2)) / np.abs(exact).max(axis=(1, 2))
    # eps ||A|| = 2.7e-6 relative to ||A0|| = 520: 5e-9 per unit of pole sensitivity; measured 1e-7
    assert error.max() <= 1e-6


def dkpy_controller():
    import json
    import pathlib

    data = json.loads((pathlib.Path(__file__).parent / "data" / "dkpy_distillation_controller.json").read_text())
    return control.ss(*(np.array(data[k]) for k in "ABCD"))


def exact_response(sys, w, digits=50):
    """C (jwI - A)^-1 B + D in 50-digit arithmetic (mpmath), the referee for one frequency."""
    import mpmath

    mpmath.mp.dps = digits
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    pencil = mpmath.mpc(0, w) * mpmath.eye(A.shape[0]) - mpmath.matrix(A.tolist())
    G = mpmath.matrix(C.tolist()) * (pencil ** -1) * mpmath.matrix(B.tolist())
    return np.array(G.tolist(), dtype=complex) + D


def test_freqresp_on_a_dkpy_controller_with_norm_2e10():
    # dkpy's D-K controller: ||A|| = 1.7e10 with modes at 1e-6 rad/s.  The Schur values
    # alone were off by a factor 3e4 at 1e-3 rad/s (mu of its loop came out 38, not 1.036).
    K = dkpy_controller()
    w = np.logspace(-3, 3, 61)
    G = freqresp(K, w)
    lu = freqresp(K, w, method="lu")
    assert np.max(np.abs(G - lu).max(axis=(1, 2)) / np.abs(lu).max(axis=(1, 2))) <= 1e-10
    unrefined = freqresp(K, w[:1], method="schur", refine_tol=np.inf)   # Schur without the check
    assert np.abs(unrefined - lu[:1]).max() > np.abs(lu[0]).max()
    for x, Gx in zip(w[[0, 20, 40]], G[[0, 20, 40]]):
        reference = exact_response(K, x)
        assert np.abs(Gx - reference).max() <= 1e-5 * np.abs(reference).max()


# ---------------------------------------------------------------- modal evaluation

def modal_accuracy(sys, w):
    """(fraction of frequencies the modal form accepts, its worst error relative to LU)."""
    from robustfdi.robust.norms import _balanced, _matrices, _transfer_modal

    A, B, C, _ = _matrices(sys)
    G, accurate = _transfer_modal(*_balanced(A, B, C), 1j * np.asarray(w), 1e-8)
    lu = freqresp(sys, w, method="lu") - np.asarray(sys.D)
    error = np.abs(G - lu).max(axis=(1, 2)) / np.abs(lu).max(axis=(1, 2))
    return accurate.mean(), error[accurate].max(initial=0.0)


def test_modal_form_used_on_well_conditioned_systems_and_accurate_where_used():
    np.random.seed(60)
    fraction, error = modal_accuracy(control.rss(60, 3, 3), np.logspace(-3, 3, 500))
    assert fraction == 1.0 and error <= 1e-10
    # dkpy's controller (||A|| = 1.7e10): the eigenvector matrix is too ill conditioned
    fraction, _ = modal_accuracy(dkpy_controller(), np.logspace(-3, 3, 61))
    assert fraction == 0.0


@pytest.mark.parametrize("split", [1e-4, 1e-7, 1e-10])
def test_modal_bound_rejects_a_nearly_defective_pair(split):
    # a Jordan block split by `split`: the modal sum cancels two terms of size 1/split;
    # wherever the bound accepts a frequency, the value must still match LU
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0 - split, 0.0], [0.0, 0.0, -5.0]])
    sys = control.ss(A, [[0.0], [1.0], [1.0]], [[1.0, 0.0, 1.0]], [[0.0]])
    w = np.logspace(-2, 2, 41)
    fraction, error = modal_accuracy(sys, w)
    assert error <= 1e-8
    exact = 1.0 / ((1j * w + 1.0) * (1j * w + 1.0 + split)) + 1.0 / (1j * w + 5.0)
    np.testing.assert_allclose(freqresp(sys, w)[:, 0, 0], exact, rtol=1e-9)
    if split <= 1e-7:
        assert fraction < 1.0
