r"""The arithmetic of one classical RK4 step on the manifold (Runge–Kutta–Munthe-Kaas).

With stage coefficients c = (0, ½, ½, 1) and k₀ = (q̇, q̈(t, q, q̇)):

    δᵢ = cᵢ h k_{i−1}^δ,   vᵢ = q̇ + cᵢ h k_{i−1}^v,   qᵢ = q ⊕ δᵢ,
    kᵢ^δ = dIntegrate(q, δᵢ)⁻¹ vᵢ,   kᵢ^v = q̈(t + cᵢ h, qᵢ, vᵢ),
    q⁺ = q ⊕ h/6 (k₀^δ + 2k₁^δ + 2k₂^δ + k₃^δ),   q̇⁺ = q̇ + h/6 (k₀^v + 2k₁^v + 2k₂^v + k₃^v).

For a Euclidean robot q ⊕ δ = q + δ and kᵢ^δ = vᵢ.  On Lie groups ⊕ is ``pin.integrate`` and
dIntegrate(q, δ) is block diagonal, one block per joint, the identity for vector-space joints:
only the blocks of Lie-group joints (a free-flyer's 6 × 6) are solved.  Kd, Kv are (4, nv).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .lu import lu_solve


@njit(cache=True, error_model="numpy")
def stage(q, v, Kd, Kv, i, c, euclidean, d, qs, vs, a):
    """The state of stage i (1–3) from stage i − 1, c = cᵢ h [s], after storing that stage's
    acceleration a as k_{i−1}^v (and k₀^δ = q̇ for i = 1): δᵢ into d, vᵢ into vs, and for a
    Euclidean robot qᵢ = q + δᵢ into qs and kᵢ^δ = vᵢ into Kd[i]."""
    for j in range(v.shape[0]):
        Kv[i - 1, j] = a[j]
        if i == 1:
            Kd[0, j] = v[j]
        d[j] = c * Kd[i - 1, j]
        vs[j] = v[j] + c * Kv[i - 1, j]
        if euclidean:
            qs[j] = q[j] + d[j]
            Kd[i, j] = vs[j]


@njit(cache=True, error_model="numpy")
def combine(q, v, Kd, Kv, h, euclidean, dq, q_new, v_new, a):
    """The step, after storing the last stage's acceleration a as k₃^v: q̇⁺ into v_new, the
    increment h/6 Σ wᵢ kᵢ^δ into dq, and for a Euclidean robot q⁺ = q + dq into q_new; True
    when all of them are finite."""
    w = h / 6.0
    finite = True
    for j in range(v.shape[0]):
        Kv[3, j] = a[j]
        dq[j] = w * (Kd[0, j] + 2.0 * Kd[1, j] + 2.0 * Kd[2, j] + Kd[3, j])
        v_new[j] = v[j] + w * (Kv[0, j] + 2.0 * Kv[1, j] + 2.0 * Kv[2, j] + Kv[3, j])
        if euclidean:
            q_new[j] = q[j] + dq[j]
        if not (np.isfinite(dq[j]) and np.isfinite(v_new[j])):
            finite = False
    return finite


@njit(cache=True, error_model="numpy")
def block_rate(D, vs, idx, At, iw, fw, out):
    """kᵢ^δ = D⁻¹ vᵢ for D = dIntegrate(q, δᵢ) block diagonal: the identity on every
    coordinate but those in ``idx`` (the Lie-group joints' velocity indices), whose block is
    solved by LU.  At (k × k), iw (int32, ≥ 2k + 4), fw (≥ 4k + 2) are work arrays; returns
    rcond₁ of the solved block."""
    for j in range(vs.shape[0]):
        out[j] = vs[j]
    k = idx.shape[0]
    if k == 0:
        return 1.0
    b = fw[4 * k + 2 : 5 * k + 2]
    for a in range(k):
        b[a] = vs[idx[a]]
        for c in range(k):
            At[c, a] = D[idx[a], idx[c]]  # column-major A
    rc = lu_solve(At, b, iw, fw[: 4 * k + 2])
    for a in range(k):
        out[idx[a]] = b[a]
    return rc
