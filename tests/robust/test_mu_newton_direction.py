"""The damped Newton direction of the batched D / D-G searches (robustfdi.robust.mu_newton):
for more than two parameters a batch of Hessians that are all positive definite beyond the
eigenvalue floor is solved directly (LU) instead of through an eigendecomposition.  Checked
against the floored-eigendecomposition step computed here with ``np.linalg.eigh``."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st_

from robustfdi.robust import mu_newton
from robustfdi.robust.mu_newton import _newton_direction

_EPS = np.finfo(float).eps


def _floored_step(grad, hess):
    """The reference: −Q diag(1/max(w, 1e-10·max|w|)) Qᵀ g, clipped to the largest step."""
    w, Q = np.linalg.eigh(0.5 * (hess + np.swapaxes(hess, 1, 2)))
    w = np.maximum(w, 1e-10 * np.max(np.abs(w), axis=1)[:, None])
    step = -np.einsum("kij,kj->ki", Q, np.einsum("kji,kj->ki", Q, grad) / w)
    big = np.max(np.abs(step), axis=1)
    return step * np.minimum(1.0, mu_newton._MAX_STEP / big)[:, None]


def _spd(rng, nw, p, log10_condition):
    """Random symmetric positive definite matrices with condition numbers up to 10^log10_condition."""
    Q, _ = np.linalg.qr(rng.standard_normal((nw, p, p)))
    w = 10.0 ** rng.uniform(-log10_condition, 0.0, (nw, p))
    w[:, 0] = 1.0
    return (Q * w[:, None, :]) @ np.swapaxes(Q, 1, 2), w.min(axis=1)


@settings(max_examples=30, deadline=None)
@given(seed=st_.integers(0, 2 ** 31 - 1), p=st_.integers(3, 5), log10_condition=st_.sampled_from([0.5, 3.0, 6.0]))
def test_direct_solve_gives_the_floored_step_on_positive_definite_batches(seed, p, log10_condition):
    rng = np.random.default_rng(seed)
    H, smallest = _spd(rng, 40, p, log10_condition)
    g = rng.standard_normal((40, p)) * 10.0 ** rng.uniform(-8, 1, (40, 1))
    assert mu_newton._clear_of_floor(H)
    step, ref = _newton_direction(g, H), _floored_step(g, H)
    # both solve H s = −g backward stably: they differ by at most a few κ(H)·ε relative
    tolerance = 50.0 * p * _EPS / smallest * np.linalg.norm(ref, axis=1)
    assert np.all(np.linalg.norm(step - ref, axis=1) <= tolerance)
    assert np.all(np.einsum("ki,ki->k", step, g) < 0)          # a descent direction


@settings(max_examples=30, deadline=None)
@given(seed=st_.integers(0, 2 ** 31 - 1), p=st_.integers(3, 5), weak=st_.sampled_from([-1.0, 0.0, 1e-13, 1e-11]))
def test_a_batch_where_the_floor_acts_takes_the_floored_step(seed, p, weak):
    rng = np.random.default_rng(seed)
    H, _ = _spd(rng, 20, p, 2.0)
    # one matrix indefinite, singular or positive definite below the floor (1e-10·λ_max)
    Q, _ = np.linalg.qr(rng.standard_normal((p, p)))
    w = np.ones(p)
    w[-1] = weak
    H[7] = (Q * w) @ Q.T
    g = rng.standard_normal((20, p))
    assert not mu_newton._clear_of_floor(H)
    step, ref = _newton_direction(g, H), _floored_step(g, H)
    assert np.allclose(step, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    # the floored step is not −H⁻¹g there: the direction along the weak eigenvector is bounded
    assert np.all(np.einsum("ki,ki->k", step, g) < 0)
