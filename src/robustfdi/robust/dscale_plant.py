"""The D-scaled generalized plant of D-K iteration: ``diag(D_L, I) · P · diag(D_R⁻¹, I)``
for fitted stable, minimum-phase, biproper D scales (Balas, Doyle, Glover, Packard & Smith,
*μ-Analysis and Synthesis Toolbox*; Zhou, Doyle & Glover 1996, sec. 11.6; the paper's
eq. 24).  The fits themselves are :mod:`robustfdi.robust.dscale`.
"""

from __future__ import annotations

import control
import numpy as np

from robustfdi.errors import InputError
from robustfdi.robust.mu_structure import FULL, REAL_SCALAR, BlockStructure

__all__ = ["full_block_dimensions", "scale_plant", "invert_biproper"]


def full_block_dimensions(blocks) -> list[tuple[int, int]]:
    """(R_i, C_i) of each Δ_i (R_i × C_i) for a structure of full complex blocks.

    MATLAB ``mussv`` rows, parsed by :class:`~robustfdi.robust.mu_structure.BlockStructure`;
    ``[1, 0]`` (a 1×1 repeated scalar) is the same as ``[1, 1]``.  D-K iteration with
    scalar D scales is implemented for full complex blocks only: repeated scalars
    (N > 1) and real blocks raise ``InputError``.  Δ_i maps C_i closed-loop outputs to
    R_i closed-loop inputs.
    """
    structure = BlockStructure(blocks)
    dims = []
    for row, block in zip(structure.rows.tolist(), structure.blocks):
        if block.kind != FULL and (block.kind == REAL_SCALAR or block.n_out > 1):
            raise InputError(
                f"D-scale fitting supports full complex blocks only, got block {row} ({block.kind})"
            )
        dims.append((block.n_out, block.n_in))
    return dims


def invert_biproper(sys: control.StateSpace) -> control.StateSpace:
    """State-space inverse of a square system with invertible feedthrough D:
    (A − B D⁻¹ C, B D⁻¹, −D⁻¹ C, D⁻¹)."""
    d = np.atleast_2d(sys.D)
    if d.shape[0] != d.shape[1] or np.linalg.cond(d) > 1e12:
        raise InputError(f"system is not biproper (feedthrough {d.tolist()} is not invertible)")
    d_inv = np.linalg.inv(d)
    if sys.nstates == 0:
        return control.ss([], [], [], d_inv)
    return control.ss(sys.A - sys.B @ d_inv @ sys.C, sys.B @ d_inv, -d_inv @ sys.C, d_inv)


def _block_diagonal(systems_with_copies) -> control.StateSpace:
    parts = []
    for sys, copies in systems_with_copies:
        parts.extend([sys] * copies)
    return control.append(*parts)


def scale_plant(P: control.StateSpace, nmeas: int, ncon: int, blocks, dscales,
                *, minimal_tol: float = 1e-9) -> control.StateSpace:
    """The D-scaled generalized plant diag(D_L, I_nmeas) · P · diag(D_R⁻¹, I_ncon).

    ``dscales`` holds one stable, minimum-phase, biproper SISO ``StateSpace`` per block
    (typically the last, the performance block, is the constant 1).  D_L repeats d_i on
    the C_i closed-loop outputs of block i, D_R⁻¹ repeats 1/d_i on its R_i inputs, so
    F_l(P_scaled, K) = D_L F_l(P, K) D_R⁻¹ for every K.  The result is a minimal
    realization (``control.minreal`` with tolerance ``minimal_tol``; the scalings' own
    states are controllable and observable, so only exact cancellations are removed).
    """
    dims = full_block_dimensions(blocks)
    if len(dscales) != len(dims):
        raise InputError(f"need one D scale per block ({len(dims)}), got {len(dscales)}")
    n_z = sum(c for _, c in dims)
    n_w = sum(r for r, _ in dims)
    if P.noutputs != n_z + nmeas or P.ninputs != n_w + ncon:
        raise InputError(
            f"plant has {P.noutputs} outputs and {P.ninputs} inputs; blocks {np.asarray(blocks).tolist()} "
            f"with nmeas={nmeas}, ncon={ncon} need {n_z + nmeas} and {n_w + ncon}"
        )
    for d in dscales:
        if d.ninputs != 1 or d.noutputs != 1:
            raise InputError("each D scale must be SISO")
        if d.nstates and np.max(np.real(np.linalg.eigvals(d.A))) >= 0:
            raise InputError("a D scale has a pole in Re s >= 0")
    unit = control.ss([], [], [], [[1.0]])
    left = _block_diagonal([(d, c) for d, (_, c) in zip(dscales, dims)] + [(unit, nmeas)])
    right = _block_diagonal([(invert_biproper(d), r) for d, (r, _) in zip(dscales, dims)] + [(unit, ncon)])
    plant = control.ss(P.A, P.B, P.C, P.D)
    scaled = control.series(right, plant, left)
    if scaled.nstates:
        scaled = control.minreal(scaled, tol=minimal_tol, verbose=False)
    return scaled
