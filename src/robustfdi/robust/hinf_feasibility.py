"""Whether one gamma is feasible: the two Hamiltonians, their Riccati solutions and the
coupling condition (Zhou, Doyle & Glover 1996, section 17.1, general D11).

:func:`solve_at` returns (X, Y, R, Rt, rho(X Y)) when gamma exceeds the Parrott
bound, both stabilizing Riccati solutions exist and are >= 0
(:mod:`robustfdi.robust.hinf_riccati`) and rho(X Y) < gamma^2; otherwise it raises
:class:`GammaInfeasible` naming the first failed condition.  :class:`HinfTolerances`
holds every threshold of the synthesis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robustfdi.robust.hinf_lapack import eigvalsh, solve
from robustfdi.robust.hinf_normalization import NormalizedPlant
from robustfdi.robust.hinf_riccati import RiccatiFailure, stabilizing_solution

__all__ = ["HinfTolerances", "GammaInfeasible", "HamiltonianPair", "riccati_options", "solve_at"]


class GammaInfeasible(Exception):
    """A gamma is infeasible; the message says which condition failed."""

    def __init__(self, message, rho=None):
        super().__init__(message)
        self.rho = rho


class HamiltonianPair:
    """The X and Y Hamiltonians of one normalized plant as functions of gamma (ZDG section 17.1,
    general D11).

    H_X = [A 0; -C1'C1 -A'] - [B; -C1'D1.] R^-1 [D1.'C1, B'],  R = D1.'D1. - diag(g^2 I, 0),
    H_Y = [A' 0; -B1 B1' -A] - [C'; -B1 D.1'] Rt^-1 [D.1 B1', C], Rt = D.1 D.1' - diag(g^2 I, 0),
    with B = [B1 B2], C = [C1; C2], D1. = [D11 D12], D.1 = [D11; D21].  Everything but
    R, Rt and the low-rank correction is independent of gamma and formed once here (a
    gamma then costs one small solve and one product per Hamiltonian); the lower right
    block is set to minus the transpose of the upper left, so each H is exactly
    Hamiltonian-structured.
    """

    def __init__(self, p: NormalizedPlant):
        n = p.A.shape[0]
        self.n, self.m1, self.p1 = n, p.D11.shape[1], p.D11.shape[0]
        self.base_x = _hamiltonian(p.A, np.zeros((n, n)), -p.C1.T @ p.C1)
        self.left_x = np.concatenate((p.B, -p.C1.T @ p.D1_))
        self.right_x = np.concatenate((p.D1_.T @ p.C1, p.B.T), axis=1)
        self.gram_x = p.D1_.T @ p.D1_
        # R = gram_x - gamma^2 diag(I, 0): a 0/1 mask times gamma^2 subtracts gamma^2 from
        # the first m1 diagonal entries and 0 elsewhere (the same numbers as in place)
        self.mask_x = np.diag((np.arange(self.gram_x.shape[0]) < self.m1).astype(float))
        self.base_y = _hamiltonian(p.A.T, np.zeros((n, n)), -p.B1 @ p.B1.T)
        self.left_y = np.concatenate((p.C.T, -p.B1 @ p.D_1.T))
        self.right_y = np.concatenate((p.D_1 @ p.B1.T, p.C), axis=1)
        self.gram_y = p.D_1 @ p.D_1.T
        self.mask_y = np.diag((np.arange(self.gram_y.shape[0]) < self.p1).astype(float))

    def at(self, gamma):
        """(H_X, H_Y, R, Rt) at gamma."""
        square = gamma**2
        R, Rt = self.gram_x - square * self.mask_x, self.gram_y - square * self.mask_y
        return (self._corrected(self.base_x, self.left_x, solve(R, self.right_x)),
                self._corrected(self.base_y, self.left_y, solve(Rt, self.right_y)), R, Rt)

    def _corrected(self, base, left, right):
        n = self.n
        H = base - left @ right
        np.negative(H[:n, :n].T, out=H[n:, n:])
        return H


def _hamiltonian(F, G, Q):
    """[[F, G], [Q, -F']] (np.block costs more than the Schur form at these sizes)."""
    n = F.shape[0]
    H = np.empty((2 * n, 2 * n))
    H[:n, :n], H[:n, n:], H[n:, :n], H[n:, n:] = F, G, Q, -F.T
    return H


@dataclass(frozen=True)
class HinfTolerances:
    """Numerical thresholds of the synthesis (all relative; defaults in parentheses).

    rank_tol : singular-value threshold of the rank and PBH tests, relative to the
        norm of the tested matrix (1e-10).
    axis_tol : an eigenvalue with |Re| <= axis_tol max(1, |lambda|) counts as on the
        imaginary axis in the assumption checks and the closed-loop stability check;
        a Hamiltonian eigenvalue with |Re| <= axis_tol |lambda| (its own magnitude),
        or without its mirror image, counts as on the axis (1e-9;
        see :func:`robustfdi.robust.hinf_riccati.near_axis_frequency`).
    basis_cond_tol : the stable-subspace basis [X1; X2] counts as having no graph
        form when ||X|| = ||X2 X1^-1|| >= 1 / basis_cond_tol (1e-12; for an
        orthonormal basis cond(X1) is about sqrt(1 + ||X||^2)).
    residual_tol : admissible Riccati residual ||X F + F'X + X G X - Q||_1 relative to
        2 || |X| |F| ||_1 + || |X| |G| |X| ||_1 + ||Q||_1 + ||H||_1 (entrywise absolute values), after Newton refinement (1e-8), or
        ``residual_cond_tol`` eps kappa if larger (100), kappa = ||H||_1 / (2 min |Re
        lambda|) over the stable eigenvalues of H: the condition of the Riccati
        equation, below which no double-precision solution gets its residual.
    newton_steps : at most this many Newton refinements of a Riccati solution whose
        residual exceeds residual_tol (2; the Schur solution of an ill-conditioned
        equation, e.g. ||X|| ~ 1e7 from a weight pole at -1e-6, can leave 3e-7, one
        step brings it to the 1e-9 rounding floor).
    psd_tol : admissible negative eigenvalue of X, Y relative to max(1, ||X||) (1e-8;
        X from an orthonormal basis in balanced coordinates carries absolute errors
        of about eps, hence the floor).
    spectral_tol : relative margin of rho(X Y) < gamma^2 and of the Parrott bound (1e-10).
    """

    rank_tol: float = 1e-10
    axis_tol: float = 1e-9
    basis_cond_tol: float = 1e-12
    residual_tol: float = 1e-8
    residual_cond_tol: float = 100.0
    newton_steps: int = 2
    psd_tol: float = 1e-8
    spectral_tol: float = 1e-10

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def riccati_options(tol: HinfTolerances) -> dict:
    """The keyword arguments of :func:`robustfdi.robust.hinf_riccati.stabilizing_solution` in ``tol``."""
    return dict(axis_tol=tol.axis_tol, basis_cond_tol=tol.basis_cond_tol, residual_tol=tol.residual_tol,
                residual_cond_tol=tol.residual_cond_tol, newton_steps=tol.newton_steps, psd_tol=tol.psd_tol)


def solve_at(pair: HamiltonianPair, gamma, parrott, tol: HinfTolerances, damping=None, options=None):
    """(X, Y, R, Rt, rho(X Y)) if gamma is feasible, else raise GammaInfeasible naming why.

    ``pair`` holds the plant's Hamiltonians (:class:`HamiltonianPair`).  When X and Y
    exist but rho(X Y) >= gamma^2, the GammaInfeasible carries rho(X Y) for the secant
    steps of the search (see :func:`robustfdi.robust.hinf_gamma_search.narrow_bracket`);
    ``damping`` (a list) receives the smallest relative damping of each Hamiltonian
    spectrum computed; ``options``: :func:`riccati_options` of ``tol``, if already formed.
    """
    if gamma <= parrott * (1.0 + tol.spectral_tol):
        raise GammaInfeasible(f"gamma below the D11 (Parrott) bound {parrott:.6g}")
    Hx, Hy, R, Rt = pair.at(gamma)
    options = riccati_options(tol) if options is None else options
    try:
        X, (lam, V) = stabilizing_solution(Hx, "X", damping=damping, eigenvectors=True, **options)
        Y, _ = stabilizing_solution(Hy, "Y", damping=damping, **options)
    except RiccatiFailure as failure:
        raise GammaInfeasible(str(failure)) from None
    rho = _spectral_radius_product(lam, V, Y)
    if gamma - math.sqrt(rho) <= tol.spectral_tol * gamma:      # IEEE sqrt: np.sqrt's value
        raise GammaInfeasible(f"rho(XY) = {rho:.6g} >= gamma^2 = {gamma**2:.6g}", rho)
    return X, Y, R, Rt, rho


def _spectral_radius_product(lam, V, Y):
    """rho(X Y) for symmetric X, Y >= 0 as lambda_max(L' Y L), X = L L' with L = V sqrt(lam)
    from the eigendecomposition X = V diag(lam) V' (negative rounding-level eigenvalues
    clipped): a symmetric eigenproblem, accurate where the nonsymmetric product X Y has
    ill-conditioned eigenvalues."""
    L = V * np.sqrt(np.maximum(lam, 0.0))
    return float(max(eigvalsh(L.T @ Y @ L)[-1], 0.0))
