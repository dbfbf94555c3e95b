"""How close can an exact elevator residual get to its Kalman bound with sensor noise only (issue 9)?

    PYTHONPATH=src python3 benchmarks/bench_elevator_parity.py [--poles 5] [--evaluations 1500]

Every filter with the same response as the noise-optimal elevator residual ``r_e`` to both
faults and to the command is ``r_e + Q(s) p`` with ``p = M(s) y`` the parity signal that
neither fault nor the command reaches: ``M = [N_an, 0, -N_alpha] / d`` for
``G_fe = [N_alpha, N_q, N_an] / den`` the (minimal) elevator-fault-to-output map and
``d = (s + a)^deg`` (a = 3.1 rad/s), so ``M G_fe = 0`` and ``M e_q = 0``.  Its low-passed
noise std (1/(s+1), the paper's W_n, gust off) is minimized over Q:

1. any causal stable Q: the Kalman (minimum-variance) estimate of the low-passed noise of
   ``r_e`` from ``p`` (continuous Riccati equation with correlated noise); the optimum's
   std is checked against ``residual_noise``'s decoupled bound (the two are computed
   independently) and the filter ``r_e - Q p`` is re-evaluated by ``lowpassed_std``;
2. Q with every pole at Re <= -3 (the design's ``min_decay_rate``):
   ``Q = c_0 + sum_k c_k / (s - p_k)``, ``p_k = -(3 + exp(x_k))``; the c are exact least
   squares for given poles, the poles by Nelder-Mead (a local optimum, not a bound).

Prints the stds and their ratios to the Kalman bound (no decoupling).
"""

import argparse

import control
import numpy as np
import scipy.linalg as sl
from scipy.optimize import minimize
from scipy.signal import ss2tf

from robustfdi.aircraft import linearize, trim
from robustfdi.fdi.noise import lowpassed_std
from robustfdi.fdi.pitch_axis_variants import pitch_axis_noise_model, pitch_axis_noise_optimal_filter

MIN_DECAY = 3.0


def stacked(blocks):
    """One system with the blocks' common input and their outputs stacked."""
    return (sl.block_diag(*[np.asarray(b.A) for b in blocks]), np.vstack([np.asarray(b.B) for b in blocks]),
            sl.block_diag(*[np.asarray(b.C) for b in blocks]), np.vstack([np.asarray(b.D) for b in blocks]))


def lowpassed_covariance(A, B, C, D, tau=1.0):
    """Stationary output covariance of 1/(tau s + 1) applied to every output (unit white input)."""
    n, k = A.shape[0], C.shape[0]
    A_aug = np.block([[A, np.zeros((n, k))], [C / tau, -np.eye(k) / tau]])
    B_aug = np.vstack([B, D / tau])
    P = sl.solve_continuous_lyapunov(A_aug, -B_aug @ B_aug.T)
    return P[n:, n:]


def parity_system(plant, signature, scale, a=3.1):
    """``p = M n`` (sensor noise n scaled to unit intensity), ``M = [N_an, 0, -N_alpha] / (s + a)^deg``."""
    G = control.minreal(control.ss(plant.A, signature.state_direction[:, None], plant.C,
                                   signature.output_direction[:, None]), verbose=False)
    num, _ = ss2tf(np.asarray(G.A), np.asarray(G.B), np.asarray(G.C), np.asarray(G.D))
    trimmed = [np.trim_zeros(np.where(np.abs(row) < 1e-9 * np.abs(row).max(), 0.0, row), "f") for row in num]
    d = np.poly([-a] * (max(len(trimmed[0]), len(trimmed[2])) - 1))
    alpha_part = control.ss(control.tf(trimmed[2], d))
    an_part = control.ss(control.tf(-trimmed[0], d))
    A = sl.block_diag(np.asarray(alpha_part.A), np.asarray(an_part.A))
    na = alpha_part.nstates
    B = np.zeros((A.shape[0], 3))
    B[:na, 0] = np.asarray(alpha_part.B)[:, 0] * scale[0]
    B[na:, 2] = np.asarray(an_part.B)[:, 0] * scale[2]
    C = np.hstack([np.asarray(alpha_part.C), np.asarray(an_part.C)])
    D = np.array([[np.asarray(alpha_part.D)[0, 0] * scale[0], 0.0, np.asarray(an_part.D)[0, 0] * scale[2]]])
    return control.ss(A, B, C, D)


def best_causal(noise, parity, tau=1.0):
    """(std, Q) of the Kalman estimate of the low-passed ``noise`` output from ``parity``."""
    Ae, Be, Ce, De = (np.asarray(M, dtype=float) for M in (noise.A, noise.B, noise.C, noise.D))
    ne = Ae.shape[0]
    A_s = np.block([[Ae, np.zeros((ne, 1))], [Ce / tau, -np.eye(1) / tau]])
    B_s = np.vstack([Be, De / tau])
    Ap, Bp, Cp, Dp = (np.asarray(M, dtype=float) for M in (parity.A, parity.B, parity.C, parity.D))
    A = sl.block_diag(A_s, Ap)
    B = np.vstack([B_s, Bp])
    C_p = np.hstack([np.zeros((1, A_s.shape[0])), Cp])
    C_s = np.hstack([np.zeros((1, ne)), np.eye(1), np.zeros((1, Ap.shape[0]))])
    R, S = Dp @ Dp.T, B @ Dp.T
    P = sl.solve_continuous_are(A.T, C_p.T, B @ B.T, R, s=S)
    K = (P @ C_p.T + S) / R[0, 0]
    estimate = control.ss(A - K @ C_p, K, C_s, np.zeros((1, 1)))            # p -> low-passed estimate
    Q = control.minreal(control.ss(control.tf([tau, 1.0], [1.0]) * control.tf(estimate)), tol=1e-6,
                        verbose=False)
    return float(np.sqrt(C_s @ P @ C_s.T)[0, 0]), Q


def constrained(noise, parity, n_poles, evaluations):
    """Least low-passed std of ``noise + Q p`` over Q with ``n_poles`` real poles at Re <= -3."""
    def std(x):
        poles = -(MIN_DECAY + np.exp(x))
        blocks = [noise, parity] + [control.series(parity, control.ss(control.tf([1.0], [1.0, -pk]))) for pk in poles]
        S = lowpassed_covariance(*stacked(blocks))
        s0p, spp = S[0, 1:], S[1:, 1:]
        w = np.sqrt(np.diag(spp))
        c = -np.linalg.lstsq(spp / np.outer(w, w), s0p / w, rcond=1e-13)[0] / w
        return float(np.sqrt(max(S[0, 0] + s0p @ c, 0.0)))

    x0 = np.log(np.geomspace(0.5, 100.0, n_poles))
    result = minimize(std, x0, method="Nelder-Mead",
                      options={"maxfev": evaluations, "xatol": 1e-3, "fatol": 1e-9, "adaptive": True})
    return result.fun, -(MIN_DECAY + np.exp(result.x)), result.nfev


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--poles", type=int, default=5)
    parser.add_argument("--evaluations", type=int, default=1500)
    args = parser.parse_args()
    airframe = linearize(trim(vt=502), gust=True)
    model = pitch_axis_noise_model(airframe, gust_intensity=0.0)
    filt = pitch_axis_noise_optimal_filter(airframe, model=model)
    kalman, decoupled = filt.noise.kalman_bound[0], filt.noise.decoupled_bound[0]
    scale = np.sqrt(model.intensities)
    err = filt.error_system()
    noise = control.ss(err.A, np.asarray(err.B)[:, 2:] * scale, np.asarray(err.C)[[0]],
                       np.asarray(err.D)[[0]][:, 2:] * scale)
    parity = parity_system(filt.plant, filt.detection.signatures[0], scale)
    print(f"elevator residual, W_n only, std after 1/(s+1): design {filt.noise.sensor[0]:.6f} deg "
          f"({filt.noise.sensor[0] / kalman:.3f}x Kalman {kalman:.6f}); decoupled bound {decoupled:.6f} "
          f"({decoupled / kalman:.3f}x)")
    best, Q = best_causal(noise, parity)
    with_q = control.parallel(noise, -1 * control.series(parity, Q))
    check = lowpassed_std(with_q.A, with_q.B, with_q.C, with_q.D, 1.0)[0]
    poles = np.sort_complex(np.linalg.eigvals(np.asarray(Q.A)))
    print(f"any stable Q: {best:.6f} deg ({best / kalman:.3f}x; r_e - Q p re-evaluated: {check:.6f}); Q of order "
          f"{Q.nstates}, slowest poles {np.round(poles[np.argsort(-poles.real)][:3], 4).tolist()}")
    value, q_poles, used = constrained(noise, parity, args.poles, args.evaluations)
    print(f"Q with {args.poles} real poles at Re <= -{MIN_DECAY:g} ({used} evaluations): {value:.6f} deg "
          f"({value / kalman:.3f}x); poles {np.round(np.sort(q_poles), 3).tolist()}")


if __name__ == "__main__":
    main()
