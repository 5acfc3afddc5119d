r"""Linear algebra shared by the controller, the plant, planning and the structure report.

One singularity measure is used everywhere (:mod:`flatforce.margins`): the reciprocal
condition number in the 1-norm,

    rcond₁(A) = 1 / (‖A‖₁ ‖A⁻¹‖₁)  ∈ [0, 1]   (0 = singular, 1 = perfectly conditioned),

as LAPACK estimates it (``dgecon`` on the LU factors).  :func:`lu_solve` is the NumPy
path (scipy's LAPACK wrappers); the compiled kernels call the same routines
(:mod:`flatforce.kernels.lapack`).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack


def lu_solve(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Solve A x = b (dgesv) and return (x, rcond₁ estimate from dlange + dgecon).

    A singular A gives (NaN, 0); an empty one (x = [], 1)."""
    if A.shape[0] == 0:
        return np.zeros(0), 1.0
    lu, piv, x, info = lapack.dgesv(A, b)
    if info != 0:
        return np.full(A.shape[0], np.nan), 0.0
    anorm = lapack.dlange("1", A)
    rc, _ = lapack.dgecon(lu, anorm, norm="1")
    return x, float(rc)


def rcond(A: np.ndarray) -> float:
    """rcond₁(A), the margin of a square matrix (1 for an empty one, 0 for a singular one)."""
    return lu_solve(A, np.zeros(A.shape[0]))[1]


def det_sign(A: np.ndarray) -> float:
    """sign det A (±1, 0 for a singular A, 1 for an empty one)."""
    return float(np.linalg.slogdet(A)[0]) if A.size else 1.0
