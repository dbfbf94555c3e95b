"""The shortcuts of the H-infinity certificate and assumptions against their numpy references.

* ``all_finite`` (a count of the finite entries) is ``np.isfinite(M).all()``;
* ``identity_minus`` and ``identity_plus`` (I without forming it) give numpy's numbers, signs of
  zeros included;
* ``condition_exceeds`` (an SVD only where ||M||_F ||M^-1||_F does not settle cond(M) > limit),
  ``condition_number`` of a 1 x 1 matrix (no SVD) and ``exceeds_norm`` (the SVD only where
  ||M||_F does not settle ``value > ||M||_2``) give numpy's verdicts and values to the bit;
* ``norms._axis_crossings`` (the mirror test on the two half-planes first) gives the crossings
  of the full pairwise definition, on Hamiltonian spectra with eigenvalues moved next to the
  axis and mirror images perturbed or dropped, and on those of random stable systems;
* ``norms._checked_peak``'s start level and frequency are the larger of numpy's sigma_max at
  the claimed peak and at w = 0.
"""

import control
import numpy as np
from hypothesis import given, settings, strategies as st

from robustfdi.robust import norms
from robustfdi.robust.frequency_response import balanced_realization
from robustfdi.robust.hinf_lapack import (all_finite, condition_exceeds, condition_number, exceeds_norm,
                                         frobenius_bound, identity_minus, identity_plus)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 100_000), scale=st.sampled_from([0.0, 1e-300, 1e-8, 1.0, 1e200]))
def test_one_by_one_condition_number_is_numpys(seed, scale):
    value = np.random.default_rng(seed).standard_normal() * scale
    M = np.array([[value]])
    assert condition_number(M) == np.linalg.cond(M)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 100_000), m=st.integers(0, 8), n=st.integers(0, 8), rank_one=st.booleans(),
       complex_entries=st.booleans(), offset=st.sampled_from([-1e-3, -1e-15, 0.0, 1e-15, 1e-3]))
def test_exceeds_norm_is_the_svd_verdict(seed, m, n, rank_one, complex_entries, offset):
    """value > ||M||_2 with numpy's 2-norm, for values next to ||M||_2 and ||M||_F (a rank-one
    M has ||M||_2 = ||M||_F, where the Frobenius bound must not decide alone)."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((m, n))
    if complex_entries:
        M = M + 1j * rng.standard_normal((m, n))
    if rank_one and m and n:
        M = np.outer(M[:, 0], M[0])
    norm_2 = float(np.linalg.norm(M, 2)) if M.size else 0.0
    norm_f = float(np.linalg.norm(M)) if M.size else 0.0
    assert frobenius_bound(M) >= norm_2
    for value in (norm_2 * (1.0 + offset), norm_f * (1.0 + offset), norm_2 + offset):
        assert exceeds_norm(value, M) == (value > norm_2)


def crossings_by_definition(eig, axis_tol):
    """The candidates of _imaginary_axis_frequencies over every pair of eigenvalues."""
    on_axis = np.abs(eig.real) <= axis_tol * np.maximum(1.0, np.abs(eig))
    distance = np.abs(eig[None, :] + eig.conj()[:, None])
    np.fill_diagonal(distance, np.inf)
    candidates = on_axis | (distance.min(axis=1) > np.abs(eig.real))
    return np.unique(np.abs(eig[candidates].imag)) if candidates.any() else np.zeros(0)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 12), axis_scale=st.sampled_from([0.0, 1e-12, 1e-9, 1e-6]),
       mirror_noise=st.sampled_from([1e-14, 1e-8, 1e-3, 0.5]), moved_share=st.sampled_from([0.0, 0.2]))
def test_axis_crossings_equal_the_full_pairwise_test_on_perturbed_spectra(seed, n, axis_scale, mirror_noise,
                                                                          moved_share):
    rng = np.random.default_rng(seed)
    F, G, Q = (rng.standard_normal((n, n)) for _ in range(3))
    eig = np.linalg.eigvals(np.block([[F, G + G.T], [Q + Q.T, -F.T]])).astype(complex)
    moved = rng.random(eig.size) < moved_share
    eig[moved] = axis_scale * rng.standard_normal(np.count_nonzero(moved)) + 1j * eig[moved].imag
    perturbed = rng.random(eig.size) < 0.3
    eig[perturbed] *= 1.0 + mirror_noise * rng.standard_normal(np.count_nonzero(perturbed))
    eig = eig[rng.random(eig.size) < 0.9]
    if eig.size == 0:
        return
    for axis_tol in (1e-7, 1e-3):
        np.testing.assert_array_equal(norms._axis_crossings(eig, axis_tol), crossings_by_definition(eig, axis_tol))


def random_stable_system(rng, n, m, p):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.05, 2.0)) * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), 0.3 * rng.standard_normal((p, m))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 10), m=st.integers(1, 3), p=st.integers(1, 3),
       level=st.sampled_from([0.5, 0.99, 1.0, 1.01, 2.0]))
def test_axis_crossings_equal_the_full_pairwise_test(seed, n, m, p, level):
    """On Hamiltonians of random stable systems at levels below, at and above the norm (where
    eigenvalues sit on the axis, next to it, or clear of it)."""
    rng = np.random.default_rng(seed)
    A, B, C, D = random_stable_system(rng, n, m, p)
    peak, _ = norms.hinf_norm(control.ss(A, B, C, D))
    gamma = max(level * peak, 1.001 * float(np.linalg.norm(D, 2)))
    spectrum = []
    crossings = norms._imaginary_axis_frequencies(A, B, C, D, gamma, 1e-7, spectrum)
    np.testing.assert_array_equal(crossings, crossings_by_definition(spectrum[0], 1e-7))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 10), m=st.integers(1, 3), p=st.integers(1, 3),
       claim_at_zero=st.booleans())
def test_checked_peak_starts_from_the_larger_lu_value(seed, n, m, p, claim_at_zero):
    """The level of the Hamiltonian test is max(sigma_max G(j w0), sigma_max G(0)) with numpy's
    SVD values (w0 the claim's frequency; the claim itself set to the LU value there, so that
    the check proceeds to the upper bound), and the accepted peak starts there."""
    rng = np.random.default_rng(seed)
    A, B, C, D = random_stable_system(rng, n, m, p)
    Ab, Bb, Cb = balanced_realization(A, B, C)
    w0 = 0.0 if claim_at_zero else float(np.abs(np.linalg.eigvals(A)).max() * rng.uniform(0.01, 2.0))
    responses = [D + Cb @ np.linalg.solve(1j * w * np.eye(n) - Ab, Bb) for w in (w0, 0.0)]
    sigmas = [np.linalg.svd(G, compute_uv=False)[0] for G in responses]
    if sigmas[0] <= np.linalg.norm(D, 2):
        return
    result = norms._checked_peak(Ab, Bb, Cb, D, sigmas[0], w0, rtol=1e-8, axis_tol=1e-7, agree_tol=1e-6,
                                 near_axis_tol=1e-3)
    if result is None:
        return                                  # a higher peak elsewhere: hinf_norm decides instead
    start = max(sigmas)
    assert result[0] >= start
    if result[0] == start:
        assert result[1] == (0.0 if sigmas[1] > sigmas[0] else w0)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(0, 6), stack=st.integers(0, 3), complex_entries=st.booleans(),
       scale=st.sampled_from([1.0, 2.9, 1e-300, 1e300]))
def test_identity_shifts_are_numpys_to_the_sign_of_zero(seed, n, stack, complex_entries, scale):
    """identity_minus(M, scale) = scale I - M and identity_plus(M) = I + M as numpy forms them,
    on matrices with zeros of both signs (compared bit by bit, signs of zeros included)."""
    rng = np.random.default_rng(seed)
    shape = ((stack,) if stack else ()) + (n, n)
    M = rng.standard_normal(shape) * (rng.random(shape) < 0.6)
    M[rng.random(shape) < 0.2] = -0.0
    if complex_entries:
        M = M + 1j * (rng.standard_normal(shape) * (rng.random(shape) < 0.5))

    def same_bits(a, b):
        return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(
            a.view(np.float64 if a.dtype == float else np.complex128).view(np.uint64),
            b.view(np.float64 if b.dtype == float else np.complex128).view(np.uint64))

    assert same_bits(identity_minus(M, scale), scale * np.eye(n) - M)
    assert same_bits(identity_minus(M), np.eye(n) - M)
    assert same_bits(identity_plus(M), np.eye(n) + M)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), m=st.integers(0, 6), n=st.integers(0, 6),
       bad=st.sampled_from([None, np.nan, np.inf, -np.inf]), scale=st.sampled_from([1.0, 1e300]),
       complex_entries=st.booleans())
def test_all_finite_is_numpys_verdict(seed, m, n, bad, scale, complex_entries):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((m, n)) * scale
    if complex_entries:
        M = M + 1j * rng.standard_normal((m, n))
    if bad is not None and M.size:
        M.flat[int(rng.integers(M.size))] = bad
    assert all_finite(M) == bool(np.isfinite(M).all())


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 30), log_cond=st.floats(0.0, 13.0),
       ratio=st.sampled_from([0.01, 0.5, 0.999, 1.0, 1.001, 2.0, 100.0]), singular=st.booleans())
def test_condition_exceeds_is_the_svd_verdict(seed, n, log_cond, ratio, singular):
    """s_max > limit s_min with numpy's singular values, for matrices of condition 1 to 1e13
    (balanced or not: rows scaled) and limits around their condition number."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    M = (U * np.logspace(0.0, -log_cond, n)) @ V.T
    M *= 10.0 ** rng.uniform(-3, 3, (n, 1))
    if singular:
        M[-1] = 0.0
    s = np.linalg.svd(M, compute_uv=False)
    cond = s[0] / s[-1] if s[-1] > 0 else np.inf
    limit = 1e9 if not np.isfinite(cond) else max(cond * ratio, 1.0)
    assert condition_exceeds(M, limit) == bool(s[0] > limit * s[-1])
