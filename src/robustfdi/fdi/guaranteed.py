"""Guaranteed (uncertainty-adaptive) residual bounds under the input multiplicative uncertainty.

The plant's uncertainty (eq. 10; ``robust.plant``) is ``elevator = delta_act + d``,
``d = Delta(v)``, ``v = W_r delta_act = W_r G_act u``, with Delta causal, stable and
``||Delta||_inf <= 1``.  ``d`` enters where the elevator fault does, so in the raw
residuals it appears as ``r_delta = G_rd d`` with ``G_rd = R_y S G_elevator`` (the
filter's measurement part, sensors, airframe; strictly proper), and the decision logic's
discrete post-filter ``z_k = sum_j c_j r(t_{k-j})``, ``c_j = (1 - a) a^j``, follows.  That map
is the filter's, not the loop's: the residual generator is fed the measured command
``u``, so ``R [u; y]`` is ``G_rd d`` plus the noise and gust parts whatever Delta does
to the loop, for a filter that decouples the command exactly (``R_u + R_y S G G_act =
0``; the study uses the augmented filter, which does).

Bound (Frank & Ding 1997, *J. Process Control* 7(6), sec. 5, "adaptive threshold";
Ding 2008, *Model-based Fault Diagnosis Techniques*, ch. 9, the threshold
``J_th = sup ||r_d||``; Emami-Naeini, Akhter & Rock 1988, *IEEE TAC* 33(12), the
threshold selector driven by the measured input).  For zero initial conditions and
``K_ik(s) = sum_j c_j g_i(t_{k-j} - s)`` the kernel from d to ``z_i(t_k)`` (``g_i`` the
impulse response of row i of ``G_rd``),

    |z_delta_i(t_k)| = |int_0^t_k K_ik(s) d(s) ds| <= ||K_ik||_L2 ||d||_L2[0,t_k]      (Cauchy-Schwarz)
                     <= gain_i ||v||_L2[0,t_k]                                        (causality, gain <= 1)

because a causal operator with L2 gain at most 1 satisfies ``||P_t Delta v|| =
||P_t Delta P_t v|| <= ||P_t v||`` (P_t truncation at t; Desoer & Vidyasagar 1975,
*Feedback Systems: Input-Output Properties*, ch. III).  ``gain_i >= sup_k ||K_ik||``
comes from the controllability Gramian (:func:`sampled_lowpass_l2_norms`; Zhou, Doyle &
Glover 1996, sec. 4.4, for the H2 norm it reduces to without post-filter).  The bound holds for every admissible Delta, LTI or not, and so does not decay
after a manoeuvre: an admissible Delta (a delay) can release the manoeuvre's energy
at any later time.  The online part ``||v||_L2[0,t_k]`` is computed from the sampled
command ``u_k`` held over each step (the flight computer's zero-order hold), exactly by
Van Loan's formula (Van Loan 1978, *IEEE TAC* 23(3)) for the quadratic form of the
state of ``W_r G_act`` and ``u``; ``energy_margin`` covers the difference between the
held and a continuous command (default 2 %, checked by the Monte Carlo campaign of
:mod:`robustfdi.sim.uncertainty`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov
from scipy.signal import lfilter, ss2tf

from robustfdi.errors import InputError

__all__ = ["impulse_l2_norms", "sampled_lowpass_l2_norms", "DeltaBound"]


def impulse_l2_norms(sys: ct.StateSpace, *, stability_margin: float = 1e-9) -> np.ndarray:
    """``||g_i||_L2`` of every output row of a stable, strictly proper ``sys`` (one
    input): ``sqrt(C_i P C_i^T)`` with ``A P + P A^T + B B^T = 0``.

    ``stability_margin``: largest real part allowed is ``-stability_margin``.
    """
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    if np.any(np.abs(D) > 0):
        raise InputError(f"the residual map must be strictly proper for an L2 impulse response, "
                         f"got feedthrough {D.ravel().tolist()}")
    if A.size and np.max(np.linalg.eigvals(A).real) >= -stability_margin:
        raise InputError(f"the residual map is not stable: largest pole real part "
                         f"{np.max(np.linalg.eigvals(A).real):+.3g}")
    if not A.size:
        return np.zeros(C.shape[0])
    P = solve_continuous_lyapunov(A, -B @ B.T)
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", C, P, C), 0.0))


def sampled_lowpass_l2_norms(sys: ct.StateSpace, pole: float, dt: float, *, tail_rtol: float = 1e-12,
                             stability_margin: float = 1e-9) -> np.ndarray:
    """L2 norms of the kernels of ``z_k = sum_j c_j r(t_{k-j})``, ``c_j = (1 - a) a^j``
    (the decision logic's discrete post-filter with pole ``a``) for ``r = sys d``.

    For ``g`` the impulse response of a row of ``sys`` (stable, strictly proper), the
    kernel ``K_k(s) = sum_j c_j g(t_{k-j} - s)`` has
    ``||K_k||^2 <= S_k = sum_{j,l<=k} c_j c_l R((j-l) dt)``, ``R(tau) = C e^{A tau} P C^T``
    (P: controllability Gramian; the inequality extends the integral of ``K_k^2 >= 0``
    to ``s < 0``).  Returns ``sqrt(max_k S_k + tail)`` over ``k <= K`` where ``K`` is
    the first k with ``2 a^(k+1) <= tail_rtol`` and ``tail = R(0) (1 - (1 - a^(K+1))^2)``
    bounds the terms beyond (``|R(tau)| <= R(0)``), so that
    ``|z_delta_k| <= gain ||d||_L2[0, t_k]`` for every k.
    """
    if not 0 <= pole < 1:
        raise InputError(f"post-filter pole must be in [0, 1), got {pole}")
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    impulse_l2_norms(sys, stability_margin=stability_margin)          # checks D = 0 and stability
    P = solve_continuous_lyapunov(A, -B @ B.T)
    Phi = expm(A * dt)
    n = A.shape[0]
    PC = P @ C.T                                                      # (n, m)
    R0 = np.einsum("ij,ji->i", C, PC)
    if not 0 < tail_rtol < 1:
        raise InputError(f"tail_rtol must be in (0, 1), got {tail_rtol}")
    horizon = 0 if pole == 0 else max(0, math.ceil(math.log(tail_rtol / 2) / math.log(pole)) - 1)
    T = np.zeros((n, n))                                              # sum_{l<k} c_l Phi^(k-l)
    S = np.zeros(C.shape[0])
    best = np.zeros(C.shape[0])
    for k in range(horizon + 1):
        ck = (1 - pole) * pole ** k
        S = S + ck * ck * R0 + 2 * ck * np.einsum("ij,jk,ki->i", C, T, PC)
        best = np.maximum(best, S)
        T = Phi @ (T + ck * np.eye(n))
    tail = R0 * (1 - (1 - pole ** (horizon + 1)) ** 2)
    return np.sqrt(best + np.maximum(tail, 0.0))


@dataclass(frozen=True)
class DeltaBound:
    """``b_i(t_k) = margin * gamma_i * ||v||_L2[0, t_k]``, computed online from ``u_k``.

    ``gains``: kernel L2 norms per residual (residual units per (deg sqrt(s))); the
    discrete (``phi``, ``gamma``) propagate the state of ``W_r G_act`` for ``u`` held
    over ``dt``; ``energy_form`` is the quadratic form Q of ``[x_k; u_k]`` with
    ``int_{t_k}^{t_k+dt} v^2 = [x_k; u_k]^T Q [x_k; u_k]``.
    """

    gains: tuple
    dt: float
    phi: np.ndarray
    gamma: np.ndarray
    energy_form: np.ndarray
    energy_margin: float = 1.02

    @classmethod
    def from_systems(cls, residual_map: ct.StateSpace, uncertainty_input: ct.StateSpace, dt: float,
                     post_filter_pole, *, energy_margin: float = 1.02) -> "DeltaBound":
        """``residual_map``: d -> raw residuals (``R_y S G``, before the post-filter);
        ``uncertainty_input``: u -> v (``W_r G_act``, SISO, continuous);
        ``post_filter_pole``: the discrete post-filter's pole, one for all residuals or one
        per residual (gains by :func:`sampled_lowpass_l2_norms`, row i with pole i)."""
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be positive and finite, got {dt}")
        if not (np.isfinite(energy_margin) and energy_margin >= 1):
            raise InputError(f"energy_margin must be >= 1, got {energy_margin}")
        m = residual_map.noutputs
        poles = np.broadcast_to(np.asarray(post_filter_pole, dtype=float), (m,)) if np.ndim(post_filter_pole) == 0 \
            else np.asarray(post_filter_pole, dtype=float)
        if poles.shape != (m,):
            raise InputError(f"need one post-filter pole per residual ({m}) or one for all, got {post_filter_pole}")
        gains = np.empty(m)
        for pole in np.unique(poles):                      # one Gramian sweep per distinct pole
            rows = np.flatnonzero(poles == pole)
            gains[rows] = sampled_lowpass_l2_norms(residual_map[rows.tolist(), :], pole, dt)
        A, B, C, D = (np.asarray(M, dtype=float) for M in (uncertainty_input.A, uncertainty_input.B,
                                                          uncertainty_input.C, uncertainty_input.D))
        if B.shape[1] != 1 or C.shape[0] != 1:
            raise InputError("uncertainty_input must be SISO (u -> W_r G_act u)")
        n = A.shape[0]
        F = np.zeros((n + 1, n + 1))
        F[:n, :n], F[:n, n:] = A, B
        H = np.hstack([C, D])
        # Van Loan (1978): expm([[-F^T, H^T H], [0, F]] dt) = [[., E12], [0, E22]], Q = E22^T E12
        size = n + 1
        M = np.zeros((2 * size, 2 * size))
        M[:size, :size], M[:size, size:], M[size:, size:] = -F.T, H.T @ H, F
        E = expm(M * dt)
        Q = E[size:, size:].T @ E[:size, size:]
        step = expm(F * dt)
        return cls(tuple(float(g) for g in gains), float(dt), step[:n, :n], step[:n, n:],
                   0.5 * (Q + Q.T), float(energy_margin))

    def energy(self, u) -> np.ndarray:
        """``||v||^2_L2[0, t_k]`` for commands ``u`` (runs, nt) (or (nt,)), k = 0..nt-1."""
        u = np.asarray(u, dtype=float)
        single = u.ndim == 1
        u = np.atleast_2d(u)
        n = self.phi.shape[0]
        # x_{k+1} = phi x_k + gamma u_k as n scalar transfer functions run by lfilter
        num, den = ss2tf(self.phi, self.gamma, np.eye(n), np.zeros((n, 1)))
        s = [lfilter(num[i], den, u, axis=1) for i in range(n)] + [u]          # x_1 .. x_n, u: (runs, nt) each
        # s' Q s = sum_i s_i (Q_ii s_i + 2 sum_{j>i} Q_ij s_j), term by term on whole histories (no 3-operand einsum)
        Q = self.energy_form
        increments, weighted = np.zeros(u.shape), np.empty(u.shape)
        for i in range(n + 1):
            np.multiply(s[i], Q[i, i], out=weighted)
            for j in range(i + 1, n + 1):
                weighted += (2.0 * Q[i, j]) * s[j]
            weighted *= s[i]
            increments += weighted
        energy = np.zeros(u.shape)
        np.cumsum(increments[:, :-1], axis=1, out=energy[:, 1:])
        return energy[0] if single else energy

    def bound(self, u) -> np.ndarray:
        """Bounds (runs, m, nt) on the post-filtered residuals the uncertainty can cause."""
        root = np.sqrt(np.maximum(self.energy(np.atleast_2d(u)), 0.0))
        return self.energy_margin * np.asarray(self.gains)[None, :, None] * root[:, None, :]

    def to_dict(self) -> dict:
        return {"gains": list(self.gains), "dt": self.dt, "phi": self.phi.tolist(),
                "gamma": self.gamma.tolist(), "energy_form": self.energy_form.tolist(),
                "energy_margin": self.energy_margin}

    @classmethod
    def from_dict(cls, record: dict) -> "DeltaBound":
        phi = np.atleast_2d(np.asarray(record["phi"], dtype=float))      # a .mat 1 x 1 matrix reads as a number
        return cls(tuple(np.atleast_1d(record["gains"]).tolist()), float(record["dt"]), phi,
                   np.reshape(np.asarray(record["gamma"], dtype=float), (phi.shape[0], 1)),
                   np.atleast_2d(np.asarray(record["energy_form"], dtype=float)), float(record["energy_margin"]))
