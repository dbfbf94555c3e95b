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

from robustfdi.robust.mu_bfgs import PARAMETER_LIMIT, batched_bfgs
from robustfdi.robust.mu_scaling import DScaling, GScaling, d_scaling
from robustfdi.robust.mu_structure import REAL_SCALAR, BlockStructure
from robustfdi.robust.mu_newton import batched_newton
from robustfdi.robust.mu_upper import NEWTON_SHARPNESS, SHARPNESS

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


class _DGNewton:
    """Exact derivatives of the smoothed ``λ_max(H)`` for scalar D scalings and 1×1 real blocks.

    ``F = Σ_k exp(r(λ_k − λ_max))``, ``r = t/scale``, ``f = λ_max + log(F)/r``; with
    ``N_rc = M_rc e^{x_b(r) − x_b(c)}`` (``∂N/∂x_i = S_i ∘ N``) and one real multiplier
    ``g_k`` at ``G̃[col_k, row_k]``, the derivatives of H are
    ``H_i = (S_i∘N)ᴴN + Nᴴ(S_i∘N) + j(G̃(S_i∘N) − h.c.)``, ``H_k = j(E_k N − h.c.)``,
    ``H_ij`` likewise with ``S_iS_j∘N`` and the cross term, ``H_ik = j(E_k(S_i∘N) − h.c.)``,
    ``H_kl = 0``; the Hessian of F is the Daleckii–Krein formula of
    :mod:`robustfdi.robust.mu_newton` with the divided differences of ``r e^{rλ}``.
    """

    def __init__(self, dsc: DScaling, gsc: GScaling):
        st = dsc.structure
        b = len(st)
        rows = (st.in_block[None, :] == np.arange(b)[:, None]).astype(float)
        cols = (st.out_block[None, :] == np.arange(b)[:, None]).astype(float)
        self.S = (rows[:, :, None] - cols[:, None, :])[:-1]
        self.dsc, self.gsc = dsc, gsc

    def values(self, M, x, g, t, scale):
        """(f, λ_max, (λ₂ − λ_max)/scale, derivatives) at each row of x (nw, b), g (nw, q), where
        ``derivatives(sel=None)`` returns (∇f, ∇²f) w.r.t. (x[:, :-1], g) of the rows ``sel``
        (all if None) from this evaluation's eigendecomposition: a line search needs them only
        where it accepts."""
        N = self.dsc.scaled(M, x)
        G = self.gsc.matrix(g)
        NH = np.conj(np.swapaxes(N, 1, 2))
        lam, V = np.linalg.eigh(_hermitian_sum(0.5 * (NH @ N) + 1j * (G @ N)))        # H = R + Rᴴ
        c = lam[:, -1]
        r = (t / scale)[:, None]
        e = np.exp(r * (lam - c[:, None]))
        F = np.sum(e, axis=1)
        rf = r[:, 0]
        f = c + np.log(F) / rf
        separation = (lam[:, -2] - c) / scale if lam.shape[1] > 1 else np.full(c.shape, -np.inf)

        def derivatives(sel=None):
            if sel is None:
                return self._derivatives(N, G, lam, V, r, e, F)
            return self._derivatives(N[sel], G[sel], lam[sel], V[sel], r[sel], e[sel], F[sel])

        return f, c, separation, derivatives

    def _derivatives(self, N, G, lam, V, r, e, F):
        """(∇f, ∇²f) from the eigendecomposition (λ, V) of H and the weights e = exp(r(λ − λ_max))."""
        psi = r * e
        gap = np.abs(lam[:, :, None] - lam[:, None, :])
        emax = np.maximum(e[:, :, None], e[:, None, :])
        rr = r[:, :, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            psi1 = np.where(rr * gap < 1e-8, rr * rr * emax, rr * emax * -np.expm1(-rr * gap) / gap)
        VH = np.conj(np.swapaxes(V, 1, 2))
        Z = N @ V
        Zc = np.conj(Z)
        Gt = VH @ G
        Zi = [(Si * N) @ V for Si in self.S]
        g_rows, g_cols = self.gsc.scalar_rows, self.gsc.scalar_cols
        Vc = [np.conj(V[:, col, :]) for col in g_cols]
        p, n = len(Zi), V.shape[1]
        n_all = p + len(g_rows)
        # first derivatives of H in its eigenbasis, each R + Rᴴ: H_i from R = Z_iᴴZ + jG̃ᵥZ_i,
        # H_k from R = j·(conj V[col_k]) ⊗ Z[row_k]
        nw = N.shape[0]
        D1 = np.empty((nw, n_all, n, n), dtype=complex)
        for i, Zk in enumerate(Zi):
            D1[:, i] = _hermitian_sum(np.conj(np.swapaxes(Zk, 1, 2)) @ Z + 1j * (Gt @ Zk))
        for k, (Vk, row) in enumerate(zip(Vc, g_rows)):
            D1[:, p + k] = _hermitian_sum(1j * (Vk[:, :, None] * Z[:, row, None, :]))
        grad_F = np.einsum("kia,ka->ki", np.diagonal(D1, axis1=2, axis2=3).real, psi)
        # Σ_ab ψ^[1]_ab (H_i)_ab (H_j)_ba with (H_j)_ba = conj((H_j)_ab): one batched product
        flat = D1.reshape(nw, n_all, n * n)
        hess_F = np.real((flat * psi1.reshape(nw, 1, n * n)) @ np.conj(np.swapaxes(flat, 1, 2)))
        for i in range(p):
            for j in range(i, p):
                Zij = ((self.S[i] * self.S[j]) * N) @ V
                diag = (2.0 * np.real(np.sum(Zc * Zij + np.conj(Zi[i]) * Zi[j], axis=1))
                        - 2.0 * np.imag(np.einsum("kac,kca->ka", Gt, Zij)))
                second = np.einsum("ka,ka->k", diag, psi)
                hess_F[:, i, j] += second
                if i != j:
                    hess_F[:, j, i] += second
            for k, row in enumerate(g_rows):
                second = np.einsum("ka,ka->k", -2.0 * np.imag(Vc[k] * Zi[i][:, row, :]), psi)
                hess_F[:, i, p + k] += second
                hess_F[:, p + k, i] += second
        rf = r[:, 0]
        grad = grad_F / (rf * F)[:, None]
        hess = hess_F / (rf * F)[:, None, None] - rf[:, None, None] * grad[:, :, None] * grad[:, None, :]
        return grad, hess


def _hermitian_sum(R: np.ndarray) -> np.ndarray:
    """R + Rᴴ per matrix of the batch (exactly Hermitian in floating point)."""
    return R + np.conj(np.swapaxes(R, 1, 2))


def _newton_dg(structure, M, x0_d, y0, gunit, top0, sharpness):
    """The D-G minimization of :func:`minimize_dg_bound` by :func:`batched_newton` (scalar
    scalings, 1×1 real blocks), in units of the starting bound λ₀ and with G̃ = g_unit·sinh(y)
    (chain rule: ∂g/∂y = g_unit cosh y, ∂²g/∂y² = g_unit sinh y).  Returns (best λ_max, x_d, y)."""
    dsc, gsc = d_scaling(structure), GScaling(structure)
    dg = _DGNewton(dsc, gsc)
    scale0 = np.maximum(top0, 1e-300)
    nd = dsc.size
    z = np.concatenate([x0_d[:, :-1] - x0_d[:, -1:], np.clip(y0, -_SINH_LIMIT, _SINH_LIMIT)], axis=1)
    p = nd - 1
    lower = np.concatenate([np.full(p, -PARAMETER_LIMIT), np.full(y0.shape[1], -_SINH_LIMIT)])
    upper = -lower
    best = np.full(z.shape[0], np.inf)
    # λ_max(H₀) ≤ 1e-100 (M is normalized to max|M_ij| = 1, so H₀ ≈ 0: a nilpotent-like M):
    # the start itself is the bound (the smoothing width 1/r would underflow)
    finished = top0 <= 1e-100
    best[finished] = top0[finished]
    for t in sharpness:
        rows = np.flatnonzero(~finished)
        if rows.size == 0:
            break
        # the smoothing width follows the current bound, so the bias stays relative
        scale = np.maximum(np.abs(np.minimum(best, scale0)), 1e-12 * scale0) / scale0

        def evaluate(idx, zs, tt):
            k = rows[idx]
            y = zs[:, p:]
            gp, cosh = gunit[k, None] * np.sinh(y), gunit[k, None] * np.cosh(y)
            x = np.concatenate([zs[:, :p], np.zeros((zs.shape[0], 1))], axis=1)
            f, true, separation, derivatives = dg.values(M[k], x, gp, tt, scale[k] * scale0[k])
            unit = scale0[k]

            def in_units(sel=None):
                grad, hess = derivatives(sel)
                gs, cs, us = (gp, cosh, unit) if sel is None else (gp[sel], cosh[sel], unit[sel])
                grad_g = grad[:, p:].copy()
                grad[:, p:] *= cs
                hess[:, p:, :] *= cs[:, :, None]
                hess[:, :, p:] *= cs[:, None, :]
                diag = np.arange(p, grad.shape[1])
                hess[:, diag, diag] += grad_g * gs
                return grad / us[:, None], hess / us[:, None, None]

            return f / unit, true / unit, separation, in_units

        val, z[rows], done = batched_newton(evaluate, z[rows], sharpness=(t,), stop_below=np.full(rows.size, -1e-12),
                                            lower=lower, upper=upper)
        best[rows] = np.minimum(best[rows], val * scale0[rows])
        finished[rows] = done
    x_d = np.concatenate([z[:, :p], np.zeros((z.shape[0], 1))], axis=1)
    return best, x_d, z[:, p:]


def minimize_dg_bound(structure: BlockStructure, M: np.ndarray, x0_d: np.ndarray, *, g0=None,
                      rtol: float = 1e-9, max_iter_per_stage: int = 80, sharpness=SHARPNESS,
                      newton_sharpness=NEWTON_SHARPNESS):
    """Mixed μ upper bound (Fan, Tits & Doyle 1991; Young, Newlin & Doyle 1995), batched.

    Minimizes ``λ_max(H)``, ``H = Nᴴ N + j(G̃ N − Nᴴ G̃ᴴ)``, ``N = P_L M P_R⁻¹``, over the
    D scalings ``P`` and the Hermitian real-block multipliers ``G̃``: ``M^H X M +
    j(Ĝ M − M^H Ĝ^H) ≤ β² X`` with ``X = P²``, ``Ĝ = P_R G̃ P_L`` is then feasible for
    ``β² = λ_max(H)``, which certifies ``μ ≤ β``.  Started from the complex bound's
    scalings ``x0_d`` and ``G̃ = 0``.  Returns ``(beta, x_d, g)``; ``beta = 0`` where
    ``H`` was made negative definite (no real/complex Δ can make ``I − MΔ`` singular).
    Scalar scalings with 1×1 real blocks are optimized by damped Newton steps with the exact
    Hessian (:class:`_DGNewton`, over ``newton_sharpness``), the others by BFGS.
    """
    dsc, gsc = d_scaling(structure), GScaling(structure)
    nd = dsc.size
    g0 = np.zeros((x0_d.shape[0], gsc.size)) if g0 is None else g0
    x0 = np.concatenate([x0_d, g0], axis=1)
    _, _, H0 = dg_matrix(dsc, gsc, M, x0)
    top0 = np.linalg.eigvalsh(H0)[:, -1]
    scale0 = np.maximum(top0, 1e-300)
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
    if dsc.scalar and gsc.scalar and len(structure) > 1:
        best, x_d, y = _newton_dg(structure, M, x0_d, np.arcsinh(g0 / gunit[:, None]), gunit, top0, newton_sharpness)
        return np.sqrt(np.maximum(best, 0.0)), x_d, gunit[:, None] * np.sinh(y)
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
    dsc, gsc = d_scaling(structure), GScaling(structure)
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

    if dsc.scalar and gsc.scalar:
        DL, DR, value = _diagonal_ynd(st, dsc, M, x_d, GLm, GM, GRm, safe)
        value[beta == 0] = 0.0
        return DL, DR, GLm, GM, GRm, value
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


def _diagonal_ynd(st, dsc, M, x_d, GLm, GM, GRm, safe):
    """(D_L, D_R, value) of :func:`ynd_certificate` where every scaling is diagonal (full and
    1×1 blocks, 1×1 real blocks): ``(I + G²)^p`` is then ``(1 + g_ii²)^p`` entry by entry (the
    eigenvalues of a diagonal G are its entries, no G² is formed) and the products elementwise;
    the certificate value is the SVD's σ̄ as in the general form."""
    gl = np.real(np.diagonal(GLm, axis1=1, axis2=2))
    gr = np.real(np.diagonal(GRm, axis1=1, axis2=2))
    pl, pr = dsc.diagonals(x_d)
    dl, dr = (1.0 + gl ** 2) ** 0.25 * pl, (1.0 + gr ** 2) ** 0.25 * pr
    last = st.blocks[-1]
    norm = np.abs(np.prod(dl[:, last.rows], axis=1)) ** (1.0 / last.n_in)
    dl, dr = dl / norm[:, None], dr / norm[:, None]
    scaled = dl[:, :, None] * M / dr[:, None, :] / safe[:, None, None] - 1j * GM
    balanced = (1.0 + gl ** 2)[:, :, None] ** -0.25 * scaled * (1.0 + gr ** 2)[:, None, :] ** -0.25
    value = np.linalg.svd(balanced, compute_uv=False)[:, 0]
    return (dl[:, :, None] * np.eye(st.n_in)).astype(complex), (dr[:, :, None] * np.eye(st.n_out)).astype(complex), value
