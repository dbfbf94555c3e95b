"""Direct LAPACK calls for the small dense matrices of the H-infinity synthesis.

``numpy.linalg``'s wrappers check and convert their arguments at a cost (about 5 to 15
microseconds a call) comparable to the factorization of a 13 x 13 matrix, and one gamma
trial of :func:`robustfdi.robust.hinf.hinfsyn` makes a dozen such calls (and the
Levenberg-Marquardt steps of the D-scale fits in :mod:`robustfdi.robust.dscale`, a 9 x 9
solve each, thousands per D-K run).  These call
``scipy.linalg.lapack`` (dgesv, dsyevd, dgeev) on real float64 arrays and fail as
``numpy.linalg`` does: ``numpy.linalg.LinAlgError`` where LAPACK reports a singular
matrix or no convergence.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgeev, dgesv, dsyevd

__all__ = ["solve", "eigvals", "eigvalsh", "eigh"]


def solve(A, B):
    """A^-1 B by LU with partial pivoting (dgesv); LinAlgError if A is exactly singular."""
    if A.shape[0] == 0:
        return np.zeros(B.shape)
    _, _, X, info = dgesv(A, B)
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return X


def eigvals(A):
    """Eigenvalues (complex) of the real square A: dgeev without eigenvectors, the values and
    order of ``np.linalg.eigvals``, and its LinAlgError on non-finite entries."""
    if A.shape[0] == 0:
        return np.zeros(0, dtype=complex)
    if not np.isfinite(A).all():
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
