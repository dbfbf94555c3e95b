"""Certificates of the μ lower bound: a structured Δ with ``det(I − MΔ) = 0`` and
``σ̄(Δ) = 1/lower``, checked frequency by frequency, all frequencies at once.

A candidate direction (e.g. the structured Q of the power iteration or of the optimal
singular vectors) is normalized to σ̄ = 1 *as measured*, rescaled exactly onto the
singularity by an eigenvalue of MΔ₀, and checked (:func:`certified_lower`); where the check
fails, the structured identity rotation is certified instead (Packard & Doyle 1993, sec. 9:
any structured Q with σ̄(Q) ≤ 1 and an eigenvalue λ of MQ gives μ ≥ |λ|).
"""

from __future__ import annotations

import numpy as np

from robustfdi.robust.mu_lower import accurate_rayleigh, take_rows as _rows
from robustfdi.robust.mu_structure import last_axis_sum, real_scaled, row_norms

__all__ = ["sigma_max", "structured_norm", "delta_defects", "certified_lower"]


def sigma_max(A: np.ndarray) -> np.ndarray:
    """σ̄ of each matrix of the batch A (SVD)."""
    return np.linalg.svd(A, compute_uv=False)[:, 0]


def _sigma_max_2x2(A: np.ndarray) -> np.ndarray:
    """σ̄ of 2×2 matrices in closed form: σ̄² = (‖A‖_F² + sqrt(‖A‖_F⁴ − 4|det A|²))/2, the
    larger root of σ⁴ − ‖A‖_F² σ² + |det A|² = 0 (the discriminant written as
    (|a|²+|b|²−|c|²−|d|²)² + 4|a c̄ + b d̄|², a sum of squares, so it never cancels below 0)."""
    big = np.maximum(np.maximum(np.abs(A[:, 0, 0]), np.abs(A[:, 0, 1])),
                     np.maximum(np.abs(A[:, 1, 0]), np.abs(A[:, 1, 1])))       # max|A_ij| without a reduction
    unit = np.where(big > 0, big, 1.0)
    A = real_scaled(A, 1.0 / unit[:, None, None])     # squares of entries near 1e200 would overflow
    a, b, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    sq = lambda z: z.real ** 2 + z.imag ** 2  # noqa: E731
    frob = sq(a) + sq(b) + sq(c) + sq(d)
    disc = (sq(a) + sq(b) - sq(c) - sq(d)) ** 2 + 4.0 * sq(a * np.conj(c) + b * np.conj(d))
    return unit * np.sqrt(0.5 * (frob + np.sqrt(disc)))


def structured_norm(st, Delta: np.ndarray) -> np.ndarray:
    """σ̄ of the block-diagonal Δ (nw, ΣR, ΣC) as the largest σ̄ of its blocks: the Frobenius
    norm of a block with one row or column, else its largest singular value (the part off
    the blocks is measured by ``structure_defect``)."""
    out = np.zeros(Delta.shape[0])
    for blk in st.blocks:
        sub = Delta[:, blk.cols, blk.rows]
        if blk.n_out == blk.n_in == 1:          # |δ|, without a reduction's setup
            norm = np.sqrt(sub.real ** 2 + sub.imag ** 2)[:, 0, 0]
        elif min(blk.n_out, blk.n_in) == 1:
            norm = np.sqrt(np.sum(sub.real ** 2 + sub.imag ** 2, axis=(1, 2)))
        elif blk.n_out == blk.n_in == 2:
            norm = _sigma_max_2x2(sub)
        else:
            norm = sigma_max(sub)
        out = np.maximum(out, norm)
    return out


def delta_defects(st, M, Delta, lower, vectors=None, delta_norm=None):
    """Per row, the three certificate defects of Δ (relative; 0 where lower = 0):
    deviation from the block structure · lower, σ_min(I − MΔ) / max(1, σ̄(MΔ)) and
    |σ̄(Δ) · lower − 1|.  With ``vectors`` x (a null vector estimate of I − MΔ per row) the
    second is bounded from above by ‖(I − MΔ)x‖ / max(‖x‖, ‖MΔx‖) (σ_min(I − MΔ) ≤
    ‖(I − MΔ)x‖/‖x‖ and σ̄(MΔ) ≥ ‖MΔx‖/‖x‖), without a singular value decomposition.
    ``delta_norm``: :func:`structured_norm` of each Δ where the caller has it already."""
    nw = M.shape[0]
    out = np.zeros((3, nw))
    pos = np.flatnonzero(lower > 0)
    if pos.size == 0:
        return out
    Delta_pos, M_pos = _rows(Delta, pos), _rows(M, pos)
    out[0, pos] = st.structure_defect(Delta_pos) * lower[pos]
    if vectors is None:
        MD = M_pos @ Delta_pos
        smin = np.linalg.svd(np.eye(M.shape[1]) - MD, compute_uv=False)[:, -1]
        out[1, pos] = smin / np.maximum(1.0, sigma_max(MD))
    else:
        x = _rows(vectors, pos)
        y = (M_pos @ (Delta_pos @ x[:, :, None]))[:, :, 0]
        norm = lambda v: np.sqrt(last_axis_sum(v.real ** 2 + v.imag ** 2))  # noqa: E731
        out[1, pos] = norm(x - y) / np.maximum(norm(x), norm(y))
    norm = structured_norm(st, Delta_pos) if delta_norm is None else delta_norm[pos]
    out[2, pos] = np.abs(norm * lower[pos] - 1.0)
    return out


def _eigenpair(st, M, D0, vectors, real_rtol):
    """(λ, x) per row: the eigenvalue of M D0 that rescales D0 onto the singularity, with its
    eigenvector.  From the estimate ``vectors`` (Rayleigh quotient) where that is accurate,
    else the eigenvalue of largest modulus (real ones only when the structure has real
    blocks, |Im λ| ≤ real_rtol·|λ|, then λ := Re λ); λ = 0 where there is none."""
    nw = M.shape[0]
    lam, x = np.zeros(nw, dtype=complex), np.zeros((nw, M.shape[1]), dtype=complex)
    dense = np.ones(nw, dtype=bool)
    if vectors is not None:
        v = real_scaled(vectors, 1.0 / np.maximum(row_norms(vectors), 1e-300)[:, None])
        lam_r, good = accurate_rayleigh(M, D0, v)
        mag = np.abs(lam_r)
        if st.has_real:
            good &= np.abs(lam_r.imag) <= real_rtol * mag
            lam_r = lam_r.real.astype(complex)
        if np.all(good):
            return lam_r, v
        lam[good], x[good], dense = lam_r[good], v[good], ~good
    rows = np.flatnonzero(dense)
    if rows.size:
        vals, vecs = np.linalg.eig(M[rows] @ D0[rows])
        mag = np.abs(vals)
        if st.has_real:
            mag = np.where(np.abs(vals.imag) <= real_rtol * mag, mag, 0.0)
        k = np.argmax(mag, axis=1)
        pick = np.take_along_axis(vals, k[:, None], axis=1)[:, 0]
        lam[rows] = np.where(np.take_along_axis(mag, k[:, None], axis=1)[:, 0] > 0,
                             pick.real if st.has_real else pick, 0.0)
        x[rows] = np.take_along_axis(vecs, k[:, None, None], axis=2)[:, :, 0]
    return lam, x


def _certify(st, M, candidate, vectors=None, *, verify_rtol, real_rtol):
    """Self-certified lower bounds from candidate perturbation directions.

    Each nonzero candidate (structured, e.g. Q/λ of the power iteration) is normalized to
    Δ₀ with σ̄(Δ₀) = 1 *as measured*, and rescaled exactly onto the singularity: with λ an
    eigenvalue of MΔ₀ (:func:`_eigenpair`; from the approximate eigenvectors ``vectors``
    where given and accurate), Δ = Δ₀/λ makes I − MΔ singular and ``lower = 1/σ̄(Δ)``.
    Then Δ is checked (:func:`_delta_defects` ≤ verify_rtol, the singularity on the
    eigenvector).  Returns (lower, Delta, ok); rows that fail or have no candidate get
    lower = 0, Delta = 0, ok = False.
    """
    nw = M.shape[0]
    norm = structured_norm(st, candidate)
    rows = np.flatnonzero((norm > 0) & np.isfinite(norm))
    if rows.size:
        D0 = real_scaled(_rows(candidate, rows), 1.0 / _rows(norm, rows)[:, None, None])
        lam, xr = _eigenpair(st, _rows(M, rows), D0, None if vectors is None else _rows(vectors, rows), real_rtol)
        found = lam != 0
        if not np.all(found):
            rows, D0, lam, xr = rows[found], D0[found], lam[found], xr[found]
    if rows.size == nw:                       # every row has its Δ: no scattered copies
        Delta, x = D0 / lam[:, None, None], xr
        delta_norm = structured_norm(st, Delta)
        lower = 1.0 / delta_norm
    else:
        lower, Delta, delta_norm = np.zeros(nw), np.zeros_like(candidate), np.zeros(nw)
        x = np.zeros((nw, M.shape[1]), dtype=complex)
        if rows.size:
            Delta[rows] = D0 / lam[:, None, None]
            x[rows] = xr
            delta_norm[rows] = structured_norm(st, Delta[rows])
            lower[rows] = 1.0 / delta_norm[rows]
    ok = np.all(delta_defects(st, M, Delta, lower, x, delta_norm=delta_norm) <= verify_rtol, axis=0) & (lower > 0)
    lower[~ok], Delta[~ok] = 0.0, 0.0
    return lower, Delta, ok


def _structured_rotation(st) -> np.ndarray:
    """The structured Q with the identity (or [I 0]) on every block: ρ(MQ) ≤ μ always."""
    Q = np.zeros((st.n_out, st.n_in), dtype=complex)
    for blk in st.blocks:
        Q[blk.cols, blk.rows] = np.eye(blk.n_out, blk.n_in)
    return Q


def certified_lower(st, M, candidate, vectors=None, *, verify_rtol, real_rtol):
    """(lower, Delta, fallback): the candidates certified by :func:`_certify`; where one fails
    its check the structured identity rotation is certified instead, else lower = 0.
    ``fallback`` marks those rows (a failed candidate is never reported)."""
    lower, Delta, ok = _certify(st, M, candidate, vectors, verify_rtol=verify_rtol, real_rtol=real_rtol)
    failed = np.flatnonzero(~ok)
    failed = failed[np.any(candidate[failed] != 0, axis=(1, 2))]
    if failed.size:
        rotation = np.broadcast_to(_structured_rotation(st), (failed.size, st.n_out, st.n_in)).copy()
        lower[failed], Delta[failed], _ = _certify(st, M[failed], rotation, verify_rtol=verify_rtol,
                                                   real_rtol=real_rtol)
    fallback = np.zeros(M.shape[0], dtype=bool)
    fallback[failed] = True
    return lower, Delta, fallback
