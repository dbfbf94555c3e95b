"""Certified H-infinity synthesis by gamma-iteration on two Riccati equations.

Given a generalized plant

    P = [A  | B1  B2 ]      inputs [w; u] (u: the last ``ncon``),
        [C1 | D11 D12]      outputs [z; y] (y: the last ``nmeas``),
        [C2 | D21 D22]

:func:`hinfsyn` finds, to a relative tolerance, the smallest gamma for which a
controller ``u = K y`` (positive feedback, eq. 13) makes ``F_l(P, K)`` internally
stable with ``||F_l(P, K)||_inf < gamma``, and returns the central controller.

Method (Glover & Doyle 1988; Doyle, Glover, Khargonekar & Francis 1989; the
general-D formulas of Zhou, Doyle & Glover 1996, "Robust and Optimal Control",
ch. 17, cited below as ZDG):

Module layout (one concept each):

* :mod:`robustfdi.robust.hinf_assumptions`: partition of P and the standing assumptions (step 1);
* :mod:`robustfdi.robust.hinf_normalization`: normalization, balancing, Parrott bound,
  and the inverse transformation of the controller (step 2);
* :mod:`robustfdi.robust.hinf_riccati`: stabilizing Riccati solutions with their checks (step 3);
* :mod:`robustfdi.robust.hinf_feasibility`: the test of one gamma and the tolerances (step 3);
* :mod:`robustfdi.robust.hinf_gamma_search`: bracketing and narrowing (step 4);
* :mod:`robustfdi.robust.hinf_central`: the central controller formulas (step 5);
* :mod:`robustfdi.robust.hinf_certificate`: the independent closed-loop check and
  :class:`HinfResult` (step 5);
* this module: :func:`hinfsyn` and :func:`hinf_controller`, which tie them together.

1. Standing assumptions are checked up front (named errors from
   :mod:`robustfdi.errors`): (A, B2) stabilizable, (C2, A) detectable, D12 full
   column rank, D21 full row rank, and the two j-omega-axis rank conditions.
2. Normalization (ZDG section 17.2, the loop-shifting of Safonov, Limebeer &
   Chiang 1989): orthogonal changes of w and z and invertible changes of u and y
   bring D12 to [0; I] and D21 to [0, I]; D22 is removed and restored at the end
   by ``K = K0 (I + D22 K0)^-1``.
   The normalized plant is then balanced by a diagonal state similarity (SLICOT
   TB01ID), so that the tests below see the same problem whatever the realization
   of P (the balanced, the original or real-Schur coordinates of one plant give the
   same gamma to 5 digits on the D-scaled distillation plants of the D-K example).
3. For each gamma: the two Hamiltonians of the general D11 case are formed (their
   gamma-independent parts once per plant); the
   stabilizing Riccati solutions X, Y come from the stable invariant subspace of
   an ordered real Schur form (LAPACK dgees and dtrsen, the arithmetic of
   ``scipy.linalg.schur(sort='lhp')``), with
   scale-aware checks: an eigenvalue is on the imaginary axis when its real part
   is small relative to its own magnitude or its Hamiltonian mirror image is
   missing (not relative to ||H||, which made slow stable modes at 1e-6 rad/s
   count as on the axis); X is judged by the residual of its Riccati equation
   after Newton refinement, relative to the equation's terms and condition; X,
   Y >= 0.  gamma is feasible when moreover rho(X Y) < gamma^2 (computed as a
   symmetric eigenvalue problem) and gamma exceeds the Parrott bound
   max(||[D1111, D1112]||, ||[D1111; D1121]||).
4. Bracketing and narrowing until the feasible/infeasible bracket
   [gamma_infeasible, gamma_feasible] is within rtol/2 (:func:`robustfdi.robust.hinf_gamma_search.narrow_bracket`,
   trials offset by rtol/12 from the root estimate): X and Y
   decrease with gamma, so sqrt(rho(X Y)) at a tested gamma bounds the optimum from
   the other side, and the root of psi(u) = 1/rho(X Y) - u, u = gamma^-2 (nearly
   affine in u), is estimated by inverse quadratic / secant interpolation; trials
   are placed just below and just above the estimate so that the bracket closes in
   few steps (5 gamma trials each on the distillation and paper plants; 10 and 13
   with plain bisection, 6 on the paper plant when the search closed at rtol/4).
5. The central controller (Q = 0) is built slightly above the optimum, where
   ``I - X Y / gamma^2`` is better conditioned: at gamma_feasible itself (its Riccati
   solutions are kept) when it lies at least rtol/16 above gamma_infeasible, else
   at gamma_feasible (1 + rtol/8); then, if that controller fails the check below,
   at gamma_feasible (1 + rtol/8, 1 + rtol/4, 1 + rtol/2) and at gamma_infeasible
   (1 + 3 rtol/4, 1 + rtol): every candidate stays within rtol of the largest
   infeasible gamma.  Each closed loop is
   checked stable and its H-infinity norm computed by the independent
   :func:`robustfdi.robust.norms.cross_checked_hinf_norm` (hinf_norm's Hamiltonian
   iteration cross-checked by slycot ab13dd, the grid-guarded hinf_norm where they
   disagree); the first controller with ``achieved_norm + spread <= gamma (1 + rtol)``
   is returned, else VerificationError (``spread``: the difference of the LU value at
   the peak and the lower LFT of the responses of P and K there, the rounding noise
   of sigma_max on ill-conditioned closed loops).
"""

from __future__ import annotations

import control
import numpy as np

from robustfdi.errors import InfeasibleError, InputError, VerificationError
from robustfdi.robust.hinf_assumptions import check_assumptions, partition_plant
from robustfdi.robust.hinf_central import central_controller
from robustfdi.robust.hinf_certificate import HinfResult, certify
from robustfdi.robust.hinf_feasibility import HinfTolerances
from robustfdi.robust.hinf_gamma_search import GammaSearch, GammaTrial, narrow_bracket
from robustfdi.robust.hinf_normalization import balance, normalize, parrott_bound, restore_controller
# the axis test under its former name, for tests/robust/test_hinf.py
from robustfdi.robust.hinf_riccati import near_axis_frequency as _near_axis_frequency  # noqa: F401

__all__ = ["HinfResult", "HinfTolerances", "GammaTrial", "hinfsyn", "hinf_controller"]


def _prepare(P, nmeas, ncon, tolerances, max_iter):
    """Partition and check P, normalize it, and set up the gamma tests."""
    tol = HinfTolerances() if tolerances is None else tolerances
    A, B1, B2, C1, C2, D11, D12, D21, D22 = partition_plant(P, nmeas, ncon)
    factors = check_assumptions(A, B1, B2, C1, C2, D11, D12, D21, tol.rank_tol, tol.axis_tol)
    p = balance(normalize(A, B1, B2, C1, C2, D11, D12, D21, D22, factors))
    return GammaSearch(p, parrott_bound(p.D11, ncon, nmeas), tol, max_iter)


def _finish(P, nmeas, ncon, search, gamma, solution, gamma_infeasible, rtol):
    AK, BK, CK, DK = restore_controller(search.p, *central_controller(search.p, gamma, *solution))
    # control.ss(A, B, C, D, ...) is this constructor call, after its dispatch on the arguments
    K = control.StateSpace(AK, BK, CK, DK, inputs=list(P.output_labels[-nmeas:]),
                           outputs=list(P.input_labels[-ncon:]), name="K")
    plant = tuple(np.asarray(M, dtype=float) for M in (P.A, P.B, P.C, P.D))     # checked finite by _prepare
    return certify(K, plant, nmeas, ncon, gamma, gamma_infeasible, rtol, search.tol.axis_tol,
                   search.history)


def hinfsyn(P, nmeas, ncon, *, gamma_range=None, rtol=1e-3, tolerances=None,
            max_iter=200) -> HinfResult:
    """Certified (near-)optimal H-infinity controller ``u = K y`` for the plant ``P``.

    Parameters
    ----------
    P : control.StateSpace, continuous time, inputs [w; u], outputs [z; y].
    nmeas, ncon : sizes of y (last outputs) and u (last inputs).
    gamma_range : optional (gamma_low, gamma_high) seeding the bisection bracket:
        gamma_high must be feasible (else InfeasibleError); if gamma_low is
        feasible too, the search continues below it.  Default: bracketed from
        max(1, 2 x Parrott bound) by factors of 4.
    rtol : relative accuracy of gamma (default 1e-3): the returned ``gamma`` is
        within rtol of the largest gamma found infeasible (``gamma_infeasible``),
        and the measured closed-loop norm satisfies ``achieved_norm <= gamma (1 + rtol)``.
        The controller is designed for the smallest feasible gamma tested, or
        ``gamma_feasible (1 + rtol/8)`` when that hugs the infeasible end (see the
        module docstring, step 5).
    tolerances : :class:`HinfTolerances` (default thresholds if None).
    max_iter : maximum number of gammas tested (200).

    Raises StabilizabilityError, DetectabilityError, RankConditionError (standing
    assumptions), InfeasibleError, VerificationError (the closed loop fails the
    independent check), InputError.

    Limitation (VerificationError by design): on nearly unstabilizable or nearly
    undetectable plants no double-precision central controller within rtol of the
    optimum may exist.  Example (tests: hypothesis seed 611): an unstable mode at
    +1.098 with PBH margin sigma_min([A - lambda I, B2]) = 6.5e-4 gives ||X|| = 2.9e9
    and an optimum of 2.74e6.  At 1.1 x the optimum the central controller computed
    in 50-digit arithmetic achieves 0.9955 gamma, but the same controller rounded to
    double (in the normalized coordinates, also after diagonal balancing of its A)
    achieves 1.0018 gamma (2.2 gamma at 1.001 x the optimum; cond(A_cl) ~ 1e12), and
    the double-precision one (relative error of X 1.5e-6) 1.0055 gamma; slycot
    sb10fd's overshoots as well.  Most of the loss is in representing the controller
    in double precision, not in the Riccati solutions or the formulas, so more
    accurate X, Y do not recover it: hinfsyn then raises rather than return an
    uncertified gamma (a larger rtol, here 0.5, certifies a controller).
    """
    if not 0 < rtol < 1:
        raise InputError(f"rtol must lie in (0, 1), got {rtol}")
    search = _prepare(P, nmeas, ncon, tolerances, max_iter)
    # trials placed as for a bracket of rtol/4, but the search stops at rtol/2: the trial
    # that would narrow a bracket already within rtol/2 to rtol/4 (the paper plant's sixth,
    # 0.55 ms of about 6) only tightens gamma_infeasible when it is infeasible
    low, high = narrow_bracket(search, *search.bracket(gamma_range), 0.5 * rtol, spacing=0.25 * rtol)
    failures = []
    # the last feasible trial is reused when it keeps rtol/16 from the infeasible end;
    # on plants with ||X|| ~ 1e9 whether a central controller passes the check varies
    # from one gamma to the next (a D-K plant of the distillation example: 1.0142
    # passes, 1.0144 achieves 1.0189, 1.0148 passes, 1.0150 achieves 1.031), so
    # several gammas within rtol are tried
    first = high if high >= low * (1.0 + rtol / 16.0) else high * (1.0 + 0.125 * rtol)
    candidates = [first] + [g for g in (high * (1.0 + 0.125 * rtol), high * (1.0 + 0.25 * rtol),
                                        high * (1.0 + 0.5 * rtol), low * (1.0 + 0.75 * rtol), low * (1.0 + rtol))
                            if first < g <= low * (1.0 + rtol)]
    for gamma in candidates:
        solution = search.attempt(gamma)
        if solution is None:
            failures.append(f"gamma = {gamma:.6g}: {search.history[-1].reason}")
            continue
        try:
            return _finish(P, nmeas, ncon, search, gamma, solution, low, rtol)
        except VerificationError as failure:
            failures.append(str(failure))
    raise VerificationError("no central controller within rtol of the optimum passed the "
                            "independent check: " + "; ".join(failures))


def hinf_controller(P, nmeas, ncon, gamma, *, rtol=1e-3, tolerances=None) -> HinfResult:
    """Central controller for a given gamma (the job of SLICOT SB10FD), certified.

    Raises InfeasibleError naming the failed condition if gamma is not feasible;
    otherwise the closed loop is checked as in :func:`hinfsyn` (stable,
    ``achieved_norm <= gamma (1 + rtol)``).  ``gamma_infeasible`` is the Parrott bound.
    """
    search = _prepare(P, nmeas, ncon, tolerances, max_iter=1)
    solution = search.attempt(float(gamma))
    if solution is None:
        raise InfeasibleError(f"gamma = {gamma:.6g} is not admissible: {search.history[-1].reason}")
    return _finish(P, nmeas, ncon, search, float(gamma), solution, search.parrott, rtol)
