"""Uncertainty block structures for the structured singular value (MATLAB ``mussv`` rows).

A structure is a list of rows, one per block of ``Δ = diag(Δ_1, …, Δ_b)``:

* ``[R, C]`` with ``C > 0``: a full complex block ``Δ_i`` of size R×C;
* ``[N, 0]``: a repeated complex scalar ``δ_i I_N``;
* ``[-N, 0]``: a repeated real scalar ``δ_i I_N``, ``δ_i`` real.

``Δ`` is ``ΣR × ΣC`` (a scalar block counts N for both R and C) and ``M`` is
``ΣC × ΣR``, so that ``MΔ`` is square and μ is defined through ``det(I − MΔ)``
(Packard & Doyle 1993; the paper's eq. 19).  Block ``i`` owns the rows
``rows(i)`` of ``M`` (its C index range, where ``M`` maps into ``Δ_i``'s input) and
the columns ``cols(i)`` (its R index range, where ``Δ_i``'s output enters ``M``).

Scalings commute with ``Δ``: a full block gets ``d_i I_{C_i}`` on the left of ``M``
and ``d_i I_{R_i}`` on the right; a repeated scalar block gets the same N×N matrix
on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from robustfdi.errors import InputError

__all__ = ["BlockStructure", "block_structure", "last_axis_sum", "last_axis_max", "row_norms", "real_scaled", "FULL",
           "COMPLEX_SCALAR", "REAL_SCALAR"]

FULL = "full"
COMPLEX_SCALAR = "complex scalar"
REAL_SCALAR = "real scalar"


@dataclass(frozen=True)
class Block:
    """One block: its kind, its size R×C, and its row (C) / column (R) ranges in ``M``."""

    kind: str
    n_out: int       # R: rows of Δ_i, columns of M it feeds
    n_in: int        # C: columns of Δ_i, rows of M that feed it
    rows: slice      # rows of M (C-space)
    cols: slice      # columns of M (R-space)

    @property
    def repeated(self) -> bool:
        return self.kind != FULL


class BlockStructure:
    """Parsed and validated ``mussv`` block structure.

    Raises :class:`InputError` naming the offending row when a row is not one of
    ``[R, C]`` (R, C ≥ 1), ``[N, 0]`` or ``[-N, 0]`` (N ≥ 1).
    """

    def __init__(self, blocks):
        rows = np.asarray(blocks)
        if rows.ndim == 1 and rows.size == 2:
            rows = rows.reshape(1, 2)
        if rows.ndim != 2 or rows.shape[1] != 2 or rows.shape[0] == 0:
            raise InputError(f"block structure must be a list of [R, C] rows, got shape {rows.shape}")
        if not np.all(np.isfinite(rows.astype(float))) or np.any(rows.astype(float) != np.round(rows.astype(float))):
            raise InputError(f"block structure entries must be integers, got {rows.tolist()}")
        rows = rows.astype(int)
        parsed, r0, c0 = [], 0, 0
        for i, (r, c) in enumerate(rows.tolist()):
            if c > 0 and r > 0:
                kind, n_out, n_in = FULL, r, c
            elif c == 0 and r > 0:
                kind, n_out, n_in = COMPLEX_SCALAR, r, r
            elif c == 0 and r < 0:
                kind, n_out, n_in = REAL_SCALAR, -r, -r
            else:
                raise InputError(
                    f"block row {i} = [{r}, {c}] is not [R, C] (R, C >= 1), [N, 0] or [-N, 0] (N >= 1)"
                )
            parsed.append(Block(kind, n_out, n_in, slice(c0, c0 + n_in), slice(r0, r0 + n_out)))
            r0 += n_out
            c0 += n_in
        self.blocks: tuple[Block, ...] = tuple(parsed)
        self.rows = rows
        self.n_in = c0     # Σ C: rows of M
        self.n_out = r0    # Σ R: columns of M
        self._index_arrays()

    def _index_arrays(self):
        """Index arrays that let the batched kernels treat all blocks in one array operation.

        ``in_block`` / ``out_block``: the block of each row / column of M; ``in_starts`` /
        ``out_starts``: where each block begins (for ``np.add.reduceat``); ``full``: per block,
        whether it is a full block; ``out_to_in`` / ``in_to_out``: on a repeated block the
        k-th column of M pairs with its k-th row (elsewhere 0, masked out by ``full``);
        ``off_full`` (ΣR×ΣC): the entries of Δ outside the full blocks; ``repeated_pairs``
        (ΣR×ΣC): the identity on the repeated blocks; ``in_members`` (ΣC×b) / ``out_members``
        (ΣR×b): 1 where a row / column belongs to a block (:meth:`block_sums`).
        """
        blocks = self.blocks
        self.in_block = np.concatenate([np.full(b.n_in, k) for k, b in enumerate(blocks)])
        self.out_block = np.concatenate([np.full(b.n_out, k) for k, b in enumerate(blocks)])
        self.in_starts = np.array([b.rows.start for b in blocks])
        self.out_starts = np.array([b.cols.start for b in blocks])
        self.in_members = (self.in_block[:, None] == np.arange(len(blocks))).astype(float)
        self.out_members = (self.out_block[:, None] == np.arange(len(blocks))).astype(float)
        self._sums_by_product = {side: bool(m.sum(axis=0).max() <= 2)
                                 for side, m in (("in", self.in_members), ("out", self.out_members))}
        self.full = np.array([b.kind == FULL for b in blocks])
        self.real = np.array([b.kind == REAL_SCALAR for b in blocks])
        self.out_to_in = np.zeros(self.n_out, dtype=int)
        self.in_to_out = np.zeros(self.n_in, dtype=int)
        inside_full = np.zeros((self.n_out, self.n_in), dtype=bool)
        self.repeated_pairs = np.zeros((self.n_out, self.n_in))
        for b in blocks:
            if b.repeated:
                self.out_to_in[b.cols] = np.arange(b.rows.start, b.rows.stop)
                self.in_to_out[b.rows] = np.arange(b.cols.start, b.cols.stop)
                self.repeated_pairs[b.cols, b.rows] = np.eye(b.n_in)
            else:
                inside_full[b.cols, b.rows] = True
        self.off_full = ~inside_full

    def __len__(self) -> int:
        return len(self.blocks)

    @property
    def diagonal_scalings(self) -> bool:
        """Every block is full or a 1×1 scalar: the D scalings are diagonal matrices."""
        return all(b.n_in == 1 or not b.repeated for b in self.blocks)

    @property
    def has_real(self) -> bool:
        return any(b.kind == REAL_SCALAR for b in self.blocks)

    @property
    def all_real(self) -> bool:
        return all(b.kind == REAL_SCALAR for b in self.blocks)

    def check_matrix(self, M: np.ndarray) -> np.ndarray:
        """Return ``M`` as a complex (nw, ΣC, ΣR) array (``M`` itself where it is one: not to be
        written to), or raise InputError on shape/NaN."""
        M = np.asarray(M)
        if M.ndim not in (2, 3):
            raise InputError(f"M must have shape (n, m) or (nw, n, m), got shape {M.shape}")
        batch = M if M.ndim == 3 else M[None]
        if batch.shape[1:] != (self.n_in, self.n_out):
            raise InputError(
                f"M has shape {M.shape[-2:]} but the block structure {self.rows.tolist()} needs "
                f"(sum C, sum R) = ({self.n_in}, {self.n_out})"
            )
        if batch.shape[0] == 0:
            raise InputError("M batch is empty (zero frequencies)")
        batch = batch.astype(complex, copy=False)
        if not np.isfinite(batch).all():
            bad = int(np.flatnonzero(~np.all(np.isfinite(batch), axis=(1, 2)))[0])
            raise InputError(f"M has non-finite entries (first at batch index {bad})")
        return batch

    def block_sums(self, values: np.ndarray, side: str) -> np.ndarray:
        """Per-block sums along the last axis of real, finite ``values`` (…, ΣC) (``side="in"``)
        or (…, ΣR) (``"out"``): ``np.add.reduceat`` at the block starts, to the bit.  Where
        every block of that side has one or two entries, as one product with the 0/1
        membership matrix (a BLAS call, 2-4x faster than ``reduceat`` on the batch's short
        rows, and exact: x·1 and x·0 are, and so is one addition); with longer blocks
        ``reduceat`` itself (the product would add in another order)."""
        members, starts = (self.in_members, self.in_starts) if side == "in" else (self.out_members, self.out_starts)
        if not self._sums_by_product[side]:
            return np.add.reduceat(values, starts, axis=-1)
        flat = values.reshape(-1, values.shape[-1])
        return (flat @ members).reshape(values.shape[:-1] + (members.shape[1],))

    def assemble(self, parts, side: str) -> np.ndarray:
        """Block-diagonal matrix from per-block parts (each (nw,) scalars or (nw, N, N)).

        ``side="left"`` gives the ΣC×ΣC matrix acting on M's rows, ``"right"`` the ΣR×ΣR one.
        """
        nw = np.shape(parts[0])[0]
        size = self.n_in if side == "left" else self.n_out
        out = np.zeros((nw, size, size), dtype=complex)
        if all(np.ndim(p) == 1 for p in parts):          # diagonal: one assignment for all blocks
            diagonal = np.arange(size)
            out[:, diagonal, diagonal] = np.stack(parts, axis=1)[:, self.in_block if side == "left" else self.out_block]
            return out
        for blk, p in zip(self.blocks, parts):
            idx = blk.rows if side == "left" else blk.cols
            p = np.asarray(p)
            if p.ndim == 1:
                diagonal = np.arange(idx.start, idx.stop)
                out[:, diagonal, diagonal] = p[:, None]
            else:
                out[:, idx, idx] = p
        return out

    def structure_defect(self, Delta: np.ndarray) -> np.ndarray:
        """Per batch row, the largest deviation of Δ (nw, ΣR, ΣC) from the structure.

        Entries outside the diagonal blocks, the non-scalar part of a repeated block and
        the imaginary part of a real block all count.
        """
        mask = np.zeros(Delta.shape[1:], dtype=bool)
        defect = np.zeros(Delta.shape[0])
        for blk in self.blocks:
            mask[blk.cols, blk.rows] = True
            if blk.repeated:
                sub = Delta[:, blk.cols, blk.rows]
                scalar = np.trace(sub, axis1=1, axis2=2) / blk.n_in
                if blk.kind == REAL_SCALAR:
                    defect = np.maximum(defect, np.abs(scalar.imag))
                    scalar = scalar.real
                rest = sub - scalar[:, None, None] * np.eye(blk.n_in)
                defect = np.maximum(defect, np.max(np.abs(rest), axis=(1, 2)))
        if mask.all():
            return defect
        # the largest |Δ_rc| off the blocks: gathered first (a short contiguous row per frequency)
        return np.maximum(defect, np.abs(Delta[:, ~mask]).max(axis=1))

    def block_norm_matrix(self, M: np.ndarray) -> np.ndarray:
        """(nw, b, b) matrix of spectral norms of the blocks M[rows(i), cols(j)] (Perron start)."""
        nw, b = M.shape[0], len(self.blocks)
        out = np.empty((nw, b, b))
        for i, bi in enumerate(self.blocks):
            for j, bj in enumerate(self.blocks):
                sub = M[:, bi.rows, bj.cols]
                out[:, i, j] = np.linalg.norm(sub, ord=2, axis=(1, 2)) if min(sub.shape[1:]) > 1 \
                    else np.sqrt(np.sum(np.abs(sub) ** 2, axis=(1, 2)))
        return out


@lru_cache(maxsize=64)
def _shared_structure(rows: tuple) -> BlockStructure:
    return BlockStructure(rows)


def block_structure(blocks) -> BlockStructure:
    """``BlockStructure(blocks)``, one shared instance per integer row list: parsing and the
    index arrays cost ~85 µs, a sizeable part of a batched ``mussv`` call, and a structure is
    never modified after construction.  Anything that is not a 2-D integer array of rows
    (where ``BlockStructure`` itself decides what is wrong) is parsed afresh."""
    try:
        rows = np.asarray(blocks)
    except (TypeError, ValueError):
        return BlockStructure(blocks)
    if rows.ndim != 2 or rows.dtype.kind not in "iu":
        return BlockStructure(blocks)
    return _shared_structure(tuple(map(tuple, rows.tolist())))


def last_axis_sum(v: np.ndarray) -> np.ndarray:
    """``np.sum(v, axis=-1)`` as elementwise additions where the last axis is short, in a fifth
    of the time on the batch's (1000, 3) rows (a reduction's setup dominates), and in numpy's
    own order, so the result is the same to the bit (measured with numpy 2.4): fewer than 8
    doubles are added in sequence (real rows of < 8, complex rows of < 4 entries), and a
    complex row of 4 (8 doubles) as (v₀ + v₁) + (v₂ + v₃).  (Also for another axis moved
    last: numpy sums a short middle axis in sequence too.)"""
    n = v.shape[-1]
    complex_row = np.iscomplexobj(v)
    if complex_row and n == 4:
        return (v[..., 0] + v[..., 1]) + (v[..., 2] + v[..., 3])
    if n < 2 or n >= (4 if complex_row else 8):
        return np.sum(v, axis=-1)
    out = v[..., 0] + v[..., 1]
    for i in range(2, n):
        out += v[..., i]
    return out


def last_axis_max(v: np.ndarray) -> np.ndarray:
    """``np.max(v, axis=-1)`` as elementwise maxima where the last axis is short (≤ 16): the same
    values (a maximum is exact, and both propagate NaN) without a buffered reduction's setup,
    which dominates on the batch's (1000, 3)-(1000, 16) rows."""
    n = v.shape[-1]
    if n > 16 or n < 2:
        return np.max(v, axis=-1)
    out = np.maximum(v[..., 0], v[..., 1])
    for i in range(2, n):
        np.maximum(out, v[..., i], out=out)
    return out


def row_norms(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=-1)`` of complex rows, as numpy forms it (√Σ Re(v̄v), measured
    equal to the bit) but with :func:`last_axis_sum` for the sum."""
    return np.sqrt(last_axis_sum((np.conj(v) * v).real))


def real_scaled(z: np.ndarray, factor) -> np.ndarray:
    """``z * factor`` for complex ``z`` and a real ``factor`` broadcastable to it, computed on
    z's real view: the same bits as numpy's mixed product, which casts the factor to (f, 0)
    and forms x·f − y·0, x·0 + y·f (exact up to the sign of a zero), but in a third to a half
    of the time.  ``z / f`` is ``real_scaled(z, 1.0 / f)``: numpy divides by (f, 0) as the
    product with 1/f (Smith's algorithm with ratio 0)."""
    f = np.asarray(factor, dtype=float)
    if f.ndim and f.shape[-1] != 1:
        f = np.repeat(f, 2, axis=-1)          # (re, im) of one entry share its factor
    return (np.ascontiguousarray(z, dtype=complex).view(float) * f).view(complex)
