"""The study's sequential decision (CUSUM, thresholds per flight hour, isolation) scheduled on air data.

At each design point the post-filtered residuals z_i under the sensor noise alone have the
stationary standard deviation sigma_i(p) (:func:`robustfdi.study.schedule_flight.noise_thresholds`).
The flight computer runs, per residual, the rectified two-sided CUSUM of
:func:`robustfdi.fdi.sequential.cusum` on the normalized residual x_i = z_i / sigma_i(p):

    g_i = CUSUM(x_i; drift kappa_i),   alarm when g_i > h_i(p),

with a constant drift in noise sigmas (Page's kappa = nu/2 is tuned to a mean change of nu
sigmas; the q-sensor fault of 0.2 deg/s gives about 8 sigma) and a threshold h_i(p) (sigma x s) calibrated at each design point for
``rate_per_hour`` false alarms per flight hour by :func:`robustfdi.fdi.sequential.threshold_for_rate`
on the per-run peaks of long noise-only runs of that point's sampled filter (the
filter + post-filter discretized exactly for the linear-between-samples noise, as in
``noise_thresholds``).  sigma_i and h_i are interpolated with the schedule's bilinear
weights.  Isolation: the study's rule (:data:`robustfdi.fdi.decision.ISOLATION_RULE`),
the residual with the largest g_i / h_i at the alarm sample.  After an alarm the sums
restart from zero (the CUSUM's renewal after an alarm; Basseville & Nikiforov 1993,
sec. 2.2), so a persistent fault raises repeated alarms and its statistic does not
linger once it ends.

What this does not cover: the thresholds are set on the noise of the linear filter; the
model mismatch of the nonlinear flight (command leakage, trim errors) is absorbed by the
drift (a bias below kappa sigma does not accumulate), and the flights measure how much
margin is left (peak g/h on fault-free segments).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from robustfdi.errors import InputError

__all__ = ["DEFAULT_DRIFT_SIGMAS", "calibrate_point", "calibrate_schedule", "noise_only_residuals", "restarting_alarms"]

#: Drift kappa_i in noise sigmas.  Larger drifts leave the noise nothing to accumulate: at
#: 5 sigma a 3200-run calibration sees too few positive peaks for a tail fit; at 3 sigma the
#: thresholds come from the noise (0.21 and 0.39 sigma x s at Mach 0.5, 10000 ft) and the
#: flights' model mismatch (elevator command leakage, up to 3.6 sigma in the noise-free climb)
#: accumulates little (the flights report the margin).
DEFAULT_DRIFT_SIGMAS = (3.0, 3.0)


def noise_only_residuals(point: dict, n_samples: int, *, time_constant: float, noise_std, sample_time: float,
                         seed: int) -> np.ndarray:
    """Post-filtered residuals (m, n_samples) of one design point's filter under seeded sensor
    noise (std ``noise_std`` every ``sample_time``, linear in between), from z = 0.

    The exact first-order-hold discretization of ``noise_thresholds`` as one transfer
    function per noise input and residual, run with ``scipy.signal.lfilter`` (a
    6th-order recursion; long runs in C instead of a Python state loop)."""
    import control as ct

    from robustfdi.study.schedule_flight import sampled_noise_chain

    chain = sampled_noise_chain(point, time_constant=time_constant, sample_time=sample_time)
    rng = np.random.default_rng(seed)
    std = np.asarray(noise_std, dtype=float)
    w = rng.standard_normal((std.size, n_samples)) * std[:, None]
    m = chain.noutputs
    z = np.zeros((m, n_samples))
    for j in range(std.size):
        for i in range(m):
            tf = ct.ss2tf(chain[i, j])
            num, den = np.ravel(tf.num[0][0]), np.ravel(tf.den[0][0])
            z[i] += signal.lfilter(num, den, w[j])
    return z


def calibrate_point(point: dict, *, time_constant: float, noise_std, sample_time: float,
                    drift_sigmas=DEFAULT_DRIFT_SIGMAS, rate_per_hour: float = 0.01, run_seconds: float = 60.0,
                    runs: int = 3000, seed: int = 0) -> dict:
    """CUSUM thresholds (sigma x s) of one design point for ``rate_per_hour`` false alarms per
    flight hour: ``runs`` consecutive noise-only windows of ``run_seconds`` (each a run with
    its sums from zero), their peaks, :func:`threshold_for_rate` at the per-run probability
    ``1 - exp(-rate run_seconds / 3600)``.  Returns sigma, drift, thresholds and the tail
    estimates (JSON data)."""
    from robustfdi.fdi.sequential import cusum, per_run_probability, threshold_for_rate
    from robustfdi.study.schedule_flight import noise_thresholds

    per_run = int(round(run_seconds / sample_time))
    if per_run < 2 or runs < 1:
        raise InputError(f"need run_seconds >= 2 samples and runs >= 1, got {run_seconds} s and {runs}")
    sigma = noise_thresholds(point, time_constant=time_constant, noise_std=noise_std, sample_time=sample_time)
    z = noise_only_residuals(point, per_run * runs, time_constant=time_constant, noise_std=noise_std,
                             sample_time=sample_time, seed=seed)
    x = (z / sigma[:, None]).reshape(z.shape[0], runs, per_run).transpose(1, 0, 2)
    drift = np.broadcast_to(np.asarray(drift_sigmas, dtype=float), (z.shape[0],))
    peaks = cusum(x, drift, sample_time).max(axis=2)
    probability = per_run_probability(rate_per_hour, run_seconds)
    estimates = [threshold_for_rate(peaks[:, i], probability) for i in range(z.shape[0])]
    return {"sigma": sigma.tolist(), "drift_sigmas": drift.tolist(),
            "thresholds": [e.threshold for e in estimates], "estimates": [e.to_dict() for e in estimates],
            "measured_sigma": (z.std(axis=1)).tolist(), "rate_per_hour": rate_per_hour,
            "run_seconds": run_seconds, "runs": runs, "seed": seed}


def restarting_alarms(x: np.ndarray, drift, thresholds: np.ndarray, dt: float):
    """Alarms of the CUSUM on normalized residuals ``x`` (m, nt) with per-sample thresholds
    ``thresholds`` (m, nt), the sums restarting from zero after each alarm.  Returns
    ``(alarms, ratio)``: ``[(sample, isolated residual), ...]`` in time order (isolation by
    :func:`robustfdi.fdi.sequential.first_alarms`, the largest g_i / h_i) and g / h (m, nt)
    of the restarting statistic."""
    from robustfdi.fdi.sequential import cusum, first_alarms

    alarms, start = [], 0
    ratio = np.zeros_like(x, dtype=float)
    while start < x.shape[1]:
        g = cusum(x[:, start:], drift, dt) / thresholds[:, start:]
        index, decided = first_alarms(g[None], np.ones(x.shape[0]))
        if index[0] < 0:
            ratio[:, start:] = g
            break
        k = int(index[0])
        ratio[:, start:start + k + 1] = g[:, :k + 1]
        alarms.append((start + k, int(decided[0])))
        start += k + 1
    return alarms, ratio


def calibrate_schedule(schedule, *, time_constant: float = 1.0, sample_time: float = 0.02, noise_std=None,
                       drift_sigmas=DEFAULT_DRIFT_SIGMAS, rate_per_hour: float = 0.01, runs: int = 3200,
                       seed: int = 0) -> dict:
    """{(mach, altitude_ft): :func:`calibrate_point` record} at every design point of ``schedule``
    (the sensor noise W_n of eqs. 47-49 unless ``noise_std``); one seed per point, ``seed`` + its index.
    3200 runs of 60 s: the fewest that :func:`threshold_for_rate` accepts for 0.01 per hour."""
    from robustfdi.study.schedule_flight import _NOISE_STD

    std = _NOISE_STD if noise_std is None else noise_std
    points = [(m, h) for m in schedule.machs for h in schedule.altitudes_ft]
    return {(m, h): calibrate_point(schedule.point(m, h), time_constant=time_constant, noise_std=std,
                                    sample_time=sample_time, drift_sigmas=drift_sigmas,
                                    rate_per_hour=rate_per_hour, runs=runs, seed=seed + i)
            for i, (m, h) in enumerate(points)}
