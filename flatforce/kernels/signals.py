r"""Reference signals from flat tables: r(t), ṙ(t), r̈(t) of every row at once.

A row is a sum of terms; a term is ``(kind, offset)`` into the float parameters:

* constant  (value)
* sine      (amplitude a, frequency f [Hz], offset o, phase φ): o + a sin(2πft + φ)
* polynomial (k, c_0 … c_{k−1}): Σ c_j t^j (Horner)
* minimum jerk (start, end, duration T, t0): start + (end − start)(10s³ − 15s⁴ + 6s⁵)
* piecewise cubic (N, x_0 … x_N, c (4 × N)): scipy ``PPoly`` layout, end values held
  outside [x_0, x_N] (derivatives 0 there)
* piecewise polynomial of degree k (N, k, x_0 … x_N, c ((k + 1) × N)): the same for any degree
  (the quintic Hermite of a chart's carried-over reference)

Rows flagged ``external`` are filled by Python (a user's own :class:`~flatforce.Signal`).
"""

from __future__ import annotations

import math

from numba import njit

SIG_CONSTANT = 0
SIG_SINE = 1
SIG_POLYNOMIAL = 2
SIG_MINIMUM_JERK = 3
SIG_PPOLY = 4
SIG_PPOLYK = 5


@njit(cache=True, error_model="numpy")
def _term(kind, p, off, t):
    if kind == SIG_CONSTANT:
        return p[off], 0.0, 0.0
    if kind == SIG_SINE:
        a, w = p[off], 2.0 * math.pi * p[off + 1]
        arg = w * t + p[off + 3]
        s, c = math.sin(arg), math.cos(arg)
        return p[off + 2] + a * s, a * w * c, -a * w * w * s
    if kind == SIG_POLYNOMIAL:
        k = int(p[off])
        f = d1 = d2 = 0.0
        for j in range(k - 1, -1, -1):  # Horner for f, f', f''
            d2 = d2 * t + 2.0 * d1
            d1 = d1 * t + f
            f = f * t + p[off + 1 + j]
        return f, d1, d2
    if kind == SIG_MINIMUM_JERK:
        start, end, T, t0 = p[off], p[off + 1], p[off + 2], p[off + 3]
        tau = t - t0
        s = min(max(tau / T, 0.0), 1.0)
        d = end - start
        f = start + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
        if tau > 0.0 and tau < T:
            return f, d * (30 * s**2 - 60 * s**3 + 30 * s**4) / T, d * (60 * s - 180 * s**2 + 120 * s**3) / T**2
        return f, 0.0, 0.0
    if kind == SIG_PPOLYK:
        return _ppoly_k(p, off, t)
    # SIG_PPOLY
    nseg = int(p[off])
    x = off + 1
    cf = x + nseg + 1
    inside = t >= p[x] and t <= p[x + nseg]
    tc = min(max(t, p[x]), p[x + nseg])
    lo = _segment(p, x, nseg, tc)
    h = tc - p[x + lo]
    c0, c1, c2, c3 = p[cf + lo], p[cf + nseg + lo], p[cf + 2 * nseg + lo], p[cf + 3 * nseg + lo]
    f = ((c0 * h + c1) * h + c2) * h + c3
    if not inside:
        return f, 0.0, 0.0
    return f, (3 * c0 * h + 2 * c1) * h + c2, 6 * c0 * h + 2 * c1


@njit(cache=True, error_model="numpy")
def _segment(p, x, nseg, tc):
    """The segment i with x_i <= tc < x_{i+1} (the last one closed) of the breakpoints p[x:x+nseg+1]."""
    lo, hi = 0, nseg - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if p[x + mid] <= tc:
            lo = mid
        else:
            hi = mid - 1
    return lo


@njit(cache=True, error_model="numpy")
def _ppoly_k(p, off, t):
    """(f, f', f'') of a degree-k ``PPoly`` at t; end values held outside [x_0, x_N]."""
    nseg, k = int(p[off]), int(p[off + 1])
    x = off + 2
    cf = x + nseg + 1
    inside = t >= p[x] and t <= p[x + nseg]
    tc = min(max(t, p[x]), p[x + nseg])
    lo = _segment(p, x, nseg, tc)
    h = tc - p[x + lo]
    f = d1 = d2 = 0.0
    for j in range(k + 1):  # Horner for f, f', f'' (c[j, i] multiplies h^(k − j))
        d2 = d2 * h + 2.0 * d1
        d1 = d1 * h + f
        f = f * h + p[cf + j * nseg + lo]
    if not inside:
        return f, 0.0, 0.0
    return f, d1, d2


@njit(cache=True, error_model="numpy")
def eval_rows(t, rows, ext, terms, par, out):
    """out[0:3, i] = (r, ṙ, r̈) of row i at time t [s]; rows[i:i+2] bound its terms; rows with
    ``ext[i]`` set are external (left as they are)."""
    n = rows.shape[0] - 1
    for i in range(n):
        a, b = rows[i], rows[i + 1]
        if ext[i]:
            continue
        f = d1 = d2 = 0.0
        for k in range(a, b):
            x, y, z = _term(terms[k, 0], par, terms[k, 1], t)
            f += x
            d1 += y
            d2 += z
        out[0, i] = f
        out[1, i] = d1
        out[2, i] = d2


@njit(cache=True, error_model="numpy")
def eval_rows_times(ts, rows, ext, terms, par, out):
    """out[k] = the (3, rows) sample at ts[k], for an array of times."""
    for k in range(ts.shape[0]):
        eval_rows(ts[k], rows, ext, terms, par, out[k])
