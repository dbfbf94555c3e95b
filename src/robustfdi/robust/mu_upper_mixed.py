"""Mixed real/complex μ upper bound: D-G scaling (Fan, Tits & Doyle 1991; Young, Newlin
& Doyle 1995), batched over frequencies.

Starting from the complex bound (real blocks treated as complex), the smoothed BFGS
continuation of :mod:`robustfdi.robust.mu_bfgs` minimizes ``λ_max(Nᴴ N + j(G̃ N − Nᴴ G̃ᴴ))``
over D and the real-block multipliers G̃ (:func:`minimize_dg_bound`);
:func:`ynd_certificate` turns the optimum into MATLAB's
``σ̄((I+G_L²)^-¼ (D_L M D_R⁻¹/β − j G_M)(I+G_R²)^-¼) ≤ 1`` form, which is checked.
"""

from __future__ import annotations

import numpy as np

from robustfdi.robust.mu_bfgs import batched_bfgs
from robustfdi.robust.mu_scaling import DScaling, GScaling
from robustfdi.robust.mu_structure import REAL_SCALAR, BlockStructure
from robustfdi.robust.mu_upper import SHARPNESS

__all__ = ["minimize_dg_bound", "ynd_certificate", "dg_matrix"]

# |y| cap of the G parameterization G̃ = β₀ sinh(y): |G| ≤ sinh(14) ≈ 6e5 keeps the
# certificate check well conditioned; larger G improves the bound by O(1/G²) only.
_SINH_LIMIT = 14.0


def dg_matrix(dsc: DScaling, gsc: GScaling, M, x):
    """(N, G̃, H): H = Nᴴ N + j(G̃ N − Nᴴ G̃ᴴ) with N = P_L M P_R⁻¹; β² ≥ λ_max(H) certifies μ ≤ β."""
    N = dsc.scaled(M, x[:, :dsc.size])
    G = gsc.matrix(x[:, dsc.size:])
    NH = np.conj(np.swapaxes(N, 1, 2))
    GN = G @ N
    H = NH @ N + 1j * (GN - np.conj(np.swapaxes(GN, 1, 2)))
    return N, G, H


def _evaluate_mixed(dsc: DScaling, gsc: GScaling, M, x, t, scale):
    """Smoothed λ_max(H) (log-sum-exp with width ``scale/t``), its gradient, true λ_max.

    ``dλ = Re tr(W dH)`` with W the softmax-weighted eigenprojector; with scalar
    scalings (:attr:`DScaling.scalar`) only the diagonals of ``N K`` and ``K N`` enter."""
    N, G, H = dg_matrix(dsc, gsc, M, x)
    lam, V = np.linalg.eigh(0.5 * (H + np.conj(np.swapaxes(H, 1, 2))))
    lam1 = lam[:, -1]
    z = t * (lam - lam1[:, None]) / scale[:, None]
    e = np.exp(z)
    total = np.sum(e, axis=1)
    f = lam1 + scale * np.log(total) / t
    w = e / total[:, None]
    W = (V * w[:, None, :]) @ np.conj(np.swapaxes(V, 1, 2))
    K = W @ np.conj(np.swapaxes(N, 1, 2)) + 1j * (W @ G)
    if dsc.scalar:
        E = 2.0 * np.real(N * np.swapaxes(K, 1, 2))          # E_rc = 2 Re N_rc K_cr
        grad_d = dsc.block_sums(np.sum(E, axis=2), np.sum(E, axis=1))
    else:
        parts = dsc.blocks_of(x[:, :dsc.size])
        grad_d = dsc.gradient(parts, dsc.inverse_blocks(parts), 2.0 * (N @ K), 2.0 * (K @ N))
    grad_g = gsc.gradient(1j * (N @ W))
    return f, np.concatenate([grad_d, grad_g], axis=1), lam1


def minimize_dg_bound(structure: BlockStructure, M: np.ndarray, x0_d: np.ndarray, *, g0=None,
                      rtol: float = 1e-9, max_iter_per_stage: int = 80, sharpness=SHARPNESS):
    """Mixed μ upper bound (Fan, Tits & Doyle 1991; Young, Newlin & Doyle 1995), batched.

    Minimizes ``λ_max(H)``, ``H = Nᴴ N + j(G̃ N − Nᴴ G̃ᴴ)``, ``N = P_L M P_R⁻¹``, over the
    D scalings ``P`` and the Hermitian real-block multipliers ``G̃``: ``M^H X M +
    j(Ĝ M − M^H Ĝ^H) ≤ β² X`` with ``X = P²``, ``Ĝ = P_R G̃ P_L`` is then feasible for
    ``β² = λ_max(H)``, which certifies ``μ ≤ β``.  Started from the complex bound's
    scalings ``x0_d`` and ``G̃ = 0``.  Returns ``(beta, x_d, g)``; ``beta = 0`` where
    ``H`` was made negative definite (no real/complex Δ can make ``I − MΔ`` singular).
    """
    dsc, gsc = DScaling(structure), GScaling(structure)
    nd = dsc.size
    g0 = np.zeros((x0_d.shape[0], gsc.size)) if g0 is None else g0
    x0 = np.concatenate([x0_d, g0], axis=1)
    _, _, H0 = dg_matrix(dsc, gsc, M, x0)
    scale0 = np.maximum(np.linalg.eigvalsh(H0)[:, -1], 1e-300)
    # G̃ = β₀ sinh(y) elementwise: the optimum is often far out (G → ∞ removes a real block
    # that cannot help), which a linear parameter reaches only in many bounded steps
    gunit = np.sqrt(scale0)

    def to_g(idx, y):
        return gunit[idx, None] * np.sinh(np.clip(y, -_SINH_LIMIT, _SINH_LIMIT))

    def evaluate(idx, z, t, scale):
        # in units of the starting bound λ₀, so that the optimizer is invariant to |M|
        y = z[:, nd:]
        f, grad, true = _evaluate_mixed(dsc, gsc, M[idx], np.concatenate([z[:, :nd], to_g(idx, y)], axis=1),
                                        t, scale[idx])
        grad[:, nd:] *= gunit[idx, None] * np.cosh(np.clip(y, -_SINH_LIMIT, _SINH_LIMIT))
        unit = scale0[idx]
        return f / unit, grad / unit[:, None], true / unit

    # a restart's multipliers may lie beyond the sinh cap (clipped): the start point is then
    # not x0, so the bound is only what the search evaluates, never λ_max at x0 itself
    z = np.concatenate([x0_d, np.arcsinh(g0 / gunit[:, None])], axis=1)
    best = np.full(z.shape[0], np.inf)
    for t in sharpness:
        # the smoothing width follows the current bound, so the bias stays relative
        scale = np.maximum(np.abs(np.minimum(best, scale0)), 1e-12 * scale0)
        val, z = batched_bfgs(lambda idx, zs, tt: evaluate(idx, zs, tt, scale), z,
                               sharpness=(t,), rtol=rtol, max_iter_per_stage=max_iter_per_stage,
                               stop_below=np.full(z.shape[0], -1e-12))
        best = np.minimum(best, val * scale0)
    beta = np.sqrt(np.maximum(best, 0.0))
    return beta, z[:, :nd], to_g(np.arange(z.shape[0]), z[:, nd:])


def ynd_certificate(structure: BlockStructure, M: np.ndarray, x_d: np.ndarray, g: np.ndarray,
                    beta: np.ndarray):
    """Convert the (P, G̃) of :func:`minimize_dg_bound` to the Young–Newlin–Doyle form.

    Returns ``(D_L, D_R, G_L, G_M, G_R, value)`` with
    ``value = σ̄((I+G_L²)^-¼ (D_L M D_R⁻¹/β − j G_M)(I+G_R²)^-¼)``, ≤ 1 when β certifies
    μ ≤ β.  With ``G₀ = G̃/β`` (ΣR×ΣC), ``G_M = G₀ᴴ``, ``Y = (I+G²)^-¼`` and
    ``D = Y⁻¹ P`` the identity ``Y_L(D_L M D_R⁻¹/β − jG_M)Y_R = (N/β − jG_M)(I+G_R²)^-½``
    holds, whose σ̄ ≤ 1 is exactly ``λ_max(H) ≤ β²``.  ``P`` is used exactly as optimized
    (lower triangular on repeated blocks), so on a repeated real block ``D`` need not be
    Hermitian; it commutes with Δ, which is all the bound needs.  Rows with β = 0 are returned
    with G = 0 and value 0 (the certificate is then λ_max(H) < 0 itself).
    """
    dsc, gsc = DScaling(structure), GScaling(structure)
    st = structure
    P = dsc.blocks_of(x_d)     # the scalings exactly as optimized (G̃ refers to them)
    safe = np.where(beta > 0, beta, 1.0)
    G0 = gsc.matrix(g) / safe[:, None, None]
    G0[beta == 0] = 0.0
    GM = np.conj(np.swapaxes(G0, 1, 2))                 # ΣC × ΣR
    # G_L, G_R themselves: the Hermitian real-block parts of G_M on either side
    GLm = np.zeros((GM.shape[0], st.n_in, st.n_in), dtype=complex)
    GRm = np.zeros((GM.shape[0], st.n_out, st.n_out), dtype=complex)
    for blk in st.blocks:
        if blk.kind == REAL_SCALAR:
            gi = GM[:, blk.rows, blk.cols]
            GLm[:, blk.rows, blk.rows] = gi
            GRm[:, blk.cols, blk.cols] = gi

    def power_of(G, power):
        # (I + G²)^power from the eigenvalues g of the Hermitian G itself: forming G² first
        # (|G| up to 6e5) would lose the small eigenvalues of I + G² to rounding, 1e-9 of the
        # certificate (hypothesis seed 6867: it passed at a β below the real spectral radius)
        lam, V = np.linalg.eigh(0.5 * (G + np.conj(np.swapaxes(G, 1, 2))))
        return (V * (1.0 + lam ** 2)[:, None, :] ** power) @ np.conj(np.swapaxes(V, 1, 2))

    PL, PR = st.assemble(P, "left"), st.assemble(P, "right")
    DL = power_of(GLm, 0.25) @ PL
    DR = power_of(GRm, 0.25) @ PR
    # the last block normalized to 1, as for the complex scalings
    last = st.blocks[-1]
    norm = np.abs(np.linalg.det(DL[:, last.rows, last.rows])) ** (1.0 / last.n_in)
    DL, DR = DL / norm[:, None, None], DR / norm[:, None, None]
    scaled = DL @ M @ np.linalg.inv(DR) / safe[:, None, None] - 1j * GM
    value = np.linalg.svd(power_of(GLm, -0.25) @ scaled @ power_of(GRm, -0.25), compute_uv=False)[:, 0]
    value[beta == 0] = 0.0
    return DL, DR, GLm, GM, GRm, value
