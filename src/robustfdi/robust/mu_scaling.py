"""Parameterizations of the μ upper bound's scalings: the block-diagonal D that commutes
with Δ (:class:`DScaling`) and the real-block multipliers G̃ of the mixed bound
(:class:`GScaling`), and the Perron starting scaling (:func:`perron_start`).

A structure whose every block is full or a 1×1 scalar ("scalar-scaled") has diagonal
scalings ``D_L = diag(d[in_block])``, ``D_R = diag(d[out_block])``: the scaled matrix is
then an elementwise product and the gradients need only diagonals, which the batched
kernels of :mod:`robustfdi.robust.mu_upper` and :mod:`robustfdi.robust.mu_upper_mixed`
use (no block assembly, no inverses; Packard & Doyle 1993, sec. 9, for the D-scaling).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from robustfdi.robust.mu_structure import REAL_SCALAR, BlockStructure, last_axis_sum, real_scaled

__all__ = ["DScaling", "d_scaling", "GScaling", "perron_start", "osborne_start", "diagonally_scaled"]


@dataclass
class DScaling:
    """Parameterization of the block-diagonal scalings commuting with Δ.

    ``x`` (nw, P): per full block one log-scale; per repeated N-block N log-diagonal
    entries then the N(N−1)/2 complex strictly-lower entries (real, imaginary parts).
    ``scalar``: every block is full or 1×1, so ``x`` holds one log-scale per block.
    """

    structure: BlockStructure

    def __post_init__(self):
        self.offsets = []
        p = 0
        for blk in self.structure.blocks:
            n = blk.n_in if blk.repeated else 1
            self.offsets.append((p, n))
            p += n * n
        self.size = p
        self.scalar = self.structure.diagonal_scalings
        self._lower = {n: np.tril_indices(n, -1) for n in {n for _, n in self.offsets}}

    def diagonals(self, x: np.ndarray):
        """(d_L, d_R): the diagonals of D_L (nw, ΣC) and D_R (nw, ΣR) of a scalar-scaled x."""
        d = np.exp(x)
        return d[:, self.structure.in_block], d[:, self.structure.out_block]

    def scaled(self, M: np.ndarray, x: np.ndarray) -> np.ndarray:
        """D_L M D_R⁻¹ for each row of x."""
        if self.scalar:
            return diagonally_scaled(M, *self.diagonals(x))
        parts = self.blocks_of(x)
        st = self.structure
        return st.assemble(parts, "left") @ M @ st.assemble(self.inverse_blocks(parts), "right")

    def block_sums(self, left_diag: np.ndarray, right_diag: np.ndarray) -> np.ndarray:
        """Gradient of a scalar-scaled x from the diagonals of Pl (nw, ΣC) and Pr (nw, ΣR):
        per block ``Σ_rows Pl_rr − Σ_cols Pr_cc`` (see :meth:`gradient`)."""
        st = self.structure
        return st.block_sums(left_diag, "in") - st.block_sums(right_diag, "out")

    def blocks_of(self, x: np.ndarray) -> list:
        """Per block: (nw,) positive scalars (full) or (nw, N, N) lower-triangular L."""
        parts = []
        for blk, (p, n) in zip(self.structure.blocks, self.offsets):
            if not blk.repeated:
                parts.append(np.exp(x[:, p]))
                continue
            L = np.zeros((x.shape[0], n, n), dtype=complex)
            diag = np.arange(n)
            L[:, diag, diag] = np.exp(x[:, p:p + n])
            lo_r, lo_c = self._lower[n]
            m = lo_r.size
            L[:, lo_r, lo_c] = x[:, p + n:p + n + m] + 1j * x[:, p + n + m:p + n + 2 * m]
            parts.append(L)
        return parts

    def inverse_blocks(self, parts: list) -> list:
        return [1.0 / p if p.ndim == 1 else np.linalg.inv(p) for p in parts]

    def gradient(self, parts: list, inv_parts: list, Pl: np.ndarray, Pr: np.ndarray) -> np.ndarray:
        """Gradient of ``Re tr(dD_L D_L⁻¹ Pl) − Re tr(dD_R D_R⁻¹ Pr)`` with respect to x."""
        nw = Pl.shape[0]
        g = np.empty((nw, self.size))
        for blk, (p, n), part, inv in zip(self.structure.blocks, self.offsets, parts, inv_parts):
            W = Pl[:, blk.rows, blk.rows]
            Wr = Pr[:, blk.cols, blk.cols]
            if not blk.repeated:
                g[:, p] = np.real(np.trace(W, axis1=1, axis2=2) - np.trace(Wr, axis1=1, axis2=2))
                continue
            X = inv @ (W - Wr)                 # df = Re tr(dL X)
            diag = np.arange(n)
            g[:, p:p + n] = np.real(part[:, diag, diag] * X[:, diag, diag])
            lo_r, lo_c = self._lower[n]
            m = lo_r.size
            g[:, p + n:p + n + m] = np.real(X[:, lo_c, lo_r])
            g[:, p + n + m:p + n + 2 * m] = -np.imag(X[:, lo_c, lo_r])
        return g

    def hermitian_blocks(self, x: np.ndarray, normalize: bool = True) -> list:
        """Per block: positive scalars or Hermitian positive (L^H L)^½; last block scaled to 1."""
        out = []
        for part in self.blocks_of(x):
            if part.ndim == 1:
                out.append(part.copy())
                continue
            evals, evecs = np.linalg.eigh(np.conj(np.swapaxes(part, 1, 2)) @ part)
            root = (evecs * np.sqrt(np.maximum(evals, 0.0))[:, None, :]) @ np.conj(np.swapaxes(evecs, 1, 2))
            out.append(root)
        if normalize:
            last = out[-1]
            n = 1 if last.ndim == 1 else last.shape[1]
            scale = last if last.ndim == 1 else np.real(np.linalg.det(last)) ** (1.0 / n)
            out = [o / (scale if o.ndim == 1 else scale[:, None, None]) for o in out]
        return out

    def from_scalars(self, d: np.ndarray) -> np.ndarray:
        """x for per-block positive scalars d (nw, b): repeated blocks start at d_i I."""
        x = np.zeros((d.shape[0], self.size))
        for blk, (p, n), col in zip(self.structure.blocks, self.offsets, d.T):
            if blk.repeated:
                x[:, p:p + n] = np.log(col)[:, None]
            else:
                x[:, p] = np.log(col)
        return x


@lru_cache(maxsize=64)
def d_scaling(structure: BlockStructure) -> DScaling:
    """``DScaling(structure)``, one per structure instance (its offsets cost ~30 µs a call,
    several calls per ``mussv``; neither is modified after construction)."""
    return DScaling(structure)


def diagonally_scaled(M: np.ndarray, d_left: np.ndarray, d_right: np.ndarray) -> np.ndarray:
    """diag(d_left) M diag(d_right)⁻¹ per row, elementwise (d_left (nw, ΣC), d_right (nw, ΣR)):
    numpy's ``d_left[:, :, None] * M / d_right[:, None, :]`` to the bit, on M's real view
    (:func:`robustfdi.robust.mu_structure.real_scaled`)."""
    scaled = real_scaled(M, d_left[:, :, None])
    scaled.view(float)[...] *= np.repeat(1.0 / d_right, 2, axis=1)[:, None, :]
    return scaled


def perron_start(structure: BlockStructure, M: np.ndarray, *, regularization: float = 1e-6) -> np.ndarray:
    """Per-block Perron scalings d (nw, b) from the block-norm matrix of M (Safonov 1982).

    With ``N_ij = ‖M_ij‖₂`` and ``x``, ``y`` its right and left Perron vectors,
    ``d_i = sqrt(y_i / x_i)`` makes the two Perron vectors of ``D N D⁻¹`` equal, so
    ``σ̄(D N D⁻¹) = ρ(N)``.  ``regularization`` (relative to the largest block norm) is
    added to every entry so the norm matrix is positive (irreducible) and its Perron
    vectors are unique.
    """
    N = structure.block_norm_matrix(M)
    b = N.shape[1]
    if b == 1:
        return np.ones((M.shape[0], 1))
    scale = np.max(N, axis=(1, 2), keepdims=True)
    scale = np.where(scale > 0, scale, 1.0)
    N = N / scale + regularization

    def perron(A):
        vals, vecs = np.linalg.eig(A)
        k = np.argmax(vals.real, axis=1)
        v = np.abs(np.take_along_axis(vecs, k[:, None, None], axis=2)[:, :, 0])
        return np.maximum(v, 1e-300)

    right, left = perron(N), perron(np.swapaxes(N, 1, 2))
    d = np.sqrt(left / right)
    return d / d[:, -1:]


@dataclass
class GScaling:
    """Parameterization of G̃ (ΣR×ΣC): a Hermitian N×N block per real block at (cols, rows).

    Per real N-block: N real diagonal entries, then the N(N−1)/2 complex strictly-lower
    entries (real parts, imaginary parts); the upper triangle is their conjugate.
    ``scalar``: every real block is 1×1 (G̃ then has one real entry per real block, at
    ``(scalar_cols, scalar_rows)``).
    """

    structure: BlockStructure

    def __post_init__(self):
        self.offsets = []
        p = 0
        for blk in self.structure.blocks:
            if blk.kind == REAL_SCALAR:
                self.offsets.append((blk, p, blk.n_in))
                p += blk.n_in ** 2
        self.size = p
        self.scalar = all(n == 1 for _, _, n in self.offsets)
        self.scalar_rows = np.array([blk.rows.start for blk, _, _ in self.offsets], dtype=int)
        self.scalar_cols = np.array([blk.cols.start for blk, _, _ in self.offsets], dtype=int)
        self._lower = {n: np.tril_indices(n, -1) for _, _, n in self.offsets}

    def matrix(self, g: np.ndarray) -> np.ndarray:
        st = self.structure
        G = np.zeros((g.shape[0], st.n_out, st.n_in), dtype=complex)
        if self.scalar:
            G[:, self.scalar_cols, self.scalar_rows] = g
            return G
        for blk, p, n in self.offsets:
            G[:, blk.cols, blk.rows] = self.block(g[:, p:p + n * n], n)
        return G

    def block(self, g: np.ndarray, n: int) -> np.ndarray:
        out = np.zeros((g.shape[0], n, n), dtype=complex)
        diag = np.arange(n)
        out[:, diag, diag] = g[:, :n]
        lo_r, lo_c = self._lower.get(n) or np.tril_indices(n, -1)
        m = lo_r.size
        low = g[:, n:n + m] + 1j * g[:, n + m:n + 2 * m]
        out[:, lo_r, lo_c] = low
        out[:, lo_c, lo_r] = np.conj(low)
        return out

    def gradient(self, T: np.ndarray) -> np.ndarray:
        """Gradient of ``2 Re tr(T dG̃)`` with respect to g, T of shape (nw, ΣC, ΣR)."""
        if self.scalar:
            return 2.0 * np.real(T[:, self.scalar_rows, self.scalar_cols])
        out = np.empty((T.shape[0], self.size))
        for blk, p, n in self.offsets:
            Ti = T[:, blk.rows, blk.cols]
            diag = np.arange(n)
            out[:, p:p + n] = 2.0 * np.real(Ti[:, diag, diag])
            lo_r, lo_c = self._lower[n]
            m = lo_r.size
            out[:, p + n:p + n + m] = 2.0 * np.real(Ti[:, lo_c, lo_r] + Ti[:, lo_r, lo_c])
            out[:, p + n + m:p + n + 2 * m] = 2.0 * np.imag(Ti[:, lo_r, lo_c] - Ti[:, lo_c, lo_r])
        return out


def osborne_start(structure: BlockStructure, M: np.ndarray, *, sweeps: int = 12) -> np.ndarray:
    """Log-scalings x (nw, b) of the block Osborne balancing: ``Σ_ij (d_i/d_j)² ‖M_ij‖_F²``
    (the squared Frobenius norm of D M D⁻¹, an upper bound of σ̄² within a factor of the
    rank) minimized by exact coordinate steps ``d_i⁴ = Σ_j d_j² ‖M_ji‖² / Σ_j ‖M_ij‖² / d_j²``
    (Osborne 1960; the block form is the start of MATLAB's ``mussv``), ``sweeps`` sweeps
    over the blocks (fewer once a sweep changes nothing), all frequencies at once by
    elementwise operations.  A block without coupling keeps its scaling; the last block is
    fixed at 1.
    """
    st = structure
    power = M.real ** 2 + M.imag ** 2
    # rows of a block summed first, then its columns (as two reduceats along axes 1 and 2)
    power = st.block_sums(st.block_sums(np.swapaxes(power, 1, 2), "in").swapaxes(1, 2), "out")
    b = power.shape[1]
    power = power * (1.0 - np.eye(b))
    into = [np.ascontiguousarray(power[:, i, :]) for i in range(b - 1)]
    out_of = [np.ascontiguousarray(power[:, :, i]) for i in range(b - 1)]
    logd = np.zeros((M.shape[0], b))
    d2 = np.ones((M.shape[0], b))          # (d_j/d_last)², kept up to date column by column
    tiny = 1e-300
    for _ in range(sweeps):
        previous = logd.copy()
        for i in range(b - 1):
            rows = last_axis_sum(into[i] / d2)
            cols = last_axis_sum(out_of[i] * d2)
            ok = (rows > tiny) & (cols > tiny)
            if ok.all():                      # every block coupled (the usual case)
                logd[:, i] = 0.25 * (np.log(cols) - np.log(rows))
            else:
                logd[:, i] = np.where(ok, 0.25 * (np.log(np.maximum(cols, tiny)) - np.log(np.maximum(rows, tiny))),
                                      logd[:, i])
            d2[:, i] = np.exp(2.0 * logd[:, i])      # the last block's log-scaling stays 0
        if np.array_equal(logd, previous):
            break                       # a fixed point: the sweeps left would repeat it
    return np.clip(logd - logd[:, -1:], -60.0, 60.0)
