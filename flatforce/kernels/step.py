r"""The control law (2.12), the fused rows and the plant's KKT solve on packed tables
(:mod:`flatforce.kernels.layout`).

Control step, split in two around the one Pinocchio call that needs q̈* (RNEA):

1. :func:`control_chart`: rows (φ, ψ), reference ζ(t), e = ψ − ψ_ref, ė = Jψ q̇ − ψ̇_ref,
   ξ̈* = (0, ψ̈_ref − Λ1 ė − Λ0 e), solve [Jφ; Jψ] q̈* = ξ̈* − J̇q̇;
2. :func:`control_split`: with b = RNEA(q, q̇, q̈*), solve
   [Jφᵀ R̄  P] (λ̄, τ̄) = b − Jφᵀ R̂ λ̂_ref; τ = P τ̄, λ = R̄ λ̄ + R̂ λ̂_ref.

Output vector (``out``), in this order: τ (n), τ̄ (l), λ (r), λ̄ (n − l), λ̂_ref (r − n + l),
ψ, ψ_ref, ψ̇_ref, ψ̈_ref, e, ė (n − r each), q̈* (n), φ (r), rcond_chart, rcond_split,
det_sign_chart, det_sign_split (the signs of the two determinants, from the LU factors).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .lu import det_sign, lu_resolve, lu_solve
from .layout import (
    D_L, D_M, D_NB, D_NF, D_NH, D_NJ, D_NOPS, D_NROWS, D_NSIG, D_NTERMS, D_NV, D_PREF, D_R, F_DJ, F_OV, I_JTREE,
    F_ACC, F_DRIFT, F_FM, F_FPAR, F_FW, F_J, F_JL, F_L0, F_L1, F_LU2, F_NT, F_P, F_PER, F_PMAT, F_R, F_RC2,
    F_SPAR, F_VAL, F_W, F_W1, I_FJOINT, I_FMASK, I_OPS, I_RBAR, I_RHAT,
    I_SEXT, I_SROWS, I_STERMS, NDIM, NI,
)  # fmt: skip
from .rows import OP_INTS, frame_kinematics, joint_jacobian_rate, write_rows, write_rows_basic
from .variant import variant
from .signals import eval_rows


# Segment views of the packed tables, inlined into each kernel at numba's IR level.  Not a
# separate compiled function: numba would compile one specialization per literal slot number
# (~30 of them), and with one explicit signature instead LLVM does not inline the view, which
# cost 0.35-0.75 us per control step (measured on paper_full and ur5_table).


@njit(cache=True, inline="always")
def _f(I, F, slot, size):
    o = I[NDIM + NI + slot]
    return F[o : o + size]


@njit(cache=True, inline="always")
def _f2(I, F, slot, a, b):
    o = I[NDIM + NI + slot]
    return F[o : o + a * b].reshape((a, b))


@njit(cache=True, inline="always")
def _f3(I, F, slot, a, b, c):
    o = I[NDIM + NI + slot]
    return F[o : o + a * b * c].reshape((a, b, c))


@njit(cache=True, inline="always")
def _i(I, slot, size):
    o = I[NDIM + slot]
    return I[o : o + size]


@njit(cache=True, inline="always")
def _i2(I, slot, a, b):
    o = I[NDIM + slot]
    return I[o : o + a * b].reshape((a, b))


def out_layout(n, r, l):
    """Name → (start, stop) in the output vector of the control step."""
    m, nb, nh = n - r, n - l, r - n + l
    sizes = [("tau", n), ("tau_bar", l), ("lambda_expected", r), ("lambda_bar", nb),
             ("lambda_hat_ref", nh), ("psi", m), ("psi_ref", m), ("psi_ref_dot", m),
             ("psi_ref_ddot", m), ("e", m), ("e_dot", m), ("qdd", n), ("phi", r),
             ("rcond_chart", 1), ("rcond_split", 1), ("det_sign_chart", 1),
             ("det_sign_split", 1)]  # fmt: skip
    out, k = {}, 0
    for name, s in sizes:
        out[name] = (k, k + s)
        k += s
    return out, k


@njit(cache=True, error_model="numpy")
def eval_packed(q, v, Jw, X, I, F):
    """Frames and rows of the packed functions into the F_VAL / F_J / F_DRIFT buffers, from J_w
    and the placements X of a position pass (J̇_w formed here, :func:`joint_jacobian_rate`)."""
    nv, nf, nops, nrows, nj = I[D_NV], I[D_NF], I[D_NOPS], I[D_NROWS], I[D_NJ]
    fjoint = _i(I, I_FJOINT, nf)
    fmask = _i2(I, I_FMASK, nf, nv)
    ops = _i2(I, I_OPS, nops, OP_INTS)
    fM = _f3(I, F, F_FM, nf, 4, 4)
    fpar = F[I[NDIM + NI + F_FPAR] :]
    P = _f2(I, F, F_P, nf, 3)
    R = _f3(I, F, F_R, nf, 3, 3)
    JL = _f3(I, F, F_JL, nf, 6, nv)
    ACC = _f2(I, F, F_ACC, nf, 6)
    W = _f2(I, F, F_W, nf, 3)
    val = _f(I, F, F_VAL, nrows)
    J = _f2(I, F, F_J, nrows, nv)
    drift = _f(I, F, F_DRIFT, nrows)
    dJ = _f2(I, F, F_DJ, 6, nv)
    if nf > 0:
        jtree = _i2(I, I_JTREE, nj, 3)
        joint_jacobian_rate(Jw, v, jtree, _f2(I, F, F_OV, nj, 6), dJ)
    frame_kinematics(Jw, dJ, X, v, fjoint, fM, fmask, P, R, JL, ACC, W)
    write_rows(q, v, ops, fpar, P, R, JL, ACC, W, val, J, drift)


@njit(cache=True, error_model="numpy")
def reference_packed(t, I, F, ref):
    """ζ(t): ref[0:3, :] = (value, rate, acceleration) of the ψ rows, then the λ̂ rows."""
    nsig, nterms = I[D_NSIG], I[D_NTERMS]
    rows = _i(I, I_SROWS, nsig + 1)
    ext = _i(I, I_SEXT, nsig)
    terms = _i2(I, I_STERMS, nterms, 2)
    par = F[I[NDIM + NI + F_SPAR] :]
    eval_rows(t, rows, ext, terms, par, ref)


@njit(cache=True, error_model="numpy")
def control_chart(t, q, v, Jw, X, I, F, iw, out, flags, ref):
    """Step 1 of the law; returns rcond₁ of the chart and leaves q̈* in ``out``.

    ``flags``: 1 evaluates the rows (else they are already in the buffers), 2 the
    reference at t into ``ref`` (else ``ref`` holds it: 3 × rows, ψ rows then λ̂ rows), 4 reuses the chart's LU factors left in
    F_W1 and ``iw`` by :func:`~flatforce.kernels.newton.newton_point` at this q (its rcond₁
    in the last entry of F_NT)."""
    n, r, m, l, nb, nh = I[D_NV], I[D_R], I[D_M], I[D_L], I[D_NB], I[D_NH]
    if flags & 1:
        eval_packed(q, v, Jw, X, I, F)
    if flags & 2:
        reference_packed(t, I, F, ref)
    val = _f(I, F, F_VAL, n)
    J = _f2(I, F, F_J, n, n)
    drift = _f(I, F, F_DRIFT, n)
    L0 = _f2(I, F, F_L0, m, m)
    L1 = _f2(I, F, F_L1, m, m)
    W1 = _f2(I, F, F_W1, n, n)
    fw = _f(I, F, F_FW, 4 * n + 2)
    o_psi = n + l + r + nb + nh
    o_e = o_psi + 4 * m
    o_qdd = o_e + 2 * m
    for i in range(nh):
        out[n + l + r + nb + i] = ref[0, m + i]
    per = _f(I, F, F_PER, m)
    for i in range(m):
        e = val[r + i] - ref[0, i]
        if per[i] > 0.0:  # a wrapping output: e modulo its period, in [−P/2, P/2)
            e -= per[i] * np.floor(e / per[i] + 0.5)
        jv = 0.0
        for c in range(n):
            jv += J[r + i, c] * v[c]
        out[o_psi + i] = val[r + i]
        out[o_psi + m + i] = ref[0, i]
        out[o_psi + 2 * m + i] = ref[1, i]
        out[o_psi + 3 * m + i] = ref[2, i]
        out[o_e + i] = e
        out[o_e + m + i] = jv - ref[1, i]
    for i in range(r):
        out[o_qdd + i] = -drift[i]
        out[o_qdd + n + i] = val[i]
    for i in range(m):
        s = ref[2, i] - drift[r + i]
        for k in range(m):
            s -= L1[i, k] * out[o_e + m + k] + L0[i, k] * out[o_e + k]
        out[o_qdd + r + i] = s
    if flags & 4:
        lu_resolve(W1, iw[4 : 4 + n], out[o_qdd : o_qdd + n], iw)
        rc = _f(I, F, F_NT, 3 * n + 1)[3 * n]
    else:
        for i in range(n):
            for j in range(n):
                W1[j, i] = J[i, j]
        rc = lu_solve(W1, out[o_qdd : o_qdd + n], iw, fw)
    out[o_qdd + n + r] = rc
    out[o_qdd + n + r + 2] = det_sign(W1, iw[4 : 4 + n]) if rc > 0.0 else 0.0
    return rc


@njit(cache=True, error_model="numpy")
def control_split(b, I, F, iw, out):
    """Step 2 of the law at b = RNEA(q, q̇, q̈*); returns rcond₁ of [Jφᵀ R̄  P]."""
    n, r, m, l, nb, nh = I[D_NV], I[D_R], I[D_M], I[D_L], I[D_NB], I[D_NH]
    J = _f2(I, F, F_J, n, n)
    Pm = _f2(I, F, F_PMAT, n, l)
    rbar = _i(I, I_RBAR, nb)
    rhat = _i(I, I_RHAT, nh)
    o_lam, o_hat = n + l, n + l + r + nb
    x = np.empty(n)
    for c in range(n):
        s = b[c]
        for k in range(nh):
            s -= J[rhat[k], c] * out[o_hat + k]
        x[c] = s
    if I[D_PREF]:
        LU = _f2(I, F, F_LU2, n, n)
        lu_resolve(LU, iw[3 * n + 8 : 4 * n + 8], x, iw)
        rc = _f(I, F, F_RC2, 2)[0]
        sign = _f(I, F, F_RC2, 2)[1]
    else:
        W1 = _f2(I, F, F_W1, n, n)
        for j in range(nb):
            for c in range(n):
                W1[j, c] = J[rbar[j], c]
        for j in range(l):
            for c in range(n):
                W1[nb + j, c] = Pm[c, j]
        rc = lu_solve(W1, x, iw, _f(I, F, F_FW, 4 * n + 2))
        sign = det_sign(W1, iw[4 : 4 + n]) if rc > 0.0 else 0.0
    for c in range(n):  # τ = P τ̄
        s = 0.0
        for j in range(l):
            s += Pm[c, j] * x[nb + j]
        out[c] = s
    for j in range(l):
        out[n + j] = x[nb + j]
    for j in range(nb):
        out[o_lam + rbar[j]] = x[j]
        out[n + l + r + j] = x[j]
    for k in range(nh):
        out[o_lam + rhat[k]] = out[o_hat + k]
    out[o_hat + nh + 6 * m + n + r + 1] = rc
    out[o_hat + nh + 6 * m + n + r + 3] = sign
    return rc


@njit(cache=True, error_model="numpy")
def chart_velocity(I, F, iw, rates, v):
    """v = [Jφ; Jψ]⁻¹ (0, ψ̇) from the last evaluated chart rows; returns rcond₁."""
    n, r = I[D_NV], I[D_R]
    J = _f2(I, F, F_J, n, n)
    W1 = _f2(I, F, F_W1, n, n)
    for i in range(n):
        v[i] = 0.0 if i < r else rates[i - r]
        for j in range(n):
            W1[j, i] = J[i, j]
    return lu_solve(W1, v, iw, _f(I, F, F_FW, 4 * n + 2))


@njit(cache=True, error_model="numpy")
def _kkt(M, J, drift, phi, v, wb, K, iw, fw, out):
    """Fill K = [[M, Jᵀ], [J, 0]] and γ = −J̇q̇ − 2ω_b Jq̇ − ω_b² φ (out[:n] holds τ − H already),
    solve in place, flip the sign of the force rows and append φ and max |φ|; return rcond₁."""
    n, r = M.shape[0], J.shape[0]
    N = n + r
    for i in range(n):
        for j in range(n):
            K[i, j] = M[i, j]
    for k in range(r):
        jv = 0.0
        for c in range(n):
            K[n + k, c] = J[k, c]
            K[c, n + k] = J[k, c]
            jv += J[k, c] * v[c]
        for c in range(r):
            K[n + k, n + c] = 0.0
        out[n + k] = -drift[k] - 2.0 * wb * jv - wb * wb * phi[k]
    rc = lu_solve(K, out[:N], iw, fw)
    worst = 0.0
    for k in range(r):
        out[n + k] = -out[n + k]
        out[N + k] = phi[k]
        worst = max(worst, abs(phi[k]))
    out[N + r] = worst
    return rc


@njit(cache=True, error_model="numpy")
def plant_kkt(q, v, tau, M, h, wb, Jw, X, I, F, iw, out):
    r"""Constrained forward dynamics with Baumgarte drift control:

        [M  Jφᵀ] [ q̈]   [τ − h                     ]
        [Jφ  0 ] [−λ] = [−J̇φq̇ − 2ω_b Jφq̇ − ω_b² φ ]

    out = (q̈ (n), λ (r), φ (r), max |φ|); returns rcond₁ of the KKT matrix (symmetric, so its
    row-major copy is already the column-major one LAPACK reads)."""
    n, r = I[D_NV], I[D_R]
    eval_packed(q, v, Jw, X, I, F)
    N = n + r
    for i in range(n):
        out[i] = tau[i] - h[i]
    return _kkt(M, _f2(I, F, F_J, r, n), _f(I, F, F_DRIFT, r), _f(I, F, F_VAL, r), v, wb,
                _f2(I, F, F_W1, N, N), iw, _f(I, F, F_FW, 4 * N + 2), out)  # fmt: skip


@njit(cache=True, error_model="numpy")
def plant_kkt_shared(ctrl, M, b, v, wb, Ic, Fc, Ip, Fp, iw, out):
    """:func:`plant_kkt` on the constraint rows the control step just evaluated at the same
    (q, v) (the first r rows of its chart, in Ic/Fc), with H = b − M q̈* from its RNEA and τ
    and q̈* read from the step's output vector ``ctrl`` (:func:`out_layout`)."""
    n, r, m, l, nb, nh = Ic[D_NV], Ic[D_R], Ic[D_M], Ic[D_L], Ic[D_NB], Ic[D_NH]
    N = n + r
    tau = ctrl[:n]
    o = n + l + r + nb + nh + 6 * m
    qdd = ctrl[o : o + n]
    for i in range(n):
        s = tau[i] - b[i]
        for j in range(n):
            s += M[i, j] * qdd[j]
        out[i] = s
    J = _f2(Ic, Fc, F_J, n, n)[:r]
    return _kkt(M, J, _f(Ic, Fc, F_DRIFT, r), _f(Ic, Fc, F_VAL, r), v, wb,
                _f2(Ip, Fp, F_W1, N, N), iw, _f(Ip, Fp, F_FW, 4 * N + 2), out)  # fmt: skip


@njit(cache=True, error_model="numpy")
def control_split_plant(b, M, v, wb, I, F, iw, out, Ip, Fp, iwp, res):
    """:func:`control_split` then :func:`plant_kkt_shared` under the τ it gives, in one call:
    returns (rcond₁ of [Jφᵀ R̄  P], rcond₁ of the KKT matrix)."""
    rs = control_split(b, I, F, iw, out)
    rc = plant_kkt_shared(out, M, b, v, wb, I, F, Ip, Fp, iwp, res)
    return rs, rc


# The kernels that evaluate rows, without the orientation rows (:mod:`.variant`).
eval_packed_basic = variant(eval_packed, "eval_packed_basic", write_rows=write_rows_basic)
control_chart_basic = variant(control_chart, "control_chart_basic", eval_packed=eval_packed_basic)
plant_kkt_basic = variant(plant_kkt, "plant_kkt_basic", eval_packed=eval_packed_basic)
