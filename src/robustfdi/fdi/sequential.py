"""Sequential change detection on post-filtered residuals: CUSUM, thresholds, isolation.

Pure array functions on residual signals ``z`` of shape (..., m, nt) (m residuals,
sampled every ``dt`` seconds); the closed-loop Monte Carlo runs that feed them live
in :mod:`robustfdi.sim.montecarlo`.

Statistic (Page's CUSUM, Basseville & Nikiforov 1993, *Detection of Abrupt Changes*,
sec. 2.2; Siegmund 1985, *Sequential Analysis*, ch. II).  Per residual, two one-sided
sums with drift ``kappa`` (residual units) integrated over time::

    S+_k = max(0, S+_{k-1} + (p(x_k) - kappa) dt),   S-_k = max(0, S-_{k-1} + (p(-x_k) - kappa) dt),
    g_k  = max(S+_k, S-_k),                          alarm when g_k > h,

with ``p(x) = max(x, 0)`` (``rectified=True``, the default) or ``p(x) = x`` (Page's
classical two-sided CUSUM).  The rectified form is what makes the uncertainty-adaptive
test of :mod:`robustfdi.fdi.guaranteed` sound: ``S+`` is nondecreasing in every
``p(x_k)``, and the dead-zoned residual ``x = dz(z, b)`` satisfies
``p(x) <= p(n)`` whenever ``z = n + r_delta`` with ``|r_delta| <= b``; so no
admissible uncertainty raises the statistic above its noise-only value, and thresholds
calibrated on noise-only runs stay valid (see :func:`dead_zone`).  For a mean change
``nu`` of Gaussian samples Page's drift is ``nu / 2``.

Thresholds (:func:`threshold_for_rate`) come from the per-run peaks ``max_k g_k`` of
fault-free runs for a target number of false alarms per flight hour; isolation
(:func:`first_alarms`) is the residual that crosses first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robustfdi.errors import InputError, InsufficientRunsError

__all__ = ["cusum", "dead_zone", "ThresholdEstimate", "threshold_for_rate", "first_alarms",
           "siegmund_arl", "fluid_delay", "per_run_probability"]


def _positive(name, value):
    if not (np.isfinite(value) and value > 0):
        raise InputError(f"{name} must be positive and finite, got {value}")


def cusum(x, drift, dt: float, *, rectified: bool = True) -> np.ndarray:
    """``g_k = max(S+_k, S-_k)`` of the module docstring for signals ``x`` (..., m, nt).

    ``drift``: scalar or one value per residual (length m, residual units); the sums
    start from zero.  Returns an array shaped like ``x`` (units: residual x seconds).
    """
    x = np.asarray(x, dtype=float)
    _positive("dt", dt)
    kappa = np.asarray(drift, dtype=float)
    if kappa.ndim == 1:
        kappa = kappa[:, None]
    if not np.all(np.isfinite(kappa)) or np.any(kappa < 0):
        raise InputError(f"CUSUM drift must be finite and >= 0, got {drift}")
    up = ((np.maximum(x, 0) if rectified else x) - kappa) * dt
    down = ((np.maximum(-x, 0) if rectified else -x) - kappa) * dt
    return np.maximum(_lindley(up), _lindley(down))


def _lindley(increments):
    """``S_k = max(0, S_{k-1} + w_k)``, ``S_{-1} = 0``, along the last axis, in closed form:
    ``S_k = W_k - min(0, min_{j<=k} W_j)`` with ``W`` the cumulative sum (Lindley's
    recursion; Asmussen 2003, *Applied Probability and Queues*, sec. III.6).  Rounding
    grows with ``|W|`` (about 1e-16 x the summed drift)."""
    W = np.cumsum(increments, axis=-1)
    return W - np.minimum(np.minimum.accumulate(W, axis=-1), 0.0)


def dead_zone(z, bound) -> np.ndarray:
    """``sign(z) max(|z| - b, 0)``: the residual less what the uncertainty may explain.

    If ``z = n + r`` with ``|r| <= b`` then ``max(dz, 0) <= max(n, 0)`` and
    ``max(-dz, 0) <= max(-n, 0)``: for ``z > b``, ``dz = n + r - b <= n``; for
    ``|z| <= b``, ``dz = 0``; symmetric for ``z < -b``.
    """
    z = np.asarray(z, dtype=float)
    bound = np.asarray(bound, dtype=float)
    if np.any(bound < 0):
        raise InputError(f"dead-zone bound must be >= 0, got minimum {bound.min()}")
    return np.sign(z) * np.maximum(np.abs(z) - bound, 0.0)


def siegmund_arl(mean: float, drift: float, threshold: float) -> float:
    """Siegmund's approximation of the average run length (in samples) of a one-sided
    CUSUM ``S_k = max(0, S_{k-1} + x_k - drift)`` on unit-variance Gaussian ``x_k`` with
    mean ``mean``, alarm at ``S > threshold`` (Siegmund 1985, eq. 2.58; Basseville &
    Nikiforov 1993, eq. 5.2.44): with ``d = mean - drift`` and ``b = threshold + 1.166``,
    ``ARL = (exp(-2 d b) + 2 d b - 1) / (2 d^2)`` (``b^2`` for ``d = 0``)."""
    d = mean - drift
    b = threshold + 1.166
    if abs(d) < 1e-12:
        return b * b
    return (math.exp(-2 * d * b) + 2 * d * b - 1) / (2 * d * d)


def fluid_delay(z_fault, drift: float, threshold: float, dt: float, *, noise_std: float = 0.0,
                bound=0.0, start: int = 0) -> float:
    """Seconds from sample ``start`` until the mean path of the rectified CUSUM (drift
    ``drift``, sums from ``start``) of ``x = dz(z_fault + n, bound)`` exceeds ``threshold``;
    ``inf`` if it never does.  ``z_fault`` (nt,): the noise-free post-filtered fault response;
    ``n``: Gaussian with standard deviation ``noise_std`` per sample (0: noise-free);
    ``bound``: the dead zone's width, a number or (nt,) (:func:`dead_zone`; 0: none), so that
    ``max(x, 0) = max(z - b, 0)``.

    The first-order ("fluid") prediction of the detection delay: once the sum is large
    against its fluctuations it follows ``sum_k (E max(z_k, 0) - drift) dt`` (positive
    side; the negative side likewise), with ``E max(z, 0) = mu Phi(mu / s) + s phi(mu / s)``
    for ``z ~ N(mu, s^2)``.  For a noise-free step of height ``nu > drift`` it is
    ``ceil(h / ((nu - drift) dt)) dt``, the leading term ``h / d`` of Siegmund's
    approximation (:func:`siegmund_arl`, Siegmund 1985 eq. 2.58) for large ``h``; for a
    lagged fault response it adds the time the response needs to rise above the drift.
    It ignores the sum's reflections at 0 before the fault, so it is an estimate of the
    median delay, not a bound.
    """
    from scipy.stats import norm

    z = np.asarray(z_fault, dtype=float)
    if z.ndim != 1 or not 0 <= start < z.size:
        raise InputError(f"z_fault must be one signal (nt,) with 0 <= start < nt, got shape {z.shape}, start {start}")
    _positive("threshold", threshold)
    if not (np.isfinite(noise_std) and noise_std >= 0):
        raise InputError(f"noise_std must be finite and >= 0, got {noise_std}")
    b = np.broadcast_to(np.asarray(bound, dtype=float), z.shape)[start:]
    z = z[start:]

    def rectified_mean(mu):
        if noise_std == 0:
            return np.maximum(mu, 0.0)
        return mu * norm.cdf(mu / noise_std) + noise_std * norm.pdf(mu / noise_std)

    path = np.maximum(_lindley((rectified_mean(z - b) - drift) * dt), _lindley((rectified_mean(-z - b) - drift) * dt))
    crossed = np.flatnonzero(path > threshold)
    return float(crossed[0] + 1) * dt if crossed.size else math.inf


def per_run_probability(alarms_per_hour: float, run_seconds: float) -> float:
    """Probability of at least one alarm in a ``run_seconds`` run for Poisson alarms at
    ``alarms_per_hour``: ``1 - exp(-rate T / 3600)`` (CUSUM alarm times are
    asymptotically exponential, Siegmund 1985 sec. II.4)."""
    if not (np.isfinite(alarms_per_hour) and 0 < alarms_per_hour < 1):
        raise InputError(f"target false-alarm rate must be in (0, 1) per flight hour, got {alarms_per_hour}")
    _positive("run_seconds", run_seconds)
    return -math.expm1(-alarms_per_hour * run_seconds / 3600.0)


@dataclass(frozen=True)
class ThresholdEstimate:
    """A threshold ``h`` for one residual and how it was obtained.

    ``method``: ``"empirical"`` (a quantile of the peaks) or ``"exponential_tail"``
    (the tail fit of :func:`threshold_for_rate`); ``tail_scale``: the fitted mean excess
    beta; ``observed_exceedances``: peaks above ``h`` in the calibration runs.
    """

    threshold: float
    per_run_probability: float
    method: str
    n_runs: int
    tail_count: int
    tail_scale: float
    observed_exceedances: int

    def to_dict(self) -> dict:
        return {k: (v if isinstance(v, str) else float(v) if isinstance(v, float) else int(v))
                for k, v in self.__dict__.items()}


def threshold_for_rate(peaks, probability: float, *, tail_count: int = 50,
                       max_extrapolation: float = 100.0) -> ThresholdEstimate:
    """The threshold whose per-run exceedance probability is ``probability``.

    ``peaks``: per-run maxima of the statistic over fault-free runs.  If at least
    ``tail_count`` runs are expected above it (``n p >= tail_count``) the threshold is
    the empirical ``1 - p`` quantile.  Otherwise it is extrapolated from the
    ``tail_count`` largest peaks with an exponential tail ``P(M > h) = (k/n)
    exp(-(h - u) / beta)`` above the k-th largest peak ``u`` (beta = mean excess, the
    maximum-likelihood estimate; if the k-th largest peak is 0, the statistic's mass at zero,
    k becomes the number of positive peaks, at least 5): a CUSUM's peak over a window has such a tail, because
    its alarm-free run length is asymptotically exponential with mean ``~ exp(theta h)``
    (Siegmund 1985, ch. II; the peaks-over-threshold estimate of Pickands 1975 with
    shape 0).  Extrapolation beyond ``max_extrapolation`` times the tail's probability
    (``k/n``) is refused with :class:`InsufficientRunsError`, which gives the number of
    runs needed.
    """
    peaks = np.sort(np.asarray(peaks, dtype=float).ravel())
    n = peaks.size
    if not (np.isfinite(probability) and 0 < probability < 1):
        raise InputError(f"per-run false-alarm probability must be in (0, 1), got {probability}")
    if not np.all(np.isfinite(peaks)):
        raise InputError("peaks must be finite")
    if tail_count < 5:
        raise InputError(f"tail_count must be >= 5, got {tail_count}")
    needed = math.ceil(tail_count / (max_extrapolation * probability))
    if n < needed or n < tail_count + 1:
        raise InsufficientRunsError(
            f"{n} fault-free runs cannot support a per-run false-alarm probability of {probability:.3g}: "
            f"the tail fit of the {tail_count} largest peaks extrapolates at most {max_extrapolation:g}x, "
            f"which needs at least {max(needed, tail_count + 1)} runs")
    if n * probability >= tail_count:
        h = float(np.quantile(peaks, 1 - probability))
        method, beta = "empirical", float("nan")
    else:
        k = tail_count
        if peaks[n - k] <= 0:
            # a mass at zero (the statistic never left 0 in most runs): fit the positive peaks above u = 0
            k = int(np.sum(peaks > 0))
            if k < 5:
                raise InsufficientRunsError(
                    f"the statistic stayed at 0 in {n - k} of {n} fault-free runs: {k} positive peaks are too "
                    f"few for a tail fit (need 5); lower the drift or add runs")
        u = peaks[n - k]
        beta = float(np.mean(peaks[n - k + 1:] - u))
        if not beta > 0:
            raise InsufficientRunsError(f"the {k} largest peaks are equal ({u}): no tail to fit")
        h = float(u + beta * math.log(k / (n * probability)))
        if h <= 0:
            raise InsufficientRunsError(f"the tail fit of {k} of {n} peaks puts the threshold at {h:.3g} <= 0: "
                                        f"add runs")
        method = "exponential_tail"
        tail_count = k
    return ThresholdEstimate(h, float(probability), method, int(n), int(tail_count), beta,
                             int(np.sum(peaks > h)))


def first_alarms(g, thresholds, start: int = 0):
    """First alarm of statistics ``g`` (runs, m, nt) against ``thresholds`` (m,).

    Returns ``(index, decided)``, each (runs,): the first sample ``k >= start`` at
    which some ``g_i > h_i`` (-1 if none) and the isolated residual there: the one
    with the largest ``g_i / h_i`` (the first to cross; -1 if no alarm).
    """
    g = np.asarray(g, dtype=float)
    h = np.asarray(thresholds, dtype=float)
    if g.ndim == 2:
        g = g[None]
    if h.shape != (g.shape[1],) or np.any(~(h > 0)):
        raise InputError(f"need one positive threshold per residual ({g.shape[1]}), got {thresholds}")
    ratio = g[:, :, start:] / h[None, :, None]
    alarm = np.any(ratio > 1, axis=1)                       # (runs, nt')
    any_alarm = alarm.any(axis=1)
    index = np.where(any_alarm, np.argmax(alarm, axis=1) + start, -1)
    at = np.take_along_axis(ratio, np.maximum(index - start, 0)[:, None, None], axis=2)[:, :, 0]
    decided = np.where(any_alarm, np.argmax(at, axis=1), -1)
    return index, decided
