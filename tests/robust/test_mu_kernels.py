"""The batched kernels of ``mussv``'s fast path (issue 11.1, mu20), each against the plain numpy
computation it replaces, on random stacks (hypothesis): the block Gram matrices of the
double-σ̄ planes against per-block ``einsum``, the elementwise diagonal scaling against the
matrix product with the inverse, the block assembly against ``np.diag``, the shared Gram
eigendecomposition against ``np.linalg.svd``, the Newton evaluation that reuses the start's
eigendecomposition against the one that computes its own, and the Rayleigh refinement that
lets accurate rows leave after one step against the dense eigenvalues of MQ.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st_

from robustfdi.robust import mu_lower
from robustfdi.robust.mu_lower import eigen_score, gram_eigh, leading_singular, structured_unitary
from robustfdi.robust.mu_newton import _ScaledGram
from robustfdi.robust.mu_scaling import DScaling, diagonally_scaled
from robustfdi.robust.mu_structure import BlockStructure

# structures with full and 1×1 blocks (diagonal scalings) and one with a repeated 2×2 block
_STRUCTURES = [[[1, 1], [1, 1], [2, 2]], [[1, 1], [2, 2]], [[2, 1], [1, 2]], [[1, 0], [2, 0], [1, 1]],
               [[2, 0], [1, 1]]]
_SEEDS = st_.integers(0, 2 ** 31 - 1)


def _complex(rng, *shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


@settings(max_examples=25, deadline=None)
@given(seed=_SEEDS, which=st_.integers(0, len(_STRUCTURES) - 1))
def test_block_gram_planes_match_per_block_einsum(seed, which):
    rng = np.random.default_rng(seed)
    st = BlockStructure(_STRUCTURES[which])
    U2, V2 = _complex(rng, 7, st.n_in, 2), _complex(rng, 7, st.n_out, 2)
    h0, h = mu_lower._pauli_coefficients(st, U2, V2)
    for i, blk in enumerate(st.blocks):
        Ui, Vi = U2[:, blk.rows], V2[:, blk.cols]
        H = np.einsum("kra,krb->kab", np.conj(Ui), Ui) - np.einsum("kra,krb->kab", np.conj(Vi), Vi)
        # H = h0 I + hx σx + hy σy + hz σz
        pauli = np.array([[[0, 1], [1, 0]], [[0, -1j], [1j, 0]], [[1, 0], [0, -1]]])
        rebuilt = h0[:, i, None, None] * np.eye(2) + np.einsum("kj,jab->kab", h[:, i], pauli)
        np.testing.assert_allclose(rebuilt, H, rtol=0, atol=1e-13 * np.max(np.abs(H)))


@settings(max_examples=25, deadline=None)
@given(seed=_SEEDS, which=st_.integers(0, len(_STRUCTURES) - 1))
def test_diagonal_scaling_and_assembly_match_the_matrix_products(seed, which):
    rng = np.random.default_rng(seed)
    st = BlockStructure(_STRUCTURES[which])
    scaling = DScaling(st)
    nw = 6
    M = _complex(rng, nw, st.n_in, st.n_out)
    parts = scaling.blocks_of(rng.uniform(-3, 3, (nw, scaling.size)))
    Dl, Dr = st.assemble(parts, "left"), st.assemble(parts, "right")
    reference = Dl @ M @ np.linalg.inv(Dr)
    if st.diagonal_scalings:
        dl, dr = np.diagonal(Dl, axis1=1, axis2=2).real, np.diagonal(Dr, axis1=1, axis2=2).real
        np.testing.assert_array_equal(Dl, np.stack([np.diag(d) for d in dl]))
        np.testing.assert_allclose(diagonally_scaled(M, dl, dr), reference, rtol=1e-13)
    else:
        np.testing.assert_allclose(scaling.scaled(M, np.zeros((nw, scaling.size))), M, rtol=1e-15)


@settings(max_examples=25, deadline=None)
@given(seed=_SEEDS, rows=st_.integers(2, 5), cols=st_.integers(2, 5))
def test_gram_eigendecomposition_gives_the_svd(seed, rows, cols):
    rng = np.random.default_rng(seed)
    A = _complex(rng, 5, rows, cols)
    s_ref = np.linalg.svd(A, compute_uv=False)
    eigen = gram_eigh(A)
    sigma, U, V = leading_singular(A, eigen=eigen)
    top = s_ref[:, :1]
    # σ̄ to rounding; all σ² to rounding of σ̄² (the Gram matrix's eigenvalues)
    assert np.all(np.abs(sigma[:, 0] - s_ref[:, 0]) <= 1e-13 * top[:, 0])
    assert np.all(np.abs(sigma ** 2 - s_ref ** 2) <= 1e-13 * top ** 2)
    # the leading pair: A v = σ u
    assert np.all(np.abs(np.einsum("kij,kj->ki", A, V[:, :, 0]) - sigma[:, :1] * U[:, :, 0]) <= 1e-12 * top)
    # the same decomposition as leading_singular computes for itself
    for mine, own in zip(leading_singular(A), (sigma, U, V)):
        np.testing.assert_array_equal(mine, own)


@settings(max_examples=20, deadline=None)
@given(seed=_SEEDS, which=st_.sampled_from([0, 1, 2]), t=st_.sampled_from([512.0, 2097152.0, 1073741824.0]))
def test_newton_evaluation_with_the_start_eigendecomposition_is_the_same(seed, which, t):
    rng = np.random.default_rng(seed)
    st = BlockStructure(_STRUCTURES[which])
    scaling = DScaling(st)
    gram = _ScaledGram(scaling)
    M = _complex(rng, 8, st.n_in, st.n_out)
    x = np.concatenate([rng.uniform(-2, 2, (8, len(st) - 1)), np.zeros((8, 1))], axis=1)
    eigen = gram_eigh(scaling.scaled(M, x))
    (*own, own_derivatives), (*reused, reused_derivatives) = gram.values(M, x, t), gram.values(M, x, t, eigen=eigen)
    for own_value, reused_value in zip((*own, *own_derivatives()), (*reused, *reused_derivatives())):
        np.testing.assert_array_equal(own_value, reused_value)


@settings(max_examples=25, deadline=None)
@given(seed=_SEEDS, noise=st_.sampled_from([1e-12, 1e-9, 1e-6, 1e-3]))
def test_refined_eigenvalue_scores_are_eigenvalues_of_MQ(seed, noise):
    """eigen_score from perturbed eigenvector estimates (refined per row, rows leaving once
    accurate): every value is |λ| of an eigenvalue of MQ, the one the estimate points at."""
    rng = np.random.default_rng(seed)
    st = BlockStructure(_STRUCTURES[0])
    nw = 12
    M = _complex(rng, nw, st.n_in, st.n_out)
    Q = structured_unitary(st, _complex(rng, nw, st.n_in), _complex(rng, nw, st.n_out))
    vals, vecs = np.linalg.eig(M @ Q)
    k = np.argmax(np.abs(vals), axis=1)
    x = np.take_along_axis(vecs, k[:, None, None], axis=2)[:, :, 0] + noise * _complex(rng, nw, st.n_in)
    x /= np.linalg.norm(x, axis=1)[:, None]
    val, lam = eigen_score(M, Q, x)
    distance = np.min(np.abs(vals - lam[:, None]), axis=1)
    assert np.all(distance <= 1e-10 * np.abs(vals).max(axis=1))
    np.testing.assert_allclose(val, np.abs(lam), rtol=1e-15)
