"""Direct LAPACK calls for the small dense matrices of the H-infinity synthesis.

``numpy.linalg``'s wrappers check and convert their arguments at a cost (about 5 to 15
microseconds a call) comparable to the factorization of a 13 x 13 matrix, and one gamma
trial of :func:`robustfdi.robust.hinf.hinfsyn` makes a dozen such calls (and the
Levenberg-Marquardt steps of the D-scale fits in :mod:`robustfdi.robust.dscale`, a 9 x 9
solve each, thousands per D-K run).  These call
``scipy.linalg.lapack`` (dgesv, zgesv, dsyevd, dgeev, dgesdd, zgesdd) and fail as
``numpy.linalg`` does: ``numpy.linalg.LinAlgError`` where LAPACK reports a singular
matrix or no convergence.  Each returns numpy's numbers to the bit (the same LAPACK
routine with the same workspace: the SVDs query it as numpy does; tests/robust/test_hinf_trial.py
checks every one against numpy on random matrices).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgeev, dgesdd, dgesdd_lwork, dgesv, dsyevd, zgesdd, zgesdd_lwork, zgesv

__all__ = ["all_finite", "solve", "complex_solve", "eigvals", "eigvalsh", "eigh", "singular_values", "svd",
           "condition_number", "frobenius_bound", "exceeds_norm", "condition_exceeds", "identity_minus",
           "identity_plus"]


def all_finite(M):
    """Whether every entry of M is finite (a count of the finite entries: the verdict of
    ``np.isfinite(M).all()`` without the reduction machinery, which costs microseconds here)."""
    return np.count_nonzero(np.isfinite(M)) == M.size


def solve(A, B):
    """A^-1 B by LU with partial pivoting (dgesv); LinAlgError if A is exactly singular."""
    if A.shape[0] == 0:
        return np.zeros(B.shape)
    _, _, X, info = dgesv(A, B)
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return X


def complex_solve(A, B):
    """A^-1 B for a complex square A (zgesv): ``np.linalg.solve``'s values for one matrix,
    LinAlgError if A is exactly singular."""
    if A.shape[0] == 0:
        return np.zeros(B.shape, dtype=complex)
    _, _, X, info = zgesv(A, B)
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return X


_WORKSPACE = {}      # (kind, m, n, compute_uv) -> lwork of the LAPACK query, as numpy sizes it


def _workspace(kind, m, n, compute_uv):
    key = (kind, m, n, compute_uv)
    if key not in _WORKSPACE:
        query = dgesdd_lwork if kind == "d" else zgesdd_lwork
        work, info = query(m, n, compute_uv=compute_uv, full_matrices=1)
        _WORKSPACE[key] = max(int(np.real(work)), 1)
    return _WORKSPACE[key]


def singular_values(M):
    """Singular values, descending, of the real or complex matrix M (dgesdd / zgesdd without
    vectors, with the queried workspace: ``np.linalg.svd(M, compute_uv=False)``'s values);
    an empty array for an empty M."""
    if M.size == 0:
        return np.zeros(0)
    if not all_finite(M):
        raise np.linalg.LinAlgError("SVD did not converge")
    kind = "z" if M.dtype.kind == "c" else "d"
    routine = zgesdd if kind == "z" else dgesdd
    _, s, _, info = routine(M, compute_uv=0, lwork=_workspace(kind, *M.shape, 0))
    if info > 0:
        raise np.linalg.LinAlgError("SVD did not converge")
    return s


def svd(M):
    """(U, s, Vt), full matrices, of the real M (dgesdd with the queried workspace:
    ``np.linalg.svd(M)``'s values; numpy's own call for an empty M)."""
    if M.size == 0:
        return np.linalg.svd(M)
    if not all_finite(M):
        raise np.linalg.LinAlgError("SVD did not converge")
    U, s, Vt, info = dgesdd(M, compute_uv=1, full_matrices=1, lwork=_workspace("d", *M.shape, 1))
    if info > 0:
        raise np.linalg.LinAlgError("SVD did not converge")
    return U, s, Vt


def condition_number(M):
    """2-norm condition number s_max / s_min of the nonempty square M as ``np.linalg.cond(M)``
    forms it (inf where s_min is 0).

    A finite 1 x 1 M (the loop of a single-input controller) has the one singular value |m|,
    so the value is 1, or inf for m = 0, without the SVD; a non-finite one goes to the SVD,
    which raises as numpy's does."""
    if M.shape == (1, 1):
        magnitude = abs(M[0, 0])
        if magnitude < np.inf:
            return 1.0 if magnitude > 0 else float("inf")
    s = singular_values(M)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def frobenius_bound(M, margin=1e-12):
    """||M||_F (1 + margin): at least the largest of :func:`singular_values` (0 for an empty M).

    ||M||_2 <= ||M||_F, and the computed largest singular value and sum of squares lie within
    a few hundred eps of the exact ones for the matrices here (sizes below ~100), far inside
    ``margin`` (1e-12): a number above the bound exceeds the SVD's value, so a test
    ``x > ||M||_2`` that x passes against the bound needs no SVD and has the SVD's verdict."""
    if M.size == 0:
        return 0.0
    squares = M.real * M.real + M.imag * M.imag if M.dtype.kind == "c" else M * M
    return float(np.sqrt(np.add.reduce(squares, axis=None))) * (1.0 + margin)


def exceeds_norm(value, M):
    """``value > ||M||_2`` (the largest of :func:`singular_values`, 0 for an empty M), the SVD's
    verdict to the bit; the SVD only where :func:`frobenius_bound` does not settle it."""
    if M.size == 0:
        return value > 0.0
    return value > frobenius_bound(M) or value > singular_values(M)[0]


def eigvals(A):
    """Eigenvalues (complex) of the real square A: dgeev without eigenvectors, the values and
    order of ``np.linalg.eigvals``, and its LinAlgError on non-finite entries."""
    if A.shape[0] == 0:
        return np.zeros(0, dtype=complex)
    if not all_finite(A):
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs")
    real, imag, _, _, info = dgeev(A, compute_vl=0, compute_vr=0)
    if info > 0:
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    return real + 1j * imag


def eigvalsh(S):
    """Eigenvalues, ascending, of the symmetric matrix S (dsyevd on its lower triangle)."""
    return _symmetric(S, 0)[0]


def eigh(S):
    """(eigenvalues ascending, orthonormal eigenvectors as columns) of the symmetric S (dsyevd)."""
    return _symmetric(S, 1)


def _symmetric(S, compute_v):
    w, V, info = dsyevd(S, compute_v=compute_v, lower=1)
    if info > 0:
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    return w, V


def condition_exceeds(M, limit, *, trust_limit=1e10):
    """``s_max > limit s_min`` for the singular values of the nonempty square M (the SVD's
    verdict to the bit), with the SVD only where the bound ||M||_F ||M^-1||_F >= cond(M) does
    not settle it.

    M^-1 comes from an LU solve (dgesv); where the bound is at most min(limit / 2,
    trust_limit) (1e10), the inverse's relative error (about n eps cond(M), below 1e-3 for n
    up to ~100) and the SVD's (the same order for s_min) cannot bring the SVD's ratio to limit,
    so the verdict is False; otherwise (or where the LU finds M singular) the SVD decides."""
    if M.shape[0] == M.shape[1] and M.size:
        try:
            inverse = solve(M, np.eye(M.shape[0]))
        except np.linalg.LinAlgError:
            inverse = None
        if inverse is not None:
            bound = frobenius_bound(M, 0.0) * frobenius_bound(inverse, 0.0)
            if bound <= min(0.5 * limit, trust_limit):
                return False
    s = singular_values(M)
    return bool(s[0] > limit * s[-1])


def _diagonal(M):
    """The diagonal of each trailing square matrix of the fresh C-ordered M, as a writable view."""
    n = M.shape[-1]
    return M.reshape(M.shape[:-2] + (n * n,))[..., ::n + 1]


def identity_minus(M, scale=1.0):
    """``scale * np.eye(n) - M`` for a square M or a stack (..., n, n), real or complex, scale
    > 0: the same numbers (0 - m off the diagonal, scale - m on it) without forming I."""
    out = np.subtract(0.0, M)
    _diagonal(out)[...] += scale
    return out


def identity_plus(M):
    """``np.eye(n) + M`` for a square M or a stack (..., n, n): the same numbers (0 + m off the
    diagonal, 1 + m on it) without forming I."""
    out = np.add(M, 0.0)
    _diagonal(out)[...] += 1.0
    return out
