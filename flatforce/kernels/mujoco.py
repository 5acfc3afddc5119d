r"""The MuJoCo loop's per-sample bookkeeping, compiled (:mod:`flatforce.sim.mujoco_run`).

Each kernel reads MuJoCo's arrays in place (``qpos``, ``qvel``, the contact list's fields,
``efc_force``, ``cvel``) through maps built once per run, and writes into preallocated buffers:

- :func:`state_to_pin`: q, q̇ from qpos, qvel: a gather, the continuous joints' (cos θ, sin θ),
  the quaternions (w, x, y, z) → (x, y, z, w), a free-flyer's linear velocity turned from the
  world into the body axes, v_lin = Rᵀ qvel_lin;
- :func:`force_to_mj`: qfrc = T⁻ᵀ τ, the same gather the other way (a free-flyer's linear block
  R τ_lin);
- :func:`contact_forces`: each contact's force on the robot [N] (world), its normal force, its
  deepest penetration and, for a sole, its moment about the sole's frame; MuJoCo's
  ``mj_contactForce`` per active contact (an elliptic cone's efc_force copied, a pyramid's
  decoded), turned into the world by the contact frame: f_w = ± Rcᵀ f_c;
- :func:`point_rows`: the point contacts' rows, λ_i = a_iᵀ f_w(k_i);
- :func:`sole_rows`: a full sole's six rows (x, y, z, and log3(R_targetᵀ R)) from its force f
  and moment τ about its frame (world): λ_xyz = f, and λ_rot = J_r(e)ᵀ Rᵀ τ, the inverse of
  the rows' map Jlog3(e)ᵀ λ_rot = Rᵀ τ (:meth:`FramePlacement.contact_map`), e = log3(R_targetᵀ R);
- :func:`slip`: a sticking contact's slip grows by |v_t| dt, v_t its site's tangential velocity
  from MuJoCo's ``mj_objectVelocity`` (the body's ``cvel`` moved from its root's subtree centre
  of mass to the site: v = v_c − (p − c) × ω).

Each follows MuJoCo's own arithmetic in MuJoCo's order, so its numbers are MuJoCo's (a test
compares them with ``mj_contactForce`` and ``mj_objectVelocity``).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.extending import intrinsic

from .checks import output_checks
from .rows import log3


@njit(cache=True, inline="always")
def _rotation(x, y, z, w, R):
    """Eigen's ``Quaternion::toRotationMatrix`` (the same products in the same order)."""
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    R[0, 0], R[0, 1], R[0, 2] = 1.0 - (tyy + tzz), txy - twz, txz + twy
    R[1, 0], R[1, 1], R[1, 2] = txy + twz, 1.0 - (txx + tzz), tyz - twx
    R[2, 0], R[2, 1], R[2, 2] = txz - twy, tyz + twx, 1.0 - (txx + tyy)


@njit(cache=True)
def state_to_pin(qpos, qvel, iq, jq, iv, jv, rub, ball, free, q, v, R):
    """(q, q̇) into ``q``, ``v`` from MuJoCo's (qpos, qvel); ``rub``, ``ball``: rows (pin idx_q,
    pin idx_v, mj qposadr, mj dofadr) of the continuous and spherical joints, ``free`` that of a
    free-flyer (its first entry −1 when there is none); ``R`` a 3 × 3 scratch.  Returns False
    when a coordinate is not finite."""
    for k in range(iq.shape[0]):
        q[iq[k]] = qpos[jq[k]]
    for k in range(iv.shape[0]):
        v[iv[k]] = qvel[jv[k]]
    for k in range(rub.shape[0]):
        pq, pv, mq, mv = rub[k, 0], rub[k, 1], rub[k, 2], rub[k, 3]
        q[pq], q[pq + 1], v[pv] = np.cos(qpos[mq]), np.sin(qpos[mq]), qvel[mv]
    for k in range(ball.shape[0]):
        pq, pv, mq, mv = ball[k, 0], ball[k, 1], ball[k, 2], ball[k, 3]
        q[pq], q[pq + 1], q[pq + 2], q[pq + 3] = qpos[mq + 1], qpos[mq + 2], qpos[mq + 3], qpos[mq]
        for i in range(3):
            v[pv + i] = qvel[mv + i]
    if free[0] >= 0:
        pq, pv, mq, mv = free[0], free[1], free[2], free[3]
        w, x, y, z = qpos[mq + 3], qpos[mq + 4], qpos[mq + 5], qpos[mq + 6]
        for i in range(3):
            q[pq + i] = qpos[mq + i]
        q[pq + 3], q[pq + 4], q[pq + 5], q[pq + 6] = x, y, z, w
        _rotation(x, y, z, w, R)
        a, b, c = qvel[mv], qvel[mv + 1], qvel[mv + 2]
        for i in range(3):  # Rᵀ qvel_lin
            v[pv + i] = R[0, i] * a + R[1, i] * b + R[2, i] * c
            v[pv + 3 + i] = qvel[mv + 3 + i]
    ok = True
    for i in range(q.shape[0]):
        ok &= np.isfinite(q[i])
    for i in range(v.shape[0]):
        ok &= np.isfinite(v[i])
    return ok


@njit(cache=True)
def force_to_mj(q, tau, iv, jv, rub, ball, free, qfrc, R):
    """qfrc = T⁻ᵀ τ into ``qfrc`` (MuJoCo's ``qfrc_applied``): the power qfrc · qvel = τ · v; 0 on
    MuJoCo's own coordinates (an environment's slider)."""
    qfrc[:] = 0.0
    for k in range(iv.shape[0]):
        qfrc[jv[k]] = tau[iv[k]]
    for k in range(rub.shape[0]):
        qfrc[rub[k, 3]] = tau[rub[k, 1]]
    for k in range(ball.shape[0]):
        for i in range(3):
            qfrc[ball[k, 3] + i] = tau[ball[k, 1] + i]
    if free[0] >= 0:
        pq, pv, mv = free[0], free[1], free[3]
        _rotation(q[pq + 3], q[pq + 4], q[pq + 5], q[pq + 6], R)
        a, b, c = tau[pv], tau[pv + 1], tau[pv + 2]
        for i in range(3):  # R τ_lin
            qfrc[mv + i] = R[i, 0] * a + R[i, 1] * b + R[i, 2] * c
            qfrc[mv + 3 + i] = tau[pv + 3 + i]


@njit(cache=True)
def tangential(force, normals, out):
    """|f − (f · n) n| of each contact's force (``normals``: K × 3, unit) into ``out`` [N]."""
    for k in range(force.shape[0]):
        fn = force[k, 0] * normals[k, 0] + force[k, 1] * normals[k, 1] + force[k, 2] * normals[k, 2]
        s = 0.0
        for i in range(3):
            ft = force[k, i] - fn * normals[k, i]
            s += ft * ft
        out[k] = np.sqrt(s)


@njit(cache=True)
def point_rows(force, rows, contact, axes, lam):
    """The point contacts' rows: λ[rows_i] = axes_iᵀ force[contact_i]."""
    for p in range(rows.shape[0]):
        k = contact[p]
        lam[rows[p]] = axes[p, 0] * force[k, 0] + axes[p, 1] * force[k, 1] + axes[p, 2] * force[k, 2]


@njit(cache=True)
def contact_forces(ncon, geom, efc_address, dim, frame, dist, pos, mu, efc_force, pyramidal, pair_k, pair_sign,
                   sole, origin, force, torque, normal, pen, normals, tang, rows, contact, axes, lam):  # fmt: skip
    """Each declared contact's force on the robot ``force`` (K × 3, world) [N], normal force
    ``normal`` [N], deepest penetration ``pen`` [m] (≥ 0) and, for a ``sole`` (its frame's origin
    in ``origin``), its moment ``torque`` (K × 3) [N m] about that origin, from MuJoCo's active
    contacts.  ``pair_k[g0, g1]``: the declared contact of a geom pair (−1 none), ``pair_sign``
    ±1 as the robot is geom 1 or 0.  The contact frame's rows are (normal, tangent 1, tangent 2).
    Then the tangential forces into ``tang`` (:func:`tangential`) and the point rows into ``lam``
    (:func:`point_rows`); returns how many declared contacts carry no normal force."""
    force[:] = 0.0
    torque[:] = 0.0
    normal[:] = 0.0
    pen[:] = 0.0
    f6 = np.zeros(6)
    for i in range(ncon):
        k = pair_k[geom[i, 0], geom[i, 1]]
        a = efc_address[i]
        if k < 0 or a < 0:
            continue
        n = dim[i]
        f6[:] = 0.0
        if n == 1 or not pyramidal:  # mj_contactForce: an elliptic cone's forces are the contact frame's
            for j in range(n):
                f6[j] = efc_force[a + j]
        else:  # mju_decodePyramid: f_n = Σ pyramid, f_t,j = (p_2j − p_2j+1) μ_j
            for j in range(2 * (n - 1)):
                f6[0] += efc_force[a + j]
            for j in range(n - 1):
                f6[j + 1] = (efc_force[a + 2 * j] - efc_force[a + 2 * j + 1]) * mu[i, j]
        s = pair_sign[geom[i, 0], geom[i, 1]]
        fw0 = s * (frame[i, 0] * f6[0] + frame[i, 3] * f6[1] + frame[i, 6] * f6[2])
        fw1 = s * (frame[i, 1] * f6[0] + frame[i, 4] * f6[1] + frame[i, 7] * f6[2])
        fw2 = s * (frame[i, 2] * f6[0] + frame[i, 5] * f6[1] + frame[i, 8] * f6[2])
        force[k, 0] += fw0
        force[k, 1] += fw1
        force[k, 2] += fw2
        normal[k] += f6[0]
        pen[k] = max(pen[k], -dist[i])
        if sole[k]:
            r0, r1, r2 = pos[i, 0] - origin[k, 0], pos[i, 1] - origin[k, 1], pos[i, 2] - origin[k, 2]
            torque[k, 0] += r1 * fw2 - r2 * fw1
            torque[k, 1] += r2 * fw0 - r0 * fw2
            torque[k, 2] += r0 * fw1 - r1 * fw0
    tangential(force, normals, tang)
    point_rows(force, rows, contact, axes, lam)
    unloaded = 0
    for k in range(normal.shape[0]):
        unloaded += normal[k] <= 0.0
    return unloaded


@njit(cache=True)
def readout(ncon, geom, efc_address, dim, frame, dist, pos, mu, efc_force, pyramidal, pair_k, pair_sign, sole, origin,
            force, torque, normal, pen, normals, tang, rows, contact, axes, lam, on_sites, sites, full, full_rows,
            full_targets, site_xpos, site_xmat, R):  # fmt: skip
    """:func:`contact_forces` with the soles on their sites in one pass: the frame origin of each
    sole ``on_sites[s]`` its site's (``sites[k]``, MuJoCo's kinematics at the sample), its moment
    about that origin, then each full sole ``full[s]``'s six rows from ``full_rows[s]`` on
    (:func:`sole_rows`, its rotation its site's, its target ``full_targets[s]``; ``R`` a 3 × 3
    scratch).  Returns how many declared contacts carry no normal force."""
    for s in range(on_sites.shape[0]):
        k = on_sites[s]
        for a in range(3):
            origin[k, a] = site_xpos[sites[k], a]
    unloaded = contact_forces(ncon, geom, efc_address, dim, frame, dist, pos, mu, efc_force, pyramidal, pair_k, pair_sign,
                              sole, origin, force, torque, normal, pen, normals, tang, rows, contact, axes, lam)  # fmt: skip
    for s in range(full.shape[0]):
        k, r = full[s], full_rows[s]
        for a in range(3):
            for b in range(3):
                R[a, b] = site_xmat[sites[k], 3 * a + b]
        sole_rows(R, full_targets[s], force[k], torque[k], lam[r : r + 6])
    return unloaded


@njit(cache=True)
def equality_rows(efc_type, efc_id, efc_force, equality, eq_active, eqs, rows, dims, tendon, axes, lam):
    """The equalities' rows from their constraint forces: equality ``eqs[e]``'s rows from
    ``rows[e]`` on (``dims[e]`` of them), 0 while it is inactive; a tendon's row its efc row's
    force (the tendon force), a connect's λ = A f with f its three efc rows' force (the world
    force on the robot's site) and A = ``axes[e]`` (dims[e] × 3).  MuJoCo's equality rows
    (``efc_type == equality``) come first, an equality's in a block."""
    for e in range(eqs.shape[0]):
        r, n = rows[e], dims[e]
        for i in range(n):
            lam[r + i] = 0.0
        if not eq_active[eqs[e]]:
            continue
        a = -1
        for i in range(efc_type.shape[0]):
            if efc_type[i] != equality:
                break
            if efc_id[i] == eqs[e]:
                a = i
                break
        if a < 0:
            continue
        if tendon[e]:
            lam[r] = efc_force[a]
        else:
            for i in range(n):
                lam[r + i] = axes[e, i, 0] * efc_force[a] + axes[e, i, 1] * efc_force[a + 1] + axes[e, i, 2] * efc_force[a + 2]


def _pointer_to(dtype):
    @intrinsic
    def at(typingctx, addr):
        """The address ``addr`` (an int64) as a pointer to ``dtype``."""
        sig = types.CPointer(dtype)(types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

        return sig, codegen

    return at


_f64_at, _i32_at, _i64_at = _pointer_to(types.float64), _pointer_to(types.int32), _pointer_to(types.int64)
_b_at = _pointer_to(types.boolean)


@intrinsic
def call_mj(typingctx, fn, m, d):
    """``fn(m, d)``: a MuJoCo function ``void f(const mjModel*, mjData*)`` at the address ``fn``
    (:func:`flatforce.sim.mujoco_layout.step_functions`), on the model and data at ``m``, ``d``."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        vp = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [vp, vp]).as_pointer())
        builder.call(f, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp)])
        return context.get_dummy_value()

    return sig, codegen

# the layout table's entries (flatforce.sim.mujoco_layout.L_*)
_NCON, _NEFC, _CONTACT, _EFC_TYPE, _EFC_ID, _EFC_FORCE, _STRIDE, _DIST, _POS, _FRAME, _FRICTION, _DIM, _GEOM, _EFC_ADDRESS = range(14)


@njit(cache=True)
def readout_raw(layout, geom, efc_address, dim, frame, dist, pos, mu, pyramidal, pair_k, pair_sign, sole, origin, force,
                torque, normal, pen, normals, tang, rows, contact, axes, lam, on_sites, sites, full, full_rows,
                full_targets, site_xpos, site_xmat, R, equality, eq_active, eqs, eq_rows_at, eq_dims, tendon, eq_axes):  # fmt: skip
    """:func:`readout` and :func:`equality_rows` with the sample's contact list and constraint
    rows read in ``mjData``'s own memory (``layout``: :func:`flatforce.sim.mujoco_layout.raw_layout`):
    ``ncon``, ``nefc`` and the pointers ``contact``, ``efc_type``, ``efc_id``, ``efc_force``,
    each contact's fields copied into the scratch arrays ``geom`` … ``mu`` (their capacity the
    first axis).  Returns how many declared contacts carry no normal force, or −1 (nothing
    read) when the contacts exceed the scratch."""
    ncon = _i32_at(layout[_NCON])[0]
    if ncon > geom.shape[0]:
        return -1
    nefc = _i32_at(layout[_NEFC])[0]
    base, stride = _i64_at(layout[_CONTACT])[0], layout[_STRIDE]
    for i in range(ncon):
        b = base + i * stride
        dist[i] = _f64_at(b + layout[_DIST])[0]
        p, fr, f = _f64_at(b + layout[_POS]), _f64_at(b + layout[_FRAME]), _f64_at(b + layout[_FRICTION])
        for a in range(3):
            pos[i, a] = p[a]
        for a in range(9):
            frame[i, a] = fr[a]
        for a in range(5):
            mu[i, a] = f[a]
        g = _i32_at(b + layout[_GEOM])
        geom[i, 0], geom[i, 1] = g[0], g[1]
        dim[i] = _i32_at(b + layout[_DIM])[0]
        efc_address[i] = _i32_at(b + layout[_EFC_ADDRESS])[0]
    efc_force = carray(_f64_at(_i64_at(layout[_EFC_FORCE])[0]), (nefc,))
    unloaded = readout(ncon, geom, efc_address, dim, frame, dist, pos, mu, efc_force, pyramidal, pair_k, pair_sign, sole,
                       origin, force, torque, normal, pen, normals, tang, rows, contact, axes, lam, on_sites, sites, full,
                       full_rows, full_targets, site_xpos, site_xmat, R)  # fmt: skip
    if eqs.shape[0]:
        efc_type = carray(_i32_at(_i64_at(layout[_EFC_TYPE])[0]), (nefc,))
        efc_id = carray(_i32_at(_i64_at(layout[_EFC_ID])[0]), (nefc,))
        equality_rows(efc_type, efc_id, efc_force, equality, eq_active, eqs, eq_rows_at, eq_dims, tendon, eq_axes, lam)
    return unloaded


@njit(cache=True, inline="always")
def _site_velocity(s, site_body, body_root, cvel, site_xpos, subtree_com):
    """The linear velocity of site s (world axes), ``mj_objectVelocity``'s: v = v_c − (p − c) × ω
    with (ω, v_c) the body's ``cvel`` about its root's subtree centre of mass c."""
    b = site_body[s]
    c = body_root[b]
    d0, d1, d2 = site_xpos[s, 0] - subtree_com[c, 0], site_xpos[s, 1] - subtree_com[c, 1], site_xpos[s, 2] - subtree_com[c, 2]
    w0, w1, w2 = cvel[b, 0], cvel[b, 1], cvel[b, 2]
    return cvel[b, 3] - (d1 * w2 - d2 * w1), cvel[b, 4] - (d2 * w0 - d0 * w2), cvel[b, 5] - (d0 * w1 - d1 * w0)


@njit(cache=True)
def slip(sticks, normal, sites, site_body, body_root, cvel, site_xpos, subtree_com, site_xmat, normals, sole, dt,
         out):  # fmt: skip
    """``out[k] += |v_t| dt`` for each contact meant to stick (``sticks``) that pushes
    (normal > 0): v the linear velocity of its site (``mj_objectVelocity``, world axes), v_t its
    part off the contact's normal (a point's ``normals[k]``, a sole's site z axis)."""
    for k in range(sticks.shape[0]):
        if not (sticks[k] and normal[k] > 0.0):
            continue
        s = sites[k]
        v0, v1, v2 = _site_velocity(s, site_body, body_root, cvel, site_xpos, subtree_com)
        if sole[k]:
            n0, n1, n2 = site_xmat[s, 2], site_xmat[s, 5], site_xmat[s, 8]
        else:
            n0, n1, n2 = normals[k, 0], normals[k, 1], normals[k, 2]
        vn = v0 * n0 + v1 * n1 + v2 * n2
        t0, t1, t2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
        out[k] += np.sqrt(t0 * t0 + t1 * t1 + t2 * t2) * dt


@njit(cache=True)
def apply_ft(f, tau, point, body, body_dofnum, body_dofadr, body_parentid, dof_parentid, body_root, cdof, subtree_com,
             qfrc):  # fmt: skip
    r"""``mj_applyFT``: qfrc ← (qfrc + Jₚᵀ f) + Jᵣᵀ τ for a force ``f`` [N] at ``point`` (world) and a
    moment ``tau`` [N m] on ``body``, with ``mj_jac``'s Jacobians along the body's dof chain
    (from its last dof, or its nearest ancestor's, through ``dof_parentid``): Jᵣ's column j the
    dof's motion axis cdof_j[0:3], Jₚ's cdof_j[3:6] + cdof_j[0:3] × (point − c), c the subtree
    centre of mass of the body's root; MuJoCo's products in MuJoCo's order."""
    c = body_root[body]
    o0, o1, o2 = point[0] - subtree_com[c, 0], point[1] - subtree_com[c, 1], point[2] - subtree_com[c, 2]
    b = body
    while b > 0 and body_dofnum[b] == 0:
        b = body_parentid[b]
    if b == 0:
        return
    j = body_dofadr[b] + body_dofnum[b] - 1
    while j >= 0:
        a0, a1, a2 = cdof[j, 0], cdof[j, 1], cdof[j, 2]
        p0 = cdof[j, 3] + (a1 * o2 - a2 * o1)
        p1 = cdof[j, 4] + (a2 * o0 - a0 * o2)
        p2 = cdof[j, 5] + (a0 * o1 - a1 * o0)
        qfrc[j] = (qfrc[j] + ((p0 * f[0] + p1 * f[1]) + p2 * f[2])) + ((a0 * tau[0] + a1 * tau[1]) + a2 * tau[2])
        j = dof_parentid[j]


@njit(cache=True)
def sliding_friction(which, mu, normals, rest, sites, site_body, body_root, cvel, site_xpos, subtree_com, fn_hist, eps,
                     cop, force, torque, magnitude, chain, cdof, qfrc):  # fmt: skip
    r"""The explicit Coulomb force of each sliding contact i (contact ``which[i]``, friction
    ``mu[i]``, normal ``normals[i]``) on the robot, f_t = −μ f_n ŝ_ε, ŝ_ε = v_t/√(|v_t|² + ε²)
    (v_t its site's velocity off the normal; where ``rest[i]`` is not zero, ŝ = ``rest[i]``: a
    start at rest, at its first sample, slides along the rigid law's unit direction), at its site
    (world) [N] into ``force[i]``; its
    moment r × f_t [N m] about the site into ``torque[i]`` (a pad's acts at its centre of
    pressure r = ``cop[k]``; a point's at the point, r = 0); |f_t| into ``magnitude``.  f_n is
    this sample's normal force extrapolated from the last two measured, 2 f_n[k−1] − f_n[k−2]
    (≥ 0; the last alone after one sample, 0 before); the generalized force added into ``qfrc``
    (:func:`apply_ft`; ``chain`` the model's body_dofnum, body_dofadr, body_parentid,
    dof_parentid)."""
    for i in range(which.shape[0]):
        k = which[i]
        v0, v1, v2 = _site_velocity(sites[k], site_body, body_root, cvel, site_xpos, subtree_com)
        n0, n1, n2 = normals[i, 0], normals[i, 1], normals[i, 2]
        vn = v0 * n0 + v1 * n1 + v2 * n2
        t0, t1, t2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
        a, b = fn_hist[0, k], fn_hist[1, k]
        fn = 0.0 if np.isnan(b) else max(b if np.isnan(a) else 2.0 * b - a, 0.0)
        r0, r1, r2 = rest[i, 0], rest[i, 1], rest[i, 2]
        if r0 != 0.0 or r1 != 0.0 or r2 != 0.0:  # a start at rest: along the direction it starts to slide
            g, t0, t1, t2 = -mu[i] * fn, r0, r1, r2
        else:
            g = -mu[i] * fn / np.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + eps * eps)
        f0, f1, f2 = g * t0, g * t1, g * t2
        force[i, 0], force[i, 1], force[i, 2] = f0, f1, f2
        magnitude[i] = np.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        r0, r1, r2 = cop[k, 0], cop[k, 1], cop[k, 2]
        torque[i, 0], torque[i, 1], torque[i, 2] = r1 * f2 - r2 * f1, r2 * f0 - r0 * f2, r0 * f1 - r1 * f0
        s = sites[k]
        apply_ft(force[i], torque[i], site_xpos[s], site_body[s], chain[0], chain[1], chain[2], chain[3], body_root, cdof,
                 subtree_com, qfrc)  # fmt: skip


@njit(cache=True)
def record(M, i, t, j, sample, buf, src, dst, phi, psrc, pdst, eq):
    """Sample i into row i of the records ``M``: (t, phase), the state and the plant's measures
    ``sample`` (one buffer), then the law's output ``buf`` gathered by (src → dst) and φ by
    (psrc → pdst) (a phase's rows into the union's columns).  Returns max |φ[eq]| (the active
    equalities' violation; 0 without any)."""
    row = M[i]
    row[0], row[1] = t, j
    for k in range(sample.shape[0]):
        row[2 + k] = sample[k]
    for p in range(src.shape[0]):
        row[dst[p]] = buf[src[p]]
    for p in range(psrc.shape[0]):
        row[pdst[p]] = phi[psrc[p]]
    worst = 0.0
    for p in range(eq.shape[0]):
        worst = max(worst, abs(phi[eq[p]]))
    return worst


@njit(cache=True, error_model="numpy")
def sole_rows(R, Rt, f, tau, out):
    r"""A full sole's rows from its force ``f`` and moment ``tau`` about its frame (world) into
    ``out`` (6): λ_xyz = f and λ_rot = J_r(e)ᵀ b with b = Rᵀ τ, e = log3(R_targetᵀ R), the right
    Jacobian J_r(e) = I − α [e]× + β [e]×², α = (1 − cos θ)/θ², β = (θ − sin θ)/θ³ (series below
    θ = 1e-2), the inverse of Jlog3(e); so J_r(e)ᵀ = I + α [e]× + β [e]×²."""
    E = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            E[i, j] = Rt[0, i] * R[0, j] + Rt[1, i] * R[1, j] + Rt[2, i] * R[2, j]
    e = np.empty(3)
    log3(E, e)
    th2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    if th2 < 1e-4:
        a = 0.5 - th2 / 24.0 + th2 * th2 / 720.0
        b = 1.0 / 6.0 - th2 / 120.0 + th2 * th2 / 5040.0
    else:
        th = math.sqrt(th2)
        a = (1.0 - math.cos(th)) / th2
        b = (th - math.sin(th)) / (th2 * th)
    b0 = R[0, 0] * tau[0] + R[1, 0] * tau[1] + R[2, 0] * tau[2]
    b1 = R[0, 1] * tau[0] + R[1, 1] * tau[1] + R[2, 1] * tau[2]
    b2 = R[0, 2] * tau[0] + R[1, 2] * tau[1] + R[2, 2] * tau[2]
    c0, c1, c2 = e[1] * b2 - e[2] * b1, e[2] * b0 - e[0] * b2, e[0] * b1 - e[1] * b0  # e × b
    d0, d1, d2 = e[1] * c2 - e[2] * c1, e[2] * c0 - e[0] * c2, e[0] * c1 - e[1] * c0  # e × (e × b)
    for i in range(3):
        out[i] = f[i]
    out[3], out[4], out[5] = b0 + a * c0 + b * d0, b1 + a * c1 + b * d1, b2 + a * c2 + b * d2


@njit(cache=True)
def advance(step, m, d, n, bad, qpos, qvel, iq, jq, iv, jv, rub, ball, free, q, v, R):
    """The rest of a control sample and the next one's state: ``n`` calls of ``mj_step`` (at the
    address ``step``, :func:`call_mj`) under the held effort, then q, q̇ from MuJoCo's state
    (:func:`state_to_pin`).  Returns 0, 1 when MuJoCo counts a bad acceleration (the int32
    counter at the address ``bad``: it reset the state), 2 when a coordinate is not finite."""
    for _ in range(n):
        call_mj(step, m, d)
    if n and _i32_at(bad)[0]:
        return 1
    return 0 if state_to_pin(qpos, qvel, iq, jq, iv, jv, rub, ball, free, q, v, R) else 2


# ------------------------------------------------------------------ arguments by address
# A kernel's arrays as rows (address, n0, n1, n2) of one int64 table (flatforce.sim.mujoco_layout.ArgTable):
# one argument to unbox instead of sixty, and arrays without reference counts (views of memory
# the run keeps alive)


@njit(cache=True, inline="always")
def _f1(T, s):
    return carray(_f64_at(T[s, 0]), (T[s, 1],))


@njit(cache=True, inline="always")
def _f2(T, s):
    return carray(_f64_at(T[s, 0]), (T[s, 1], T[s, 2]))


@njit(cache=True, inline="always")
def _f3(T, s):
    return carray(_f64_at(T[s, 0]), (T[s, 1], T[s, 2], T[s, 3]))


@njit(cache=True, inline="always")
def _i1(T, s):
    return carray(_i64_at(T[s, 0]), (T[s, 1],))


@njit(cache=True, inline="always")
def _i2(T, s):
    return carray(_i64_at(T[s, 0]), (T[s, 1], T[s, 2]))


@njit(cache=True, inline="always")
def _j1(T, s):
    return carray(_i32_at(T[s, 0]), (T[s, 1],))


@njit(cache=True, inline="always")
def _j2(T, s):
    return carray(_i32_at(T[s, 0]), (T[s, 1], T[s, 2]))


@njit(cache=True, inline="always")
def _b1(T, s):
    return carray(_b_at(T[s, 0]), (T[s, 1],))


#: sample_at's arrays and values in its table's rows, and their kinds (flatforce.sim.mujoco_layout.ArgTable):
#: "int" a value in the row's first entry, "float" one in the float table (after the effort: mj_step2's
#: address, the model's and the data's, the bad-acceleration counter's; the state map; the sliding
#: friction; the readout; the slip)
AFTER_LAW = (("step2", "int"), ("m", "int"), ("d", "int"), ("bad", "int"), ("q", "f1"), ("iv", "i1"), ("jv", "i1"),
             ("rub", "i2"), ("ball", "i2"), ("free", "i1"), ("R", "f2"), ("qfrc", "f1"), ("which", "i1"), ("mu_s", "f1"),
             ("normals_s", "f2"), ("sites", "i1"), ("site_body", "j1"), ("body_root", "j1"), ("cvel", "f2"),
             ("site_xpos", "f2"), ("subtree_com", "f2"), ("fn_hist", "f2"), ("eps", "float"), ("cop", "f2"),
             ("force_s", "f2"), ("torque_s", "f2"), ("magnitude", "f1"), ("dofnum", "j1"), ("dofadr", "j1"),
             ("parent", "j1"), ("dof_parent", "j1"), ("cdof", "f2"), ("layout", "i1"), ("geom", "j2"),
             ("efc_address", "j1"), ("dim", "j1"), ("frame", "f2"), ("dist", "f1"), ("pos", "f2"), ("mu", "f2"),
             ("pyramidal", "int"), ("pair_k", "i2"), ("pair_sign", "f2"), ("sole", "b1"), ("origin", "f2"), ("force", "f2"),
             ("torque", "f2"), ("normal", "f1"), ("pen", "f1"), ("normals", "f2"), ("tang", "f1"), ("rows", "i1"),
             ("contact", "i1"), ("axes", "f2"), ("lam", "f1"), ("on_sites", "i1"), ("full", "i1"), ("full_rows", "i1"),
             ("full_targets", "f3"), ("site_xmat", "f2"), ("R3", "f2"), ("equality", "int"), ("eq_active", "b1"),
             ("eqs", "i1"), ("eq_rows_at", "i1"), ("eq_dims", "i1"), ("tendon", "b1"), ("eq_axes", "f3"), ("sticks", "b1"),
             ("dt", "float"), ("slipped", "f1"))  # fmt: skip


#: the rows after AFTER_LAW's in sample_at's table: the records, the advance, the held contacts
SAMPLE = (("M", "f2"), ("sample", "f1"), ("finish", "int"), ("max_violation", "float"), ("step", "int"), ("qpos", "f1"),
          ("qvel", "f1"), ("iq", "i1"), ("jq", "i1"), ("v", "f1"), ("watched", "b1"), ("step1", "int"),
          ("step1_next", "int"), ("rest_s", "f2"))  # fmt: skip
#: the rows of sample_at's plan table (a phase's output layout's: the effort's, ψ's and e's entries in the
#: law's output, the records' gathers, the active equalities' φ entries, the output checks' arrays)
PLAN = (("tau_a", "int"), ("tau_b", "int"), ("psi_a", "int"), ("psi_b", "int"), ("e_a", "int"), ("e_b", "int"),
        ("src", "i1"), ("dst", "i1"), ("psrc", "i1"), ("pdst", "i1"), ("eq", "i1"), ("prev", "f1"), ("prev_t", "f1"),
        ("idx", "i1"), ("half", "f1"), ("bounds", "f1"))  # fmt: skip
#: sample_at's outcomes
(DONE, NOT_FINITE, UNSTABLE, UNSTABLE_AFTER, READ, UNREAD, VIOLATED, CHECKED) = range(8)
STEP1_NEXT = 83  # the row of step1_next (the caller sets it per sample)
REST_S = 84  # the row of the sliding contacts' directions at rest (sliding_friction's ``rest``)


@njit(cache=True)
def sample_at(T, F, P, buf, phi, i, t, j, sub):
    """A control sample after the law's call, compiled, its arrays by address (``T``, ``F``: the
    rows of ``AFTER_LAW`` then ``SAMPLE``; ``P``: the rows of ``PLAN``): the output checks of
    ψ = ``buf[psi_a:psi_b]`` and e = ``buf[e_a:e_b]``
    (:func:`~flatforce.kernels.checks.output_checks`: a jump of the rows ``idx`` from ``prev``,
    an error past ``bounds``); its effort τ = ``buf[tau_a:tau_b]`` into ``qfrc_applied``
    (:func:`force_to_mj`) with the explicit sliding friction's (:func:`sliding_friction`, none
    without sliding contacts), ``mj_step2`` (at its address), the readout in MuJoCo's memory
    (:func:`readout_raw`), the sliding friction's last two normal forces, the slip of the
    contacts that stick (:func:`slip`); the record i (:func:`record`, none when i < 0) of the
    law's output ``buf`` gathered by (src → dst), φ (``phi``) by (psrc → pdst); then ``sub``
    MuJoCo steps and the next state (:func:`advance`; none when sub < 0, the last sample), and
    the next sample's ``mj_step1`` where ``step1_next`` says so.  Returns (outcome, unloaded
    contacts, max |φ[eq]|): DONE, NOT_FINITE (the next state), UNSTABLE (MuJoCo's bad
    acceleration at mj_step2: nothing read), UNSTABLE_AFTER (in the rest of the sample:
    recorded), READ (read, not recorded: the caller's rows, loss check, record and rest follow —
    always where ``finish`` is 2; where it is 1, when a contact the phase's law holds,
    ``watched``, carries no force), UNREAD (more contacts than the readout's scratch: stepped,
    not read), VIOLATED (an equality past ``max_violation``: recorded, not advanced), CHECKED (an
    output check failed, its code second: nothing stepped)."""
    tau_a, tau_b, psi_a, psi_b, e_a, e_b = P[0, 0], P[1, 0], P[2, 0], P[3, 0], P[4, 0], P[5, 0]
    prev, prev_t, idx, half, bounds = _f1(P, 11), _f1(P, 12), _i1(P, 13), _f1(P, 14), _f1(P, 15)
    if idx.shape[0] or bounds.shape[0]:
        c = output_checks(buf[psi_a:psi_b], prev, prev_t, idx, half, t, buf[e_a:e_b], bounds)
        if c != 0:
            return CHECKED, c, 0.0
    q, iv, jv, rub, ball, free, R, qfrc = _f1(T, 4), _i1(T, 5), _i1(T, 6), _i2(T, 7), _i2(T, 8), _i1(T, 9), _f2(T, 10), _f1(T, 11)
    force_to_mj(q, buf[tau_a:tau_b], iv, jv, rub, ball, free, qfrc, R)
    which, sites, site_body, body_root = _i1(T, 12), _i1(T, 15), _j1(T, 16), _j1(T, 17)
    cvel, site_xpos, subtree_com, fn_hist = _f2(T, 18), _f2(T, 19), _f2(T, 20), _f2(T, 21)
    if which.shape[0]:
        sliding_friction(which, _f1(T, 13), _f2(T, 14), _f2(T, REST_S), sites, site_body, body_root, cvel, site_xpos, subtree_com, fn_hist,
                         F[T[22, 0]], _f2(T, 23), _f2(T, 24), _f2(T, 25), _f1(T, 26),
                         (_j1(T, 27), _j1(T, 28), _j1(T, 29), _j1(T, 30)), _f2(T, 31), qfrc)  # fmt: skip
    call_mj(T[0, 0], T[1, 0], T[2, 0])
    if _i32_at(T[3, 0])[0]:
        return UNSTABLE, 0, 0.0
    sole, normal, normals, site_xmat = _b1(T, 43), _f1(T, 47), _f2(T, 49), _f2(T, 59)
    n = readout_raw(_i1(T, 32), _j2(T, 33), _j1(T, 34), _j1(T, 35), _f2(T, 36), _f1(T, 37), _f2(T, 38), _f2(T, 39),
                    T[40, 0] != 0, _i2(T, 41), _f2(T, 42), sole, _f2(T, 44), _f2(T, 45), _f2(T, 46), normal, _f1(T, 48),
                    normals, _f1(T, 50), _i1(T, 51), _i1(T, 52), _f2(T, 53), _f1(T, 54), _i1(T, 55), sites, _i1(T, 56),
                    _i1(T, 57), _f3(T, 58), site_xpos, site_xmat, _f2(T, 60), T[61, 0], _b1(T, 62), _i1(T, 63),
                    _i1(T, 64), _i1(T, 65), _b1(T, 66), _f3(T, 67))  # fmt: skip
    if n < 0:
        return UNREAD, 0, 0.0
    if which.shape[0]:
        for k in range(normal.shape[0]):
            fn_hist[0, k], fn_hist[1, k] = fn_hist[1, k], normal[k]
    slip(_b1(T, 68), normal, sites, site_body, body_root, cvel, site_xpos, subtree_com, site_xmat, normals, sole, F[T[69, 0]],
         _f1(T, 70))  # fmt: skip
    if T[73, 0] == 2:
        return READ, n, 0.0
    if n > 0 and T[73, 0] == 1:
        watched = _b1(T, 81)
        for k in range(normal.shape[0]):
            if watched[k] and not normal[k] > 0.0:
                return READ, n, 0.0
    worst = 0.0
    if i >= 0:
        worst = record(_f2(T, 71), i, t, j, _f1(T, 72), buf, _i1(P, 6), _i1(P, 7), phi, _i1(P, 8), _i1(P, 9), _i1(P, 10))
        if worst > F[T[74, 0]]:
            return VIOLATED, n, worst
    if sub < 0:
        return DONE, n, worst
    code = advance(T[75, 0], T[1, 0], T[2, 0], sub, T[3, 0], _f1(T, 76), _f1(T, 77), _i1(T, 78), _i1(T, 79), iv, jv, rub, ball,
                   free, q, _f1(T, 80), R)  # fmt: skip
    if code == 1:
        return UNSTABLE_AFTER, n, worst
    if code == 2:
        return NOT_FINITE, n, worst
    if T[STEP1_NEXT, 0]:  # the next sample's mj_step1 (no phase to switch before it)
        call_mj(T[82, 0], T[1, 0], T[2, 0])
    return DONE, n, worst
