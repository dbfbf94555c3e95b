"""The exact derivatives behind the batched Newton μ upper bounds (robustfdi.robust.mu_newton,
robustfdi.robust.mu_upper_mixed), checked against central finite differences (a second,
independent computation), and the block Osborne start against its defining property."""

from __future__ import annotations

import numpy as np
import pytest

from robustfdi.robust.mu_newton import _ScaledGram
from robustfdi.robust.mu_scaling import DScaling, GScaling, osborne_start
from robustfdi.robust.mu_structure import BlockStructure
from robustfdi.robust.mu_upper_mixed import _DGNewton

STEP = 1e-6


def _with_derivatives(values):
    """(f, ∇f, ∇²f, true, separation) from a ``values`` answer (f, true, separation, derivatives)."""
    f, true, separation, derivatives = values
    return (f, *derivatives(), true, separation)


def _central_differences(evaluate, z, count):
    """(∇f, ∇²f) of evaluate(z) -> (f, ∇f, ...) by central differences of f and ∇f."""
    grad, hess = np.zeros((z.shape[0], count)), np.zeros((z.shape[0], count, count))
    for i in range(count):
        e = np.zeros(z.shape[1])
        e[i] = STEP
        fp, gp = evaluate(z + e)[:2]
        fm, gm = evaluate(z - e)[:2]
        grad[:, i] = (fp - fm) / (2 * STEP)
        hess[:, :, i] = (gp - gm) / (2 * STEP)
    return grad, hess


def _random(rng, shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


@pytest.mark.parametrize("blocks", [[[1, 1], [1, 1], [2, 2]], [[2, 1], [1, 2]], [[1, 0], [1, 1], [1, 1]]])
@pytest.mark.parametrize("t", [8.0, 512.0])
def test_complex_surrogate_gradient_and_hessian_are_exact(blocks, t):
    rng = np.random.default_rng(5)
    st = BlockStructure(blocks)
    M = _random(rng, (4, st.n_in, st.n_out))
    gram = _ScaledGram(DScaling(st))
    z = 0.3 * rng.standard_normal((4, len(st)))
    z[:, -1] = 0.0
    _, grad, hess, _, _ = _with_derivatives(gram.values(M, z, t))
    num_grad, num_hess = _central_differences(lambda x: _with_derivatives(gram.values(M, x, t)), z, len(st) - 1)
    np.testing.assert_allclose(grad, num_grad, rtol=0, atol=1e-7 * np.max(np.abs(grad)))
    np.testing.assert_allclose(hess, num_hess, rtol=0, atol=1e-6 * np.max(np.abs(hess)))
    assert np.all(np.linalg.eigvalsh(hess) > -1e-8 * np.max(np.abs(hess)))   # convex in log d


@pytest.mark.parametrize("t", [8.0, 512.0])
def test_dg_surrogate_gradient_and_hessian_are_exact(t):
    rng = np.random.default_rng(3)
    st = BlockStructure([[-1, 0], [-1, 0], [2, 2]])
    M = _random(rng, (3, 4, 4))
    dg = _DGNewton(DScaling(st), GScaling(st))
    scale = np.full(3, 5.0)

    def evaluate(zz):
        x = np.concatenate([zz[:, :2], np.zeros((3, 1))], axis=1)
        return _with_derivatives(dg.values(M, x, zz[:, 2:], t, scale))

    z = np.concatenate([0.3 * rng.standard_normal((3, 2)), 0.5 * rng.standard_normal((3, 2))], axis=1)
    _, grad, hess, _, _ = evaluate(z)
    num_grad, num_hess = _central_differences(evaluate, z, 4)
    np.testing.assert_allclose(grad, num_grad, rtol=0, atol=1e-7 * np.max(np.abs(grad)))
    np.testing.assert_allclose(hess, num_hess, rtol=0, atol=1e-6 * np.max(np.abs(hess)))


def test_osborne_start_decreases_the_block_frobenius_norm_to_its_minimum():
    # exact coordinate steps: every sweep lowers ‖D M D⁻¹‖_F, and after enough sweeps no single
    # block's scaling can lower it further (the coordinate-wise, hence global, minimum of this
    # convex function of log d)
    rng = np.random.default_rng(8)
    st = BlockStructure([[1, 1], [2, 2], [1, 1]])
    M = _random(rng, (6, 4, 4)) * np.array([1e3, 1.0, 1.0, 1e-3])[None, :, None]
    scaling = DScaling(st)
    frob = lambda xs: np.linalg.norm(scaling.scaled(M, xs), axis=(1, 2))  # noqa: E731
    norms = [frob(np.zeros((6, 3)))] + [frob(osborne_start(st, M, sweeps=k)) for k in (1, 2, 4, 12)]
    assert all(np.all(b <= a * (1 + 1e-14)) for a, b in zip(norms, norms[1:]))
    assert np.all(norms[-1] < 0.9 * norms[0])          # the badly scaled rows are balanced
    x = osborne_start(st, M, sweeps=3000)
    assert np.all(x[:, -1] == 0.0)
    for i in range(len(st) - 1):
        for h in (-1e-3, 1e-3):
            moved = x.copy()
            moved[:, i] += h
            assert np.all(frob(moved) >= frob(x) * (1 - 1e-12))
