r"""Linear algebra shared by the controller, the plant, planning and the structure report.

One singularity measure is used everywhere (:mod:`flatforce.margins`): the reciprocal
condition number in the 1-norm,

    rcond₁(A) = 1 / (‖A‖₁ ‖A⁻¹‖₁)  ∈ [0, 1]   (0 = singular, 1 = perfectly conditioned),

as LAPACK estimates it (``dgecon`` on the LU factors).  :func:`lu_solve` is the NumPy
path (scipy's LAPACK wrappers); the compiled kernels call the same routines
(:mod:`flatforce.kernels.lapack`).  :func:`linprog` is HiGHS for the small LPs of the force
distribution and of the plant's stick forces.
"""

from __future__ import annotations

import os
import threading
from types import SimpleNamespace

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


_HIGHS_STATUS = {"kOptimal": 0, "kTimeLimit": 1, "kIterationLimit": 1, "kInfeasible": 2, "kUnbounded": 3}
_SOLVERS = threading.local()  # {method: (pid, Highs)} per thread


def _highs(method: str):
    """A HiGHS instance of this thread and process for ``method``, reused from call to call:
    ``clearModel`` leaves it as a new one with its options (no model, basis or solution), without
    highspy's set-up of a new instance (about 85 µs; a plan's force distribution solves one LP per
    sample).  A forked process makes its own."""
    import highspy  # on use

    pid, h = getattr(_SOLVERS, method, (None, None))
    if pid == os.getpid():
        h.clearModel()
        return h
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    if method == "highs-ipm":
        h.setOptionValue("solver", "ipm")
    setattr(_SOLVERS, method, (os.getpid(), h))
    return h


def linprog(cost, A_ub, b_ub, bounds, method="highs"):
    """min costᵀz s.t. A_ub z ≤ b_ub, bounds, by HiGHS (highspy, the solver scipy's ``linprog``
    wraps, without its 1.4 ms of checks and conversions per call): a namespace with ``status``
    (0 optimal, 1 limit, 2 infeasible, 3 unbounded, 4 other: scipy's numbers), ``x`` and
    ``ineqlin.marginals``."""
    import highspy  # on use

    if method not in ("highs", "highs-ipm"):
        raise ValueError(f"LP method: 'highs' or 'highs-ipm', got {method!r}")
    h = _highs(method)
    inf = highspy.kHighsInf
    A = np.asarray(A_ub, dtype=float)
    m, nz = A.shape
    rows, cols = np.nonzero(A)  # row-major: the rows' entries in order
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = nz, m
    lp.col_cost_ = np.asarray(cost, dtype=float)
    lp.col_lower_ = np.array([-inf if lo is None else lo for lo, _ in bounds], dtype=float)
    lp.col_upper_ = np.array([inf if up is None else up for _, up in bounds], dtype=float)
    lp.row_lower_, lp.row_upper_ = np.full(m, -inf), np.asarray(b_ub, dtype=float)
    mat = lp.a_matrix_
    mat.format_ = highspy.MatrixFormat.kRowwise
    mat.num_col_, mat.num_row_ = nz, m
    mat.start_ = np.searchsorted(rows, np.arange(m + 1)).astype(np.int32)
    mat.index_, mat.value_ = cols.astype(np.int32), A[rows, cols]
    h.passModel(lp)
    h.run()
    status = _HIGHS_STATUS.get(h.getModelStatus().name, 4)
    sol = h.getSolution()
    x = np.array(sol.col_value) if status == 0 else None
    return SimpleNamespace(status=status, x=x, ineqlin=SimpleNamespace(marginals=np.array(sol.row_dual)))
