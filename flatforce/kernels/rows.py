r"""The fused rows f(q), J = ∂f/∂q and J̇v of every compiled holonomic function, from one
Pinocchio pass ``computeJointJacobians`` (world-frame joint Jacobians J_w, read in place; their
time derivative J̇_w is formed here from J_w and q̇, :func:`joint_jacobian_rate`, as
``computeJointJacobiansTimeVariation`` forms it) and the joint placements X (one row per
joint: rotation column-major, then translation; a view of ``data.oMi``, see
:func:`flatforce.model.evaluator.placements_view`).

For a frame at p (world) with rotation R on joint j (columns S(j) of its support):

    (v_O, ω) = J_w[:, S] v,  (a_O, α) = J̇_w[:, S] v      (spatial, at the world origin)
    J_lin = J_w,lin − [p]× J_w,ang,   v_p = v_O − p × ω,
    a_p = a_O − p × α + ω × v_p                         (classical acceleration, q̈ = 0)

— the same numbers as ``getFrameJacobian(LOCAL_WORLD_ALIGNED)`` and
``getFrameClassicalAcceleration``.  Angular quantities in the frame's own axes are Rᵀ(·).

Row kinds (``KIND_*``), one op each, written at rows ``row0 .. row0 + k``:

* position  a_i·p − c_i               (J: a_i·J_lin, drift a_i·a_p)
* difference a_i·(p_a − p_b) − c_i     (loop closures)
* orientation log3(R_tᵀ R) on the selected rows (J: Jlog3 Rᵀ J_ang; exact drift)
* joint coordinate θ − c               (unit J row, drift 0)
* sphere    f(u), u = A (p − c): radius |u| − ρ, azimuth atan2(u₂, u₁), elevation
  atan2(u₃, √(u₁² + u₂²))           (J: ∇fᵀ A J_lin, drift ∇fᵀ A a_p + u̇ᵀ ∇²f u̇, u̇ = A v_p)
* expression f(θ) of joint coordinates, its tape (:mod:`.expression`)
                                      (J: ∇f at the joints' columns, drift θ̇ᵀ ∇²f θ̇; a point
                                      outside a node's domain writes NaN into the row)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .expression import tape_jet
from .variant import variant

KIND_POSITION = 0
KIND_DIFFERENCE = 1
KIND_ORIENTATION = 2
KIND_JOINT = 3
KIND_SPHERE = 4
KIND_EXPRESSION = 5

#: ints per op: kind, row0, nrows, frame_a, frame_b, float offset, int a, int b
OP_INTS = 8
#: whether :func:`write_rows` evaluates orientation, sphere and expression ops (False in
#: :data:`write_rows_basic`)
WITH_ORIENTATION = True


@njit(cache=True, error_model="numpy")
def sphere_jet(kind, u, g, H):
    """One spherical coordinate of u (``kind`` 0 radius |u| [m], 1 azimuth atan2(u₂, u₁), 2
    elevation atan2(u₃, √(u₁² + u₂²)) [rad]): returns f, writes ∇f into g (3) and ∇²f into
    H (3 × 3), in closed form (:func:`flatforce.model.functions.frame_sphere._jet`)."""
    x, y, z = u[0], u[1], u[2]
    if kind == 0:
        r = math.sqrt(x * x + y * y + z * z)
        for a in range(3):
            g[a] = u[a] / r
        for a in range(3):
            for b in range(3):
                H[a, b] = ((1.0 if a == b else 0.0) - g[a] * g[b]) / r
        return r
    s2 = x * x + y * y
    if kind == 1:
        g[0], g[1], g[2] = -y / s2, x / s2, 0.0
        s4 = s2 * s2
        for a in range(3):
            for b in range(3):
                H[a, b] = 0.0
        H[0, 0], H[1, 1] = 2.0 * x * y / s4, -2.0 * x * y / s4
        H[0, 1] = H[1, 0] = (y * y - x * x) / s4
        return math.atan2(y, x)
    w = math.sqrt(s2)
    R2 = s2 + z * z
    Fz, Fw = w / R2, -z / R2
    R4 = R2 * R2
    Fzz, Fww, Fzw = -2.0 * z * w / R4, 2.0 * z * w / R4, (z * z - w * w) / R4
    wx, wy = x / w, y / w
    w3 = w * w * w
    wxx, wyy, wxy = y * y / w3, x * x / w3, -x * y / w3
    g[0], g[1], g[2] = Fw * wx, Fw * wy, Fz
    H[0, 0] = Fww * wx * wx + Fw * wxx
    H[0, 1] = H[1, 0] = Fww * wx * wy + Fw * wxy
    H[1, 1] = Fww * wy * wy + Fw * wyy
    H[0, 2] = H[2, 0] = Fzw * wx
    H[1, 2] = H[2, 1] = Fzw * wy
    H[2, 2] = Fzz
    return math.atan2(z, w)


@njit(cache=True, error_model="numpy")
def frame_kinematics(Jw, dJw, X, v, fjoint, fM, fmask, P, R, JL, ACC, W):
    """Placement (P, R), LWA Jacobian JL (6 × nv), classical acceleration ACC (lin, ang, world)
    and angular velocity W (world) of every frame; see the module docstring."""
    nf = fjoint.shape[0]
    nv = v.shape[0]
    for k in range(nf):
        Xj = X[fjoint[k]]  # joint rotation column-major (Xj[a + 3b] = R[a, b]), then translation
        for a in range(3):
            s = Xj[9 + a]
            for b in range(3):
                s += Xj[a + 3 * b] * fM[k, b, 3]
                acc = 0.0
                for c in range(3):
                    acc += Xj[a + 3 * c] * fM[k, c, b]
                R[k, a, b] = acc
            P[k, a] = s
        p0, p1, p2 = P[k, 0], P[k, 1], P[k, 2]
        vo0 = vo1 = vo2 = w0 = w1 = w2 = ao0 = ao1 = ao2 = al0 = al1 = al2 = 0.0
        for c in range(nv):
            if fmask[k, c]:
                j0, j1, j2, j3, j4, j5 = Jw[0, c], Jw[1, c], Jw[2, c], Jw[3, c], Jw[4, c], Jw[5, c]
                JL[k, 0, c] = j0 - (p1 * j5 - p2 * j4)
                JL[k, 1, c] = j1 - (p2 * j3 - p0 * j5)
                JL[k, 2, c] = j2 - (p0 * j4 - p1 * j3)
                JL[k, 3, c] = j3
                JL[k, 4, c] = j4
                JL[k, 5, c] = j5
                vc = v[c]
                vo0 += j0 * vc
                vo1 += j1 * vc
                vo2 += j2 * vc
                w0 += j3 * vc
                w1 += j4 * vc
                w2 += j5 * vc
                ao0 += dJw[0, c] * vc
                ao1 += dJw[1, c] * vc
                ao2 += dJw[2, c] * vc
                al0 += dJw[3, c] * vc
                al1 += dJw[4, c] * vc
                al2 += dJw[5, c] * vc
            else:
                for i in range(6):
                    JL[k, i, c] = 0.0
        vp0 = vo0 - (p1 * w2 - p2 * w1)
        vp1 = vo1 - (p2 * w0 - p0 * w2)
        vp2 = vo2 - (p0 * w1 - p1 * w0)
        ACC[k, 0] = ao0 - (p1 * al2 - p2 * al1) + (w1 * vp2 - w2 * vp1)
        ACC[k, 1] = ao1 - (p2 * al0 - p0 * al2) + (w2 * vp0 - w0 * vp2)
        ACC[k, 2] = ao2 - (p0 * al1 - p1 * al0) + (w0 * vp1 - w1 * vp0)
        ACC[k, 3] = al0
        ACC[k, 4] = al1
        ACC[k, 5] = al2
        W[k, 0] = w0
        W[k, 1] = w1
        W[k, 2] = w2


@njit(cache=True, error_model="numpy")
def joint_jacobian_rate(Jw, v, jtree, OV, dJ):
    r"""J̇_w from J_w and q̇, as ``computeJointJacobiansTimeVariation`` forms it: the world
    spatial velocity of every joint (at the world origin), in tree order,

        ov_i = ov_parent(i) + J_w[:, cols(i)] q̇[cols(i)],

    then dJ[:, c] = ov_joint(c) × J_w[:, c], the motion cross product
    (v, ω) × (v', ω') = (ω × v' + v × ω', ω × ω').  ``jtree`` rows: (parent, first column,
    columns) per joint (row 0, the world, unused); OV (njoints × 6) is work."""
    for a in range(6):
        OV[0, a] = 0.0
    for i in range(1, jtree.shape[0]):
        par, c0, nc = jtree[i, 0], jtree[i, 1], jtree[i, 2]
        for a in range(6):
            s = OV[par, a]
            for c in range(c0, c0 + nc):
                s += Jw[a, c] * v[c]
            OV[i, a] = s
        l0, l1, l2, w0, w1, w2 = OV[i, 0], OV[i, 1], OV[i, 2], OV[i, 3], OV[i, 4], OV[i, 5]
        for c in range(c0, c0 + nc):
            j0, j1, j2, j3, j4, j5 = Jw[0, c], Jw[1, c], Jw[2, c], Jw[3, c], Jw[4, c], Jw[5, c]
            dJ[0, c] = (w1 * j2 - w2 * j1) + (l1 * j5 - l2 * j4)
            dJ[1, c] = (w2 * j0 - w0 * j2) + (l2 * j3 - l0 * j5)
            dJ[2, c] = (w0 * j1 - w1 * j0) + (l0 * j4 - l1 * j3)
            dJ[3, c] = w1 * j5 - w2 * j4
            dJ[4, c] = w2 * j3 - w0 * j5
            dJ[5, c] = w0 * j4 - w1 * j3


@njit(cache=True, error_model="numpy")
def log3(Rm, e):
    r"""e = log3(R) (3,), θ = |e| ∈ [0, π]: θ = atan2(|vee(R − Rᵀ)|/2, (tr R − 1)/2), the axis from
    the skew part, or from the symmetric part near θ = π.  Returns θ."""
    w0 = 0.5 * (Rm[2, 1] - Rm[1, 2])
    w1 = 0.5 * (Rm[0, 2] - Rm[2, 0])
    w2 = 0.5 * (Rm[1, 0] - Rm[0, 1])
    s = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    c = 0.5 * (Rm[0, 0] + Rm[1, 1] + Rm[2, 2] - 1.0)
    th = math.atan2(s, c)
    if c > 0.0 or s > 1e-3:
        if s < 1e-8:
            f = 1.0 + s * s / 6.0  # θ / sin θ
        else:
            f = th / s
        e[0], e[1], e[2] = f * w0, f * w1, f * w2
        return th
    # near π: (R + Rᵀ)/2 − c I = (1 − c) u uᵀ; the largest diagonal gives a stable column
    k = 0
    if Rm[1, 1] > Rm[k, k]:
        k = 1
    if Rm[2, 2] > Rm[k, k]:
        k = 2
    omc = 1.0 - c
    uk = math.sqrt(max((Rm[k, k] - c) / omc, 0.0))
    u = np.empty(3)
    for i in range(3):
        u[i] = 0.5 * (Rm[i, k] + Rm[k, i]) / (omc * uk) if i != k else uk
    if u[0] * w0 + u[1] * w1 + u[2] * w2 < 0.0:
        for i in range(3):
            u[i] = -u[i]
    for i in range(3):
        e[i] = th * u[i]
    return th


@njit(cache=True, error_model="numpy")
def _c_coeffs(th2):
    """c(θ) = 1/θ² − cot(θ/2)/(2θ) and c'(θ)/θ, with series below θ = 0.2."""
    if th2 < 0.04:
        c = 1.0 / 12 + th2 / 720 + th2 * th2 / 30240 + th2 * th2 * th2 / 1209600
        dc = 1.0 / 360 + th2 / 7560 + th2 * th2 / 201600 + th2 * th2 * th2 / 5987520
        return c, dc
    th = math.sqrt(th2)
    cot = 1.0 / math.tan(th / 2)
    c = 1.0 / th2 - cot / (2 * th)
    sh = math.sin(th / 2)
    dc = -2.0 / (th2 * th2) + cot / (2 * th * th2) + 1.0 / (4 * th2 * sh * sh)
    return c, dc


@njit(cache=True, error_model="numpy")
def jlog3(e, Jl):
    r"""Jlog3 = I + ½[e]× + c(θ)[e]×² (the inverse right Jacobian: d/dt log3 R = Jlog3 ω)."""
    th2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    c, _ = _c_coeffs(th2)
    S = np.zeros((3, 3))
    S[0, 1], S[0, 2], S[1, 2] = -e[2], e[1], -e[0]
    S[1, 0], S[2, 0], S[2, 1] = e[2], -e[1], e[0]
    for i in range(3):
        for j in range(3):
            s2 = S[i, 0] * S[0, j] + S[i, 1] * S[1, j] + S[i, 2] * S[2, j]
            Jl[i, j] = (1.0 if i == j else 0.0) + 0.5 * S[i, j] + c * s2


@njit(cache=True, error_model="numpy")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, error_model="numpy")
def jlog3_rate(e, ed, w, out):
    r"""(d/dt Jlog3) ω = ½ ė × ω + ċ e × (e × ω) + c (ė × (e × ω) + e × (ė × ω)),
    ċ = (c'(θ)/θ) eᵀė (see :func:`flatforce.model.functions.jlog3_rate`)."""
    th2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    c, dc = _c_coeffs(th2)
    ew = np.empty(3)
    edw = np.empty(3)
    t1 = np.empty(3)
    t2 = np.empty(3)
    t3 = np.empty(3)
    _cross(e, w, ew)
    _cross(ed, w, edw)
    _cross(e, ew, t1)
    _cross(ed, ew, t2)
    _cross(e, edw, t3)
    cd = dc * (e[0] * ed[0] + e[1] * ed[1] + e[2] * ed[2])
    for i in range(3):
        out[i] = 0.5 * edw[i] + cd * t1[i] + c * (t2[i] + t3[i])


@njit(cache=True, error_model="numpy")
def write_rows(q, v, ops, fpar, P, R, JL, ACC, W, val, J, drift):
    """Write every op's rows into (val, J, drift); rows of other (Python) functions are left."""
    nv = v.shape[0]
    Rerr = np.empty((3, 3))
    e = np.empty(3)
    Jl = np.empty((3, 3))
    wl = np.empty(3)
    al = np.empty(3)
    ed = np.empty(3)
    rate = np.empty(3)
    for o in range(ops.shape[0]):
        kind, row0, k, fa, fb, off = ops[o, 0], ops[o, 1], ops[o, 2], ops[o, 3], ops[o, 4], ops[o, 5]
        if kind == KIND_POSITION or kind == KIND_DIFFERENCE:
            for i in range(k):
                a0, a1, a2 = fpar[off + 3 * i], fpar[off + 3 * i + 1], fpar[off + 3 * i + 2]
                ci = fpar[off + 3 * k + i]
                row = row0 + i
                if kind == KIND_POSITION:
                    val[row] = a0 * P[fa, 0] + a1 * P[fa, 1] + a2 * P[fa, 2] - ci
                    drift[row] = a0 * ACC[fa, 0] + a1 * ACC[fa, 1] + a2 * ACC[fa, 2]
                    for c in range(nv):
                        J[row, c] = a0 * JL[fa, 0, c] + a1 * JL[fa, 1, c] + a2 * JL[fa, 2, c]
                else:
                    val[row] = (a0 * (P[fa, 0] - P[fb, 0]) + a1 * (P[fa, 1] - P[fb, 1])
                                + a2 * (P[fa, 2] - P[fb, 2]) - ci)  # fmt: skip
                    drift[row] = (a0 * (ACC[fa, 0] - ACC[fb, 0]) + a1 * (ACC[fa, 1] - ACC[fb, 1])
                                  + a2 * (ACC[fa, 2] - ACC[fb, 2]))  # fmt: skip
                    for c in range(nv):
                        J[row, c] = (a0 * (JL[fa, 0, c] - JL[fb, 0, c]) + a1 * (JL[fa, 1, c] - JL[fb, 1, c])
                                     + a2 * (JL[fa, 2, c] - JL[fb, 2, c]))  # fmt: skip
        elif kind == KIND_ORIENTATION:
            if WITH_ORIENTATION:  # a compile-time constant: False prunes the branch (write_rows_basic)
                # R_err = R_tᵀ R, stored row-major as 9 numbers of R_t at off; rows: ops[o, 6] = mask
                for a in range(3):
                    for b in range(3):
                        s = 0.0
                        for c in range(3):
                            s += fpar[off + 3 * c + a] * R[fa, c, b]
                        Rerr[a, b] = s
                log3(Rerr, e)
                jlog3(e, Jl)
                for a in range(3):  # local angular velocity and acceleration: Rᵀ (world)
                    wl[a] = R[fa, 0, a] * W[fa, 0] + R[fa, 1, a] * W[fa, 1] + R[fa, 2, a] * W[fa, 2]
                    al[a] = R[fa, 0, a] * ACC[fa, 3] + R[fa, 1, a] * ACC[fa, 4] + R[fa, 2, a] * ACC[fa, 5]
                for a in range(3):
                    ed[a] = Jl[a, 0] * wl[0] + Jl[a, 1] * wl[1] + Jl[a, 2] * wl[2]
                jlog3_rate(e, ed, wl, rate)
                if ops[o, 7] == 1:  # k rows S e, the selection S (k × 3) after R_t's 9 numbers
                    for i in range(k):
                        row = row0 + i
                        sv, sd = 0.0, 0.0
                        m0 = m1 = m2 = 0.0
                        for a in range(3):
                            sa = fpar[off + 9 + 3 * i + a]
                            sv += sa * e[a]
                            sd += sa * (Jl[a, 0] * al[0] + Jl[a, 1] * al[1] + Jl[a, 2] * al[2] + rate[a])
                            for c in range(3):
                                m0 += sa * Jl[a, c] * R[fa, 0, c]
                                m1 += sa * Jl[a, c] * R[fa, 1, c]
                                m2 += sa * Jl[a, c] * R[fa, 2, c]
                        val[row] = sv
                        drift[row] = sd
                        for c in range(nv):
                            J[row, c] = m0 * JL[fa, 3, c] + m1 * JL[fa, 4, c] + m2 * JL[fa, 5, c]
                    continue
                mask = ops[o, 6]
                row = row0
                for a in range(3):
                    if not (mask >> a) & 1:
                        continue
                    val[row] = e[a]
                    drift[row] = Jl[a, 0] * al[0] + Jl[a, 1] * al[1] + Jl[a, 2] * al[2] + rate[a]
                    # Jlog3 Rᵀ J_ang: (Jl Rᵀ)[a, b] = Σ_c Jl[a, c] R[b, c]
                    m0 = Jl[a, 0] * R[fa, 0, 0] + Jl[a, 1] * R[fa, 0, 1] + Jl[a, 2] * R[fa, 0, 2]
                    m1 = Jl[a, 0] * R[fa, 1, 0] + Jl[a, 1] * R[fa, 1, 1] + Jl[a, 2] * R[fa, 1, 2]
                    m2 = Jl[a, 0] * R[fa, 2, 0] + Jl[a, 1] * R[fa, 2, 1] + Jl[a, 2] * R[fa, 2, 2]
                    for c in range(nv):
                        J[row, c] = m0 * JL[fa, 3, c] + m1 * JL[fa, 4, c] + m2 * JL[fa, 5, c]
                    row += 1
        elif kind == KIND_SPHERE:
            if WITH_ORIENTATION:  # (pruned with the orientation rows in write_rows_basic)
                # A (3 × 3, row-major), c (3), rho at off; ops[o, 6] = mask of radius, azimuth, elevation
                u, au, vp, ud = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
                g, H = np.empty(3), np.empty((3, 3))
                for b in range(3):
                    s = 0.0
                    for c in range(nv):
                        s += JL[fa, b, c] * v[c]
                    vp[b] = s
                for a in range(3):
                    su, sa, sv = 0.0, 0.0, 0.0
                    for b in range(3):
                        Aab = fpar[off + 3 * a + b]
                        su += Aab * (P[fa, b] - fpar[off + 9 + b])
                        sa += Aab * ACC[fa, b]
                        sv += Aab * vp[b]
                    u[a], au[a], ud[a] = su, sa, sv
                mask = ops[o, 6]
                row = row0
                for kk in range(3):
                    if not (mask >> kk) & 1:
                        continue
                    f = sphere_jet(kk, u, g, H)
                    val[row] = f - fpar[off + 12] if kk == 0 else f
                    d = g[0] * au[0] + g[1] * au[1] + g[2] * au[2]
                    for a in range(3):
                        d += ud[a] * (H[a, 0] * ud[0] + H[a, 1] * ud[1] + H[a, 2] * ud[2])
                    drift[row] = d
                    # ∇fᵀ A J_lin: m_b = Σ_a g_a A[a, b]
                    m0 = g[0] * fpar[off] + g[1] * fpar[off + 3] + g[2] * fpar[off + 6]
                    m1 = g[0] * fpar[off + 1] + g[1] * fpar[off + 4] + g[2] * fpar[off + 7]
                    m2 = g[0] * fpar[off + 2] + g[1] * fpar[off + 5] + g[2] * fpar[off + 8]
                    for c in range(nv):
                        J[row, c] = m0 * JL[fa, 0, c] + m1 * JL[fa, 1, c] + m2 * JL[fa, 2, c]
                    row += 1
        elif kind == KIND_EXPRESSION:
            if WITH_ORIENTATION:  # (pruned with the orientation rows in write_rows_basic)
                # ops[o, 6] = k variables, ops[o, 7] = N tape nodes; at off: (idx_q, idx_v, nq) of
                # each variable's joint, the tape's N (op, a, b), its N constants
                nk, nn = ops[o, 6], ops[o, 7]
                x = np.empty(nk)
                for p in range(nk):
                    iq = int(fpar[off + 3 * p])
                    x[p] = math.atan2(q[iq + 1], q[iq]) if fpar[off + 3 * p + 2] == 2.0 else q[iq]
                t0 = off + 3 * nk
                tape = np.empty((nn, 3), np.int64)
                consts = np.empty(nn)
                for i in range(nn):
                    tape[i, 0], tape[i, 1], tape[i, 2] = int(fpar[t0 + 3 * i]), int(fpar[t0 + 3 * i + 1]), int(fpar[t0 + 3 * i + 2])
                    consts[i] = fpar[t0 + 3 * nn + i]
                Fx, Gx, Hx = np.empty(nn), np.empty((nn, nk)), np.empty((nn, nk, nk))
                bad = tape_jet(tape, consts, x, Fx, Gx, Hx) != 0
                for c in range(nv):
                    J[row0, c] = np.nan if bad else 0.0
                if bad:  # outside a node's domain: the caller names the point (Evaluator.explain)
                    val[row0] = drift[row0] = np.nan
                    continue
                val[row0] = Fx[nn - 1]
                d = 0.0
                for p in range(nk):
                    ivp = int(fpar[off + 3 * p + 1])
                    J[row0, ivp] = Gx[nn - 1, p]
                    for s_ in range(nk):
                        d += v[ivp] * Hx[nn - 1, p, s_] * v[int(fpar[off + 3 * s_ + 1])]
                drift[row0] = d
        else:  # KIND_JOINT: ops[o, 6] = idx_q, ops[o, 7] = idx_v; nq = 2 for continuous joints
            iq, iv = ops[o, 6], ops[o, 7]
            if fb == 2:
                th = math.atan2(q[iq + 1], q[iq])
            else:
                th = q[iq]
            val[row0] = th - fpar[off]
            drift[row0] = 0.0
            for c in range(nv):
                J[row0, c] = 0.0
            J[row0, iv] = 1.0


#: :func:`write_rows` for ops without orientation, sphere or expression rows (:mod:`.variant`): with
#: the global ``WITH_ORIENTATION`` False, numba prunes those branches before typing them, so neither
#: they nor log3, Jlog3, its rate, the sphere's jet and the expression tape are compiled.
write_rows_basic = variant(write_rows, "write_rows_basic", WITH_ORIENTATION=False)
