r"""A MuJoCo model of a flatforce robot, built from its Pinocchio model (``mujoco.MjSpec``).

Not MuJoCo's URDF import (it cannot resolve ``package://``, reads no ``.dae`` meshes and fixes
the root link to the world): the Pinocchio model has already resolved the files, merged the
fixed links and placed every frame.  Here

* each Pinocchio joint becomes a body with that joint (same name): revolute (aligned, unaligned,
  continuous) as a hinge, prismatic as a slide, a free-flyer as a free joint, a spherical joint
  as a ball; its inertia, and the model's joint dynamics (damping, armature, and the Coulomb
  friction as ``frictionloss``) are copied (a rotational inertia
  that is not positive definite, a point mass, gets 1e-14 kg m² per kg on its diagonal: MuJoCo
  refuses it otherwise);
* each frame becomes a site of the same name (a site per frame name);
* collision geometry (Pinocchio's geometry model) is attached when asked for.

Angles are radians (``compiler.degree = False``), inertias are never inferred from geometry.

:class:`StateMap` converts states and forces between the two by joint name:

    qvel = T v,   τ_mj = T⁻ᵀ τ,   M_pin = Tᵀ M_mj T,

with T the identity except on a free-flyer, whose linear velocity MuJoCo keeps in the world
frame (T = blkdiag(R, I)) and whose quaternion it stores w first.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import FlatforceError
from ..kernels import mujoco as _k

_HINGE = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1),
          "JointModelRUBX": (1, 0, 0), "JointModelRUBY": (0, 1, 0), "JointModelRUBZ": (0, 0, 1)}  # fmt: skip
_MIN_INERTIA = 1e-14  # [kg m² per kg] added to a rotational inertia that is not positive definite
_SLIDE = {"JointModelPX": (1, 0, 0), "JointModelPY": (0, 1, 0), "JointModelPZ": (0, 0, 1)}


WARNINGS: list[str] = []
"""MuJoCo's warnings (routed here, not to stdout or MUJOCO_LOG.TXT; a run reports an unstable
simulation itself)."""


def mujoco_module():
    """The ``mujoco`` package, or a clear error saying how to install it."""
    try:
        import mujoco
    except ImportError:
        raise FlatforceError('the MuJoCo plant needs mujoco-core 4.0 (Python >= 3.11): pip install -e ".[mujoco]"') from None
    if not getattr(mujoco_module, "_routed", False):
        mujoco.set_mju_user_warning(lambda msg: WARNINGS.append(str(msg)))
        mujoco_module._routed = True
    return mujoco


def wxyz(R: np.ndarray) -> list[float]:
    """A rotation matrix as MuJoCo's quaternion (w, x, y, z)."""
    x, y, z, w = pin.Quaternion(np.asarray(R)).coeffs()
    return [float(w), float(x), float(y), float(z)]


def _joint_type(mujoco, jm, name):
    sn = jm.shortname()
    if sn in _HINGE:
        return mujoco.mjtJoint.mjJNT_HINGE, _HINGE[sn], sn.startswith("JointModelRUB")
    if sn == "JointModelRevoluteUnaligned":
        return mujoco.mjtJoint.mjJNT_HINGE, tuple(np.asarray(jm.extract().axis, float)), False
    if sn == "JointModelRevoluteUnboundedUnaligned":
        return mujoco.mjtJoint.mjJNT_HINGE, tuple(np.asarray(jm.extract().axis, float)), True
    if sn in _SLIDE:
        return mujoco.mjtJoint.mjJNT_SLIDE, _SLIDE[sn], False
    if sn == "JointModelPrismaticUnaligned":
        return mujoco.mjtJoint.mjJNT_SLIDE, tuple(np.asarray(jm.extract().axis, float)), False
    raise FlatforceError(f"joint {name!r}: a {sn} has no MuJoCo counterpart here (revolute, prismatic, "
                         f"continuous, spherical and free-flyer joints convert)")  # fmt: skip


def build_spec(robot, timestep: float = 1e-3, collisions: bool = False, frictionloss: bool = True,
               friction_solref=None, friction_solimp=None):  # fmt: skip
    """An ``mujoco.MjSpec`` of the robot (see the module); ``collisions`` attaches Pinocchio's
    collision geometry (contype 0 unless the caller changes it: flatforce's own contacts are
    the ones declared on constraints); ``frictionloss`` False leaves the joints' Coulomb friction
    out (a caller that applies it itself); ``friction_solref`` and ``friction_solimp`` are the
    solver parameters of a joint with Coulomb friction (MuJoCo's ``solreffriction`` and
    ``solimpfriction``; None: MuJoCo's defaults)."""
    mujoco = mujoco_module()
    model = robot.model
    spec = mujoco.MjSpec()
    spec.modelname = robot.name
    spec.compiler.degree = False  # MjSpec reads angles in degrees unless told otherwise
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True
    spec.option.timestep = float(timestep)
    spec.option.gravity = [float(x) for x in model.gravity.linear]
    bodies = {0: spec.worldbody}
    for j in range(1, model.njoints):  # parents come before children
        jm, name = model.joints[j], model.names[j]
        Mj, Y = model.jointPlacements[j], model.inertias[j]
        b = bodies[model.parents[j]].add_body(name=name, pos=[float(x) for x in Mj.translation], quat=wxyz(Mj.rotation))
        bodies[j] = b
        b.explicitinertial = True
        b.mass = float(Y.mass)
        b.ipos = [float(x) for x in Y.lever]
        I = np.array(Y.inertia)
        if Y.mass > 0 and np.linalg.eigvalsh(I)[0] <= _MIN_INERTIA * max(Y.mass, 1.0):
            I = I + _MIN_INERTIA * max(Y.mass, 1.0) * np.eye(3)  # MuJoCo needs it positive definite (a point mass)
        b.fullinertia = [float(I[0, 0]), float(I[1, 1]), float(I[2, 2]), float(I[0, 1]), float(I[0, 2]), float(I[1, 2])]
        sn, iq, iv = jm.shortname(), jm.idx_q, jm.idx_v
        if sn == "JointModelFreeFlyer":
            b.add_freejoint(name=name)
            continue
        if sn == "JointModelSpherical":
            jt = b.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_BALL)
        else:
            typ, axis, unbounded = _joint_type(mujoco, jm, name)
            jt = b.add_joint(name=name, type=typ, axis=[float(x) for x in axis])
            lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
            if not unbounded and np.isfinite([lo, hi]).all() and lo < hi < lo + 1e6:
                jt.range = [float(lo), float(hi)]
        jt.damping = [float(model.damping[iv]), 0.0, 0.0]  # 4.0: polynomial damping [a, b, c]
        jt.armature = float(model.armature[iv])
        if frictionloss and model.friction[iv] > 0:  # Coulomb friction [N m]: MuJoCo's own constraint
            jt.frictionloss = float(model.friction[iv])
            if friction_solref is not None:
                jt.solref_friction = [float(x) for x in friction_solref]
            if friction_solimp is not None:
                jt.solimp_friction = [float(x) for x in friction_solimp]
    seen = set()
    for f in model.frames:
        if f.name in seen or f.name == "universe":
            continue
        seen.add(f.name)
        bodies[f.parentJoint].add_site(name=f.name, pos=[float(x) for x in f.placement.translation],
                                       quat=wxyz(f.placement.rotation), size=[0.005, 0.0, 0.0])  # fmt: skip
    if collisions:
        _add_collisions(mujoco, spec, robot, bodies)
    return spec


def _add_collisions(mujoco, spec, robot, bodies) -> None:
    """Pinocchio's collision geometry as MuJoCo geoms (meshes by their vertices: Pinocchio has
    loaded every format)."""
    import coal

    G = mujoco.mjtGeom
    urdf = str(robot.urdf_path)
    gm = pin.buildGeomFromUrdf(robot.model, urdf, pin.GeometryType.COLLISION, package_dirs=robot.package_dirs)
    for k, go in enumerate(gm.geometryObjects):
        g, P = go.geometry, go.placement
        kw = dict(name=f"col_{k}_{go.name}", pos=[float(x) for x in P.translation], quat=wxyz(P.rotation),
                  contype=0, conaffinity=0, group=3)  # fmt: skip
        body = bodies[go.parentJoint]
        if isinstance(g, coal.Box):
            body.add_geom(type=G.mjGEOM_BOX, size=[float(x) for x in g.halfSide], **kw)
        elif isinstance(g, coal.Sphere):
            body.add_geom(type=G.mjGEOM_SPHERE, size=[float(g.radius), 0, 0], **kw)
        elif isinstance(g, coal.Capsule):
            body.add_geom(type=G.mjGEOM_CAPSULE, size=[float(g.radius), float(g.halfLength), 0], **kw)
        elif isinstance(g, coal.Cylinder):
            body.add_geom(type=G.mjGEOM_CYLINDER, size=[float(g.radius), float(g.halfLength), 0], **kw)
        elif isinstance(g, coal.BVHModelBase):
            V = np.asarray(g.vertices())
            F = np.array([[tri[0], tri[1], tri[2]] for tri in (g.tri_indices(i) for i in range(g.num_tris))])
            spec.add_mesh(name=f"mesh_{k}", uservert=V.ravel().tolist(), userface=F.ravel().tolist())
            body.add_geom(type=G.mjGEOM_MESH, meshname=f"mesh_{k}", **kw)
        elif isinstance(g, coal.ConvexBase):
            spec.add_mesh(name=f"mesh_{k}", uservert=np.asarray(g.points()).ravel().tolist())
            body.add_geom(type=G.mjGEOM_MESH, meshname=f"mesh_{k}", **kw)


class StateMap:
    r"""Pinocchio ↔ MuJoCo coordinates of one robot, by joint name (see the module).

    ``to_pin(qpos, qvel) → (q, v)``, ``to_mj(q, v) → (qpos, qvel)``, ``force_to_mj(τ) → qfrc``,
    ``force_to_pin(qfrc) → τ``, ``T(q)`` the velocity map qvel = T v.
    """

    def __init__(self, robot, m):
        model = robot.model
        self.nq, self.nv = model.nq, model.nv
        self.mj_nq, self.mj_nv = int(m.nq), int(m.nv)
        iq, iv, jq, jv = [], [], [], []
        self.free = None  # (pin idx_q, pin idx_v, mj qposadr, mj dofadr) of a free-flyer
        self.rub: list[tuple] = []  # the same of continuous joints (Pinocchio: cos, sin)
        self.ball: list[tuple] = []  # and of spherical joints
        for j in range(1, model.njoints):
            jm, name = model.joints[j], model.names[j]
            mj = m.joint(name)
            qa, da = int(mj.qposadr[0]), int(mj.dofadr[0])
            if jm.shortname() == "JointModelFreeFlyer":
                self.free = (jm.idx_q, jm.idx_v, qa, da)
                continue
            if jm.shortname().startswith("JointModelRUB") or jm.shortname() == "JointModelRevoluteUnboundedUnaligned":
                self.rub.append((jm.idx_q, jm.idx_v, qa, da))
                continue
            if jm.shortname() == "JointModelSpherical":
                self.ball.append((jm.idx_q, jm.idx_v, qa, da))
                continue
            iq.append(jm.idx_q)
            jq.append(qa)
            iv.append(jm.idx_v)
            jv.append(da)
        self.iq, self.jq = np.array(iq, np.int64), np.array(jq, np.int64)
        self.iv, self.jv = np.array(iv, np.int64), np.array(jv, np.int64)
        # the same as the kernels' maps: (pin idx_q, pin idx_v, mj qposadr, mj dofadr) rows
        self._rub = np.array(self.rub, np.int64).reshape(-1, 4)
        self._ball = np.array(self.ball, np.int64).reshape(-1, 4)
        self._free = np.array(self.free if self.free is not None else (-1, -1, -1, -1), np.int64)
        self._R = np.empty((3, 3))

    def to_pin(self, qpos, qvel):
        q, v = np.empty(self.nq), np.empty(self.nv)
        self.to_pin_into(qpos, qvel, q, v)
        return q, v

    def to_pin_into(self, qpos, qvel, q, v) -> bool:
        """(q, v) into the given arrays (:func:`~flatforce.kernels.mujoco.state_to_pin`); False
        when a coordinate is not finite."""
        return _k.state_to_pin(qpos, qvel, self.iq, self.jq, self.iv, self.jv, self._rub, self._ball, self._free, q, v,
                               self._R)  # fmt: skip

    def to_mj(self, q, v):
        qpos, qvel = np.zeros(self.mj_nq), np.zeros(self.mj_nv)
        qpos[self.jq], qvel[self.jv] = q[self.iq], v[self.iv]
        for pq, pv, mq, mv in self.rub:
            qpos[mq], qvel[mv] = np.arctan2(q[pq + 1], q[pq]), v[pv]
        for pq, pv, mq, mv in self.ball:
            x, y, z, w = q[pq : pq + 4]
            qpos[mq : mq + 4] = (w, x, y, z)
            qvel[mv : mv + 3] = v[pv : pv + 3]
        if self.free is not None:
            pq, pv, mq, mv = self.free
            x, y, z, w = q[pq + 3 : pq + 7]
            qpos[mq : mq + 3] = q[pq : pq + 3]
            qpos[mq + 3 : mq + 7] = (w, x, y, z)
            R = pin.Quaternion(w, x, y, z).toRotationMatrix()
            qvel[mv : mv + 3] = R @ v[pv : pv + 3]
            qvel[mv + 3 : mv + 6] = v[pv + 3 : pv + 6]
        return qpos, qvel

    def T(self, q) -> np.ndarray:
        """qvel = T v (mj_nv × nv)."""
        T = np.zeros((self.mj_nv, self.nv))
        T[self.jv, self.iv] = 1.0
        for _, pv, _, mv in self.rub:
            T[mv, pv] = 1.0
        for _, pv, _, mv in self.ball:
            T[mv : mv + 3, pv : pv + 3] = np.eye(3)
        if self.free is not None:
            pq, pv, mq, mv = self.free
            x, y, z, w = q[pq + 3 : pq + 7]
            T[mv : mv + 3, pv : pv + 3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
            T[mv + 3 : mv + 6, pv + 3 : pv + 6] = np.eye(3)
        return T

    def acc_to_mj(self, q, v, a) -> np.ndarray:
        """qacc = T a + Ṫ v: T's only moving block is a free-flyer's rotation, so its world linear
        velocity R v_l has the rate R (v̇_l + ω_l × v_l) (a slider's dofs left at 0)."""
        T = self.T(q)
        acc = T @ a
        if self.free is not None:
            _, pv, _, mv = self.free
            acc[mv : mv + 3] += T[mv : mv + 3, pv : pv + 3] @ np.cross(v[pv + 3 : pv + 6], v[pv : pv + 3])
        return acc

    def force_to_mj(self, q, tau, qfrc=None) -> np.ndarray:
        """qfrc with the same power as τ: qfrc · qvel = τ · v, i.e. qfrc = T⁻ᵀ τ; T is a gather but
        for a free-flyer's linear block, the rotation R (R⁻ᵀ = R), so no solve is needed
        (:func:`~flatforce.kernels.mujoco.force_to_mj`; into ``qfrc`` when given, MuJoCo's
        ``qfrc_applied`` in the loop)."""
        qfrc = np.empty(self.mj_nv) if qfrc is None else qfrc
        _k.force_to_mj(q, tau, self.iv, self.jv, self._rub, self._ball, self._free, qfrc, self._R)
        return qfrc

    def force_to_pin(self, q, qfrc) -> np.ndarray:
        """τ = Tᵀ qfrc."""
        return self.T(q).T @ qfrc


def compile_model(spec):
    """``spec.compile()`` with MuJoCo's warnings routed to a Python list (no MUJOCO_LOG.TXT)."""
    mujoco_module()  # routes the warnings
    try:
        return spec.compile()
    except Exception as exc:  # MuJoCo's compile errors are ValueErrors with the element named
        raise FlatforceError(f"MuJoCo could not compile the model: {exc}") from None


def pin_dynamics_of_mujoco(m, d, smap: StateMap, q, v):
    """(M, nle, g) of the MuJoCo model at the Pinocchio state (q, v), in Pinocchio coordinates
    (for tests and checks): M_pin = Tᵀ M_mj T, nle = Tᵀ (qfrc_bias + M_mj Ṫ v), g from v = 0."""
    mujoco = mujoco_module()
    qpos, qvel = smap.to_mj(q, v)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    Mmj = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, Mmj)
    T = smap.T(q)
    bias = d.qfrc_bias.copy()
    if smap.free is not None:  # Ṫ v: the world-frame linear velocity turns with the base
        pq, pv, mq, mv = smap.free
        x, y, z, w = q[pq + 3 : pq + 7]
        R = pin.Quaternion(w, x, y, z).toRotationMatrix()
        Tdv = np.zeros(m.nv)
        Tdv[mv : mv + 3] = R @ np.cross(v[pv + 3 : pv + 6], v[pv : pv + 3])
        bias = bias + Mmj @ Tdv
    M = T.T @ Mmj @ T
    nle = T.T @ bias
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    g = T.T @ d.qfrc_bias
    return M, nle, g
