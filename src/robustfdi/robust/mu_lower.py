"""μ lower bounds: structured perturbations Δ that make ``I − MΔ`` singular.

Any structured ``Q`` with ``σ̄(Q) ≤ 1`` and an eigenvalue ``λ ≠ 0`` of ``MQ`` gives
``Δ = Q/λ`` with ``det(I − MΔ) = 0`` and ``σ̄(Δ) ≤ 1/|λ|``, so ``μ(M) ≥ |λ|``
(for real blocks λ must be real so that Δ stays real on them).  The work is finding
a good ``Q``:

* **complex blocks**: the power iteration of Packard & Doyle (1993, sec. 9.2), the
  fixed-point form of the stationarity conditions of ``ρ(MQ)`` over structured
  unitary ``Q``: with ``a = Q b``, ``b ∝ M a``, ``η = Qᴴ w``, ``w ∝ Mᴴ η``, a full block
  takes ``Q_i = w_i b_iᴴ / (|w_i||b_i|)`` and a repeated scalar
  ``q_i = b_iᴴ w_i / |b_iᴴ w_i|``.  It is started from the singular vectors of the
  optimally D-scaled matrix (at the optimum of the upper bound they satisfy the
  same conditions when μ equals the bound) and from a few random vectors.
* **real scalar blocks**: see :func:`robustfdi.robust.mu_lower_mixed.mixed_lower_bound`.
"""

from __future__ import annotations

import numpy as np

from robustfdi.robust.mu_structure import BlockStructure, last_axis_max, last_axis_sum, real_scaled

__all__ = ["structured_unitary", "complex_power_iteration", "spectral_lower_bound", "singular_subspace_candidates",
           "block_norms", "rayleigh_eigenpair", "frobenius_norms", "accurate_rayleigh", "eigen_score",
           "leading_singular", "gram_eigh",
           "staged_candidates", "take_rows"]

_TINY = 1e-300
# Norms below this (squares below 1e-280, near the subnormal range) are recomputed scaled.
_SQUARES_NORMAL = 1e-140


def block_norms(structure: BlockStructure, v: np.ndarray, side: str) -> np.ndarray:
    """(nw, b) Euclidean norms of the blocks of the rows of v (the structure's ``side``, "in"
    for ΣC-vectors, "out" for ΣR-vectors), scaled first where a square would underflow.

    The power iteration drives the components of weakly coupled blocks towards zero
    geometrically (1e-18 per step for the distillation column's order-0 controller); a
    plain sqrt(Σ|v|²) of entries near 1e-160 squares them into the subnormal range and
    loses up to 4 digits, so a "unit" block came out with norm 1.00037 (issue 4).
    """
    n = np.sqrt(structure.block_sums(v.real ** 2 + v.imag ** 2, side))
    small = n < _SQUARES_NORMAL
    if np.any(small):
        starts = structure.in_starts if side == "in" else structure.out_starts
        block_of = structure.in_block if side == "in" else structure.out_block
        big = np.maximum.reduceat(np.abs(v), starts, axis=1)
        # blocks below _TINY count as zero for every caller: left unscaled (1/big would overflow)
        safe = np.where(big > _TINY, big, 1.0)
        scaled = v / safe[:, block_of]
        rescaled = safe * np.sqrt(structure.block_sums(scaled.real ** 2 + scaled.imag ** 2, side))
        n = np.where(small, rescaled, n)
    return n


def _repeated_phases(structure: BlockStructure, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(nw, b) the scalar q_i of each repeated block aligning q_i b_i with w_i: the phase of
    b_iᴴ w_i (complex), its sign (real, +1 at 0); 1 on full blocks (unused there)."""
    if np.all(structure.full):
        return np.ones((b.shape[0], len(structure)), dtype=complex)
    inner = np.add.reduceat(np.conj(b[:, structure.out_to_in]) * w, structure.out_starts, axis=1)
    mag = np.abs(inner)
    q = np.where(mag > _TINY, inner / np.maximum(mag, _TINY), 1.0)
    return np.where(structure.real, np.where(inner.real >= 0, 1.0, -1.0), q)


def _unit_blocks(v, nrm, starts, block_of, full):
    """v with every full block scaled to unit norm (a zero block becomes its first basis vector)."""
    zero = nrm <= _TINY
    out = real_scaled(v, 1.0 / np.where(zero, 1.0, nrm)[:, block_of])
    if np.any(zero & full):
        out = np.where(zero[:, block_of], 0.0, out)
        out[:, starts] += np.where(zero & full, 1.0, 0.0)
    return out


def structured_unitary(structure: BlockStructure, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The (nw, ΣR, ΣC) structured Q aligning Q b with w block by block (σ̄(Q) = 1)."""
    st = structure
    bh = _unit_blocks(b, block_norms(st, b, "in"), st.in_starts, st.in_block, st.full)
    wh = _unit_blocks(w, block_norms(st, w, "out"), st.out_starts, st.out_block, st.full)
    Q = wh[:, :, None] * np.conj(bh)[:, None, :]
    np.copyto(Q, 0.0, where=st.off_full)
    if not np.all(st.full):
        Q += _repeated_phases(st, b, w)[:, st.out_block][:, :, None] * st.repeated_pairs
    return Q


def spectral_lower_bound(M: np.ndarray, Q: np.ndarray, *, real_eigenvalue: bool = False,
                         real_rtol: float = 1e-9):
    """Largest |λ| of MQ (or largest |λ| over real λ); returns (bound, λ) per frequency.

    With ``real_eigenvalue`` only eigenvalues with ``|Im λ| ≤ real_rtol |λ|`` count (needed
    when Q carries real blocks, so that Δ = Q/λ stays real on them; the certificate check
    of Δ = Q/Re λ then sees a residual of that order); the bound is 0 if there is none.
    """
    lam = np.linalg.eigvals(M @ Q)
    mag = np.abs(lam)
    if real_eigenvalue:
        mag = np.where(np.abs(lam.imag) <= real_rtol * np.maximum(mag, _TINY), mag, 0.0)
    k = np.argmax(mag, axis=1)
    best = np.take_along_axis(mag, k[:, None], axis=1)[:, 0]
    lam_best = np.take_along_axis(lam, k[:, None], axis=1)[:, 0]
    if real_eigenvalue:
        lam_best = lam_best.real.astype(complex)
    return best, lam_best


def _block_grams(structure: BlockStructure, X: np.ndarray, side: str) -> np.ndarray:
    """Per block, the Gram matrix of the two columns of X (nw, n, 2) restricted to the
    block's rows (the structure's ``side``), as (nw, 4, b) real parts
    ``[|x₀|², |x₁|², Re x₀ᴴx₁, Im x₀ᴴx₁]``: all blocks in one reduction."""
    parts = np.empty((X.shape[0], 4, X.shape[1]))
    np.swapaxes(parts[:, :2], 1, 2)[...] = X.real ** 2 + X.imag ** 2
    cross = np.conj(X[:, :, 0]) * X[:, :, 1]
    parts[:, 2], parts[:, 3] = cross.real, cross.imag
    return structure.block_sums(parts, side)


def _pauli_coefficients(structure: BlockStructure, U2: np.ndarray, V2: np.ndarray):
    """(h0, h) (nw, b), (nw, b, 3) with H_i = h0_i I + h_i·(σx, σy, σz) for the Hermitian 2×2
    ``H_i = U₂,iᴴU₂,i − V₂,iᴴV₂,i`` of every block i (batched)."""
    H = _block_grams(structure, U2, "in") - _block_grams(structure, V2, "out")
    h0 = 0.5 * (H[:, 0] + H[:, 1])
    h = np.empty(H.shape[:1] + H.shape[2:] + (3,))
    h[:, :, 0], h[:, :, 1], h[:, :, 2] = H[:, 2], -H[:, 3], 0.5 * (H[:, 0] - H[:, 1])
    return h0, h


def _bloch_vector_on_planes(h0: np.ndarray, h: np.ndarray, *, rank_rtol: float = 1e-9) -> np.ndarray:
    """A unit n ∈ R³ with h0_i + h_i·n = 0 for all blocks i (least squares if none exists).

    The minimum-norm solution n₀ is extended along a null direction of the b×3 system
    to the unit sphere when |n₀| < 1; otherwise (no exact solution on the sphere) n₀/|n₀|.
    """
    P, S, Wt = np.linalg.svd(h, full_matrices=True)         # h: (nw, b, 3)
    r = S.shape[1]
    keep = S > rank_rtol * np.maximum(S[:, :1], _TINY)
    coef = np.einsum("kbj,kb->kj", P[:, :, :r], -h0) / np.where(keep, S, 1.0)
    n0 = np.einsum("kj,kjc->kc", np.where(keep, coef, 0.0), Wt[:, :r])
    null_free = (r < 3) | ~keep[:, -1]
    return _onto_sphere(n0, Wt[:, -1], null_free)


def _onto_sphere(n0: np.ndarray, z: np.ndarray, null_free: np.ndarray) -> np.ndarray:
    """n₀ + √(1 − |n₀|²) z where z is a unit null direction (``null_free``) and |n₀| < 1, else
    n₀/|n₀| (z where n₀ = 0 and no null direction)."""
    norm0 = np.sqrt(last_axis_sum(n0 ** 2))
    extend = null_free & (norm0 < 1.0)
    n = np.where(extend[:, None], n0 + np.sqrt(np.maximum(1.0 - norm0 ** 2, 0.0))[:, None] * z,
                 n0 / np.maximum(norm0, _TINY)[:, None])
    return np.where((norm0 > 0)[:, None] | extend[:, None], n, z)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _unit_normal(d: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to each row d (nw, 3): d × e_k for the axis least aligned with d."""
    z = _cross(d, np.eye(3)[np.argmin(np.abs(d), axis=1)])
    return z / np.maximum(np.sqrt(last_axis_sum(z * z)), _TINY)[:, None]


def _bloch_vector_reduced(h0: np.ndarray, h: np.ndarray, *, rank_rtol: float = 1e-9) -> np.ndarray:
    """:func:`_bloch_vector_on_planes` for b ≤ 3 blocks whose planes sum to zero (Σ_i h0_i = 0,
    Σ_i h_i = 0: ``Σ_i (U_iᴴU_i − V_iᴴV_i) = U₂ᴴU₂ − V₂ᴴV₂ = 0`` for orthonormal singular
    vectors), so the system has rank ≤ 2 and a null direction: the same minimum-norm point
    (singular values below ``rank_rtol`` of the largest dropped) in closed form by cross
    products.  Rank 2 (b = 3: the first two planes span the rows): n₀ = (r₁ c×x + r₂ x×a)/|x|²
    with x = a×c the null direction, r = −h0; rank 1 (b = 2, or parallel planes): n₀ = d·pᵀr/|p|²
    with d the unit direction of the largest row and p = h d, the null direction a×c (made
    orthogonal to d) where that is not zero, else any normal of d.  All-zero rows go to the SVD."""
    nw, b = h0.shape
    sq = lambda v: last_axis_sum(v * v)  # noqa: E731
    if b == 3:
        a, c = h[:, 0], h[:, 1]
        cross = _cross(a, c)
        gram = sq(cross)                                     # = S₁²S₂² of the 2×3 system
        # S₂/S₁ > rank_rtol ⇔ S₁²S₂² > rank_rtol² S₁⁴, with S₁² ≤ |a|² + |c|²
        two = gram > (rank_rtol * (sq(a) + sq(c))) ** 2 + _TINY
        if np.all(two):                                      # the usual case: no row needs the rest
            return _rank_two_point(h0, h, cross, gram)
    else:
        cross, gram, two = np.zeros((nw, 3)), np.zeros(nw), np.zeros(nw, dtype=bool)
    n = np.empty((nw, 3))
    norms = sq(h)                                            # (nw, b)
    largest = last_axis_max(norms)
    one = ~two & (largest > _TINY)
    if np.any(two):
        k = np.flatnonzero(two)
        n[k] = _rank_two_point(h0[k], h[k], cross[k], gram[k])
    if np.any(one):
        k = np.flatnonzero(one)
        hk, cross_k = take_rows(h, k), take_rows(cross, k)     # no copies where k is every row
        d = hk[np.arange(k.size), np.argmax(take_rows(norms, k), axis=1)]
        d = d / np.sqrt(sq(d))[:, None]
        p = np.einsum("kbj,kj->kb", hk, d)
        n0 = d * (last_axis_sum(p * -take_rows(h0, k)) / sq(p))[:, None]
        # a×c (the SVD's third direction where S₂ > 0) taken orthogonal to d: for nearly
        # parallel planes it carries rounding noise along d
        z = cross_k - last_axis_sum(cross_k * d)[:, None] * d
        zz = sq(z)
        z = z / np.sqrt(np.maximum(zz, _TINY))[:, None]
        vanished = np.flatnonzero(zz <= _TINY)
        if vanished.size:
            z[vanished] = _unit_normal(d[vanished])
        n[k] = _onto_sphere(n0, z, np.ones(k.size, dtype=bool))
    rest = np.flatnonzero(~two & ~one)
    if rest.size:
        n[rest] = _bloch_vector_on_planes(h0[rest], h[rest], rank_rtol=rank_rtol)
    return n


def _rank_two_point(h0, h, x, gram):
    """The rank-2 case of :func:`_bloch_vector_reduced`: n₀ = (r₁ c×x + r₂ x×a)/|x|² with
    a, c = h[:, 0], h[:, 1], x = a×c and gram = |x|², extended along x/|x| onto the sphere."""
    a, c = h[:, 0], h[:, 1]
    n0 = (-h0[:, 0] / gram)[:, None] * _cross(c, x) + (-h0[:, 1] / gram)[:, None] * _cross(x, a)
    return _onto_sphere(n0, x / np.sqrt(gram)[:, None], np.ones(h0.shape[0], dtype=bool))


# The b block equations of the double-σ̄ candidate sum to zero up to this (relative to the
# largest coefficient) when the singular vectors are orthonormal to rounding: then b − 1 of
# them are solved in closed form (:func:`_bloch_vector_reduced`).
_PLANE_SUM_RTOL = 1e-12


def double_sigma_candidate(structure: BlockStructure, U: np.ndarray, V: np.ndarray):
    """The candidate vector pair (u, v) = (U₂α, V₂α) of :func:`singular_subspace_candidates`
    for a double σ̄, from the two leading singular vector pairs (U, V: (nw, ·, ≥ 2))."""
    U2, V2 = U[:, :, :2], V[:, :, :2]
    h0, h = _pauli_coefficients(structure, U2, V2)
    n = np.empty((h0.shape[0], 3))
    if len(structure) <= 3:
        scale = np.maximum(last_axis_max(np.abs(h).reshape(h.shape[0], -1)), last_axis_max(np.abs(h0)))
        residual = np.maximum(np.abs(last_axis_sum(h0)), last_axis_max(np.abs(last_axis_sum(np.moveaxis(h, 1, -1)))))
        summed = residual <= _PLANE_SUM_RTOL * np.maximum(scale, _TINY)
    else:
        summed = np.zeros(h0.shape[0], dtype=bool)
    if np.all(summed):
        n = _bloch_vector_reduced(h0, h)
    elif np.any(summed):
        n[summed] = _bloch_vector_reduced(h0[summed], h[summed])
    if not np.all(summed):
        n[~summed] = _bloch_vector_on_planes(h0[~summed], h[~summed])
    up = 1.0 + n[:, 2]
    # α ∝ (1 + n_z, n_x + j n_y), or (n_x − j n_y, 1 − n_z) near the south pole
    south = up < 1e-8
    alpha = np.stack([up + 0j, n[:, 0] + 1j * n[:, 1]], axis=1)
    if np.any(south):
        alpha = np.where(south[:, None], np.stack([n[:, 0] - 1j * n[:, 1], 1.0 - n[:, 2] + 0j], axis=1), alpha)
    alpha = _normalized(alpha)
    return np.einsum("kra,ka->kr", U2, alpha), np.einsum("kra,ka->kr", V2, alpha)


def singular_subspace_candidates(structure: BlockStructure, U: np.ndarray, V: np.ndarray):
    """Candidate vector pairs (u, v) (C-space, R-space) for :func:`structured_unitary` from
    the leading singular vectors of a D-scaled matrix A = D_L M D_R⁻¹ (U, V: (nw, ·, r)).

    With σ̄ simple at the optimal scaling, u₁, v₁ align blockwise (|u_i| = |v_i|) and
    Q(u₁, v₁) attains ρ(MQ) = σ̄.  With σ̄ double (common at the optimum, Packard & Doyle
    1993 sec. 9) the right vectors are u = U₂α, v = V₂α for an α ∈ C² with
    αᴴ(U₂,iᴴU₂,i − V₂,iᴴV₂,i)α = 0 on every block i; writing ααᴴ = (I + n·σ)/2 (Bloch
    vector n, Pauli matrices σ) these are planes h0_i + h_i·n = 0 cut with the unit sphere,
    solved in closed form (exact for ≤ 3 full blocks, least squares beyond;
    :func:`double_sigma_candidate`).  Any α gives a valid Q; the certified value is ρ(MQ)
    whichever way α was found.
    """
    pairs = [(U[:, :, 0], V[:, :, 0])]
    if _has_double_candidate(structure, U, V):
        pairs.append(double_sigma_candidate(structure, U, V))
    return pairs


def _has_double_candidate(structure, U, V) -> bool:
    return U.shape[2] >= 2 and V.shape[2] >= 2 and len(structure) >= 2


def gram_eigh(A: np.ndarray):
    """(λ, W) ascending, as ``np.linalg.eigh``, of the smaller Gram matrix of each matrix of
    the batch A: ``A Aᴴ`` where A has no more rows than columns, else ``Aᴴ A``."""
    AH = np.conj(np.swapaxes(A, 1, 2))
    return np.linalg.eigh(A @ AH if A.shape[1] <= A.shape[2] else AH @ A)


def leading_singular(A: np.ndarray, count: int = 2, eigen=None):
    """(σ, U, V): all singular values (descending, (nw, min(n, m))) of the batch A and the
    ``count`` leading singular vector pairs (U (nw, n, count), V (nw, m, count)), from the
    Hermitian eigendecomposition of the smaller Gram matrix (:func:`gram_eigh`, or ``eigen``
    where the caller has it already; A Aᴴ = U Σ² Uᴴ or Aᴴ A), half the cost of an SVD; the
    other side follows as V = Aᴴ U Σ⁻¹ (or U = A V Σ⁻¹).  σ̄ = √λ_max carries a relative
    rounding error of order ε, as the SVD's does; a pair with σ_k = 0 gets a zero vector on
    the far side (any structured Q built from it is still valid)."""
    AH = np.conj(np.swapaxes(A, 1, 2))
    left = A.shape[1] <= A.shape[2]
    lam, W = gram_eigh(A) if eigen is None else eigen
    lam, W = lam[:, ::-1], W[:, :, ::-1]
    sigma = np.sqrt(np.maximum(lam, 0.0))
    near = W[:, :, :count]
    top = sigma[:, :count]
    inv = np.divide(1.0, top, out=np.zeros_like(top), where=top > 1e-300)
    far = real_scaled(AH @ near if left else A @ near, inv[:, None, :])
    return (sigma, near, far) if left else (sigma, far, near)


# The double-σ̄ (Bloch) candidate is formed only where the best bound so far is more than
# this (relative) below σ̄: it could not raise the bound by more.
SECOND_CANDIDATE_RTOL = 1e-12
# Where σ₂ ≥ σ̄·(1 − this) the double-σ̄ candidate is tried first (the leading pair alone is an
# arbitrary vector of a near-double singular subspace there, and seldom aligned).
DOUBLE_SIGMA_RTOL = 1e-4


def staged_candidates(structure: BlockStructure, U: np.ndarray, V: np.ndarray, sigma: np.ndarray, score,
                      double_rtol=None):
    """Run ``score(rows, u, v) -> bound`` (nw,) on the candidates of
    :func:`singular_subspace_candidates` (``sigma`` the singular values, descending): on rows
    with σ₂ ≥ σ̄·(1 − DOUBLE_SIGMA_RTOL) the double-σ̄ candidate first, then the leading pair
    where the bound so far is below ``σ̄·(1 − SECOND_CANDIDATE_RTOL)``; on the other rows the
    leading pair, then the double-σ̄ one where the bound is below that and, with
    ``double_rtol``, σ₂ ≥ σ̄·(1 − double_rtol) (a screen for callers that only need a
    candidate reaching σ̄).  Returns the best bound per row."""
    nw = U.shape[0]
    best = np.full(nw, -1.0)
    has_double = _has_double_candidate(structure, U, V) and sigma.shape[1] > 1

    def double(rows):
        if rows.size:
            u, v = double_sigma_candidate(structure, take_rows(U, rows), take_rows(V, rows))
            best[rows] = np.maximum(best[rows], score(rows, u, v))

    def short(rows):
        return rows[best[rows] < sigma[rows, 0] * (1.0 - SECOND_CANDIDATE_RTOL)]

    near = sigma[:, 1] >= sigma[:, 0] * (1.0 - DOUBLE_SIGMA_RTOL) if has_double else np.zeros(nw, dtype=bool)
    double(np.flatnonzero(near))
    rows = np.flatnonzero(~near)
    rows = np.concatenate([short(np.flatnonzero(near)), rows])
    if rows.size:
        best[rows] = np.maximum(best[rows], score(rows, U[rows, :, 0], V[rows, :, 0]))
    if has_double:
        rows = short(np.flatnonzero(~near))
        if double_rtol is not None:
            rows = rows[sigma[rows, 1] >= sigma[rows, 0] * (1.0 - double_rtol)]
        double(rows)
    return best


def take_rows(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """a[rows] for an index array ``rows``, without a gathered copy (a itself) where rows is
    0, 1, …, len(a) − 1 (every row in order, the usual case)."""
    if rows.size == a.shape[0] and (rows.size < 2 or (rows[1:] > rows[:-1]).all()):
        return a
    return a[rows]


def _normalized(v: np.ndarray) -> np.ndarray:
    """Rows of v scaled to unit norm (zero rows stay zero: only used inside iterations)."""
    return real_scaled(v, 1.0 / np.maximum(np.sqrt(last_axis_sum(v.real ** 2 + v.imag ** 2)), _TINY)[:, None])


def _aligned(structure: BlockStructure, b: np.ndarray, w: np.ndarray):
    """(Q b, Qᴴ w) for Q = structured_unitary(b, w), all blocks at once without forming Q.

    Full block: Q_i = ŵ b̂ᴴ, so a_i = ŵ |b_i| and η_i = b̂ |w_i| (a zero vector's direction
    is e₁); repeated block: a_i = q_i b_i, η_i = q̄_i w_i.
    """
    st = structure
    nb_ = block_norms(st, b, "in")
    nw_ = block_norms(st, w, "out")
    ratio_a = np.divide(nb_, nw_, out=np.zeros_like(nb_), where=nw_ > _TINY)
    ratio_e = np.divide(nw_, nb_, out=np.zeros_like(nb_), where=nb_ > _TINY)
    a = real_scaled(w, ratio_a[:, st.out_block])
    eta = real_scaled(b, ratio_e[:, st.in_block])
    if not np.all(st.full):
        q = _repeated_phases(st, b, w)
        a = np.where(st.full[st.out_block], a, b[:, st.out_to_in] * q[:, st.out_block])
        eta = np.where(st.full[st.in_block], eta, w[:, st.in_to_out] * np.conj(q)[:, st.in_block])
    lost_w, lost_b = (nw_ <= _TINY) & st.full, (nb_ <= _TINY) & st.full
    if np.any(lost_w):
        a[:, st.out_starts] += np.where(lost_w, nb_, 0.0)
    if np.any(lost_b):
        eta[:, st.in_starts] += np.where(lost_b, nw_, 0.0)
    return a, eta


def _matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    return (A @ x[:, :, None])[:, :, 0]


def rayleigh_eigenpair(M: np.ndarray, Q: np.ndarray, x: np.ndarray):
    """(λ, residual) for the approximate eigenvector x of M Q (rows of unit norm):
    λ = xᴴ M Q x and ‖M Q x − λ x‖."""
    y = _matvec(M, _matvec(Q, x))
    lam = last_axis_sum(np.conj(x) * y)
    r = y - lam[:, None] * x
    return lam, np.sqrt(last_axis_sum(r.real ** 2 + r.imag ** 2))


# An eigenvector estimate x of MQ whose residual ‖MQx − λx‖ is at most EIGEN_RTOL·|λ| gives
# the eigenvalue λ = xᴴMQx to rounding, provided |λ| ≥ EIGEN_FLOOR·‖M‖_F: below that the
# rounding of MQx is no longer small against |λ|, and a relative residual cannot tell a tiny
# eigenvalue from an exact 0 (a nilpotent M), which only a dense eigensolver shows.
EIGEN_RTOL = 1e-13
EIGEN_FLOOR = 1e-6


def frobenius_norms(M: np.ndarray) -> np.ndarray:
    """‖M‖_F of each matrix of the batch, in one pass (each row's own sum: the same value
    whichever batch the row is in)."""
    flat = np.ascontiguousarray(M).reshape(M.shape[0], -1).view(float)
    return np.sqrt(np.einsum("ki,ki->k", flat, flat))


def accurate_rayleigh(M: np.ndarray, Q: np.ndarray, x: np.ndarray, *, return_residual=False, frobenius=None):
    """(λ, accurate): the Rayleigh quotient of the eigenvector estimate x (unit rows) of MQ,
    and where it is an eigenvalue to rounding (residual test above); with
    ``return_residual`` also the residual ‖MQx − λx‖.  ``frobenius``: the
    :func:`frobenius_norms` of M where the caller has them."""
    lam, res = rayleigh_eigenpair(M, Q, x)
    mag = np.abs(lam)
    scale = frobenius_norms(M) if frobenius is None else frobenius
    ok = (res <= EIGEN_RTOL * mag) & (mag >= EIGEN_FLOOR * scale)
    return (lam, ok, res) if return_residual else (lam, ok)


# Rayleigh-quotient-iteration steps tried on an eigenvector estimate that is not yet accurate,
# before the dense eigensolver, and the relative shift that keeps (MQ − λI) invertible.
_REFINE_STEPS = 2
_REFINE_SHIFT = 1e-10


def _rayleigh_step(MQ, x, lam):
    """x after one Rayleigh quotient iteration step ``x ← (MQ − λ̃I)⁻¹x`` with
    λ̃ = λ(1 + _REFINE_SHIFT) (cubic convergence to the eigenpair nearest λ; Parlett, *The
    Symmetric Eigenvalue Problem*, sec. 4.6; used here for non-Hermitian MQ, where it
    converges quadratically); None if a shifted matrix is exactly singular; rows whose solve
    overflows keep their vector."""
    shifted = MQ.copy()
    diagonal = np.arange(MQ.shape[1])
    shifted[:, diagonal, diagonal] -= (lam * (1.0 + _REFINE_SHIFT))[:, None]
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            y = np.linalg.solve(shifted, x[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return None
    big = last_axis_max(np.abs(y))
    usable = np.isfinite(big) & (big > 0)          # scaled first: |y| reaches 1e300 near λ
    if usable.all():
        return _normalized(real_scaled(y, 1.0 / big[:, None]))
    y = np.where(usable[:, None], y, x) / np.where(usable, big, 1.0)[:, None]
    return np.where(usable[:, None], _normalized(y), x)


def eigen_score(M: np.ndarray, Q: np.ndarray, x: np.ndarray, *, screen_rtol=None, return_vectors=False,
                frobenius=None):
    """(ρ-value, λ) per row, as :func:`spectral_lower_bound`: |λ| of an eigenvalue of MQ, the
    Rayleigh quotient of x where that is accurate (:func:`accurate_rayleigh`); where it is not,
    of x refined by up to ``_REFINE_STEPS`` Rayleigh quotient iteration steps
    (:func:`_rayleigh_step`; a row leaves as soon as it is accurate) if that makes it accurate
    without lowering |λ| (by more than 1e-9), else the largest |λ| from a dense eigensolver
    (only on those rows).  With ``screen_rtol``, rows whose Rayleigh residual exceeds
    ``screen_rtol·|λ|`` (x far from an eigenvector: the vectors that built Q are not
    aligned) skip all that and get value 0, λ = 0.  ``return_vectors``: also return the
    eigenvector estimates (refined where they were refined).  ``frobenius``: the
    :func:`frobenius_norms` of M where the caller has them."""
    frobenius = frobenius_norms(M) if frobenius is None else frobenius
    lam, ok, res = accurate_rayleigh(M, Q, x, return_residual=True, frobenius=frobenius)
    val = np.abs(lam)
    x = x.copy()
    rest = ~ok
    if screen_rtol is not None:
        far = rest & (res > screen_rtol * val)
        val[far], lam[far] = 0.0, 0.0
        rest &= ~far
    tried = np.flatnonzero(rest & (val > 0))
    if tried.size:
        Mt, Qt, frob_t = take_rows(M, tried), take_rows(Q, tried), frobenius[tried]
        MQ, vectors, shift = Mt @ Qt, x[tried], lam[tried]
        pending = np.arange(tried.size)           # positions in ``tried`` not yet accurate
        for _ in range(_REFINE_STEPS):
            refined = _rayleigh_step(take_rows(MQ, pending), take_rows(vectors, pending), take_rows(shift, pending))
            if refined is None:
                break
            rows = tried[pending]
            lam_r, good = accurate_rayleigh(take_rows(Mt, pending), take_rows(Qt, pending), refined,
                                            frobenius=frob_t[pending])
            good &= np.abs(lam_r) >= val[rows] * (1.0 - 1e-9)
            k = rows[good]
            lam[k], val[k], x[k] = lam_r[good], np.abs(lam_r[good]), refined[good]
            rest[k] = False
            vectors[pending], shift[pending] = refined, lam_r
            pending = pending[~good]
            if pending.size == 0:
                break
    rest = np.flatnonzero(rest)
    if rest.size:
        val[rest], lam[rest] = spectral_lower_bound(M[rest], Q[rest])
    return (val, lam, x) if return_vectors else (val, lam)


def complex_power_iteration(structure: BlockStructure, M: np.ndarray, b0: np.ndarray, w0: np.ndarray,
                            *, iterations: int = 60, check_every: int = 4, target=None,
                            gap_rtol: float = 1e-9, stall_checks: int = 6, stall_rtol: float = 1e-10):
    """Packard–Doyle power iteration for the complex μ lower bound, batched over frequencies
    and blocks (one array operation per step for the whole batch; converged rows drop out).

    After the first iteration (a start at the optimal upper-bound vectors is often already
    converged) and then every ``check_every`` iterations the iterates give a structured
    unitary Q (never formed in the loop) and the eigenvalue estimate ``λ = bᴴ M Q b`` with
    residual ``r = ‖M Q b − λ b‖``; ``|λ| − r`` scores the iterate and the best is kept.  A row
    stops after ``iterations`` iterations, when its score reaches ``target·(1 − gap_rtol)``
    (the upper bound, if given), or when ``stall_checks`` consecutive checks improve it by
    less than ``stall_rtol`` (relative).  The score only steers the search: the bound is
    certified afterwards from Q and b (:func:`robustfdi.robust.mu_bounds.mussv`).

    Returns ``(bound, Q, lam, b, w)``: for the best-scored Q, ``bound = |lam|`` with ``lam``
    an eigenvalue of MQ (:func:`eigen_score`), and the vectors b (an approximate eigenvector
    of M Q, unit norm) and w that gave it (also a warm start for a later call).
    """
    nw = M.shape[0]
    Mh = np.conj(np.swapaxes(M, 1, 2))
    b, w = b0.astype(complex).copy(), w0.astype(complex).copy()
    best = np.full(nw, -1.0)
    best_lam = np.zeros(nw, dtype=complex)
    best_b, best_w = _normalized(b), _normalized(w)
    stalled = np.zeros(nw, dtype=int)
    goal = np.full(nw, np.inf) if target is None else np.asarray(target) * (1.0 - gap_rtol)
    act = np.arange(nw)
    Ma, Mha, ba, wa = M, Mh, b, w
    for it in range(iterations):
        if act.size == 0:
            break
        a, _ = _aligned(structure, ba, wa)
        ba = _normalized(_matvec(Ma, a))
        _, eta = _aligned(structure, ba, wa)
        wa = _normalized(_matvec(Mha, eta))
        if it == 0 or it % check_every == check_every - 1 or it == iterations - 1:
            a, _ = _aligned(structure, ba, wa)
            y = _matvec(Ma, a)
            lam = last_axis_sum(np.conj(ba) * y)
            r = y - lam[:, None] * ba
            val = np.abs(lam) - np.sqrt(last_axis_sum(r.real ** 2 + r.imag ** 2))
            gain = val > best[act] * (1.0 + stall_rtol)
            better = val > best[act]
            k = act[better]
            best[k], best_lam[k], best_b[k], best_w[k] = val[better], lam[better], ba[better], wa[better]
            stalled[act] = np.where(gain, 0, stalled[act] + 1)
            keep = (best[act] < goal[act]) & (stalled[act] < stall_checks)
            if not np.all(keep):
                b[act], w[act] = ba, wa
                act = act[keep]
                Ma, Mha, ba, wa = M[act], Mh[act], b[act], w[act]
    Q = structured_unitary(structure, best_b, best_w)
    best, best_lam = eigen_score(M, Q, best_b)
    return best, Q, best_lam, best_b, best_w
