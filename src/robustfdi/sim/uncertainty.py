"""The decision logic under the input multiplicative uncertainty: Delta samples,
uncertain closed loops, the Monte Carlo campaign and the guaranteed fault sizes.

Delta closes ``d = Delta v`` around the :func:`robustfdi.sim.montecarlo.fdi_loop`
(``v = W_r delta_act``; eq. 10).  Samples (:func:`random_delta`): random stable SISO
systems of order 0-4 scaled to ``||Delta||_inf = 1`` (H-infinity norm by
``robust.norms.hinf_norm``), and :func:`worst_case_delta`, the destabilizing
direction of the mu lower bound: for the single complex scalar block the bound is
exact, ``mu(jw) = |T_vd(jw)|`` with ``T_vd`` the nominal loop from d to v, and the
unit-norm Delta with ``Delta(j w0) = conj(T_vd(j w0)) / |T_vd(j w0)|`` at the peak
``w0`` (so ``T_vd Delta = mu`` is real positive there: the loop gain that destabilizes
first; Zhou, Doyle & Glover 1996, sec. 11.2) is realized by a first-order all-pass.

:func:`guaranteed_fault_size` is the smallest fault that the uncertainty-adaptive
logic detects for every admissible Delta, from the bound of
:mod:`robustfdi.fdi.guaranteed` and the small-gain bound of the command's energy
``||v||_L2[0,t] <= ||v_nominal||_L2[0,t] / (1 - ||T_vd||_inf)`` (causal truncation;
Desoer & Vidyasagar 1975, ch. III).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from robustfdi.errors import InputError, UnstableUncertaintyError, VerificationError
from robustfdi.fdi.decision import DecisionLogic
from robustfdi.fdi.sequential import cusum, first_alarms
from robustfdi.robust.norms import freqresp, hinf_norm
from robustfdi.sim.montecarlo import FdiMonteCarlo
from robustfdi.sim.scenarios import zero_signal

__all__ = ["random_delta", "worst_case_delta", "check_delta", "uncertain_loop", "DeltaCampaign",
           "delta_campaign", "GuaranteedFault", "guaranteed_fault_size", "uncertainty_gain"]


def check_delta(delta: ct.StateSpace, *, norm_tol: float = 1e-6, stability_margin: float = 1e-9) -> float:
    """``||Delta||_inf`` after checking that Delta is SISO, stable (poles below
    ``-stability_margin``) and of norm at most ``1 + norm_tol``."""
    if not isinstance(delta, ct.StateSpace) or (delta.ninputs, delta.noutputs) != (1, 1):
        raise InputError("Delta must be a SISO control.StateSpace")
    A = np.asarray(delta.A, dtype=float)
    if A.size:
        abscissa = float(np.max(np.linalg.eigvals(A).real))
        if abscissa >= -stability_margin:
            raise UnstableUncertaintyError(f"Delta sample is not stable: largest pole real part {abscissa:+.4g}")
    norm = hinf_norm(delta)[0] if A.size else float(abs(np.asarray(delta.D)).max())
    if norm > 1 + norm_tol:
        raise UnstableUncertaintyError(f"Delta sample has ||Delta||_inf = {norm:.6g} > 1")
    return norm


def random_delta(rng, *, max_order: int = 4, pole_range=(0.05, 100.0)) -> ct.StateSpace:
    """A random stable SISO system with ``||Delta||_inf = 1``: order uniform in
    0..max_order, poles (real, or complex pairs with damping in (0.05, 1)) with
    magnitudes log-uniform in ``pole_range`` rad/s, random zeros and sign."""
    order = int(rng.integers(0, max_order + 1))
    if order == 0:
        return ct.ss([], [], [], [[float(rng.choice([-1.0, 1.0]))]])
    poles = []
    while len(poles) < order:
        magnitude = math.exp(rng.uniform(*np.log(pole_range)))
        if order - len(poles) >= 2 and rng.random() < 0.5:
            zeta = rng.uniform(0.05, 1.0)
            re, im = -zeta * magnitude, magnitude * math.sqrt(1 - zeta ** 2)
            poles += [complex(re, im), complex(re, -im)]
        else:
            poles.append(-magnitude)
    den = np.real(np.poly(poles))
    num = rng.standard_normal(order + 1) * np.abs(den)
    sys = ct.ss(ct.tf(num, den))
    norm = hinf_norm(sys)[0]
    return ct.ss(sys.A, sys.B, sys.C / norm, sys.D / norm)


def _delta_loop_gain(system: ct.StateSpace) -> ct.StateSpace:
    labels_in, labels_out = list(system.input_labels), list(system.output_labels)
    i, o = labels_in.index("d"), labels_out.index("v")
    return ct.ss(system.A, system.B[:, [i]], system.C[[o], :], system.D[[o]][:, [i]])


def uncertainty_gain(system: ct.StateSpace) -> tuple[float, float]:
    """``(||T_vd||_inf, peak frequency)`` of the nominal loop from d to v; below 1 the
    loop is robustly stable for every admissible Delta (small gain)."""
    return hinf_norm(_delta_loop_gain(system))


def worst_case_delta(system: ct.StateSpace) -> ct.StateSpace:
    """The unit-norm all-pass Delta aligned with the mu lower bound's destabilizing
    direction at the peak of ``|T_vd|`` (module docstring)."""
    gain, w0 = uncertainty_gain(system)
    T = complex(freqresp(_delta_loop_gain(system), np.array([max(w0, 1e-9)]))[0, 0, 0])
    target = np.conj(T) / abs(T)
    phase = float(np.angle(target))            # in (-pi, pi]
    # (a - s)/(a + s) has phase -2 atan(w/a) in (-pi, 0); its negative covers (0, pi)
    sign = 1.0 if phase <= 0 else -1.0
    lag = -phase if phase <= 0 else math.pi - phase
    if w0 <= 0 or lag < 1e-9:
        return ct.ss([], [], [], [[sign]])
    if lag >= math.pi - 1e-9:
        return ct.ss([], [], [], [[-sign]])
    a = w0 / math.tan(lag / 2)
    return ct.ss(ct.tf([-sign, sign * a], [1.0, a]))


def uncertain_loop(system: ct.StateSpace, delta: ct.StateSpace) -> ct.StateSpace:
    """``system`` with ``d = Delta v`` closed; same input names (``d`` kept, now without
    effect) and outputs.  Needs no direct term from d to v (``v = W_r delta_act`` is
    strictly proper through the actuator), so the loop is well posed for any Delta:
    with ``d = C_D x_D + D_D v`` and ``v = C_v x + D_vw w``, the closed loop has
    ``A = [[A + B_d D_D C_v, B_d C_D], [B_D C_v, A_D]]`` and the corresponding B, C, D.
    """
    check_delta(delta)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (system.A, system.B, system.C, system.D))
    Ad, Bd, Cd, Dd = (np.asarray(M, dtype=float).reshape(shape) for M, shape in (
        (delta.A, (delta.nstates, delta.nstates)), (delta.B, (delta.nstates, 1)),
        (delta.C, (1, delta.nstates)), (delta.D, (1, 1))))
    labels_in, labels_out = list(system.input_labels), list(system.output_labels)
    i, o = labels_in.index("d"), labels_out.index("v")
    if D[o, i] != 0:
        raise InputError(f"the loop has a direct term {D[o, i]} from d to v: the Delta loop may be ill-posed")
    b_d, c_v, d_vw, d_yd = B[:, [i]], C[[o], :], D[[o], :].copy(), D[:, [i]]
    d_vw[0, i] = 0.0
    A_cl = np.block([[A + b_d @ Dd @ c_v, b_d @ Cd], [Bd @ c_v, Ad]])
    B_cl = np.vstack([B + b_d @ Dd @ d_vw, Bd @ d_vw])
    C_cl = np.hstack([C + d_yd @ Dd @ c_v, d_yd @ Cd])
    D_cl = D + d_yd @ Dd @ d_vw
    B_cl[:, i] = 0.0
    D_cl[:, i] = 0.0
    return ct.ss(A_cl, B_cl, C_cl, D_cl, inputs=labels_in, outputs=labels_out)


@dataclass(frozen=True)
class DeltaCampaign:
    """Results of :func:`delta_campaign` (counts over Delta samples x manoeuvres)."""

    n_deltas: int
    manoeuvres: tuple
    fault_free_runs: int
    false_alarms: int
    unstable_loops: int
    detection: dict
    seed: int

    def to_dict(self) -> dict:
        return {"n_deltas": self.n_deltas, "manoeuvres": list(self.manoeuvres),
                "fault_free_runs": self.fault_free_runs, "false_alarms": self.false_alarms,
                "unstable_loops": self.unstable_loops, "detection": self.detection, "seed": self.seed}


def delta_campaign(setup: FdiMonteCarlo, logic: DecisionLogic, *, n_deltas: int, commands: dict,
                   faults=(), seed: int = 0, include_worst_case: bool = True,
                   stability_margin: float = 1e-9) -> DeltaCampaign:
    """Fault-free runs (one noisy run per Delta and command) of ``logic`` on the loops
    closed with ``n_deltas`` random Delta (plus the worst case), and the detection
    rate of each :class:`robustfdi.sim.montecarlo.FaultCase` in ``faults`` under the same
    Delta with the setup's command.  ``commands`` maps a name to a pilot command
    (e.g. the 1 deg/s doublet and a 5 deg/s one).  A loop that Delta destabilizes
    (possible only if ``||T_vd||_inf >= 1``) is counted, not simulated."""
    rng = np.random.default_rng(seed)
    deltas = [random_delta(rng) for _ in range(n_deltas)]
    if include_worst_case:
        deltas.append(worst_case_delta(setup.system))
    false_alarms, unstable, runs = 0, 0, 0
    hits = {case.name: [0, 0, 0] for case in faults}                   # detected, isolated, runs
    for delta in deltas:
        loop = uncertain_loop(setup.system, delta)
        if np.max(np.linalg.eigvals(np.asarray(loop.A)).real) >= -stability_margin:
            unstable += 1
            continue
        # one batch per Delta, the runs in the order (and with the noise draws) of one call each
        scenarios = [(command, zero_signal(), zero_signal()) for command in commands.values()]
        scenarios += [(setup.command, case.elevator_fault, case.q_fault) for case in faults]
        if not scenarios:
            continue
        r, u = setup.scenario_runs(scenarios, rng, system=loop)
        quiet = len(commands)
        if quiet:
            index, _ = logic.decide(r[:quiet], u[:quiet])
            false_alarms += int(np.sum(index >= 0))
            runs += quiet
        g = logic.statistic(r[quiet:], u[quiet:]) if faults else None
        for k, case in enumerate(faults):
            index, decided = first_alarms(g[k:k + 1], logic.thresholds, int(round(case.onset / setup.dt)))
            entry = hits[case.name]
            entry[0] += int(index[0] >= 0)
            entry[1] += int(index[0] >= 0 and decided[0] == case.residual)
            entry[2] += 1
    detection = {name: {"runs": n, "detection_rate": d / n if n else float("nan"),
                        "isolation_rate": i / d if d else float("nan")} for name, (d, i, n) in hits.items()}
    return DeltaCampaign(len(deltas), tuple(commands), runs, false_alarms, unstable, detection, seed)


@dataclass(frozen=True)
class GuaranteedFault:
    """The smallest fault amplitude detected for every admissible Delta, with the noise
    within its ``quantile`` bounds, and the detection time of that fault at 1.01x.

    ``amplitude`` is ``inf`` when no size is guaranteed: the bound scales with the
    fault's own command change, so a size exists only if ``asymptotic_margin`` =
    ``max_t (|z_f| - 2 b_f) / a`` of the noise-free unit fault is positive.
    """

    name: str
    amplitude: float
    unit: str
    loop_gain: float
    noise_quantile: float
    detection_delay: float
    asymptotic_margin: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _lower_cusum(z_fault, bound, noise, drift, dt):
    """CUSUM of the per-side lower bounds ``max(+-z_f - 2 b - nu, 0)`` of one residual."""
    up = np.maximum(z_fault - 2 * bound - noise, 0.0)
    down = np.maximum(-z_fault - 2 * bound - noise, 0.0)
    return np.maximum(cusum(up, drift, dt), cusum(-down, drift, dt))


def guaranteed_fault_size(setup: FdiMonteCarlo, logic: DecisionLogic, case_of, *, name: str, unit: str,
                          residual: int, onset: float, n_noise_runs: int = 200, quantile: float = 0.99,
                          seed: int = 7, upper: float = 20.0, rtol: float = 1e-3) -> GuaranteedFault:
    """Smallest amplitude ``a`` such that the fault ``case_of(a)`` (a FaultCase) is
    detected (``g > h`` after ``onset``) for every admissible Delta and every noise
    realization whose post-filtered residual stays within its ``quantile`` peak
    (``nu``) and whose command energy stays within its ``quantile`` path, both from
    ``n_noise_runs`` fault-free nominal runs (so with probability >= 1 - 2(1 - quantile));
    ``inf`` if not even ``upper`` is (see :class:`GuaranteedFault`).

    Lower bound used: ``z = z_f + z_delta + z_n`` with ``|z_delta| <= b_bar``,
    ``b <= b_bar``, ``|z_n| <= nu``, hence ``max(dz(z, b), 0) >= max(z_f - 2 b_bar - nu, 0)``
    and the rectified CUSUM is at least that of the bound; ``b_bar = margin gamma
    (||v_det|| + ||v_noise||) / (1 - ||T_vd||_inf)``.  Bisection to ``rtol``.
    """
    if logic.delta_bound is None:
        raise InputError("guaranteed_fault_size needs a decision logic with a delta_bound")
    gain, _ = uncertainty_gain(setup.system)
    if not gain < 1:
        raise VerificationError(f"||T_vd||_inf = {gain:.4g} >= 1: no small-gain bound on the command energy")
    bound = logic.delta_bound
    rng = np.random.default_rng(seed)
    r0, u0 = setup.runs(n_noise_runs, rng)
    z0 = logic.post_filter(r0)
    nu = float(np.quantile(np.abs(z0[:, residual]).max(axis=1), quantile))
    # the noise part of the command: runs minus the deterministic (noise-free) part
    quiet = FdiMonteCarlo(setup.system, setup.t_final, setup.dt, (0.0, 0.0, 0.0), 0.0, setup.command)
    _, u_det0 = quiet.runs(1, rng)
    noise_energy = np.quantile(np.sqrt(bound.energy(u0 - u_det0)), quantile, axis=0)
    onset_k = int(round(onset / setup.dt))
    margin_gamma = bound.energy_margin * bound.gains[residual] / (1 - gain)

    def detected(a):
        case = case_of(a)
        r, u = quiet.runs(1, rng, elevator_fault=case.elevator_fault, q_fault=case.q_fault)
        z = logic.post_filter(r)[0, residual]
        b_bar = margin_gamma * (np.sqrt(bound.energy(u[0])) + noise_energy)
        g = _lower_cusum(z, b_bar, nu, logic.drift[residual], logic.dt)
        crossed = np.flatnonzero(g[onset_k:] > logic.thresholds[residual])
        return (crossed.size > 0), (crossed[0] * setup.dt if crossed.size else float("nan"))

    unit_case = case_of(1.0)
    r1, u1 = quiet.runs(1, rng, elevator_fault=unit_case.elevator_fault, q_fault=unit_case.q_fault,
                        command=zero_signal())
    z1 = logic.post_filter(r1)[0, residual][onset_k:]
    margin = float(np.max(np.abs(z1) - 2 * margin_gamma * np.sqrt(bound.energy(u1[0]))[onset_k:]))
    if not detected(upper)[0]:
        return GuaranteedFault(name, float("inf"), unit, gain, quantile, float("nan"), margin)
    low, high = 0.0, upper
    while high - low > rtol * high:
        mid = 0.5 * (low + high)
        low, high = (low, mid) if detected(mid)[0] else (mid, high)
    return GuaranteedFault(name, high, unit, gain, quantile, detected(1.01 * high)[1], margin)
