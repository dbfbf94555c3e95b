"""The pieces of one gamma trial of hinfsyn against independent references.

* the ordered real Schur form (LAPACK dgees + dtrsen) against
  ``scipy.linalg.schur(sort='lhp')`` on random Hamiltonian matrices (the same T's spectrum
  order, the same stable count, the same invariant subspace);
* the Hamiltonians of HamiltonianPair (gamma-independent parts formed once) against the
  formulas of Zhou, Doyle & Glover (1996), section 17.1, written out per gamma;
* the direct LAPACK calls against numpy.linalg;
* near_axis_frequency (mirror candidates from the other half-plane only) against its
  definition over every other eigenvalue.
"""

import numpy as np
import pytest
import scipy.linalg
from hypothesis import assume, given, settings, strategies as st

from robustfdi.robust.hinf import _prepare
from robustfdi.robust.hinf_feasibility import HamiltonianPair
from robustfdi.robust.hinf_lapack import (complex_solve, condition_number, eigh, eigvals, eigvalsh, singular_values,
                                         solve, svd)
from robustfdi.robust.hinf_riccati import RiccatiFailure, _ordered_schur, near_axis_frequency

from test_hinf import random_test_plant


def random_hamiltonian(seed, n):
    rng = np.random.default_rng(seed)
    F = rng.standard_normal((n, n))
    G = rng.standard_normal((n, n))
    Q = rng.standard_normal((n, n))
    return np.block([[F, G + G.T], [Q + Q.T, -F.T]])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 12))
def test_ordered_schur_equals_scipy_sorted_schur(seed, n):
    H = random_hamiltonian(seed, n)
    try:
        T_ref, Z_ref, sdim_ref = scipy.linalg.schur(H, sort="lhp")
    except np.linalg.LinAlgError:
        with pytest.raises(RiccatiFailure):
            _ordered_schur(H, "X")
        return
    Z, eigenvalues, sdim = _ordered_schur(H, "X")
    assert sdim == sdim_ref
    np.testing.assert_array_equal(Z, Z_ref)
    # the eigenvalues in the order of the Schur form: a pair from each 2x2 block
    reference = scipy.linalg.eigvals(T_ref)
    np.testing.assert_allclose(np.sort_complex(eigenvalues[:sdim]), np.sort_complex(reference[reference.real < 0]),
                               rtol=1e-10, atol=1e-12 * np.abs(H).max())
    assert np.all(eigenvalues[:sdim].real < 0) and np.all(eigenvalues[sdim:].real >= 0)
    # the leading sdim Schur vectors span an invariant subspace: H Z1 = Z1 T11
    Z1 = Z[:, :sdim]
    np.testing.assert_allclose(H @ Z1, Z1 @ (Z1.T @ H @ Z1), atol=1e-10 * np.abs(H).sum(axis=0).max())


def zdg_hamiltonians(p, gamma):
    """H_X and H_Y of ZDG section 17.1 (general D11), formed directly at gamma."""
    n = p.A.shape[0]
    p1, m1 = p.D11.shape
    R = p.D1_.T @ p.D1_ - np.diag(np.r_[np.full(m1, gamma**2), np.zeros(p.D1_.shape[1] - m1)])
    Rt = p.D_1 @ p.D_1.T - np.diag(np.r_[np.full(p1, gamma**2), np.zeros(p.D_1.shape[0] - p1)])
    Hx = (np.block([[p.A, np.zeros((n, n))], [-p.C1.T @ p.C1, -p.A.T]])
          - np.vstack([p.B, -p.C1.T @ p.D1_]) @ np.linalg.inv(R) @ np.hstack([p.D1_.T @ p.C1, p.B.T]))
    Hy = (np.block([[p.A.T, np.zeros((n, n))], [-p.B1 @ p.B1.T, -p.A]])
          - np.vstack([p.C.T, -p.B1 @ p.D_1.T]) @ np.linalg.inv(Rt) @ np.hstack([p.D_1 @ p.B1.T, p.C]))
    return Hx, Hy, R, Rt


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 6), nz=st.integers(0, 2), nw=st.integers(0, 2),
       nmeas=st.integers(1, 2), ncon=st.integers(1, 2), gamma=st.floats(1.5, 50.0))
def test_hamiltonian_pair_matches_the_zdg_formulas(seed, n, nz, nw, nmeas, ncon, gamma):
    P = random_test_plant(seed, n, nz, nw, nmeas, ncon, 0.3)
    p = _prepare(P, nmeas, ncon, None, 1).p
    gamma = gamma * max(1.0, 2.0 * np.abs(p.D11).sum())   # R and Rt invertible
    ours = HamiltonianPair(p).at(gamma)
    for H, H_ref in zip(ours, zdg_hamiltonians(p, gamma)):
        np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-9 * max(1.0, np.abs(H_ref).max()))
    Hx, Hy = ours[:2]
    for H in (Hx, Hy):     # exactly Hamiltonian-structured: H22 = -H11'
        np.testing.assert_array_equal(H[n:, n:], -H[:n, :n].T)


def test_direct_lapack_calls_match_numpy():
    rng = np.random.default_rng(7)
    A, B = rng.standard_normal((9, 9)), rng.standard_normal((9, 4))
    np.testing.assert_allclose(solve(A, B), np.linalg.solve(A, B), rtol=1e-12)
    S = A + A.T
    np.testing.assert_allclose(eigvalsh(S), np.linalg.eigvalsh(S), rtol=1e-12, atol=1e-12)
    w, V = eigh(S)
    np.testing.assert_allclose(S @ V, V * w, atol=1e-12 * np.abs(S).max())
    np.testing.assert_allclose(V.T @ V, np.eye(9), atol=1e-13)
    with pytest.raises(np.linalg.LinAlgError):
        solve(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones((2, 1)))
    assert solve(np.zeros((0, 0)), np.zeros((0, 3))).shape == (0, 3)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 30), symmetric=st.booleans())
def test_direct_eigenvalues_are_numpys_to_the_bit(seed, n, symmetric):
    """hinf_lapack.eigvals (dgeev, no eigenvectors) returns np.linalg.eigvals' values in its order,
    so the stability and axis verdicts built on it are those of numpy's."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-4, 4, (n, 1))
    if symmetric:
        A = A + A.T                 # real spectrum: numpy returns it as a real array
    np.testing.assert_array_equal(eigvals(A), np.linalg.eigvals(A).astype(complex))
    assert eigvals(np.zeros((0, 0))).shape == (0,)
    A[0, 0] = np.nan
    with pytest.raises(np.linalg.LinAlgError):
        eigvals(A)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.integers(1, 40), n=st.integers(1, 40), singular=st.booleans())
def test_direct_svd_and_solves_are_numpys_to_the_bit(seed, m, n, singular):
    """singular_values, svd, condition_number and complex_solve (dgesdd / zgesdd with numpy's
    workspace, zgesv) return numpy's numbers to the bit, so every verdict and value built on
    them (the certificate's LU values at the peak, its condition test, the rank tests) is the one
    numpy's would give."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((m, n)) * 10.0 ** rng.uniform(-4, 4, (m, 1))
    if singular:
        M[-1] = 0.0
    np.testing.assert_array_equal(singular_values(M), np.linalg.svd(M, compute_uv=False))
    for ours, numpys in zip(svd(M), np.linalg.svd(M)):
        np.testing.assert_array_equal(ours, numpys)
    Z = M + 1j * rng.standard_normal((m, n))
    np.testing.assert_array_equal(singular_values(Z), np.linalg.svd(Z, compute_uv=False))
    S = rng.standard_normal((m, m)) * 10.0 ** rng.uniform(-4, 4, (m, 1))
    if singular:
        S[-1] = 0.0
    assert condition_number(S) == np.linalg.cond(S)
    pencil = 1j * rng.uniform(0.0, 10.0) * np.eye(m) - S
    B = rng.standard_normal((m, 3)).astype(complex)
    try:
        expected = np.linalg.solve(pencil, B)
    except np.linalg.LinAlgError:
        with pytest.raises(np.linalg.LinAlgError):
            complex_solve(pencil, B)
    else:
        np.testing.assert_array_equal(complex_solve(pencil, B), expected)
    assert singular_values(np.zeros((0, 3))).shape == (0,)
    M[0, 0] = np.inf
    with pytest.raises(np.linalg.LinAlgError):
        singular_values(M)


def near_axis_by_definition(eigenvalues, axis_tol):
    """The near-axis test over all pairs: |Re| <= axis_tol |lambda|, or no other eigenvalue
    within |Re lambda| of the mirror image -conj(lambda)."""
    on_axis = np.abs(eigenvalues.real) <= axis_tol * np.abs(eigenvalues)
    for i, lam in enumerate(eigenvalues):
        others = np.delete(eigenvalues, i)
        on_axis[i] |= not np.any(np.abs(others + np.conj(lam)) < abs(lam.real))
    return float(np.abs(eigenvalues[on_axis].imag).min()) if on_axis.any() else None


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 12), axis_scale=st.sampled_from([0.0, 1e-12, 1e-9, 1e-6]))
def test_near_axis_frequency_equals_its_definition_over_all_pairs(seed, n, axis_scale):
    # a Hamiltonian spectrum, with some eigenvalues moved next to the axis (a partner or
    # none) and some mirror images perturbed or dropped
    rng = np.random.default_rng(seed)
    eigenvalues = np.linalg.eigvals(random_hamiltonian(seed, n)).astype(complex)   # real when every eigenvalue is
    moved = rng.random(eigenvalues.size) < 0.3
    eigenvalues[moved] = (axis_scale * rng.standard_normal(np.count_nonzero(moved))
                          + 1j * eigenvalues[moved].imag)
    perturbed = rng.random(eigenvalues.size) < 0.2
    eigenvalues[perturbed] *= 1.0 + 1e-3 * rng.standard_normal(np.count_nonzero(perturbed))
    eigenvalues = eigenvalues[rng.random(eigenvalues.size) < 0.9]
    for axis_tol in (1e-9, 1e-3):
        assert near_axis_frequency(eigenvalues, axis_tol) == near_axis_by_definition(eigenvalues, axis_tol)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 6), nz=st.integers(0, 2), nw=st.integers(0, 2),
       nmeas=st.integers(1, 2), ncon=st.integers(1, 2))
def test_search_closing_at_half_rtol_is_a_prefix_of_the_quarter_rtol_search(seed, n, nz, nw, nmeas, ncon):
    """hinfsyn's search stops at rtol/2 with the trials of a search to rtol/4: its gammas are
    the first ones of that search (the same numbers), it ends as soon as the bracket is within
    rtol/2, and both ends are tested gammas with the right verdicts."""
    from robustfdi.errors import InfeasibleError
    from robustfdi.robust.hinf_gamma_search import narrow_bracket

    # no exogenous channels: the Riccati equations degenerate (R singular; excluded as in test_hinf)
    assume(nz + nw > 0)
    rtol = 1e-3
    P = random_test_plant(seed, n, nz, nw, nmeas, ncon, 0.3)
    runs = []
    for width, spacing in ((0.25 * rtol, None), (0.5 * rtol, 0.25 * rtol)):
        search = _prepare(P, nmeas, ncon, None, 200)
        try:
            bracket = narrow_bracket(search, *search.bracket(None), width, spacing)
        except InfeasibleError:
            return
        runs.append((bracket, search))
    ((quarter_low, quarter_high), quarter), ((low, high), half) = runs
    gammas = [t.gamma for t in half.history]
    assert gammas == [t.gamma for t in quarter.history][:len(gammas)]
    assert high <= low * (1.0 + 0.5 * rtol)
    verdicts = {t.gamma: t.feasible for t in half.history}
    assert verdicts[high] and (low not in verdicts or not verdicts[low])
    # the search to rtol/4 only went on narrowing the same bracket
    assert low <= quarter_low <= quarter_high <= high
