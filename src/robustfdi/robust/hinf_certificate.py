"""The independent check of an H-infinity controller and the certified result.

:func:`certify` forms ``F_l(P, K)`` (:func:`robustfdi.robust.norms.lft_lower`), checks
it stable and measures its H-infinity norm with
:func:`robustfdi.robust.norms.cross_checked_hinf_norm` (``hinf_norm`` cross-checked by
slycot's ab13dd; neither shares code with the synthesis); only a controller with
``achieved_norm + spread <= gamma (1 + rtol)`` becomes a :class:`HinfResult`.  It works on
the arrays of P and K (the same numbers as norms' StateSpace functions give, without their
conversions and without building the closed loop as a StateSpace).
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import control
import numpy as np

from robustfdi.errors import VerificationError
from robustfdi.robust.frequency_response import require_finite
from robustfdi.robust.hinf_lapack import eigvals, singular_values
from robustfdi.robust.norms import _cross_checked_norms, _lft_lower, _lft_lower_response

__all__ = ["HinfResult", "certify"]


@dataclass(frozen=True)
class HinfResult:
    """A certified H-infinity controller.

    ``K`` (u = K y) is the central controller designed for ``gamma``;
    ``achieved_norm`` is ``||F_l(P, K)||_inf`` measured by ``norms.cross_checked_hinf_norm`` at
    ``peak_frequency`` (rad/s), and ``achieved_norm <= gamma (1 + rtol)``;
    ``gamma_infeasible`` is the largest gamma found infeasible (or the analytic
    lower bound), so the optimum lies in ``[gamma_infeasible, achieved_norm]``.
    ``iterations`` counts the gammas tested; ``history`` lists them.
    """

    K: control.StateSpace
    gamma: float
    achieved_norm: float
    peak_frequency: float
    gamma_infeasible: float
    closed_loop_spectral_abscissa: float
    iterations: int
    history: tuple

    def to_dict(self) -> dict:
        return {
            "gamma": float(self.gamma),
            "achieved_norm": float(self.achieved_norm),
            "peak_frequency": float(self.peak_frequency),
            "gamma_infeasible": float(self.gamma_infeasible),
            "closed_loop_spectral_abscissa": float(self.closed_loop_spectral_abscissa),
            "iterations": int(self.iterations),
            "history": [trial.to_dict() for trial in self.history],
            "controller": {
                "A": np.asarray(self.K.A).tolist(), "B": np.asarray(self.K.B).tolist(),
                "C": np.asarray(self.K.C).tolist(), "D": np.asarray(self.K.D).tolist(),
                "inputs": list(self.K.input_labels), "outputs": list(self.K.output_labels),
            },
        }


def certify(K, plant, nmeas, ncon, gamma, gamma_infeasible, rtol, axis_tol, history) -> HinfResult:
    """Check the closed loop independently; return the result or raise VerificationError.

    The closed loop must be stable (poles with Re < -axis_tol max(1, |p|)) and satisfy
    ``achieved + spread <= gamma (1 + rtol)`` and ``achieved >= gamma_infeasible (1 - rtol)``,
    with ``achieved`` from :func:`robustfdi.robust.norms.cross_checked_hinf_norm` (LU
    values at the peak; it receives the poles of the stability check rather than
    recomputing them) and ``spread`` its difference from a second evaluation at the
    peak that never forms the closed loop's realization: the lower LFT of the LU
    responses of P and K (:func:`robustfdi.robust.norms.lft_lower_response`).

    ``achieved`` is two-sided (norms' tolerances: rtol 1e-8, agree_tol 1e-6): slycot
    ab13dd claims a peak nu at w0; sigma_max(F_l(P, K)(j w0)) by an LU solve of the
    balanced closed loop, a value attained and so a lower bound of the norm, must agree
    with nu to 1e-6; the closed loop's Hamiltonian at (1 + 2e-8) times that value must
    have no imaginary-axis eigenvalue (bounded real lemma: then it bounds the norm from
    above), with LU checks where rounding may have pushed one off the axis
    (:func:`robustfdi.robust.norms._checked_peak`).  Where ab13dd fails, the two
    disagree, or the balanced closed-loop A has cond > 1e9, the grid-guarded
    Bruinsma-Steinbuch iteration :func:`robustfdi.robust.norms.hinf_norm` decides instead.
    None of it shares code with the synthesis beyond LAPACK calls.

    ``plant``: the arrays (A, B, C, D) of the continuous-time P (finite); K's are checked
    finite here (InputError naming a non-finite one, as :func:`robustfdi.robust.norms.lft_lower`).
    """
    controller = require_finite(tuple(np.asarray(M, dtype=float) for M in (K.A, K.B, K.C, K.D)))
    closed = _lft_lower(*plant, *controller, nmeas, ncon)
    poles = eigvals(closed[0])
    abscissa = float(np.maximum.reduce(poles.real))      # np.max's reduction without its wrapper
    if np.count_nonzero(poles.real >= -axis_tol * np.maximum(1.0, np.abs(poles))):
        raise VerificationError(f"closed loop at gamma = {gamma:.6g} is not stable "
                                f"(spectral abscissa {abscissa:+.3g})")
    achieved, frequency = _cross_checked_norms(*closed, 0.0, [(slice(None), slice(None))], poles=poles)[0]
    # On very ill-conditioned closed loops (cond(A) ~ 1e14) a double-precision value of
    # sigma_max carries noise of up to ~1e-3; the spread of two evaluations at the peak
    # (from the closed loop's realization and from the responses of P and K) estimates
    # it and must fit under the bound as well.
    if math.isfinite(frequency):
        second = _lft_lower_response(plant, controller, nmeas, ncon, [frequency])[0]
        at_peak = float(singular_values(second)[0]) if second.size else 0.0
    else:
        at_peak = achieved
    noise = abs(at_peak - achieved)
    if not achieved + noise <= gamma * (1.0 + rtol):
        raise VerificationError(f"controller designed for gamma = {gamma:.6g} achieves "
                                f"||F_l(P, K)||_inf = {achieved:.6g} (evaluation spread {noise:.2g})")
    if achieved < gamma_infeasible * (1.0 - rtol):
        raise VerificationError(f"gamma = {gamma_infeasible:.6g} was judged infeasible, yet the "
                                f"controller achieves {achieved:.6g}: the bisection is unreliable here")
    return HinfResult(K=K, gamma=float(gamma), achieved_norm=float(achieved),
                      peak_frequency=float(frequency), gamma_infeasible=float(gamma_infeasible),
                      closed_loop_spectral_abscissa=abscissa, iterations=len(history),
                      history=tuple(history))
