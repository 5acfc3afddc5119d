r"""LU solves with the 1-norm condition estimate, compiled, for the small matrices of a step.

:func:`lu_solve` solves A x = b and returns rcond₁ = 1 / (‖A‖₁ est‖A⁻¹‖₁): the same
factorization as LAPACK's ``dgetrf`` (partial pivoting by the first largest |a_ik|, row
interchanges recorded 1-based in ``iwork[4:4+n]``), the same substitutions as ``dgetrs`` and
the same estimator as ``dgecon`` (Higham's ``dlacn2`` iteration on U⁻¹L⁻¹, with plain
triangular solves where ``dgecon`` uses the overflow-guarded ``dlatrs``: equal for every
matrix that is not within a factor 1e-300 of overflow).  Written out here because for
n ≤ :data:`NATIVE_MAX` a LAPACK call through a pointer costs more than the arithmetic
(1.3 µs against 0.05 µs at n = 2, measured); above it the LAPACK routines are called.

Storage as in :mod:`flatforce.kernels.lapack`: ``At`` is Aᵀ C-ordered, that is A
column-major, A[i, j] = At[j, i]; it is overwritten by the factors.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .lapack import lapack_lu_resolve, lapack_lu_solve, norm1

NATIVE_MAX = 24
"""Largest n solved by the code here; LAPACK above."""


@njit(cache=True, error_model="numpy")
def _factor(At, ipiv):
    """dgetrf on A (column-major in At): returns False at an exactly zero pivot."""
    n = At.shape[0]
    ok = True
    for k in range(n):
        p, mx = k, abs(At[k, k])
        for i in range(k + 1, n):
            a = abs(At[k, i])
            if a > mx:
                p, mx = i, a
        ipiv[k] = p + 1
        if At[k, p] == 0.0:
            ok = False
            continue
        if p != k:
            for j in range(n):
                At[j, k], At[j, p] = At[j, p], At[j, k]
        inv = 1.0 / At[k, k]
        for i in range(k + 1, n):
            At[k, i] *= inv
        for j in range(k + 1, n):
            f = At[j, k]
            if f != 0.0:
                for i in range(k + 1, n):
                    At[j, i] -= At[k, i] * f
    return ok


@njit(cache=True, error_model="numpy")
def _solve_lu(At, x):
    """x ← U⁻¹ L⁻¹ x (no interchanges)."""
    n = At.shape[0]
    for j in range(n):  # L unit lower, column-oriented as dtrsv
        xj = x[j]
        if xj != 0.0:
            for i in range(j + 1, n):
                x[i] -= xj * At[j, i]
    for j in range(n - 1, -1, -1):  # U
        if x[j] != 0.0:
            x[j] /= At[j, j]
            xj = x[j]
            for i in range(j):
                x[i] -= xj * At[j, i]


@njit(cache=True, error_model="numpy")
def _solve_lu_t(At, x):
    """x ← L⁻ᵀ U⁻ᵀ x."""
    n = At.shape[0]
    for j in range(n):  # Uᵀ: row j of U is column j of Uᵀ
        s = x[j]
        for i in range(j):
            s -= At[j, i] * x[i]
        x[j] = s / At[j, j]
    for j in range(n - 1, -1, -1):  # Lᵀ, unit diagonal
        s = x[j]
        for i in range(j + 1, n):
            s -= At[j, i] * x[i]
        x[j] = s


@njit(cache=True, error_model="numpy")
def _sign(a):
    return 1.0 if a >= 0.0 else -1.0


@njit(cache=True, error_model="numpy")
def _idamax(x):
    j, mx = 0, abs(x[0])
    for i in range(1, x.shape[0]):
        if abs(x[i]) > mx:
            j, mx = i, abs(x[i])
    return j


@njit(cache=True, error_model="numpy")
def _inverse_norm(At, x, isgn):
    """dlacn2's estimate of ‖A⁻¹‖₁ from the factors (x, isgn: work of length n)."""
    n = At.shape[0]
    for i in range(n):
        x[i] = 1.0 / n
    _solve_lu(At, x)
    if n == 1:
        return abs(x[0])
    est = 0.0
    for i in range(n):
        est += abs(x[i])
        x[i] = _sign(x[i])
        isgn[i] = int(x[i])
    _solve_lu_t(At, x)
    j = _idamax(x)
    it = 2
    while True:
        for i in range(n):
            x[i] = 0.0
        x[j] = 1.0
        _solve_lu(At, x)
        estold = est
        est = 0.0
        for i in range(n):
            est += abs(x[i])
        repeated = True
        for i in range(n):
            if int(_sign(x[i])) != isgn[i]:
                repeated = False
                break
        if repeated or est <= estold:
            break
        for i in range(n):
            x[i] = _sign(x[i])
            isgn[i] = int(x[i])
        _solve_lu_t(At, x)
        jlast = j
        j = _idamax(x)
        if x[jlast] != abs(x[j]) and it < 5:
            it += 1
            continue
        break
    alt = 1.0
    for i in range(n):
        x[i] = alt * (1.0 + i / (n - 1))
        alt = -alt
    _solve_lu(At, x)
    temp = 0.0
    for i in range(n):
        temp += abs(x[i])
    temp = 2.0 * temp / (3 * n)
    return max(est, temp)


@njit(cache=True, error_model="numpy")
def lu_solve(At, b, iwork, fwork):
    r"""Solve A x = b (n × n) in place by LU with partial pivoting; return rcond₁.

    Args:
        At: Aᵀ as a C-ordered n × n array (A in column-major order); overwritten by the
            LU factors.
        b: the right-hand side (n,); overwritten by x.
        iwork: int32 work array, length ≥ 2 n + 4 (the pivots stay in ``iwork[4:4+n]``).
        fwork: float64 work array, length ≥ 4 n + 2.

    Returns 1 for n = 0 and 0 for an exactly singular A (b is then left unsolved).
    """
    n = At.shape[0]
    if n > NATIVE_MAX:
        return lapack_lu_solve(At, b, iwork, fwork)
    if n == 0:
        return 1.0
    anorm = norm1(At)
    ipiv = iwork[4 : 4 + n]
    if not _factor(At, ipiv):
        return 0.0
    _apply_pivots(ipiv, b)
    _solve_lu(At, b)
    if anorm == 0.0:
        return 0.0
    ainv = _inverse_norm(At, fwork[:n], iwork[4 + n : 4 + 2 * n])
    return (1.0 / ainv) / anorm if ainv != 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def _apply_pivots(ipiv, b):
    for k in range(ipiv.shape[0]):
        p = ipiv[k] - 1
        if p != k:
            b[k], b[p] = b[p], b[k]


@njit(cache=True, error_model="numpy")
def lu_resolve(LUt, ipiv, b, iwork):
    """Solve A x = b in place with the factors of an earlier :func:`lu_solve` (LUt, ipiv)."""
    n = LUt.shape[0]
    if n > NATIVE_MAX:
        lapack_lu_resolve(LUt, ipiv, b, iwork)
        return
    _apply_pivots(ipiv, b)
    _solve_lu(LUt, b)


@njit(cache=True, error_model="numpy")
def det_sign(LUt, ipiv):
    """sign det A (+1, −1, or 0) from the LU factors of :func:`lu_solve` (LAPACK's or the
    written-out ones: the same storage): the signs of U's diagonal and one flip per row
    interchange.  A sign change between two evaluations of a continuous A(q) means a
    singular A in between."""
    s = 1.0
    for k in range(LUt.shape[0]):
        u = LUt[k, k]
        if u == 0.0:
            return 0.0
        if u < 0.0:
            s = -s
        if ipiv[k] != k + 1:
            s = -s
    return s


@njit(cache=True, error_model="numpy")
def batch_margins(A, rc, sign):
    """rcond₁ and sign det of each A[k] of a stack (T × n × n), into rc and sign (T,)."""
    T, n = A.shape[0], A.shape[1]
    At = np.empty((n, n))
    b = np.zeros(n)
    iw = np.zeros(2 * n + 4, np.int32)
    fw = np.zeros(4 * n + 2)
    for k in range(T):
        for i in range(n):
            for j in range(n):
                At[j, i] = A[k, i, j]
        rc[k] = lu_solve(At, b, iw, fw)
        sign[k] = det_sign(At, iw[4 : 4 + n]) if rc[k] > 0.0 else 0.0
