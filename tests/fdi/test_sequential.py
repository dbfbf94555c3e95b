"""CUSUM, dead zone, thresholds and isolation against theory on seeded iid cases."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from robustfdi.errors import InputError, InsufficientRunsError
from robustfdi.fdi.sequential import (cusum, dead_zone, first_alarms, fluid_delay, per_run_probability,
                                      siegmund_arl, threshold_for_rate)


def _run_lengths(mean, drift, h, runs=4000, length=1500, seed=0):
    x = np.random.default_rng(seed).standard_normal((runs, 1, length)) + mean
    g = cusum(x, drift, 1.0, rectified=False)
    index, _ = first_alarms(g, [h])
    assert np.all(index >= 0)               # every run alarms within the window
    return index + 1                         # run length in samples


def test_cusum_average_run_length_matches_siegmund():
    # out of control (mean 1, drift 0.5, h 4): one-sided ARL 8.34 (S- is negligible)
    arl = _run_lengths(1.0, 0.5, 4.0).mean()
    assert arl == pytest.approx(siegmund_arl(1.0, 0.5, 4.0), rel=0.03)
    assert siegmund_arl(1.0, 0.5, 4.0) == pytest.approx((math.exp(-5.166) + 4.166) / 0.5, rel=1e-12)
    # in control, two-sided: 1/ARL = 1/ARL+ + 1/ARL- (Lucas & Crosier 1982): 338.1 / 2
    one_sided = siegmund_arl(0.0, 0.5, 4.0)
    assert one_sided == pytest.approx((math.exp(5.166) - 6.166) / 0.5, rel=1e-12)
    arl0 = _run_lengths(0.0, 0.5, 4.0, runs=3000, length=3000, seed=1).mean()
    assert arl0 == pytest.approx(one_sided / 2, rel=0.06)


def test_noise_free_fluid_delay_against_closed_forms_and_siegmund():
    # a step of 1 with drift 0.5, dt 1: g_k = 0.5 (k + 1) first exceeds 4 at k + 1 = 9
    assert fluid_delay(np.ones(50), 0.5, 4.0, 1.0) == 9.0
    assert fluid_delay(np.r_[np.zeros(10), np.ones(40)], 0.5, 4.0, 1.0, start=10) == 9.0
    # for large h it is Siegmund's ARL up to O(1) terms: 1 sample (the strict crossing) less
    # (1.166 - 1 / (2 d)) / d = 0.332 samples here
    h = 200.0
    assert fluid_delay(np.ones(1000), 0.5, h, 1.0) - siegmund_arl(1.0, 0.5, h) == pytest.approx(1 - 0.332, abs=1e-3)
    # a ramp z = c t: the sum int (c t - kappa)+ dt = c (t - kappa/c)^2 / 2 reaches h at kappa/c + sqrt(2 h / c)
    dt = 1e-3
    t = np.arange(4000) * dt
    assert fluid_delay(2.0 * t, 0.5, 1.0, dt) == pytest.approx(0.25 + 1.0, abs=2 * dt)
    assert fluid_delay(np.full(10, 0.4), 0.5, 1.0, 1.0) == math.inf
    with pytest.raises(InputError, match="one signal"):
        fluid_delay(np.ones((2, 5)), 0.5, 1.0, 1.0)


def test_fluid_delay_predicts_the_median_delay_of_a_lagged_step_in_noise():
    # a first-order lagged step (tau 20 samples) of 1 in unit white noise, drift 0.5, h 30: the
    # median Monte Carlo delay is the fluid prediction with the rectified mean, a few samples earlier:
    # the reflected sum is not 0 at the rise but ~ var / (2 |mean increment|) = 0.34 / 0.2 = 1.7 above,
    # 1.7 / 0.5 = 3.4 samples of the final slope; without the noise's rectified mean (E max(n, 0) = 0.4
    # at 0) the prediction would be 25 % late
    k = np.arange(400)
    response = 1 - np.exp(-k / 20.0)
    predicted = fluid_delay(response, 0.5, 30.0, 1.0, noise_std=1.0)
    assert fluid_delay(response, 0.5, 30.0, 1.0) > 1.2 * predicted
    x = response + np.random.default_rng(4).standard_normal((2000, 1, k.size))
    index, _ = first_alarms(cusum(x, 0.5, 1.0), [30.0])
    assert np.all(index >= 0)
    assert predicted - 5 <= np.median(index + 1) <= predicted


def test_rectified_cusum_of_a_constant():
    # x = 1 from the start, drift 0.25, dt 0.1: g_k = (k + 1) * 0.75 * 0.1
    g = cusum(np.ones((1, 50)), [0.25], 0.1)
    np.testing.assert_allclose(g[0], 0.075 * np.arange(1, 51), rtol=1e-12)
    # a negative excursion feeds S- through max(-x, 0)
    g = cusum(-2 * np.ones((1, 10)), [0.5], 1.0)
    np.testing.assert_allclose(g[0], 1.5 * np.arange(1, 11))


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 2.0))
def test_dead_zone_never_raises_the_statistic_above_noise_only(seed, scale):
    """z = n + r with |r| <= b: the rectified CUSUM of dz(z, b) <= that of n, pointwise."""
    rng = np.random.default_rng(seed)
    n = rng.standard_normal((3, 200))
    b = scale * rng.random((3, 200))
    r = b * rng.uniform(-1, 1, (3, 200))
    g_dz = cusum(dead_zone(n + r, b), 0.3, 0.01)
    g_n = cusum(n, 0.3, 0.01)
    assert np.all(g_dz <= g_n + 1e-15)


def test_thresholds_recover_known_exponential_tail():
    rng = np.random.default_rng(5)
    peaks = rng.exponential(1.0, 20_000)                   # P(M > h) = exp(-h)
    empirical = threshold_for_rate(peaks, 0.05, tail_count=500)
    assert empirical.method == "empirical"
    assert empirical.threshold == pytest.approx(math.log(20), abs=0.05)
    tail = threshold_for_rate(peaks, 1e-4, tail_count=200)
    assert tail.method == "exponential_tail"
    assert tail.tail_scale == pytest.approx(1.0, rel=0.15)
    assert tail.threshold == pytest.approx(math.log(1e4), abs=0.8)


def test_mass_at_zero_fits_the_positive_peaks():
    rng = np.random.default_rng(8)
    peaks = np.where(rng.random(6000) < 0.01, 1.0 + rng.exponential(0.5, 6000), 0.0)   # ~60 positive
    estimate = threshold_for_rate(peaks, 1e-3, tail_count=100)
    assert estimate.tail_count == np.sum(peaks > 0)
    # P(M > h) = 0.01 exp(-(h - 1) / 0.5): 1e-3 at h = 1 + 0.5 ln 10 = 2.15 (~60 positive: use them all)
    assert estimate.threshold == pytest.approx(1 + 0.5 * math.log(10), abs=0.3)
    with pytest.raises(InsufficientRunsError, match="stayed at 0 in 3998 of 4000"):
        threshold_for_rate(np.r_[np.zeros(3998), 1.0, 2.0], 1e-3, tail_count=50)


def test_too_few_runs_and_bad_rates_are_named():
    peaks = np.random.default_rng(0).exponential(1.0, 200)
    with pytest.raises(InsufficientRunsError, match="200 fault-free runs.*1e-05.*at least 50000"):
        threshold_for_rate(peaks, 1e-5, tail_count=50, max_extrapolation=100)
    for bad in (0.0, 1.0, -0.1, float("nan")):
        with pytest.raises(InputError, match="in \\(0, 1\\)"):
            per_run_probability(bad, 40.0)
    assert per_run_probability(0.09, 40.0) == pytest.approx(1 - math.exp(-0.001), rel=1e-12)


def test_first_alarms_and_isolation():
    g = np.array([[[0.0, 0.5, 2.0, 3.0], [0.0, 0.2, 1.5, 9.0]]])
    assert [a.tolist() for a in first_alarms(g, [1.0, 1.0])] == [[2], [0]]
    assert [a.tolist() for a in first_alarms(g, [1.0, 0.1])] == [[1], [1]]
    assert [a.tolist() for a in first_alarms(g, [10.0, 10.0])] == [[-1], [-1]]
    assert [a.tolist() for a in first_alarms(g, [1.0, 1.0], start=3)] == [[3], [1]]
    with pytest.raises(InputError, match="threshold"):
        first_alarms(g, [1.0])
