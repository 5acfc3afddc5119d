r"""LAPACK from numba: dgetrf / dgetrs / dgecon of scipy's ``cython_lapack``.

The symbols are registered with LLVM by name (``llvmlite.binding.add_symbol``) when this
module is imported, so kernels that call them can be cached on disk (``cache=True``):
the cached machine code refers to the name, not to an address of this process.

:func:`lapack_lu_solve` solves A x = b in place and returns the 1-norm reciprocal condition
estimate rcond₁ = 1 / (‖A‖₁ ‖A⁻¹‖₁) (LAPACK's estimate of ‖A⁻¹‖₁, as ``dgecon``).
"""

from __future__ import annotations

import llvmlite.binding as _ll
import numpy as np
from numba import njit, types
from numba.extending import get_cython_function_address

for _name in ("dgetrf", "dgetrs", "dgecon"):
    _ll.add_symbol(f"flatforce_{_name}", get_cython_function_address("scipy.linalg.cython_lapack", _name))

_i32p = types.CPointer(types.int32)
_f64p = types.CPointer(types.float64)
_chp = types.CPointer(types.int8)
dgetrf = types.ExternalFunction("flatforce_dgetrf", types.void(_i32p, _i32p, _f64p, _i32p, _i32p, _i32p))
dgetrs = types.ExternalFunction(
    "flatforce_dgetrs", types.void(_chp, _i32p, _i32p, _f64p, _i32p, _i32p, _f64p, _i32p, _i32p)
)
dgecon = types.ExternalFunction(
    "flatforce_dgecon", types.void(_chp, _i32p, _f64p, _i32p, _f64p, _f64p, _f64p, _i32p, _i32p)
)


@njit(cache=True, error_model="numpy")
def norm1(At):
    """‖A‖₁, the largest column sum of |A|, for A column-major in At (column j is row j)."""
    anorm = 0.0
    for j in range(At.shape[0]):
        s = 0.0
        for i in range(At.shape[1]):
            s += abs(At[j, i])
        anorm = max(anorm, s)
    return anorm


@njit(cache=True, error_model="numpy")
def lapack_lu_solve(At, b, iwork, fwork):
    r"""Solve A x = b (n × n) in place by LU with partial pivoting; return rcond₁.

    Args:
        At: Aᵀ as a C-ordered n × n array (that is A in column-major order); overwritten by
            the LU factors.
        b: the right-hand side (n,); overwritten by x.
        iwork: int32 work array, length ≥ 2 n + 4 (the pivots stay in ``iwork[4:4+n]``).
        fwork: float64 work array, length ≥ 4 n + 2.

    Returns 1 for n = 0 and 0 for an exactly singular A (b is then left unsolved).
    """
    n = At.shape[0]
    if n == 0:
        return 1.0
    anorm = norm1(At)
    iwork[0] = n
    iwork[1] = 1
    iwork[2] = 0
    nn = iwork[0:1].ctypes
    info = iwork[2:3]
    ipiv = iwork[4 : 4 + n]
    dgetrf(nn, nn, At.ctypes, nn, ipiv.ctypes, info.ctypes)
    if info[0] != 0:
        return 0.0
    code = np.empty(1, dtype=np.int8)
    code[0] = 49  # '1': the 1-norm
    fwork[0] = anorm
    dgecon(code.ctypes, nn, At.ctypes, nn, fwork[0:1].ctypes, fwork[1:2].ctypes, fwork[2:].ctypes,
           iwork[4 + n :].ctypes, info.ctypes)  # fmt: skip
    code[0] = 78  # 'N': no transpose
    dgetrs(code.ctypes, nn, iwork[1:2].ctypes, At.ctypes, nn, ipiv.ctypes, b.ctypes, nn, info.ctypes)
    return fwork[1]


@njit(cache=True, error_model="numpy")
def lapack_lu_resolve(LUt, ipiv, b, iwork):
    """Solve A x = b in place with the factors of an earlier :func:`lapack_lu_solve` (LUt, ipiv)."""
    n = LUt.shape[0]
    if n == 0:
        return
    iwork[0] = n
    iwork[1] = 1
    nn = iwork[0:1].ctypes
    code = np.empty(1, dtype=np.int8)
    code[0] = 78
    dgetrs(code.ctypes, nn, iwork[1:2].ctypes, LUt.ctypes, nn, ipiv.ctypes, b.ctypes, nn, iwork[2:3].ctypes)
