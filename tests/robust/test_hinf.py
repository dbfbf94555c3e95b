"""Tests of robustfdi.robust.hinf against published examples and independent references.

References: the SLICOT SB10FD documentation example (printed controller and closed-loop
poles at gamma = 15), slycot's sb10fd (Fortran Glover-Doyle formulas) both for the
controller at a fixed gamma and for an independent bisection of the optimal gamma, the
Skogestad & Postlethwaite distillation example (2nd ed., Tables 8.1/8.2, first H-infinity
step of their D-K iteration, gamma = 1.1823), slycot ab13dd (control.linfnorm) for
closed-loop norms, and property tests on random plants.
"""

import json

import control
import numpy as np
import pytest
import scipy.linalg
import slycot
from hypothesis import assume, example, given, settings, strategies as st

from robustfdi.errors import (
    DetectabilityError,
    InfeasibleError,
    InputError,
    RankConditionError,
    StabilizabilityError,
    VerificationError,
)
from robustfdi.robust.hinf import hinf_controller, hinfsyn
from robustfdi.robust.norms import freqresp, lft_lower

# ---------------------------------------------------------------- SLICOT SB10FD example data
SB10FD_A = [[-1.0, 0.0, 4.0, 5.0, -3.0, -2.0], [-2.0, 4.0, -7.0, -2.0, 0.0, 3.0],
            [-6.0, 9.0, -5.0, 0.0, 2.0, -1.0], [-8.0, 4.0, 7.0, -1.0, -3.0, 0.0],
            [2.0, 5.0, 8.0, -9.0, 1.0, -4.0], [3.0, -5.0, 8.0, 0.0, 2.0, -6.0]]
SB10FD_B = [[-3.0, -4.0, -2.0, 1.0, 0.0], [2.0, 0.0, 1.0, -5.0, 2.0], [-5.0, -7.0, 0.0, 7.0, -2.0],
            [4.0, -6.0, 1.0, 1.0, -2.0], [-3.0, 9.0, -8.0, 0.0, 5.0], [1.0, -2.0, 3.0, -6.0, -2.0]]
SB10FD_C = [[1.0, -1.0, 2.0, -4.0, 0.0, -3.0], [-3.0, 0.0, 5.0, -1.0, 1.0, 1.0],
            [-7.0, 5.0, 0.0, -8.0, 2.0, -2.0], [9.0, -3.0, 4.0, 0.0, 3.0, 7.0],
            [0.0, 1.0, -2.0, 1.0, -6.0, -2.0]]
SB10FD_D = [[1.0, -2.0, -3.0, 0.0, 0.0], [0.0, 4.0, 0.0, 1.0, 0.0], [5.0, -3.0, -4.0, 0.0, 1.0],
            [0.0, 1.0, 0.0, 1.0, -3.0], [0.0, 0.0, 1.0, 7.0, 1.0]]
# The controller printed in the documentation (4 decimals) for gamma = 15
SB10FD_AK = [[-2.8043, 14.7367, 4.6658, 8.1596, 0.0848, 2.5290],
             [4.6609, 3.2756, -3.5754, -2.8941, 0.2393, 8.2920],
             [-15.3127, 23.5592, -7.1229, 2.7599, 5.9775, -2.0285],
             [-22.0691, 16.4758, 12.5523, -16.3602, 4.4300, -3.3168],
             [30.6789, -3.9026, -1.3868, 26.2357, -8.8267, 10.4860],
             [-5.7429, 0.0577, 10.8216, -11.2275, 1.5074, -10.7244]]
SB10FD_BK = [[-0.1581, -0.0793], [-0.9237, -0.5718], [0.7984, 0.6627],
             [0.1145, 0.1496], [-0.6743, -0.2376], [0.0196, -0.7598]]
SB10FD_CK = [[-0.2480, -0.1713, -0.0880, 0.1534, 0.5016, -0.0730],
             [2.8810, -0.3658, 1.3007, 0.3945, 1.2244, 2.5690]]
SB10FD_DK = [[0.0554, 0.1334], [-0.3195, 0.0333]]
# Printed closed-loop poles (5 significant digits)
SB10FD_POLES = np.array([
    -107.31, -66.556, -38.269 + 13.114j, -38.269 - 13.114j, -20.089,
    -6.2557 + 12.961j, -6.2557 - 12.961j, -3.2405 + 6.7998j, -3.2405 - 6.7998j, -1.7178,
    -4.1466, -7.6437])


def sb10fd_plant():
    return control.ss(SB10FD_A, SB10FD_B, SB10FD_C, SB10FD_D)


def distillation_plant():
    """Skogestad & Postlethwaite (2nd ed.) Table 8.1 plant with the RP weights of Table 8.2.

    G = 1/(75 s + 1) [[87.8, -86.4], [108.2, -109.6]], WI = (s + 0.2)/(0.5 s + 1) I,
    Wp = 0.5 (10 s + 1)/(10 s + 1e-5) I = (s/2 + 0.05)/(s + 1e-6) I.
    Inputs [u_delta (2), w (2), u (2)], outputs [WI u (2), Wp e (2), -e (2)],
    e = G (u + u_delta) + w.  State [x_G, x_Wp, x_WI].
    """
    G0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    I2, Z2 = np.eye(2), np.zeros((2, 2))
    wp_c, wp_d = 0.05 * (1.0 - 1e-5), 0.5        # Wp = 0.5 + 0.05 (1 - 1e-5)/(s + 1e-6)
    wi_c, wi_d = -3.6, 2.0                       # WI = 2 - 3.6/(s + 2)
    A = np.block([[-I2 / 75, Z2, Z2], [I2, -1e-6 * I2, Z2], [Z2, Z2, -2 * I2]])
    B = np.block([[G0 / 75, Z2, G0 / 75], [Z2, I2, Z2], [Z2, Z2, I2]])
    C = np.block([[Z2, Z2, wi_c * I2], [wp_d * I2, wp_c * I2, Z2], [-I2, Z2, Z2]])
    D = np.block([[Z2, Z2, wi_d * I2], [Z2, wp_d * I2, Z2], [Z2, -I2, Z2]])
    return control.ss(A, B, C, D)


def random_plant(seed, n, nw, nz, nmeas, ncon, feedthrough=1.0):
    """A random plant with general D11, D12, D21, D22 (all standing assumptions hold generically)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, nw + ncon))
    C = rng.standard_normal((nz + nmeas, n))
    D = feedthrough * rng.standard_normal((nz + nmeas, nw + ncon))
    return control.ss(A, B, C, D)


def random_test_plant(seed, n, nz, nw, nmeas, ncon, feedthrough):
    """The plant of the random-plant property tests: D12, D21 kept away from rank loss."""
    P = random_plant(seed, n, nw + nmeas, nz + ncon, nmeas, ncon, feedthrough)
    D = np.array(P.D)
    D[-nmeas:, :nw + nmeas][:, -nmeas:] += np.eye(nmeas)
    D[:nz + ncon, -ncon:][-ncon:] += np.eye(ncon)
    return control.ss(P.A, P.B, P.C, D)


def weakest_unstable_pbh_margin(P, nmeas, ncon):
    """min over the unstable modes lambda of A of sigma_min([A - lambda I, B2]) and
    sigma_min([A - lambda I; C2]), relative to ||A||_2 (inf if A is stable): how close the
    plant is to unstabilizable or undetectable (the limitation of hinfsyn's docstring)."""
    A = np.asarray(P.A)
    B2, C2 = np.asarray(P.B)[:, -ncon:], np.asarray(P.C)[-nmeas:, :]
    margins = [np.inf]
    for lam in np.linalg.eigvals(A):
        if lam.real >= 0:
            shifted = A - lam * np.eye(A.shape[0])
            margins += [np.linalg.svd(np.hstack([shifted, B2]), compute_uv=False)[-1],
                        np.linalg.svd(np.vstack([shifted, C2]), compute_uv=False)[-1]]
    return min(margins) / max(np.linalg.norm(A, 2), np.finfo(float).tiny)


def agreement_tolerance(closed_loop):
    """Relative agreement expected of two correct H-infinity norm algorithms.

    Both are backward stable, so they can differ by about eps cond(A_cl): near-optimal
    central controllers often have a very fast pole (cond(A_cl) up to 1e11 on random
    plants, where exact rational arithmetic confirmed hinf_norm to 2e-7 and ab13dd to 3e-6).
    """
    return 1e-7 + 1e-15 * np.linalg.cond(closed_loop.A)


def independent_closed_loop_norm(P, K, nmeas, ncon):
    """Closed-loop H-infinity norm by slycot ab13dd, or inf when the loop is unstable."""
    closed = lft_lower(P, K, nmeas, ncon)
    if np.max(np.linalg.eigvals(closed.A).real) >= 0:
        return np.inf
    return control.linfnorm(closed, tol=1e-10)[0]


def sb10fd_gamma_bracket(P, nmeas, ncon, low, high, rtol):
    """Bisection of the optimal gamma with slycot sb10fd alone.

    A gamma is accepted only when sb10fd returns a controller whose closed loop is
    stable with ab13dd norm <= gamma.  Returns the final (rejected, accepted) pair.
    """
    n, m, p = P.nstates, P.ninputs, P.noutputs

    def accepted(gamma):
        try:
            AK, BK, CK, DK, _ = slycot.sb10fd(n, m, p, ncon, nmeas, gamma, P.A, P.B, P.C, P.D)
        except slycot.exceptions.SlycotError:
            return False
        return independent_closed_loop_norm(P, control.ss(AK, BK, CK, DK), nmeas, ncon) <= gamma

    assert accepted(high) and not accepted(low)
    while high > low * (1 + rtol):
        mid = np.sqrt(low * high)
        low, high = (low, mid) if accepted(mid) else (mid, high)
    return low, high


# ---------------------------------------------------------------- SLICOT SB10FD example

def test_sb10fd_example_controller_matches_printed_results():
    P = sb10fd_plant()
    result = hinf_controller(P, nmeas=2, ncon=2, gamma=15.0)
    printed = control.ss(SB10FD_AK, SB10FD_BK, SB10FD_CK, SB10FD_DK)
    w = np.array([0.0, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0])
    ours, theirs = freqresp(result.K, w), freqresp(printed, w)
    # 4 printed decimals leave a relative error of about 1e-4 in the transfer function
    relative = np.abs(ours - theirs).max(axis=(1, 2)) / np.abs(theirs).max(axis=(1, 2))
    assert relative.max() < 5e-4
    np.testing.assert_allclose(result.K.D, SB10FD_DK, atol=5e-5)
    poles = np.linalg.eigvals(lft_lower(P, result.K, 2, 2).A)
    for printed_pole in SB10FD_POLES:
        assert np.min(np.abs(poles - printed_pole)) <= 6e-5 * abs(printed_pole) + 1e-4
    assert result.achieved_norm < 15.0
    assert result.achieved_norm == pytest.approx(independent_closed_loop_norm(P, result.K, 2, 2), rel=1e-7)


def test_sb10fd_example_fixed_gamma_controller_equals_slycot():
    P = sb10fd_plant()
    ours = hinf_controller(P, 2, 2, 15.0).K
    AK, BK, CK, DK, _ = slycot.sb10fd(6, 5, 5, 2, 2, 15.0, P.A, P.B, P.C, P.D)
    w = np.array([0.0, 0.5, 2.0, 10.0, 100.0])
    theirs = freqresp(control.ss(AK, BK, CK, DK), w)
    assert np.max(np.abs(freqresp(ours, w) - theirs)) <= 1e-9 * np.max(np.abs(theirs))


def test_sb10fd_example_optimal_gamma_matches_slycot_bisection():
    P = sb10fd_plant()
    result = hinfsyn(P, 2, 2, rtol=1e-3)
    low, high = sb10fd_gamma_bracket(P, 2, 2, 5.0, 15.0, rtol=1e-4)
    assert low * (1 - 1e-4) <= result.gamma <= high * (1 + 1e-3)
    assert result.achieved_norm <= result.gamma * (1 + 1e-3)
    assert result.gamma <= result.gamma_infeasible * (1 + 1e-3)


# ---------------------------------------------------------------- Skogestad & Postlethwaite

def test_distillation_first_hinf_step():
    P = distillation_plant()
    result = hinfsyn(P, nmeas=2, ncon=2)
    # S&P print gamma = 1.1823 for the first H-infinity step of their D-K iteration
    # (MATLAB's gamma tolerance); the optimum is 1.1797-1.1802 (see the sb10fd bisection).
    assert result.gamma == pytest.approx(1.1823, rel=3e-3)
    assert result.K.nstates == 6
    assert result.achieved_norm == pytest.approx(independent_closed_loop_norm(P, result.K, 2, 2), rel=1e-6)
    low, high = sb10fd_gamma_bracket(P, 2, 2, 1.0, 2.0, rtol=1e-4)
    assert low * (1 - 1e-4) <= result.gamma <= high * (1 + 1e-3)


def test_distillation_bracket_closes_in_few_riccati_pairs_and_bounds_hold():
    # the search used 10 Riccati pairs here before the monotonicity bounds and the
    # interpolation on 1/rho(XY) - gamma^-2; every trial's sqrt(rho(XY)) must bound the
    # optimum from the other side (feasible: a lower bound; infeasible: feasible)
    from robustfdi.robust.hinf import _prepare

    P = distillation_plant()
    result = hinfsyn(P, 2, 2)
    assert result.iterations <= 6
    low, high = sb10fd_gamma_bracket(P, 2, 2, 1.0, 2.0, rtol=1e-5)
    search = _prepare(P, 2, 2, None, 50)
    for gamma in (1.0, 1.1, 1.17, 1.19, 1.3, 2.0, 4.0):
        feasible = search.attempt(gamma) is not None
        assert feasible == (gamma > high)
        bound = search.coupling_bound(gamma)
        if feasible:
            assert bound <= low * (1 + 1e-5)
        else:
            assert search.attempt(bound * (1 + 1e-9)) is not None


def test_nearly_unstabilizable_plant_raises_verification_error_not_a_number():
    # hypothesis seed 611: the unstable mode +1.098 is nearly uncontrollable from u
    # (PBH sigma_min 6.5e-4), X reaches 2.9e9 and the optimum is gamma ~ 2.74e6.  Even the
    # central controller computed in 50-digit arithmetic, rounded to double, achieves
    # 1.0018 gamma at 1.1 x the optimum (2.2 gamma at 1.001 x); in 50 digits it achieves
    # 0.9955 gamma.  No double-precision central controller within rtol exists: the
    # designed outcome is VerificationError.
    P = random_test_plant(90040, 6, 2, 0, 1, 1, 0.3)
    with pytest.raises(VerificationError, match="no central controller within rtol"):
        hinfsyn(P, 1, 1)
    result = hinfsyn(P, 1, 1, rtol=0.5)          # far enough above the optimum, it certifies
    assert result.gamma_infeasible <= 2.7435e6 <= result.achieved_norm <= result.gamma * 1.5


def test_distillation_gamma_range_below_optimum_is_infeasible():
    with pytest.raises(InfeasibleError, match="gamma <= 1"):
        hinfsyn(distillation_plant(), 2, 2, gamma_range=(0.5, 1.0))


def test_gamma_range_with_feasible_low_end_keeps_searching_down():
    result = hinfsyn(distillation_plant(), 2, 2, gamma_range=(1.5, 3.0))
    assert result.gamma == pytest.approx(1.18, rel=3e-3)


def test_result_to_dict_is_json_safe():
    result = hinfsyn(distillation_plant(), 2, 2)
    data = json.loads(json.dumps(result.to_dict()))
    assert data["gamma"] == result.gamma and len(data["history"]) == result.iterations
    assert np.array(data["controller"]["A"]).shape == (6, 6)


# ---------------------------------------------------------------- random plants

plant_sizes = dict(
    seed=st.integers(0, 100_000), n=st.integers(1, 6), nz=st.integers(0, 2), nw=st.integers(0, 2),
    nmeas=st.integers(1, 2), ncon=st.integers(1, 2), feedthrough=st.sampled_from([0.0, 0.3, 1.0]),
)


@settings(max_examples=30, deadline=None)
@given(**plant_sizes)
@example(seed=49, n=5, nz=0, nw=2, nmeas=1, ncon=1, feedthrough=0.3)
def test_random_plants_closed_loop_stable_and_certified(seed, n, nz, nw, nmeas, ncon, feedthrough):
    P = random_test_plant(seed, n, nz, nw, nmeas, ncon, feedthrough)
    # With D12 and D21 square and D11 = 0 the optimum can be gamma = 0, where the
    # Riccati equations degenerate (hinfsyn then raises VerificationError): excluded.
    assume(nz + nw > 0)
    rtol = 1e-3
    try:
        result = hinfsyn(P, nmeas, ncon, rtol=rtol)
    except VerificationError:
        # the designed outcome only on a nearly unstabilizable or undetectable plant (see
        # test_nearly_unstabilizable_plant_raises_verification_error_not_a_number; seed 49:
        # an unstable mode at +1.957 with relative PBH margin 7.3e-4 from y, optimum
        # 2.65e5, where sb10fd's controller at 1.005 x the optimum also achieves 1.00013 gamma)
        assert weakest_unstable_pbh_margin(P, nmeas, ncon) < 1e-2
        rtol = 0.5
        result = hinfsyn(P, nmeas, ncon, rtol=rtol)
    closed = lft_lower(P, result.K, nmeas, ncon)
    assert np.max(np.linalg.eigvals(closed.A).real) < 0
    assert result.achieved_norm <= result.gamma * (1 + rtol)
    assert result.gamma <= result.gamma_infeasible * (1 + rtol)
    # ab13dd's peak frequency, evaluated by a plain dense solve, must not beat our norm
    # (ab13dd's own value is off by up to 1e-4 on closed loops with cond(A) ~ 1e10,
    # as 60-digit arithmetic showed, so its value is compared only when well conditioned)
    ab13dd, w_ab13dd = control.linfnorm(closed, tol=1e-10)
    A, B, C, D = (np.asarray(M) for M in (closed.A, closed.B, closed.C, closed.D))
    if np.isfinite(w_ab13dd):
        G = C @ np.linalg.solve(1j * w_ab13dd * np.eye(A.shape[0]) - A, B) + D
    else:                           # peak at infinite frequency (e.g. optimum = Parrott bound)
        G = D
    at_their_peak = np.linalg.svd(G, compute_uv=False)[0]
    assert at_their_peak <= result.achieved_norm * (1 + agreement_tolerance(closed))
    assert at_their_peak <= result.gamma * (1 + rtol)
    if np.linalg.cond(A) < 1e8:
        assert result.achieved_norm == pytest.approx(ab13dd, rel=1e-6)


@settings(max_examples=15, deadline=None)
@given(**plant_sizes)
def test_random_plants_fixed_gamma_controller_equals_slycot(seed, n, nz, nw, nmeas, ncon, feedthrough):
    P = random_test_plant(seed, n, nz, nw, nmeas, ncon, feedthrough)
    assume(nz + nw > 0)
    gamma = 1.5 * hinfsyn(P, nmeas, ncon).gamma
    ours = hinf_controller(P, nmeas, ncon, gamma).K
    AK, BK, CK, DK, _ = slycot.sb10fd(n, P.ninputs, P.noutputs, ncon, nmeas, gamma, P.A, P.B, P.C, P.D)
    w = np.array([0.0, 0.7, 5.0, 40.0])
    theirs = freqresp(control.ss(AK, BK, CK, DK), w)
    assert np.max(np.abs(freqresp(ours, w) - theirs)) <= 1e-6 * max(1.0, np.max(np.abs(theirs)))


# ---------------------------------------------------------------- violated assumptions

def small_plant(A, B1, B2, C1, C2, D11=0.0, D12=1.0, D21=1.0, D22=0.0):
    A = np.atleast_2d(A)
    B = np.hstack([np.atleast_2d(B1).reshape(A.shape[0], -1), np.atleast_2d(B2).reshape(A.shape[0], -1)])
    C = np.vstack([np.atleast_2d(C1), np.atleast_2d(C2)])
    D = np.block([[np.atleast_2d(D11), np.atleast_2d(D12)], [np.atleast_2d(D21), np.atleast_2d(D22)]])
    return control.ss(A, B, C, D)


def test_unstabilizable_plant_names_the_mode():
    P = small_plant(np.diag([0.0976, -1.0]), [[1.0], [1.0]], [[0.0], [1.0]], [[1.0, 1.0]], [[1.0, 1.0]])
    with pytest.raises(StabilizabilityError, match=r"\(A, B2\) is not stabilizable: mode \+0.0976 is uncontrollable"):
        hinfsyn(P, 1, 1)


def test_undetectable_plant_names_the_mode():
    P = small_plant(np.diag([0.0976, -1.0]), [[1.0], [1.0]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.0, 1.0]])
    with pytest.raises(DetectabilityError, match=r"\(C2, A\) is not detectable: mode \+0.0976 is unobservable"):
        hinfsyn(P, 1, 1)


def test_rank_deficient_d12_and_d21():
    args = (np.diag([-1.0, -2.0]), [[1.0], [1.0]], [[1.0], [1.0]], [[1.0, 1.0]], [[1.0, 1.0]])
    with pytest.raises(RankConditionError, match="D12 .* full column rank"):
        hinfsyn(small_plant(*args, D12=0.0), 1, 1)
    with pytest.raises(RankConditionError, match="D21 .* full row rank"):
        hinfsyn(small_plant(*args, D21=0.0), 1, 1)


def test_imaginary_axis_zero_of_control_channel_names_the_frequency():
    # u -> z = 3 x1 - x2 + u has its zeros at eig(A - B2 C1) = +-2j
    A = [[0.0, 1.0], [-1.0, -1.0]]
    P = small_plant(A, [[1.0], [0.0]], [[0.0], [1.0]], [[3.0, -1.0]], [[1.0, 0.0]])
    with pytest.raises(RankConditionError, match=r"\[A - jwI, B2; C1, D12\] loses column rank at w = 2 rad/s"):
        hinfsyn(P, 1, 1)


def test_imaginary_axis_zero_of_measurement_channel_names_the_frequency():
    # w -> y = 3 x1 - x2 + w, with w entering through B1 = [0; 1]: zeros at eig(A - B1 C2) = +-2j
    A = [[0.0, 1.0], [-1.0, -1.0]]
    P = small_plant(A, [[0.0], [1.0]], [[1.0], [0.0]], [[1.0, 0.0]], [[3.0, -1.0]])
    with pytest.raises(RankConditionError, match=r"\[A - jwI, B1; C2, D21\] loses row rank at w = 2 rad/s"):
        hinfsyn(P, 1, 1)


def test_bad_arguments_raise_input_error():
    P = distillation_plant()
    with pytest.raises(InputError, match="ncon"):
        hinfsyn(P, nmeas=7, ncon=2)
    with pytest.raises(InputError, match="continuous-time"):
        hinfsyn(control.ss(P.A, P.B, P.C, P.D, 0.1), 2, 2)
    with pytest.raises(InputError, match="rtol"):
        hinfsyn(P, 2, 2, rtol=0.0)
    with pytest.raises(InputError, match="StateSpace"):
        hinfsyn(control.tf([1], [1, 1]), 1, 1)


def test_fixed_gamma_below_optimum_is_infeasible():
    with pytest.raises(InfeasibleError, match="gamma = 1 is not admissible"):
        hinf_controller(distillation_plant(), 2, 2, 1.0)


# ---------------------------------------------------------------- ill-scaled plants

def dk_scaled_distillation():
    """A D-scaled distillation plant from a D-K K step (see the file's "source")."""
    import pathlib

    data = json.loads((pathlib.Path(__file__).parent / "data" / "dk_scaled_distillation.json").read_text())
    return control.ss(*(np.array(data[k]) for k in "ABCD"))


def similar(P, T):
    T = np.asarray(T, float)
    Ti = np.linalg.inv(T)
    return control.ss(Ti @ P.A @ T, Ti @ P.B, P.C @ T, P.D)


@pytest.mark.parametrize("spread", [1e2, 1e4, 1e8])
def test_gamma_does_not_depend_on_the_state_scaling(spread):
    # the distillation plant's W_P modes sit at -1e-6 rad/s; a diagonal state scaling
    # inflates ||H|| (the former ||H||-relative axis test then called them imaginary
    # and found no admissible gamma below 1e11 from spread 1e4 on)
    P = distillation_plant()
    reference = hinfsyn(P, 2, 2)
    scaled = similar(P, np.diag(np.geomspace(1 / spread, spread, P.nstates)))
    result = hinfsyn(scaled, 2, 2)
    assert result.gamma == pytest.approx(reference.gamma, rel=1e-6)
    assert result.achieved_norm == pytest.approx(independent_closed_loop_norm(scaled, result.K, 2, 2), rel=1e-6)


def test_dk_scaled_plant_any_realization():
    # Former behaviour on this plant: "X: solution is not symmetric" at every gamma up to
    # 2.75e11 in the original coordinates, "Y: imaginary-axis eigenvalue" in real-Schur ones.
    P = dk_scaled_distillation()
    T, Z = scipy.linalg.schur(np.asarray(P.A))
    realizations = {"original": P, "real Schur": similar(P, Z),
                    "ill-conditioned": similar(P, Z @ np.diag(np.geomspace(1e-3, 1e3, P.nstates)))}
    gammas = {}
    for name, plant in realizations.items():
        result = hinfsyn(plant, 2, 2)
        closed = lft_lower(plant, result.K, 2, 2)
        assert np.max(np.linalg.eigvals(closed.A).real) < 0, name
        assert result.achieved_norm <= result.gamma * (1 + 1e-3), name
        # second opinion on the closed-loop norm: ab13dd (cond(A_cl) ~ 3e11 here)
        assert result.achieved_norm == pytest.approx(control.linfnorm(closed, tol=1e-10)[0], rel=1e-5), name
        gammas[name] = result.gamma
    assert max(gammas.values()) <= min(gammas.values()) * (1 + 1e-3)
    # slycot sb10fd's central controller at 1.033 achieves 1.03314 (its rcond 1e-11 here;
    # at 1.035 it achieves 1.0372): our certified gamma is not worse
    AK, BK, CK, DK, _ = slycot.sb10fd(P.nstates, 6, 6, 2, 2, 1.033, P.A, P.B, P.C, P.D)
    sb10fd_norm = independent_closed_loop_norm(P, control.ss(AK, BK, CK, DK), 2, 2)
    assert sb10fd_norm == pytest.approx(1.03314, abs=1e-4)
    assert min(gammas.values()) <= sb10fd_norm
    assert 1.0315 <= min(gammas.values()) <= 1.0320


def _hamiltonian_of(F, G, Q):
    return np.block([[F, G], [Q, -F.T]])


def test_axis_test_is_relative_to_each_eigenvalue_not_to_norm_h():
    from robustfdi.robust.hinf import _near_axis_frequency

    # states: a slow stable mode (+-1e-7), a fast one (+-1e3) and an oscillator whose
    # Hamiltonian pair is +-2j (a = 0, g q = -4), with ||H|| ~ 1e6 from the units
    F, G, Q = np.diag([-1e-7, -1e3, 0.0]), np.diag([0.0, 0.0, 1e6]), np.diag([0.0, 0.0, -4e-6])
    rng = np.random.default_rng(3)
    T = np.linalg.qr(rng.standard_normal((3, 3)))[0] * [1.0, 10.0, 0.1]     # non-orthogonal similarity
    Ti = np.linalg.inv(T)
    symplectic = lambda F, G, Q: _hamiltonian_of(Ti @ F @ T, Ti @ G @ Ti.T, T.T @ Q @ T)  # noqa: E731
    eig = scipy.linalg.eigvals(symplectic(F, G, Q))
    assert _near_axis_frequency(eig, 1e-9) == pytest.approx(2.0, rel=1e-6)
    # the same with the oscillator replaced by a stable mode at -5: nothing on the axis,
    # although |Re| of the slow pair is 1e-13 ||H||
    eig = scipy.linalg.eigvals(symplectic(np.diag([-1e-7, -1e3, -5.0]), np.zeros((3, 3)), np.diag([0.0, 0.0, -4e-6])))
    assert np.min(np.abs(eig.real)) <= 1e-12 * np.abs(symplectic(F, G, Q)).sum(axis=0).max()
    assert _near_axis_frequency(eig, 1e-9) is None
