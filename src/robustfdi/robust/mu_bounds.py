"""Structured singular value bounds: :func:`mussv` and its result :class:`MuBounds`.

``μ_Δ(M) = 1 / min{σ̄(Δ) : Δ ∈ 𝚫, det(I − MΔ) = 0}`` (the paper's eq. 19; Packard &
Doyle 1993).  :func:`mussv` brackets it, ``lower ≤ μ ≤ upper``, at one matrix or a
batch of frequencies, and returns the certificates of both bounds:

* the **upper bound** comes with the scalings ``D`` (and ``G`` for real blocks):
  ``upper = σ̄(D M D_R⁻¹)`` for complex structures (eq. 23), see
  :mod:`robustfdi.robust.mu_upper`;
* the **lower bound** comes with the perturbation ``Delta``: structured,
  ``σ̄(Delta) = 1/lower`` and ``det(I − M·Delta) = 0``, both checked (see
  :mod:`robustfdi.robust.mu_lower`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustfdi.errors import VerificationError
from robustfdi.robust.allocator import warm_allocator
from robustfdi.robust.mu_lower import complex_power_iteration, leading_singular
from robustfdi.robust.mu_lower_certificate import certified_lower
from robustfdi.robust.mu_lower_mixed import mixed_lower_bound
from robustfdi.robust.mu_structure import BlockStructure, block_structure, last_axis_max, real_scaled
from robustfdi.robust.mu_scaling import DScaling, GScaling, d_scaling, diagonally_scaled, osborne_start, perron_start
from robustfdi.robust.mu_upper import minimize_dscaled_norm, subspace_candidate
from robustfdi.robust.mu_upper_mixed import dg_matrix, minimize_dg_bound, ynd_certificate

__all__ = ["MuBounds", "mussv"]


def _jsonable(x):
    x = np.asarray(x)
    if np.iscomplexobj(x):
        return {"real": x.real.tolist(), "imag": x.imag.tolist()}
    return x.tolist()


@dataclass(frozen=True)
class MuBounds:
    """Bounds ``lower ≤ μ(M) ≤ upper`` with their certificates.

    For a single matrix the fields are a float / one matrix; for a batch of ``nw``
    matrices every field gains a leading frequency axis.

    * ``upper``, ``lower``: the bounds.
    * ``D`` (ΣC×ΣC) and ``D_right`` (ΣR×ΣR): the block-diagonal scalings, with
      ``upper = σ̄(D · M · D_right⁻¹)`` for complex structures.  ``D_blocks`` holds one
      entry per block: a positive scalar for a full block (the same ``d_i`` sits on
      ``C_i`` rows of ``D`` and ``R_i`` rows of ``D_right``), a Hermitian positive N×N
      matrix for a repeated scalar block.  The last block is normalized to 1 (a
      repeated last block to unit determinant).
    * ``G_left``, ``G_middle``, ``G_right``: the real-block G scalings of the mixed bound
      (zero for complex structures), such that
      ``σ̄((I+G_left²)^-¼ (D M D_right⁻¹ / upper − j G_middle) (I+G_right²)^-¼) ≤ 1``.
    * ``Delta`` (ΣR×ΣC): a structured perturbation with ``σ̄(Delta) = 1/lower`` and
      ``det(I − M Delta) = 0``; all zeros where ``lower = 0`` (none found).
    * ``blocks``: the structure, MATLAB ``mussv`` rows.
    * ``lower_fallback`` (bool per frequency): the search's candidate Δ failed its
      certificate there, and ``lower``/``Delta`` come from the fallback (the structured
      identity rotation, or 0); the bound is still certified, only weaker.
    """

    upper: object
    lower: object
    D: np.ndarray
    D_right: np.ndarray
    D_blocks: tuple
    G_left: np.ndarray
    G_middle: np.ndarray
    G_right: np.ndarray
    Delta: np.ndarray
    blocks: tuple
    lower_fallback: object = False

    @property
    def G(self) -> np.ndarray:
        """The middle G scaling (``G_middle``), the one the interface calls ``G``."""
        return self.G_middle

    def to_dict(self) -> dict:
        return {
            "upper": _jsonable(self.upper),
            "lower": _jsonable(self.lower),
            "D": _jsonable(self.D),
            "D_right": _jsonable(self.D_right),
            "D_blocks": [_jsonable(d) for d in self.D_blocks],
            "G_left": _jsonable(self.G_left),
            "G_middle": _jsonable(self.G_middle),
            "G_right": _jsonable(self.G_right),
            "Delta": _jsonable(self.Delta),
            "blocks": [list(r) for r in self.blocks],
            "lower_fallback": _jsonable(self.lower_fallback),
        }


# A neighbour's scalings restart a frequency where they lower its bound by more than this.
_NEIGHBOUR_GAIN = 1e-6


def _complex_upper(st: BlockStructure, M: np.ndarray, rtol: float, gap_rtol: float):
    """(DScaling, optimized scalings x (nw, P), x0, upper, start) for the complex D-scaled bound;
    ``start`` is the lower-bound candidate at the starting scalings x0
    (:func:`minimize_dscaled_norm`; None without ``gap_rtol``).

    Structures of full and 1×1 blocks start from the block Osborne balancing
    (:func:`osborne_start`, elementwise and cheap), the others from the Perron scalings."""
    scaling = d_scaling(st)
    if scaling.scalar:
        x0 = osborne_start(st, M)
    else:
        x0 = scaling.from_scalars(perron_start(st, M))
    upper, x, _, start = minimize_dscaled_norm(st, M, x0, rtol=rtol, gap_rtol=gap_rtol)
    return scaling, x, x0, upper, start


def _neighbour_restarts(st, scaling, M, x, upper, lower, rtol, gap_rtol):
    """A frequency whose neighbour's optimal scaling beats its own was caught in a poor region:
    restart it from the neighbour's scaling (batched, both sides), where that lowers its bound
    by more than ``_NEIGHBOUR_GAIN``; a warm start that cannot make the bound worse.  Rows whose
    lower bound ``lower`` (≤ μ ≤ any scaled σ̄) is already that close are not tried.  Updates x
    and upper in place; returns the rows whose scalings changed."""
    changed = np.zeros(M.shape[0], dtype=bool)
    for shift in (1, -1):
        idx = np.arange(1, M.shape[0]) if shift == 1 else np.arange(M.shape[0] - 1)
        idx = idx[lower[idx] < upper[idx] * (1.0 - _NEIGHBOUR_GAIN)]
        if idx.size == 0:
            continue
        cand = x[idx - shift]                 # the neighbour's scalings
        val = leading_singular(scaling.scaled(M[idx], cand), count=0)[0][:, 0]
        better = val < upper[idx] * (1.0 - _NEIGHBOUR_GAIN)
        redo = idx[better]
        if redo.size:
            u2, x2, _, _ = minimize_dscaled_norm(st, M[redo], cand[better], rtol=rtol, gap_rtol=gap_rtol)
            gain = u2 < upper[redo]
            upper[redo[gain]], x[redo[gain]] = u2[gain], x2[gain]
            changed[redo[gain]] = True
    return np.flatnonzero(changed)


# The power iteration runs where the lower bound is below the upper one by more than this
# (relative); a candidate that close is kept.
_LOWER_REACH = 1e-9


def _subspace_lower(st, M, Dl, Dr, reuse=None):
    """The best structured Q from the optimally scaled matrix's leading singular vectors
    (:func:`subspace_candidate`): (ρ-value, Q, λ, b, w) with (b, w) the vectors in M's own
    coordinates (b an eigenvector estimate of MQ, and a power-iteration start), and σ̄(A), the
    upper bound at these scalings.  ``reuse = (rows, σ̄, candidate)``: σ̄ and candidate for
    every row, of which ``rows`` were already evaluated at these scalings (the start's
    certificate) and are taken as they are; where that is every row, so are the arrays."""
    nw = M.shape[0]
    if reuse is not None and reuse[0].size == nw:
        return tuple(reuse[2]), reuse[1]
    todo = np.ones(nw, dtype=bool)
    if reuse is None:
        sigma = np.empty(nw)
        parts = [np.zeros(nw), np.zeros((nw, st.n_out, st.n_in), dtype=complex), np.zeros(nw, dtype=complex),
                 np.zeros((nw, st.n_in), dtype=complex), np.zeros((nw, st.n_out), dtype=complex)]
    else:
        todo[reuse[0]] = False
        sigma, parts = reuse[1].copy(), [part.copy() for part in reuse[2]]
    rows = np.flatnonzero(todo)
    if rows.size:
        Dl, Dr = Dl[rows], Dr[rows]
        if st.diagonal_scalings:         # elementwise, passed as diagonals
            Dl, Dr = (np.diagonal(D, axis1=1, axis2=2).real for D in (Dl, Dr))
            A = diagonally_scaled(M[rows], Dl, Dr)
        else:
            A = Dl @ M[rows] @ np.linalg.inv(Dr)
        s, candidate = subspace_candidate(st, M[rows], A, Dl, Dr)
        sigma[rows] = s[:, 0]
        for target, source in zip(parts, candidate):
            target[rows] = source
    return tuple(parts), sigma


def _power_starts(st, b0, w0, starts, rng):
    """Start vectors (b in ΣC-space, w in ΣR-space) for the power iteration: the given
    ones, then random."""
    yield b0, w0
    nw = b0.shape[0]
    for _ in range(starts - 1):
        b = rng.standard_normal((nw, st.n_in)) + 1j * rng.standard_normal((nw, st.n_in))
        w = rng.standard_normal((nw, st.n_out)) + 1j * rng.standard_normal((nw, st.n_out))
        yield b, w


def mussv(M, blocks, *, upper_rtol: float = 1e-14, gap_rtol: float = 1e-11, lower_iterations: int = 400,
          lower_starts: int = 3,
          verify_rtol: float = 1e-8, real_eigenvalue_rtol: float = 1e-9, bound_rtol: float = 1e-9,
          certificate_rtol: float = 1e-9, warm_start: bool = True,
          seed: int = 0) -> MuBounds:
    """Upper and lower bounds on the structured singular value μ_Δ(M).

    Parameters
    ----------
    M : complex array (ΣC, ΣR) or batch (nw, ΣC, ΣR), e.g. a frequency response.
    blocks : MATLAB ``mussv`` rows: ``[R, C]`` full complex R×C block, ``[N, 0]``
        repeated complex scalar, ``[-N, 0]`` repeated real scalar.
    upper_rtol : stopping tolerance of the scaling optimization (relative decrease).
    gap_rtol : the scaling optimization also stops at a frequency (before it starts, and
        between continuation stages) once a structured Q built from the scaled matrix's
        leading singular vectors certifies ``ρ(MQ) ≥ upper·(1 − gap_rtol)``: then no
        scaling can lower the bound by more than that.
    lower_iterations, lower_starts : the lower bound first tries the structured Q of the
        optimal upper-bound singular vectors (closed form on the leading singular pair or,
        for a double σ̄, on the 2-dimensional subspace); where that is not within 1e-9 of
        the upper bound, a power iteration of at most ``lower_iterations`` steps from
        ``lower_starts`` starts (the first from those vectors, the others random) stops
        early on reaching the upper bound or when it stalls.
    verify_rtol : tolerance of the lower-bound certificate checks
        ``σ_min(I − MΔ) ≤ verify_rtol · max(1, σ̄(MΔ))``, ``|σ̄(Δ)·lower − 1| ≤ verify_rtol``
        and Δ's deviation from the block structure ≤ ``verify_rtol · σ̄(Δ)``.  The lower
        bound is self-certifying: the search's best Δ is normalized, rescaled exactly onto
        ``det(I − MΔ) = 0`` by an eigenvalue of ``MΔ₀`` and checked per frequency; where
        it fails the check, the structured identity rotation is certified instead (else
        ``lower = 0``) and ``lower_fallback`` is set: the call never fails for it.
    real_eigenvalue_rtol : with real blocks, an eigenvalue λ of MΔ₀ counts as real (Δ =
        Δ₀/Re λ) when ``|Im λ| ≤ real_eigenvalue_rtol·|λ|``.
    certificate_rtol : the mixed bound's D-G certificate (see :class:`MuBounds`) may exceed 1
        by at most this much (rounding), otherwise VerificationError.
    bound_rtol : a lower bound exceeding the upper by more than this relative amount is
        a bug and raises VerificationError; within it (rounding) lower is clipped to upper.
    warm_start : all frequencies are optimized at once (batched); then every frequency
        whose lower bound is not yet within 1e-6 of its upper bound tries the optimal
        scalings of the previous and the next one and is re-optimized from them where they
        do better by more than that (a warm start that cannot make the bound worse).
    seed : seed of the random power-iteration starts (results are reproducible).

    Returns :class:`MuBounds` (see there for the exact D / G / Delta conventions).
    Raises InputError on a malformed structure or M, VerificationError if an upper-bound
    certificate fails or the bounds cross (both would be bugs).
    """
    st = block_structure(blocks)
    Mb = st.check_matrix(M)
    warm_allocator()                 # the batch's temporaries are not page-faulted in anew per call
    # μ(sM) = s μ(M) for s > 0: work on max|M_ij| = 1 so that nothing under- or overflows
    scale = last_axis_max(np.abs(Mb).reshape(Mb.shape[0], -1))
    scale = np.where(scale > 0, scale, 1.0)
    options = dict(upper_rtol=upper_rtol, gap_rtol=gap_rtol, lower_iterations=lower_iterations,
                   lower_starts=lower_starts,
                   verify_rtol=verify_rtol, real_eigenvalue_rtol=real_eigenvalue_rtol, bound_rtol=bound_rtol,
                   certificate_rtol=certificate_rtol, warm_start=warm_start, rng=np.random.default_rng(seed))
    unit = 1.0 / scale[:, None, None]
    upper, lower, Dl, Dr, D_blocks, G, Delta, fallback = _bounds(st, real_scaled(Mb, unit), **options)
    # certified on M/σ̄(M); the unscaling below changes every checked ratio by rounding only
    return _package(M, st, upper * scale, lower * scale, Dl, Dr, D_blocks, G, real_scaled(Delta, unit),
                    fallback)


def _bounds(st, Mb, *, upper_rtol, gap_rtol, lower_iterations, lower_starts, verify_rtol, real_eigenvalue_rtol,
            bound_rtol, certificate_rtol, warm_start, rng):
    """mussv on a validated batch: (upper, lower, D_L, D_R, D_blocks, G, Delta, lower_fallback)."""
    nw = Mb.shape[0]
    # real blocks first treated as complex scalars: a valid (larger) bound and the start
    cst = block_structure([[abs(r), c] for r, c in st.rows.tolist()]) if st.has_real else st
    # with real blocks the complex scalings only start the D-G search, which ended worse
    # from the certified early stop's point of the flat optimal set (distillation, mixed:
    # 2.3e-8 above ab13md instead of 1.5e-8): run the complex optimization to its end there
    gap = None if st.has_real else gap_rtol
    scaling, x, x0, upper_x, start = _complex_upper(cst, Mb, upper_rtol, gap)
    D_blocks = scaling.hermitian_blocks(x)
    Dl, Dr = st.assemble(D_blocks, "left"), st.assemble(D_blocks, "right")
    reuse = None
    if start is not None:
        # where the scalings stayed at the start and its candidate is within reach of σ̄ there,
        # the subspace candidate at the final scalings is the one already computed
        sigma0, candidate = start
        kept = np.flatnonzero(np.all(x == x0, axis=1) & (candidate[0] >= sigma0 * (1.0 - _LOWER_REACH)))
        reuse = (kept, sigma0, candidate)
    parts, upper = _subspace_lower(cst, Mb, Dl, Dr, reuse)
    if warm_start and nw > 1:
        changed = _neighbour_restarts(cst, scaling, Mb, x, upper_x, parts[0], upper_rtol, gap)
        if changed.size:
            D_blocks = scaling.hermitian_blocks(x)
            Dl, Dr = st.assemble(D_blocks, "left"), st.assemble(D_blocks, "right")
            kept = np.flatnonzero(~np.isin(np.arange(nw), changed))
            parts, upper = _subspace_lower(cst, Mb, Dl, Dr, (kept, upper, parts))
    G = (np.zeros((nw, st.n_in, st.n_in)), np.zeros((nw, st.n_in, st.n_out)),
         np.zeros((nw, st.n_out, st.n_out)))

    lower, Q_best, lam_best, b_best, w_best = parts
    for b0, w0 in _power_starts(cst, b_best.copy(), w_best.copy(), lower_starts, rng):
        # later starts only where the bound is not yet within reach of the upper bound
        # (with real blocks this is the complexified problem, a start for the mixed search)
        rows = np.flatnonzero(lower < upper * (1.0 - _LOWER_REACH))
        if rows.size == 0:
            break
        val, Q, lam, b, w = complex_power_iteration(cst, Mb[rows], b0[rows], w0[rows], iterations=lower_iterations,
                                                    target=upper[rows])
        better = val > lower[rows]
        k = rows[better]
        lower[k], Q_best[k], lam_best[k] = val[better], Q[better], lam[better]
        b_best[k], w_best[k] = b[better], w[better]

    if st.has_real:
        bound = _mixed_upper(st, Mb, x, upper_rtol, certificate_rtol)
        upper = bound[0]
        _, candidate = mixed_lower_bound(st, Mb, upper, Q_best, lam_best, b_best, w_best,
                                         iterations=12, rng=rng)
    else:
        candidate = Q_best
    lower, Delta, fallback = certified_lower(st, Mb, candidate, None if st.has_real else b_best,
                                              verify_rtol=verify_rtol,
                                              real_rtol=real_eigenvalue_rtol)
    if st.has_real:
        upper, Dl, Dr, G, D_blocks = _refine_mixed_upper(st, Mb, lower, bound, upper_rtol, certificate_rtol)
    _check_order(lower, upper, bound_rtol)
    lower = np.minimum(lower, upper)
    return upper, lower, Dl, Dr, D_blocks, G, Delta, fallback


# Relative raises of β tried, in turn, where the D-G certificate at the optimized β exceeds 1:
# λ_max(H) is computed from H = Nᴴ N + j(G̃ N − Nᴴ G̃ᴴ), whose terms reach 1e9 times μ² for
# large multipliers, so the optimized β can fall below μ by 1e-9 (hypothesis seed 6867: 5e-10
# below the real spectral radius); the well-conditioned certificate form decides.
_DG_RAISES = (1e-12, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6)


# Probe step (relative) of β for the certificate's sensitivity, and the rounding of the
# certificate value σ̄ in units of n·ε.
_DG_PROBE = 1e-6
_DG_ROUNDING_UNITS = 8.0


def _resolved_upper(st, M, x_d, g, upper, value):
    """β raised by the certificate's resolution in β: with large multipliers the certificate
    value hardly depends on β (the real blocks' rows are scaled by (1 + G²)^-¼), so its
    rounding (``_DG_ROUNDING_UNITS``·n·ε) covers a relative range of β of that rounding over
    the slope of the value in β (measured by a probe ``_DG_PROBE`` above β).  Hypothesis
    seed 6867: a slope of 1e-7 let the certificate pass, also in 40-digit arithmetic, at a β
    6e-10 below the real spectral radius, a lower bound of μ."""
    pos = np.flatnonzero(upper > 0)
    if pos.size == 0:
        return upper
    probe = ynd_certificate(st, M[pos], x_d[pos], g[pos], upper[pos] * (1.0 + _DG_PROBE))[-1]
    slope = (value[pos] - probe) / _DG_PROBE
    rounding = _DG_ROUNDING_UNITS * max(st.n_in, st.n_out) * np.finfo(float).eps
    out = upper.copy()
    out[pos] *= 1.0 + np.where(slope > rounding, rounding / np.maximum(slope, 1e-300), _DG_PROBE)
    return out


def _mixed_upper(st, M, x_complex, rtol, certificate_rtol, g0=None, strict=True):
    """D-G upper bound with its Young–Newlin–Doyle certificate, checked; started from the
    scalings x_complex (and multipliers g0).  Returns (upper, D_L, D_R, G, D_blocks, x_d, g).
    A failed certificate raises, or with ``strict=False`` (a restart, whose result is only
    kept where better) gives that row upper = inf."""
    beta, x_d, g = minimize_dg_bound(st, M, x_complex, g0=g0, rtol=rtol)
    upper = np.where(beta > 0, beta * (1.0 + _DG_RAISES[0]), 0.0)
    DL, DR, GL, GM, GR, value = ynd_certificate(st, M, x_d, g, upper)
    for raise_ in _DG_RAISES[1:]:
        redo = np.flatnonzero(value > 1.0)
        if redo.size == 0:
            break
        trial = beta[redo] * (1.0 + raise_)
        parts = ynd_certificate(st, M[redo], x_d[redo], g[redo], trial)
        passed = parts[-1] <= 1.0
        k = redo[passed]
        upper[k] = trial[passed]
        for target, source in zip((DL, DR, GL, GM, GR, value), parts):
            target[k] = source[passed]
    upper = _resolved_upper(st, M, x_d, g, upper, value)
    bad = value > 1.0 + certificate_rtol
    if not strict:
        upper[bad] = np.inf
        bad[:] = False
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise VerificationError(f"mixed mu upper bound certificate failed at batch index {k}: "
                                f"sigma_max of the D-G scaled matrix = {value[k]:.15g} > 1")
    zero = upper == 0
    if np.any(zero):
        # no G certificate in the YND form for β = 0: λ_max(H) ≤ 0 itself certifies μ ≤ β for
        # every β > 0 (H − β² I is then negative definite), i.e. μ = 0
        _, _, H = dg_matrix(DScaling(st), GScaling(st), M[zero],
                                      np.concatenate([x_d[zero], g[zero]], axis=1))
        uncertified = np.linalg.eigvalsh(H)[:, -1] > 0
        if np.any(uncertified) and strict:
            raise VerificationError("mixed mu upper bound 0 is not certified (lambda_max(H) > 0)")
        upper[np.flatnonzero(zero)[uncertified]] = np.inf
    D_blocks = [DL[:, b.rows, b.rows][:, 0, 0].real if not b.repeated else DL[:, b.rows, b.rows]
                for b in st.blocks]
    return upper, DL, DR, (GL, GM, GR), D_blocks, x_d, g


# Mixed D-G search restarts (from its own end point, multipliers kept) where the bound is
# still this far above the certified lower bound: λ_max(H) is not jointly convex in the
# (D, G̃) parameterization and one continuation pass can stall 1e-3 short (a repeated
# real block, hypothesis seed 746); a restart resets the quasi-Newton model.
_DG_RESTART_GAP = 1e-6
_DG_RESTARTS = 2


def _refine_mixed_upper(st, M, lower, bound, rtol, certificate_rtol):
    """Restart the D-G search where upper > lower·(1 + _DG_RESTART_GAP); keep improvements."""
    upper, Dl, Dr, G, D_blocks, x_d, g = bound
    G, D_blocks = list(G), list(D_blocks)
    for _ in range(_DG_RESTARTS):
        rows = np.flatnonzero(upper > lower * (1.0 + _DG_RESTART_GAP))
        if rows.size == 0:
            break
        u2, Dl2, Dr2, G2, Db2, xd2, g2 = _mixed_upper(st, M[rows], x_d[rows], rtol, certificate_rtol, g0=g[rows],
                                                      strict=False)
        better = u2 < upper[rows]
        k, kb = rows[better], np.flatnonzero(better)
        upper[k], Dl[k], Dr[k], x_d[k], g[k] = u2[kb], Dl2[kb], Dr2[kb], xd2[kb], g2[kb]
        for target, source in ((G, G2), (D_blocks, Db2)):
            for i, part in enumerate(source):
                target[i][k] = part[kb]
        if not np.any(better):
            break
    return upper, Dl, Dr, tuple(G), D_blocks


def _check_order(lower, upper, rtol):
    over = lower - upper * (1.0 + rtol)
    if np.any(over > 1e-300):
        k = int(np.argmax(over))
        raise VerificationError(f"mu lower bound {lower[k]:.12g} exceeds upper bound {upper[k]:.12g} "
                                f"at batch index {k}")


def _package(M, st, upper, lower, Dl, Dr, D_blocks, G, Delta, fallback) -> MuBounds:
    single = np.ndim(M) == 2
    pick = (lambda a: a[0]) if single else (lambda a: a)
    blocks_out = tuple(pick(np.real(d) if d.ndim == 1 else d) for d in D_blocks)
    return MuBounds(
        upper=float(upper[0]) if single else upper,
        lower=float(lower[0]) if single else lower,
        D=pick(Dl), D_right=pick(Dr), D_blocks=tuple(float(b) if single and np.ndim(b) == 0 else b
                                                    for b in blocks_out),
        G_left=pick(G[0]), G_middle=pick(G[1]), G_right=pick(G[2]),
        Delta=pick(Delta), blocks=tuple(tuple(int(v) for v in r) for r in st.rows),
        lower_fallback=bool(fallback[0]) if single else fallback,
    )
