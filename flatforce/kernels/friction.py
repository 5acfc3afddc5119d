r"""Friction in the law's second solve: the joints' own dynamics and Coulomb sliding contacts.

:func:`add_joint_dynamics` adds, in place, to b = RNEA(q, q̇, q̈*) = M q̈* + H

    b_j += D_j w_j + F_j ŝ_j,   w_j = q̇_j + h q̈*_j,   ŝ_j = sign(w_j) if |w_j| > rest_speed else sign(q̈*_j),

with D the damping [N·m·s/rad], F the Coulomb friction [N·m], h the timestep of a plant that
takes both at the velocity its step ends with (MuJoCo; 0 for the own, continuous plant) [s].

:func:`control_split_ext` is :func:`~flatforce.kernels.step.control_split` with both: the joint
dynamics added to b (packed segment F_JDYN = (D, F, h, rest_speed)), and each sliding contact's
normal row i replaced, in the force columns only, by its effective row (``shared/notes/friction.md``)

    J_eff,i = Jφ,i − μ σ ŝᵀ J_p,     ŝ = v_t/|v_t|  (|v_t| > rest speed),
                                     ŝ = a_t/|a_t|  (else, |a_t| > rest acceleration), else 0,

and a pad's tilt rows j by J_φ,j + μ (τ_j·ŝ) nᵀJ_ω (J_ω the frame's angular Jacobian, τ_j the
row's torque axis), where J_p is the contact frame's world-aligned linear Jacobian, σ = a_i·n the
row's axis along the normal n, v_t = (I − nnᵀ) J_p q̇ and a_t = (I − nnᵀ)(J_p q̈* + J̇_p q̇) the commanded tangential
acceleration.  Then [J_effᵀ R̄  P] (λ̄, τ̄) = b − J_effᵀ R̂ λ̂_ref: the friction −μ λ_n ŝ acts through
J_p and stays linear in λ.  The chart rows are restored afterwards (the chart solve and the
plant use Jφ).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .layout import (
    D_JDYN, D_L, D_M, D_NB, D_NH, D_NROWS, D_NSL, D_NV, D_R, F_ACC, F_DRIFT, F_FW, F_J, F_JDYN, F_JL, F_JSAVE,
    F_SLIDE, F_VAL, F_W1, I_SLIDE, NDIM, NI, SI_COLS, SL_COLS, SL_ROWS,
)  # fmt: skip
from .lu import lu_solve
from .step import _f, _f2, _i2, control_split, plant_kkt_shared


@njit(cache=True, error_model="numpy")
def add_joint_dynamics(b, v, qdd, D, F, h, rest_speed):
    """b += D (q̇ + h q̈*) + F ŝ (see the module), over the velocity coordinates."""
    for j in range(b.size):
        vj = v[j]
        wj = vj + h * qdd[j]
        if wj > rest_speed:
            s = 1.0
        elif wj < -rest_speed:
            s = -1.0
        elif qdd[j] > 0.0:
            s = 1.0
        elif qdd[j] < 0.0:
            s = -1.0
        else:
            s = 0.0
        b[j] += D[j] * wj + F[j] * s


@njit(cache=True, error_model="numpy")
def effective_rows(v, I, F, out):
    """Each sliding contact's row of the packed J replaced by J_eff (the original kept in
    F_JSAVE), ŝ written to F_SLIDE and its reversals counted there; q̈* read from the step's
    output vector.  (Flat offsets into I and F: no array views are built in this hot loop.)"""
    n, r, m, l, nb, nh = I[D_NV], I[D_R], I[D_M], I[D_L], I[D_NB], I[D_NH]
    ns = I[D_NSL]
    o_qdd = n + l + r + nb + nh + 6 * m
    oS, oP, oJL = I[NDIM + NI + F_JSAVE], I[NDIM + NI + F_SLIDE], I[NDIM + NI + F_JL]
    oA, oJ, oI = I[NDIM + NI + F_ACC], I[NDIM + NI + F_J], I[NDIM + I_SLIDE]
    for k in range(ns):
        ik, pk = oI + SI_COLS * k, oP + SL_COLS * k
        row, slot = I[ik], I[ik + 1]
        jl, ja = oJL + 6 * n * slot, oA + 6 * slot
        n0, n1, n2 = F[pk + 1], F[pk + 2], F[pk + 3]
        v0 = v1 = v2 = 0.0  # v_t and a_t of the frame (slip_direction, inlined on the flat rows)
        a0, a1, a2 = F[ja], F[ja + 1], F[ja + 2]
        for c in range(n):
            vc, qc = v[c], out[o_qdd + c]
            j0, j1, j2 = F[jl + c], F[jl + n + c], F[jl + 2 * n + c]
            v0 += j0 * vc
            v1 += j1 * vc
            v2 += j2 * vc
            a0 += j0 * qc
            a1 += j1 * qc
            a2 += j2 * qc
        vn = v0 * n0 + v1 * n1 + v2 * n2
        v0, v1, v2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
        speed = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        p0, p1, p2 = F[pk + 6], F[pk + 7], F[pk + 8]
        if speed > F[pk + 4] and speed > 0.0:
            s0, s1, s2 = v0 / speed, v1 / speed, v2 / speed
        else:
            an = a0 * n0 + a1 * n1 + a2 * n2
            a0, a1, a2 = a0 - an * n0, a1 - an * n1, a2 - an * n2
            acc = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            if acc > F[pk + 5] and acc > 0.0:
                s0, s1, s2 = a0 / acc, a1 / acc, a2 / acc
            else:
                s0 = s1 = s2 = 0.0
        F[pk + 6], F[pk + 7], F[pk + 8] = s0, s1, s2
        if p0 * s0 + p1 * s1 + p2 * s2 < 0.0:  # it turned back: the split's determinant may jump
            F[pk + 9] += 1.0
        musig = F[pk]
        jr, sv = oJ + n * row, oS + SL_ROWS * n * k
        for c in range(n):
            x = F[jr + c]
            F[sv + c] = x
            F[jr + c] = x - musig * (s0 * F[jl + c] + s1 * F[jl + n + c] + s2 * F[jl + 2 * n + c])
        if I[ik + 2]:  # a pad's two tilt rows: + μ (τ_j·ŝ) nᵀJ_ω
            ja_, jb_ = oJ + n * I[ik + 3], oJ + n * I[ik + 4]
            ga = F[pk + 10] * s0 + F[pk + 11] * s1 + F[pk + 12] * s2
            gb = F[pk + 13] * s0 + F[pk + 14] * s1 + F[pk + 15] * s2
            for c in range(n):
                w = n0 * F[jl + 3 * n + c] + n1 * F[jl + 4 * n + c] + n2 * F[jl + 5 * n + c]
                xa, xb = F[ja_ + c], F[jb_ + c]
                F[sv + n + c], F[sv + 2 * n + c] = xa, xb
                F[ja_ + c], F[jb_ + c] = xa + ga * w, xb + gb * w


@njit(cache=True, error_model="numpy")
def restore_rows(I, F):
    n, ns = I[D_NV], I[D_NSL]
    oS, oJ, oI = I[NDIM + NI + F_JSAVE], I[NDIM + NI + F_J], I[NDIM + I_SLIDE]
    for k in range(ns):
        ik, sv = oI + SI_COLS * k, oS + SL_ROWS * n * k
        jr = oJ + n * I[ik]
        for c in range(n):
            F[jr + c] = F[sv + c]
        if I[ik + 2]:  # a pad's tilt rows
            ja_, jb_ = oJ + n * I[ik + 3], oJ + n * I[ik + 4]
            for c in range(n):
                F[ja_ + c], F[jb_ + c] = F[sv + n + c], F[sv + 2 * n + c]


@njit(cache=True, error_model="numpy")
def _friction_terms(b, v, I, F, out):
    n, r, m, l, nb, nh = I[D_NV], I[D_R], I[D_M], I[D_L], I[D_NB], I[D_NH]
    if I[D_JDYN]:
        jd = _f(I, F, F_JDYN, 2 * n + 2)
        o_qdd = n + l + r + nb + nh + 6 * m
        add_joint_dynamics(b, v, out[o_qdd : o_qdd + n], jd[:n], jd[n : 2 * n], jd[2 * n], jd[2 * n + 1])
    if I[D_NSL]:
        effective_rows(v, I, F, out)


@njit(cache=True, error_model="numpy")
def control_split_ext(b, v, I, F, iw, out):
    """:func:`~flatforce.kernels.step.control_split` with the joint dynamics and the sliding
    contacts' effective rows (see the module); returns rcond₁ of [J_effᵀ R̄  P]."""
    _friction_terms(b, v, I, F, out)
    rc = control_split(b, I, F, iw, out)
    if I[D_NSL]:
        restore_rows(I, F)
    return rc


@njit(cache=True, error_model="numpy")
def plant_kkt_eff(ctrl, M, b, v, wb, I, F, Ip, Fp, iwp, out):
    r"""The plant's KKT solve (:func:`kkt_general`) on the rows the law just evaluated, with the
    sliding contacts' J_eff (the law's, in the packed J; Jφ saved in F_JSAVE) in the force
    columns and H = b − M q̈* from the law's RNEA (and its joint dynamics).  out = (q̈, λ, φ,
    max |φ|); returns rcond₁."""
    n, r, m, l, nb, nh, ns = I[D_NV], I[D_R], I[D_M], I[D_L], I[D_NB], I[D_NH], I[D_NSL]
    N = n + r
    nrows = I[D_NROWS]
    J = _f2(I, F, F_J, nrows, n)
    save = _f2(I, F, F_JSAVE, SL_ROWS * ns, n)
    sl = _i2(I, I_SLIDE, ns, SI_COLS)
    Jk = J[:r].copy()  # the kinematic rows: Jφ (saved where a sliding row was replaced)
    for k in range(ns):  # (element loops: an array assigned into a row costs numba seconds to compile)
        for c in range(n):
            Jk[sl[k, 0], c] = save[SL_ROWS * k, c]
        for j in range(sl[k, 2]):
            for c in range(n):
                Jk[sl[k, 3 + j], c] = save[SL_ROWS * k + 1 + j, c]
    o = n + l + r + nb + nh + 6 * m
    rhs = np.empty(n)
    for i in range(n):
        s = ctrl[i] - b[i]
        for j in range(n):
            s += M[i, j] * ctrl[o + j]
        rhs[i] = s
    return kkt_general(M, Jk, J[:r], _f(I, F, F_DRIFT, nrows), _f(I, F, F_VAL, nrows), v, wb, rhs,
                       _f2(Ip, Fp, F_W1, N, N), iwp, _f(Ip, Fp, F_FW, 4 * N + 2), out)  # fmt: skip


@njit(cache=True, error_model="numpy")
def control_split_plant_ext(b, M, v, wb, I, F, iw, out, Ip, Fp, iwp, res):
    """:func:`control_split_ext` then the plant's KKT solve on the shared rows: the plant takes
    H = b − M q̈* (the law's joint dynamics, with its ŝ) and the law's J_eff (its ŝ of each sliding
    contact) — the plant's Coulomb mode wherever the law's model is the plant's."""
    _friction_terms(b, v, I, F, out)
    rs = control_split(b, I, F, iw, out)
    if I[D_NSL]:
        rc = plant_kkt_eff(out, M, b, v, wb, I, F, Ip, Fp, iwp, res)
        restore_rows(I, F)
    else:
        rc = plant_kkt_shared(out, M, b, v, wb, I, F, Ip, Fp, iwp, res)
    return rs, rc


@njit(cache=True, error_model="numpy")
def kkt_general(M, Jk, Jf, drift, phi, v, wb, rhs, Kt, iw, fw, out):
    r"""[[M, −J_fᵀ], [J_k, 0]] (q̈, λ) = (τ − H, −J̇q̇ − 2ω_b J_k q̇ − ω_b² φ): the KKT solve with
    separate kinematic rows J_k and force rows J_f (J_eff), by LU of its transpose.  ``rhs`` holds
    τ − H (n); out = (q̈, λ, φ, max |φ|); returns rcond₁."""
    n, r = M.shape[0], Jk.shape[0]
    N = n + r
    for i in range(n):
        out[i] = rhs[i]
        for j in range(n):
            Kt[j, i] = M[i, j]
    for k in range(r):
        jv = 0.0
        for c in range(n):
            Kt[c, n + k] = Jk[k, c]
            Kt[n + k, c] = -Jf[k, c]
            jv += Jk[k, c] * v[c]
        for c in range(r):
            Kt[n + k, n + c] = 0.0
        out[n + k] = -drift[k] - 2.0 * wb * jv - wb * wb * phi[k]
    rc = lu_solve(Kt, out[:N], iw, fw)
    worst = 0.0
    for k in range(r):
        out[N + k] = phi[k]
        worst = max(worst, abs(phi[k]))
    out[N + r] = worst
    return rc


#: floats per sliding contact in :func:`plant_slipping`'s ``cflt``: μ, σ, n (3), two tilt axes (6)
PC_FLT = 11
#: ints per sliding contact in ``cint``: normal row, frame slot, tilt rows (count, two rows)
PC_INT = 5


@njit(cache=True, inline="always")
def _tangential(v, JL, slot, n0, n1, n2):
    """v_t = (I − nnᵀ) J_p q̇ [m/s] of the contact frame in ``slot`` of the packed J_L, n = (n0, n1, n2)."""
    x0 = x1 = x2 = 0.0
    for c in range(v.shape[0]):
        vc = v[c]
        x0 += JL[slot, 0, c] * vc
        x1 += JL[slot, 1, c] * vc
        x2 += JL[slot, 2, c] * vc
    xn = x0 * n0 + x1 * n1 + x2 * n2
    return x0 - xn * n0, x1 - xn * n1, x2 - xn * n2


@njit(cache=True, error_model="numpy")
def slip_turned(v, JL, slots, normals, contacts, released, dirs):
    """True when a slipping contact k (``contacts[k]`` ≠ 0, not ``released``) has v_t·ŝ_k ≤ 0: its
    tangential velocity (:func:`_tangential`, at the rows last evaluated) turned against, or
    stopped on, the direction ``dirs[k]`` its piece was integrated with (a friction event)."""
    for k in range(slots.shape[0]):
        if contacts[k] != 0.0 and not released[k]:
            x0, x1, x2 = _tangential(v, JL, slots[k], normals[k, 0], normals[k, 1], normals[k, 2])
            if x0 * dirs[k, 0] + x1 * dirs[k, 1] + x2 * dirs[k, 2] <= 0.0:
                return True
    return False


@njit(cache=True, error_model="numpy")
def slip_directions(v, JL, slots, normals, contacts, rest_speed, dirs):
    """dirs[k] = v_t/|v_t| (in place) for each slipping contact (``contacts[k]`` ≠ 0) that moves
    faster than ``rest_speed`` [m/s]; the others' directions are left as they are."""
    for k in range(slots.shape[0]):
        if contacts[k] != 0.0:
            x0, x1, x2 = _tangential(v, JL, slots[k], normals[k, 0], normals[k, 1], normals[k, 2])
            speed = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            if speed > rest_speed:
                dirs[k, 0], dirs[k, 1], dirs[k, 2] = x0 / speed, x1 / speed, x2 / speed


@njit(cache=True, error_model="numpy")
def plant_slipping(v, base, M, h, wb, cd, Fc, JL, J, drift, phi, cint, cflt, rest_speed, released, frozen,
                   mjoints, mcontacts, mdirs, Jf, Kt, iw, fw, sj, moving, vdir, out):  # fmt: skip
    r"""The own plant's KKT solve where nothing sticks (:meth:`~flatforce.model.dynamics.Plant._slipping`),
    compiled: each sliding contact's tangential velocity v_t = (I − nnᵀ) J_p q̇ (moving past
    ``rest_speed``, then along ŝ = v_t/|v_t| into ``vdir``), each Coulomb joint's sign(q̇_j) into
    ``sj``; then τ − H − F ŝ on the joints (ŝ the frozen modes' ``mjoints`` when ``frozen``) and
    J_eff in the force columns, J_eff,i = Jφ,i − μσ ŝᵀJ_p on a contact's normal row and
    + μ (τ_j·ŝ) nᵀJ_ω on a pad's tilt rows (:func:`~flatforce.model.sliding.slide_rows`; ŝ its
    velocity's direction, or while frozen the mode's ``mdirs`` unless it still moves that way), and
    :func:`kkt_general` into out = (q̈, λ, φ, max |φ|).  Returns (status, rcond₁): status 1, and
    nothing solved, where a joint or a held contact is at rest (unfrozen), or a frozen mode sticks
    one (``mjoints``, ``mcontacts`` 0): the active set decides those (Python)."""
    n = v.shape[0]
    r = J.shape[0]
    K = cint.shape[0]
    for k in range(K):
        x0, x1, x2 = _tangential(v, JL, cint[k, 1], cflt[k, 2], cflt[k, 3], cflt[k, 4])
        speed = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        if speed > rest_speed:
            moving[k] = True
            vdir[k, 0], vdir[k, 1], vdir[k, 2] = x0 / speed, x1 / speed, x2 / speed
        else:
            moving[k] = False
            vdir[k, 0] = vdir[k, 1] = vdir[k, 2] = 0.0
    nc = cd.shape[0]
    for i in range(nc):
        x = v[cd[i]]
        sj[i] = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
        if (mjoints[i] if frozen else sj[i]) == 0.0:
            return 1, 0.0
    for k in range(K):
        if not released[k] and not (mcontacts[k] != 0.0 if frozen else moving[k]):
            return 1, 0.0
    rhs = np.empty(n)
    for i in range(n):
        rhs[i] = base[i] - h[i]
    for i in range(nc):
        rhs[cd[i]] -= Fc[i] * (mjoints[i] if frozen else sj[i])
    for i in range(r):
        for c in range(n):
            Jf[i, c] = J[i, c]
    for k in range(K):
        if released[k]:
            continue
        s0, s1, s2 = vdir[k, 0], vdir[k, 1], vdir[k, 2]
        if frozen and not (moving[k] and s0 * mdirs[k, 0] + s1 * mdirs[k, 1] + s2 * mdirs[k, 2] > 0.0):
            s0, s1, s2 = mdirs[k, 0], mdirs[k, 1], mdirs[k, 2]
        slot, row = cint[k, 1], cint[k, 0]
        musig = cflt[k, 0] * cflt[k, 1]
        for c in range(n):
            Jf[row, c] -= musig * (s0 * JL[slot, 0, c] + s1 * JL[slot, 1, c] + s2 * JL[slot, 2, c])
        for j in range(cint[k, 2]):
            a = 5 + 3 * j
            g = cflt[k, 0] * (cflt[k, a] * s0 + cflt[k, a + 1] * s1 + cflt[k, a + 2] * s2)
            tr = cint[k, 3 + j]
            for c in range(n):
                Jf[tr, c] += g * (cflt[k, 2] * JL[slot, 3, c] + cflt[k, 3] * JL[slot, 4, c] + cflt[k, 4] * JL[slot, 5, c])
    return 0, kkt_general(M, J, Jf, drift, phi, v, wb, rhs, Kt, iw, fw, out)


@njit(cache=True, error_model="numpy")
def plant_stuck_joints(M, h, base, cd, Fc, sgn, stuck, J, Jf, drift, phi, v, wb, W, iw, fw, out, f):
    r"""The own plant's KKT solve with stuck Coulomb joints and no stuck sliding contact
    (:meth:`~flatforce.model.dynamics.Plant._with_modes`), compiled: a stuck joint's row
    q̈_j = 0 removes its coordinate, so on the free coordinates F

        [M_FF  −J_f,Fᵀ] [q̈_F]   [τ − H − F ŝ]_F
        [J_F      0   ] [λ  ] = [γ          ],   γ = −J̇q̇ − 2ω_b J q̇ − ω_b² φ,

    and a stuck joint's force f_j = (M q̈ − J_fᵀλ − (τ − H − F ŝ))_j (M q̈ − J_fᵀλ − Gᵀf = τ − H − F ŝ
    with G the stuck joints' unit rows).  J_f (``Jf``) carries the constraint forces: J where no
    contact slips, else J with each slipping contact's rows made J_eff (its Coulomb force −μ f_n ŝ
    through J_p: :func:`~flatforce.model.sliding.slide_rows`).  ``sgn``: each Coulomb joint's ŝ (0 stuck or released),
    ``stuck``: which are; ``W`` a flat work buffer of at least (n + r)² numbers.  out = (q̈, λ, φ,
    max |φ|), f the stick forces (0 for the others).  Returns rcond₁ of the reduced matrix: at
    most 1e-13 where the stuck rows and the constraints are dependent (then nothing is written
    but out's first entries: the caller solves the full system, whose forces are not unique)."""
    n, r = v.shape[0], J.shape[0]
    nc = cd.shape[0]
    free = np.ones(n, np.bool_)
    for i in range(nc):
        if stuck[i]:
            free[cd[i]] = False
    idx = np.empty(n, np.int64)
    m = 0
    for c in range(n):
        if free[c]:
            idx[m] = c
            m += 1
    rhs = np.empty(n)
    for i in range(n):
        rhs[i] = base[i] - h[i]
    for i in range(nc):
        rhs[cd[i]] -= Fc[i] * sgn[i]
    N = m + r
    Kt = W[: N * N].reshape((N, N))  # the transpose: column-major K
    x = np.empty(N)
    for a in range(m):
        ia = idx[a]
        x[a] = rhs[ia]
        for b in range(m):
            Kt[b, a] = M[ia, idx[b]]
        for k in range(r):
            Kt[m + k, a] = -Jf[k, ia]  # K[a, m + k] = −J_f,F[k, a] (the force columns)
            Kt[a, m + k] = J[k, ia]    # K[m + k, a] = J_F[k, a]
    for k in range(r):
        jv = 0.0
        for c in range(n):
            jv += J[k, c] * v[c]
        x[m + k] = -drift[k] - 2.0 * wb * jv - wb * wb * phi[k]
        for s in range(r):
            Kt[m + s, m + k] = 0.0
    rc = lu_solve(Kt, x, iw, fw)
    if not rc > 1e-13:
        return rc
    for c in range(n):
        out[c] = 0.0
    for a in range(m):
        out[idx[a]] = x[a]
    worst = 0.0
    for k in range(r):
        out[n + k] = x[m + k]
        out[n + r + k] = phi[k]
        worst = max(worst, abs(phi[k]))
    out[n + 2 * r] = worst
    for i in range(nc):
        f[i] = 0.0
        if stuck[i]:
            j = cd[i]
            s = -rhs[j]
            for c in range(n):
                s += M[j, c] * out[c]
            for k in range(r):
                s -= Jf[k, j] * x[m + k]
            f[i] = s
    return rc
