"""The decision logic: post-filter, CUSUM statistic, thresholds, adaptive bound, isolation.

:class:`DecisionLogic` turns the detection filter's raw residual samples ``r_k``
(m residuals) and the elevator command samples ``u_k`` (deg), both every ``dt``
seconds, into alarms:

1. post-filter: ``z_k = a z_{k-1} + (1 - a) r_k`` from ``z_{-1} = 0``,
   ``a = exp(-dt / tau)`` (first-order low-pass, time constant ``tau``; one for all residuals
   or one per residual);
2. uncertainty dead zone (if ``delta_bound`` is set): ``x = dz(z, b_k)`` with
   ``b_k`` the guaranteed bound of what the admissible uncertainty can put into ``z``
   given ``u`` (:class:`robustfdi.fdi.guaranteed.DeltaBound`); otherwise ``x = z``;
3. statistic: the rectified two-sided CUSUM ``g`` of ``x`` with drift ``kappa_i``
   (:func:`robustfdi.fdi.sequential.cusum`);
4. alarm at the first ``k`` with ``g_ik > h_i`` for some i; isolation: the residual
   with the largest ``g_ik / h_i`` there.

The record is plain data (:meth:`DecisionLogic.to_dict` / :meth:`from_dict`), so a
flight computer can run it without this package; :func:`run_decision_record` is that
implementation in a few lines of plain numpy (tested against :class:`DecisionLogic`)::

    import json, numpy as np
    from robustfdi.fdi.decision import run_decision_record
    record = json.load(open("filter.json"))["decision"]   # or DecisionLogic.to_dict()
    alarm_index, isolated = run_decision_record(record, residuals, command)  # (m, nt), (nt,)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robustfdi.errors import InputError
from robustfdi.fdi.guaranteed import DeltaBound
from robustfdi.fdi.sequential import cusum, dead_zone, first_alarms

__all__ = ["DecisionLogic", "run_decision_record", "ISOLATION_RULE"]

#: The isolation rule, as written into the record.
ISOLATION_RULE = "first sample with any g_i > h_i; decide argmax_i g_i / h_i at that sample"


@dataclass(frozen=True)
class DecisionLogic:
    """Post-filter, statistic, thresholds, adaptive bound and isolation of m residuals.

    ``residuals``: names (in the filter's output order); ``dt``: sample time (s);
    ``time_constant``: post-filter tau (s), a number (every residual) or a tuple (one per
    residual: a fast one where the residual's fault must be seen quickly); ``drift``: CUSUM
    drifts kappa_i (residual units); ``thresholds``: h_i (residual units x s); ``delta_bound``: the
    uncertainty-adaptive part or None; ``calibration``: how the thresholds were set
    (target alarms per hour, runs, seeds, per-residual tail estimates; JSON data).
    """

    residuals: tuple
    dt: float
    time_constant: float
    drift: tuple
    thresholds: tuple
    delta_bound: DeltaBound | None = None
    calibration: dict = field(default_factory=dict)

    def __post_init__(self):
        m = len(self.residuals)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise InputError(f"dt must be positive and finite, got {self.dt}")
        if not np.isscalar(self.time_constant):
            object.__setattr__(self, "time_constant", tuple(float(t) for t in self.time_constant))
            if len(self.time_constant) != m:
                raise InputError(f"need one post-filter time_constant per residual ({m}) or one for all, got "
                                 f"{len(self.time_constant)}")
        if any(not (np.isfinite(t) and t > 0) for t in self.time_constants):
            raise InputError(f"time_constant must be positive and finite, got {self.time_constant}")
        if len(self.drift) != m or len(self.thresholds) != m:
            raise InputError(f"need one drift and one threshold per residual ({m}), got "
                             f"{len(self.drift)} and {len(self.thresholds)}")
        if any(not (np.isfinite(h) and h > 0) for h in self.thresholds):
            raise InputError(f"thresholds must be positive and finite, got {self.thresholds}")
        if self.delta_bound is not None:
            if len(self.delta_bound.gains) != m:
                raise InputError(f"delta_bound has {len(self.delta_bound.gains)} gains for {m} residuals")
            if not math.isclose(self.delta_bound.dt, self.dt, rel_tol=1e-12):
                raise InputError(f"delta_bound.dt = {self.delta_bound.dt} differs from dt = {self.dt}")

    @property
    def time_constants(self) -> tuple:
        """The post-filter time constant of each residual (s)."""
        tau = self.time_constant
        return tuple(tau) if isinstance(tau, tuple) else (float(tau),) * len(self.residuals)

    @property
    def pole(self) -> float | tuple:
        """The discrete post-filter's pole ``a = exp(-dt / tau)`` (a tuple if tau is per residual)."""
        poles = tuple(math.exp(-self.dt / tau) for tau in self.time_constants)
        return poles if isinstance(self.time_constant, tuple) else poles[0]

    def post_filter(self, r) -> np.ndarray:
        """``z`` of raw residuals ``r`` (..., m, nt)."""
        from scipy.signal import lfilter

        r = np.asarray(r, dtype=float)
        z = np.empty_like(r)
        for i, tau in enumerate(self.time_constants):
            a = math.exp(-self.dt / tau)
            z[..., i, :] = lfilter([1 - a], [1, -a], r[..., i, :], axis=-1)
        return z

    def bound(self, u) -> np.ndarray | float:
        """The dead-zone widths (runs, m, nt) for commands ``u`` (runs, nt), 0 without ``delta_bound``."""
        if self.delta_bound is None:
            return 0.0
        return self.delta_bound.bound(u)

    def statistic(self, r, u=None, *, filtered: bool = False) -> np.ndarray:
        """``g`` (runs, m, nt) for raw residuals ``r`` (runs, m, nt) (or post-filtered ones
        with ``filtered=True``) and commands ``u`` (runs, nt; needed with ``delta_bound``)."""
        r = np.asarray(r, dtype=float)
        single = r.ndim == 2
        r = r[None] if single else r
        z = r if filtered else self.post_filter(r)
        if self.delta_bound is not None:
            if u is None:
                raise InputError("this decision logic has an uncertainty bound: pass the command u")
            u = np.atleast_2d(np.asarray(u, dtype=float))
            if u.shape != (z.shape[0], z.shape[2]):
                raise InputError(f"u must have shape {(z.shape[0], z.shape[2])}, got {u.shape}")
            z = dead_zone(z, self.bound(u))
        g = cusum(z, np.asarray(self.drift), self.dt)
        return g[0] if single else g

    def decide(self, r, u=None, *, filtered: bool = False, start: int = 0):
        """``(alarm index, isolated residual index)`` per run (-1: no alarm), see :func:`first_alarms`."""
        g = self.statistic(r, u, filtered=filtered)
        index, decided = first_alarms(g if g.ndim == 3 else g[None], self.thresholds, start)
        return (index, decided) if g.ndim == 3 else (int(index[0]), int(decided[0]))

    def with_thresholds(self, thresholds, calibration: dict) -> "DecisionLogic":
        return DecisionLogic(self.residuals, self.dt, self.time_constant, self.drift, tuple(thresholds),
                             self.delta_bound, calibration)

    def to_dict(self) -> dict:
        return {"residuals": list(self.residuals), "dt": self.dt,
                "post_filter": {"type": "first_order_lowpass",
                                "time_constant": _json_number_or_list(self.time_constant),
                                "pole": _json_number_or_list(self.pole),
                                "equation": "z[k] = pole*z[k-1] + (1-pole)*r[k], z[-1] = 0 "
                                            "(pole per residual if a list)"},
                "statistic": {"type": "rectified_two_sided_cusum", "drift": list(self.drift),
                              "equation": "S+[k] = max(0, S+[k-1] + (max(x,0) - drift)*dt), "
                                          "S-[k] = max(0, S-[k-1] + (max(-x,0) - drift)*dt), "
                                          "g = max(S+, S-)"},
                "thresholds": list(self.thresholds),
                "adaptive_threshold": None if self.delta_bound is None else {
                    **self.delta_bound.to_dict(),
                    "equation": "s = [x; u[k]]; E[k+1] = E[k] + s' energy_form s; x <- phi x + gamma u[k]; "
                                "b_i[k] = energy_margin * gains_i * sqrt(E[k]); "
                                "x_i = sign(z_i) * max(|z_i| - b_i, 0)"},
                "isolation": ISOLATION_RULE, "calibration": self.calibration}

    @classmethod
    def from_dict(cls, record: dict) -> "DecisionLogic":
        bound = record.get("adaptive_threshold")
        tau = record["post_filter"]["time_constant"]
        return cls(tuple(record["residuals"]), float(record["dt"]),
                   float(tau) if np.isscalar(tau) else tuple(float(t) for t in tau),
                   tuple(record["statistic"]["drift"]), tuple(record["thresholds"]),
                   None if bound is None else DeltaBound.from_dict(bound), dict(record.get("calibration", {})))


def _json_number_or_list(value):
    return list(value) if isinstance(value, tuple) else value


def run_decision_record(record: dict, residuals, command):
    """The decision of a :meth:`DecisionLogic.to_dict` record on one recorded run, in plain
    numpy: ``residuals`` (m, nt) raw filter outputs, ``command`` (nt,) elevator command
    (deg), both every ``record["dt"]`` s.  Returns ``(alarm sample or -1, residual index
    or -1)``."""
    r, u = np.asarray(residuals, dtype=float), np.asarray(command, dtype=float)
    dt, a = record["dt"], np.asarray(record["post_filter"]["pole"])
    drift, h = np.asarray(record["statistic"]["drift"]), np.asarray(record["thresholds"])
    bound = record["adaptive_threshold"]
    z, s_up, s_down = np.zeros(r.shape[0]), np.zeros(r.shape[0]), np.zeros(r.shape[0])
    if bound is not None:
        # atleast_2d / reshape: a .mat round trip turns a 1 x 1 matrix into a number
        phi, form = np.atleast_2d(bound["phi"]), np.atleast_2d(bound["energy_form"])
        gamma = np.reshape(bound["gamma"], (phi.shape[0], 1))
        gains, x, energy = bound["energy_margin"] * np.asarray(bound["gains"]), np.zeros(phi.shape[0]), 0.0
    for k in range(r.shape[1]):
        z = a * z + (1 - a) * r[:, k]
        e = z
        if bound is not None:
            e = np.sign(z) * np.maximum(np.abs(z) - gains * np.sqrt(energy), 0.0)
            s = np.append(x, u[k])
            energy, x = energy + s @ form @ s, phi @ x + gamma[:, 0] * u[k]
        s_up = np.maximum(s_up + (np.maximum(e, 0) - drift) * dt, 0)
        s_down = np.maximum(s_down + (np.maximum(-e, 0) - drift) * dt, 0)
        ratio = np.maximum(s_up, s_down) / h
        if np.any(ratio > 1):
            return k, int(np.argmax(ratio))
    return -1, -1
