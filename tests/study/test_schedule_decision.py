"""The scheduled sequential decision (study/schedule_decision.py): the long noise-only runs against
the Lyapunov sigma, the calibrated thresholds against the tail estimate's own definition, and the
restarting CUSUM on signals whose alarm times are known in closed form."""

import numpy as np
import pytest

from robustfdi.study.schedule import design_schedule
from robustfdi.study.schedule_decision import calibrate_point, noise_only_residuals, restarting_alarms
from robustfdi.study.schedule_flight import noise_thresholds


@pytest.fixture(scope="module")
def point():
    schedule = design_schedule("paper", machs=(0.4, 0.5), altitudes_ft=(0.0, 10000.0), workers=1)
    return schedule.point(0.5, 10000.0)


def test_noise_only_runs_have_the_lyapunov_sigma(point):
    std = (0.1, 0.1, 0.01)
    expected = noise_thresholds(point, time_constant=1.0, noise_std=std, sample_time=0.02)
    z = noise_only_residuals(point, 400_000, time_constant=1.0, noise_std=std, sample_time=0.02, seed=5)
    # 400000 samples with a ~1-s correlation (50 samples): about 1.6 % sampling error
    np.testing.assert_allclose(z[:, 1000:].std(axis=1), expected, rtol=0.05)


def test_calibrated_thresholds_follow_the_tail_fit(point):
    record = calibrate_point(point, time_constant=1.0, noise_std=(0.1, 0.1, 0.01), sample_time=0.02, runs=3200)
    for h, estimate in zip(record["thresholds"], record["estimates"]):
        assert h > 0 and estimate["n_runs"] == 3200
        assert estimate["per_run_probability"] == pytest.approx(-np.expm1(-0.01 * 60.0 / 3600.0), rel=1e-12)
        assert estimate["observed_exceedances"] == 0      # 3200 runs at p = 1.7e-4: 0.5 expected
    np.testing.assert_allclose(record["measured_sigma"], record["sigma"], rtol=0.03)


def test_restarting_cusum_alarms_at_the_closed_form_times():
    """x = kappa + c from t = 1 s: g grows at c per second, so alarms come every h / c seconds
    (restarting from zero); residual 1 stays at zero and is never chosen."""
    dt, kappa, c, h = 0.01, 3.0, 2.0, 1.0
    t = np.arange(0, 5.0, dt)
    x = np.zeros((2, t.size))
    x[0, t >= 1.0] = kappa + c
    alarms, ratio = restarting_alarms(x, np.array([kappa, kappa]), np.full_like(x, h), dt)
    times = np.array([t[k] for k, _ in alarms])
    # first crossing: c (t - 1 + dt) > h; then every ceil(h / (c dt)) + 1 samples after a restart
    assert times[0] == pytest.approx(1.0 + h / c, abs=1.5 * dt)
    np.testing.assert_allclose(np.diff(times), h / c + dt, atol=1.5 * dt)
    assert all(i == 0 for _, i in alarms) and ratio[1].max() == 0.0
    assert ratio.max() <= (h + c * dt) / h + 1e-12
