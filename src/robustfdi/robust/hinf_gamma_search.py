"""The gamma search of :func:`robustfdi.robust.hinf.hinfsyn`: bracketing and narrowing
the feasible/infeasible bracket with few Riccati pairs.

:class:`GammaSearch` tests gammas (:func:`robustfdi.robust.hinf_feasibility.solve_at`)
and records them; :meth:`GammaSearch.bracket` finds a first (infeasible, feasible)
pair and :func:`narrow_bracket` shrinks it: X and Y decrease with gamma, so
sqrt(rho(X Y)) at a tested gamma bounds the optimum from the other side, and the
root of psi(u) = 1/rho(X Y) - u, u = gamma^-2 (nearly affine in u), is estimated by
inverse quadratic / secant interpolation, with trials placed just below and just
above the estimate (5 gamma trials each on the distillation and paper plants).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robustfdi.errors import InfeasibleError, InputError
from robustfdi.robust.hinf_feasibility import GammaInfeasible, HamiltonianPair, HinfTolerances, riccati_options, solve_at
from robustfdi.robust.hinf_normalization import NormalizedPlant

__all__ = ["GammaTrial", "GammaSearch", "narrow_bracket"]


@dataclass(frozen=True)
class GammaTrial:
    """One tested gamma: feasible or not, and the first condition that failed."""

    gamma: float
    feasible: bool
    reason: str

    def to_dict(self) -> dict:
        return {"gamma": float(self.gamma), "feasible": bool(self.feasible), "reason": self.reason}


class GammaSearch:
    """Feasibility tests of gamma on one normalized plant, with their record."""

    def __init__(self, p: NormalizedPlant, parrott: float, tol: HinfTolerances, max_iter: int):
        self.p, self.parrott, self.tol, self.max_iter = p, parrott, tol, max_iter
        self.hamiltonians, self.riccati_options = HamiltonianPair(p), riccati_options(tol)
        self.history: list[GammaTrial] = []
        self.rhos: dict[float, float | None] = {}
        self.dampings: dict[float, float] = {}
        self.solutions: dict[float, tuple] = {}

    def attempt(self, gamma):
        """The Riccati solutions at gamma (X, Y, R, Rt, rho), or None if infeasible.

        ``self.rhos[gamma]`` keeps rho(X Y) when both Riccati solutions exist (None
        otherwise), for the secant steps and monotonicity bounds of :func:`narrow_bracket`;
        ``self.solutions`` keeps the feasible solutions.
        """
        gamma = float(gamma)
        if gamma in self.solutions:
            return self.solutions[gamma]
        if len(self.history) >= self.max_iter:
            raise InfeasibleError(f"no conclusion after {self.max_iter} gamma trials "
                                  f"(last tried {self.history[-1].gamma:.6g})")
        damping = []
        try:
            solution = solve_at(self.hamiltonians, gamma, self.parrott, self.tol, damping, self.riccati_options)
        except GammaInfeasible as failure:
            self.history.append(GammaTrial(gamma, False, str(failure)))
            self.rhos[gamma] = failure.rho
            return None
        self.history.append(GammaTrial(gamma, True, "X >= 0, Y >= 0, rho(XY) < gamma^2"))
        self.rhos[gamma] = solution[-1]
        self.dampings[gamma] = min(damping)
        self.solutions[gamma] = solution
        return solution

    def coupling_bound(self, gamma):
        """sqrt(rho(X Y)) at a tested gamma, or None: by the monotonicity of X, Y in gamma
        (see :func:`narrow_bracket`) a lower bound of the optimum if gamma is feasible, a feasible
        gamma if gamma is not."""
        rho = self.rhos.get(gamma)
        return None if rho is None else math.sqrt(rho)       # IEEE sqrt: np.sqrt's value

    def bracket(self, gamma_range):
        """(infeasible low, feasible high), tested gammas.

        Upwards from an infeasible gamma where X, Y exist, the next trial is just above
        sqrt(rho(X Y)) (feasible by monotonicity), otherwise 4 times higher; downwards
        from a feasible one, it is sqrt(rho(X Y)) (infeasible by monotonicity) when that
        is above a quarter of gamma, otherwise a quarter.  ``gamma_range = (low, high)``
        seeds the bracket: high must be feasible; if low is feasible too, the search
        continues below it.
        """
        if gamma_range is None:
            low, high = None, max(1.0, 2.0 * self.parrott)
        else:
            low, high = (float(g) for g in gamma_range)
            if not 0 <= low < high:
                raise InputError(f"gamma_range must satisfy 0 <= low < high, got {gamma_range}")
        feasible = self.attempt(high) is not None
        if not feasible and gamma_range is not None:
            raise InfeasibleError(f"no admissible controller with gamma <= {high:.6g} "
                                  f"({self.history[-1].reason})")
        while not feasible:
            bound = self.coupling_bound(high)
            low, high = high, (1.01 * bound if bound is not None and 1.01 * bound > 1.001 * high
                               else 4.0 * high)
            if high > 1e12 * max(1.0, self.parrott):
                raise InfeasibleError(f"no admissible controller with gamma <= {low:.3g} "
                                      f"({self.history[-1].reason})")
            feasible = self.attempt(high) is not None
        if low is not None and gamma_range is None:
            return low, high

        def below(high):
            bound = self.coupling_bound(high) or 0.0
            return max(bound, high / 4.0, low or 0.0)

        candidate = below(high)
        while candidate > self.parrott and candidate > 1e-12 * high:
            if self.attempt(candidate) is None:
                return candidate, high
            high, candidate = candidate, below(candidate) if candidate != low else candidate / 4.0
        return max(candidate, self.parrott), high


def narrow_bracket(search: GammaSearch, low, high, width, spacing=None):
    """Shrink the bracket (infeasible low, feasible high) until high <= low (1 + width).

    X(gamma) and Y(gamma) are nonincreasing in gamma where they exist (x0' X x0 is the
    value of the differential game min_u sup_w of the integral of ||z||^2 -
    gamma^2 ||w||^2, which decreases with gamma; Y is the dual), so rho(X Y) is
    nonincreasing and every trial where X, Y exist bounds the optimum from the other side: sqrt(rho) at
    a feasible gamma is a lower bound, sqrt(rho) at an infeasible one is feasible.
    The interpolation works on psi(u) = 1/rho(X Y) - u with u = gamma^-2, whose root
    is the optimum when the coupling condition is the active one: psi is nearly
    affine in u (slope -2.2 to -2.8 over u in [0.01, 1] on the distillation plant,
    where gamma - sqrt(rho) varies in slope from 1 to 3.5).  The next trial is the
    root estimate of :func:`_root_estimate` from the latest trials (or, where X or
    Y did not exist at the infeasible end, the later of it and
    :func:`_existence_estimate`), confined to the monotonicity bounds and offset by
    spacing/3 below it after a feasible trial and above it after an infeasible one
    (``spacing``: ``width`` unless given; an estimate beyond the end just tested is
    contradicted by it: bisection), so that an accurate estimate closes the bracket
    with one trial on each side of the optimum; a third consecutive trial
    on the same side is a geometric bisection (the safeguard).  Both ends of the
    returned bracket are tested gammas.
    """
    spacing = width if spacing is None else spacing
    def psi(gamma):
        rho = search.rhos.get(gamma)
        return None if rho is None or rho <= 0.0 else 1.0 / rho - gamma**-2

    same_side, last_feasible = 0, None
    while high > low * (1.0 + width):
        bound_high, bound_low = search.coupling_bound(high), search.coupling_bound(low)
        lower = max(low, bound_high) if bound_high is not None else low
        upper = min(high, bound_low) if bound_low is not None else high
        known = []                # (u, psi) of the latest three distinct trials where psi exists
        for g in dict.fromkeys(t.gamma for t in reversed(search.history)):
            value = psi(g)
            if value is not None:
                known.append((g**-2, value))
                if len(known) == 3:
                    break
        if same_side >= 3 or upper <= lower:
            trial = math.sqrt(low * high) if low > 0 else 0.5 * high
        else:
            estimate = _root_estimate(known, lower, upper)
            existence = _existence_estimate(search) if psi(low) is None else None
            if existence is not None:   # X or Y did not exist at low: that may be the active limit
                estimate = max(estimate, existence)
            if (estimate <= low and last_feasible is False) or (estimate >= high and last_feasible):
                # the estimate lies beyond the end just tested, whose outcome contradicts
                # it: no information, so bisect instead of creeping along that end
                trial = math.sqrt(low * high) if low > 0 else 0.5 * high
            else:
                estimate = min(max(float(estimate), lower), upper)   # np.clip's value on scalars, cheaper
                trial = estimate * (1.0 - spacing / 3.0 if last_feasible else 1.0 + spacing / 3.0)
                guard = 0.125 * spacing * low
                trial = min(max(trial, low + guard), high - guard)
        feasible = search.attempt(trial) is not None
        same_side = same_side + 1 if feasible == last_feasible else 1
        last_feasible = feasible
        if feasible:
            high = trial
        else:
            low = trial
    return low, high


def _existence_estimate(search: GammaSearch):
    """Where X or Y ceases to exist, extrapolated from the two latest feasible trials.

    Two Hamiltonian eigenvalues that meet on the imaginary axis at gamma_X (or
    gamma_Y) separate from it like sqrt(gamma - gamma_X), so the square of the
    smallest relative damping |Re lambda| / |lambda| is about affine in gamma there;
    its root is the estimate (None if there are fewer than two feasible trials or
    the slope is not positive).
    """
    feasible = [g for g in dict.fromkeys(t.gamma for t in reversed(search.history)) if g in search.dampings][:2]
    if len(feasible) < 2:
        return None
    (g0, g1), (d0, d1) = feasible, (search.dampings[feasible[0]] ** 2, search.dampings[feasible[1]] ** 2)
    if (d1 - d0) * (g1 - g0) <= 0:
        return None
    return float(g0 - d0 * (g1 - g0) / (d1 - d0))


def _root_estimate(points, lower, upper):
    """The gamma where psi(u) = 0 (u = gamma^-2), from the latest (u, psi) points:
    inverse quadratic interpolation through three (as in Brent's method), else the
    secant through two, each used only if it lands in [lower, upper]; else the
    geometric midpoint of [lower, upper]."""
    candidates = []
    if len(points) == 3 and len({p for _, p in points}) == 3:
        (u0, p0), (u1, p1), (u2, p2) = points
        candidates.append(u0 * p1 * p2 / ((p0 - p1) * (p0 - p2)) + u1 * p0 * p2 / ((p1 - p0) * (p1 - p2))
                          + u2 * p0 * p1 / ((p2 - p0) * (p2 - p1)))
    if len(points) >= 2 and points[0][1] != points[1][1]:
        (u0, p0), (u1, p1) = points[:2]
        candidates.append(u0 + (u1 - u0) * p0 / (p0 - p1))
    for u in candidates:
        if u > 0 and lower <= u**-0.5 <= upper:
            return float(u**-0.5)
    return math.sqrt(lower * upper) if lower > 0 else 0.5 * upper
