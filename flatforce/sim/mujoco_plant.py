r"""MuJoCo as the plant: soft, unilateral, frictional contacts in place of flatforce's rigid KKT plant.

The robot is the Pinocchio model converted by :mod:`.mujoco_model`; the environment comes from
the constraints (:class:`MujocoPlant`):

* a contact on a ``frame_position`` (a tool on a surface, a point foot) is a sphere of radius ρ
  at the frame, touching a plane through the constraint's surface, moved by ρ along the normal so
  that the frame lies on the surface when the sphere touches;
* a sole (a ``frame_placement`` contact) is a box of the declared rectangle whose bottom face is
  the sole frame's xy plane, on a plane through the target placement; a pad (a sole on rows z,
  rx, ry with μ) is the same box, sliding: by default frictionless, with Coulomb's force from
  the loop at its centre of pressure r = n × τ / f_n (of the previous sample's contacts);
* the friction is ``contact.friction`` (none: a frictionless contact, ``condim`` 1); a sliding
  contact's (one row, with μ) is by default ``explicit``: a frictionless MuJoCo contact and
  Coulomb's −μ f_n ŝ_ε applied from the loop through the frame's Jacobian (f_n the contact's
  normal force of the previous sample, ŝ_ε = v_t/√(|v_t|² + ε²)); ``native`` gives it MuJoCo's
  own friction (``condim`` 3), whose soft convex model inflates the normal force of a sliding
  contact at stiff settings (``shared/notes/friction.md`` §2: the tip off the table in 91 % of
  the steps);
* a bilateral constraint without ``contact:`` is an equality: a point on a plane or a line is a
  site-to-site ``connect`` to a light body on slide joints in the plane or along the line
  (``diagexact``, so the constraint stays stiff), a fixed point or a loop closure a ``connect``.

Only the declared pairs collide (explicit ``<pair>``s, every geom's contype/conaffinity 0).

**The loop** (:mod:`.mujoco_run`, per control sample at t = t0 + k dt): ``mj_step1``
(positions, velocities, collisions at the current state) → the state in Pinocchio's coordinates →
the law → τ through ``qfrc_applied`` → ``mj_step2`` (the constraint forces at this state, then the
step), and with dt a multiple of MuJoCo's timestep, ``mj_step`` under the held τ for the rest of
the sample.  The measured forces are mapped onto the constraint rows (:meth:`MujocoPlant.measure`):
for a point, λ = A f with f the contact force on the robot and A the rows' world axes; for a sole,
λ solves the map from λ to the sole-frame wrench (:meth:`~flatforce.HolonomicFunction.contact_map`);
for an equality, the same from the connect's force.  So λ, λ̂ and the law's prediction
λ_expected land in the same :class:`~flatforce.SimulationResult` as with the own plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import DimensionError, FlatforceError
from ..kernels import mujoco as _k
from ..model.functions import FramePlacement, FramePosition, FrameSphere, FramesCoincide
from ..model.contacts import gap_weights
from ..model.sliding import is_sliding
from ..model.task import Task
from .mujoco_model import StateMap, build_spec, compile_model, mujoco_module, wxyz


@dataclass(frozen=True)
class MujocoParams:
    """MuJoCo's settings for near-rigid contacts: a 2 ms time constant (solref), MuJoCo's own
    default impedance (solimp d = 0.9 to 0.95: with 0.99 to 0.999 the paper's light arm chattered
    on its line, 147 lift-offs and a 6 N force error in 8 s, against a steady 7e-5 N with 0.9,
    while ur5_table's error was 1.3e-4 N either way and its penetration 1.2e-7 against 1.2e-6 m),
    elliptic cones, impratio 10, three noslip iterations against static-friction creep.

    Attributes:
        timestep [s]; solref (time constant [s], damping ratio) and solimp of every contact and
        equality; cone (``elliptic`` | ``pyramidal``); impratio; noslip_iterations; integrator
        (``implicitfast`` | ``euler`` | ``implicit`` | ``discrete``); radius [m] of a point contact's sphere
        (small: a rigid point contact holds the frame itself, a sphere rolls about its contact
        point, and its centre moves by radius × angle; 0.1 mm held solo12's feet to 0.17 mm of
        slip over 1 s against 2.7 mm with 5 mm);
        sole_thickness [m] of a sole's box; slider_mass [kg] of the bodies that carry a point on a
        plane or a line; collisions: attach the robot's collision geometry (Pinocchio's geometry
        model; drawn, never colliding: only the declared contacts do); sliding_friction
        (``explicit`` | ``native``) and sliding_eps ε [m/s] of a sliding contact (see the module);
        solreffriction: a frictional contact pair's ``solreffriction`` (MuJoCo's; None: its
        solref; elliptic cones only);
        frictionloss_solref, frictionloss_solimp: the ``solreffriction`` and ``solimpfriction``
        of a joint with Coulomb friction (MuJoCo's ``frictionloss``).  The default (solref None)
        is Coulomb's friction on MuJoCo's velocity step: impedance 0.9999 (MuJoCo's largest) and
        the direct damping that makes the row's reference acceleration a_ref = −q̇/h, so that a
        joint sticks within one step (q̇_{t+h} = 0) while the friction it needs stays within F,
        and slips with F otherwise (``discrete`` takes a_ref = −b q̇/(1 + h b): b = 10⁶/h there).
        The law's ŝ = sign(q̇ + h q̈*) is that step's Coulomb mode.  MuJoCo's own default,
        (0.02, 1) and (0.9, 0.95, …), is a soft row whose force is only part of F below about
        F/(I_eff b) (0.9 rad/s on the xArm7's wrist), so that the law's F ŝ is off at every
        reversal: xarm7_table's force error 4.3 N, 5.7e-3 N with the default, 3.0e-4 N with the
        default under ``discrete`` (which solves the constraints with M + hD, the damping's own
        metric; ``benchmarks/friction.md``).
        integrator ``discrete``: MuJoCo 4's step with the damping in the constraint metric.
        settled_start: start every constraint loaded with the rigid law's λ at t = 0
            (:meth:`MujocoPlant.settle`), not unloaded at zero penetration.
        lift_band [m]: a contact the law holds as a constraint is lost when MuJoCo gives it no
            force and its frame is more than this above its surface (``on_contact_loss``; 1e-4
            stopped the arm's bounce 0.1 mm high after a touchdown with velocity; 1e-3 stops
            solo12's pulled feet at 6 ms, before the law's torques grow).
    """

    timestep: float = 1e-3
    solref: tuple[float, float] = (0.002, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    cone: str = "elliptic"
    impratio: float = 10.0
    noslip_iterations: int = 3
    integrator: str = "implicitfast"
    radius: float = 1e-4
    sole_thickness: float = 0.01
    slider_mass: float = 1e-3
    collisions: bool = False
    sliding_friction: str = "explicit"
    sliding_eps: float = 1e-5
    solreffriction: tuple[float, float] | None = None
    frictionloss_solref: tuple[float, float] | None = None
    frictionloss_solimp: tuple[float, float, float, float, float] = (0.9999, 0.9999, 0.001, 0.5, 2.0)
    settled_start: bool = False
    lift_band: float = 1e-3


_INTEGRATORS = {"implicitfast": "mjINT_IMPLICITFAST", "euler": "mjINT_EULER", "implicit": "mjINT_IMPLICIT", "discrete": "mjINT_DISCRETE"}
_CONES = {"elliptic": "mjCONE_ELLIPTIC", "pyramidal": "mjCONE_PYRAMIDAL"}


def _z_to(n):
    """The rotation (w, x, y, z) that takes z to the unit vector n."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        return [1.0, 0.0, 0.0, 0.0] if c > 0 else [0.0, 1.0, 0.0, 0.0]
    return wxyz(pin.exp3(axis / s * np.arctan2(s, c)))


def _complement(A):
    """An orthonormal basis (rows) of the directions orthogonal to the rows of A."""
    _, _, Vt = np.linalg.svd(np.atleast_2d(A))
    return Vt[np.atleast_2d(A).shape[0] :]


class _Item:
    """One constraint function in the MuJoCo model: how its force is measured."""

    def __init__(self, f, kind, rows):
        self.f, self.kind, self.rows = f, kind, rows
        self.robot_geom = self.env_geom = self.eq = self.site = -1
        self.rail = None  # (joint ids, axes, origin) of a slider body
        self.sliding = None  # an explicit sliding contact's (μ, frame id, normal)
        self.box = None  # a sole's box: (its frame's placement on the body, its bottom face's centre, half height)
        self.tilt = np.zeros(3)  # the box tilted about that centre by the settled start [rad]


class _SettleRows(NamedTuple):
    """MuJoCo's constraint rows in one pass of :meth:`MujocoPlant.settle` (per efc row)."""

    Jv: np.ndarray  # J v, the rows' velocity
    damp: np.ndarray  # B J v, a_ref's damping term
    extra: np.ndarray  # J q̈* + B J v: what a row's offset carries besides R λ
    vel: dict  # efc row -> the velocity it is to start with (the rate)
    half: np.ndarray  # ½ h J q̈*: the semi-implicit step's position lead, taken off the start velocity


class MujocoPlant:
    r"""The MuJoCo plant of a :class:`~flatforce.ConstrainedSystem` or a :class:`~flatforce.Task`
    (see the module), accepted by :func:`~flatforce.simulate` in place of the system.

    Args:
        system: the plant's system or task (its constraints make the environment), or a
            :class:`~flatforce.PerturbedPlant` (its model errors are in the model it builds).
        effects: the plant's running effects (:class:`~flatforce.PlantEffects`: joint friction,
            saturation, noise, delay), applied by flatforce around MuJoCo, so the clamp stays
            explicit (default: a PerturbedPlant's own).
        **params: :class:`MujocoParams` fields.

    Raises:
        FlatforceError: a constraint MuJoCo cannot express (named), or mujoco missing.
    """

    def __init__(self, system, effects=None, **params):
        self.mujoco = mj = mujoco_module()
        try:
            self.params = p = MujocoParams(**params)
        except TypeError as exc:
            raise DimensionError(f"mujoco: {exc}") from None
        if p.integrator not in _INTEGRATORS:
            raise DimensionError(f"mujoco.integrator: one of {sorted(_INTEGRATORS)}, got {p.integrator!r}")
        if not 0 < p.frictionloss_solimp[0] < 1 or not 0 < p.frictionloss_solimp[1] < 1:
            raise DimensionError(f"mujoco.frictionloss_solimp: its impedances must lie in (0, 1), got {list(p.frictionloss_solimp)}")
        if p.sliding_friction not in ("explicit", "native"):
            raise DimensionError(f"mujoco.sliding_friction: 'explicit' or 'native', got {p.sliding_friction!r}")
        if not p.sliding_eps > 0:
            raise DimensionError(f"mujoco.sliding_eps must be > 0 [m/s], got {p.sliding_eps}")
        from .perturbation import PerturbedPlant

        if isinstance(system, PerturbedPlant):  # its model errors are built in, its running effects kept
            system, effects = system.system, system.effects if effects is None else effects
        self.effects = effects if effects is not None and effects.active else None
        self.system = system
        self.task = system if isinstance(system, Task) else None
        self.robot = system.robot
        if self.task is not None:
            funcs = self.task.deck("constraints")
        else:
            funcs = list(system.constraints)
        self.functions = funcs
        self.rows = [r for f in funcs for r in f.rows]
        spec = build_spec(self.robot, p.timestep, collisions=p.collisions and self.robot.urdf_path is not None,
                          friction_solref=self.frictionloss_solref(),
                          friction_solimp=p.frictionloss_solimp)  # fmt: skip
        o = spec.option
        o.integrator = getattr(mj.mjtIntegrator, _INTEGRATORS[p.integrator])
        o.cone = getattr(mj.mjtCone, _CONES[p.cone])
        o.impratio = float(p.impratio)
        o.noslip_iterations = int(p.noslip_iterations)
        self.items = []
        diagexact = False
        for f in funcs:
            item = self._environment(spec, f)
            diagexact |= item.rail is not None
            self.items.append(item)
        if diagexact:  # a light slider's connect stays stiff only with the exact diagonal
            o.enableflags |= mj.mjtEnableBit.mjENBL_DIAGEXACT
        self.spec = spec
        self.m = compile_model(spec)
        self.d = mj.MjData(self.m)
        self.smap = StateMap(self.robot, self.m)
        self._ids()
        self._tendon_lengths()
        self.model = self.robot.model
        self.data = self.model.createData()
        self.contacts = [it for it in self.items if it.kind in ("point", "sole")]
        self.cop = np.zeros((len(self.contacts), 3))  # a pad's centre of pressure from its frame [m], world
        # what the per-sample readout needs, once (:mod:`flatforce.kernels.mujoco`): the declared
        # contact of a geom pair and the sign of its force on the robot's geom (−1: none), each
        # contact's normal (a point's, world; a sole's plane), its site, the point rows' axes
        K, ng = len(self.contacts), int(self.m.ngeom)
        self._pair_k, self._pair_sign = np.full((ng, ng), -1, np.int64), np.zeros((ng, ng))
        for k, it in enumerate(self.contacts):
            self._pair_k[it.env_geom, it.robot_geom], self._pair_sign[it.env_geom, it.robot_geom] = k, 1.0  # robot: geom 1
            self._pair_k[it.robot_geom, it.env_geom], self._pair_sign[it.robot_geom, it.env_geom] = k, -1.0  # robot: geom 0
        self._dims = [it.f.dim for it in self.items]
        self._is_sole = np.array([it.kind == "sole" for it in self.contacts], dtype=bool)
        self._normals = np.array([np.asarray(it.f.contact.normal if it.kind == "point" else it.f.rotation_target[:, 2], float)
                                  for it in self.contacts]).reshape(K, 3)  # fmt: skip
        self._sites = np.array([mj.mj_name2id(self.m, mj.mjtObj.mjOBJ_SITE, self.robot.model.frames[it.f.frame_id].name)
                                for it in self.contacts], dtype=np.int64)  # fmt: skip
        self._pyramidal = p.cone == "pyramidal"
        items = self._rows_of_items()
        points = [(row, dim, kc, np.asarray(it.f.axes, float).reshape(dim, 3)) for it, row, dim, kc in items if it.kind == "point"]
        self._prow = np.array([row + i for row, dim, _, _ in points for i in range(dim)], np.int64)
        self._pk = np.array([kc for _, dim, kc, _ in points for _ in range(dim)], np.int64)
        self._pax = np.array([a for *_, ax in points for a in ax], float).reshape(-1, 3)
        self._others = [x for x in items if x[0].kind != "point"]  # soles and equalities: their own readout
        self._force, self._torque = np.zeros((K, 3)), np.zeros((K, 3))
        self._origin, self._R = np.zeros((K, 3)), np.zeros((K, 3, 3))
        self._soles, self._tang = bool(self._is_sole.any()), np.zeros(K)
        # a sole's frame is its site's (the site of a frame's name sits on the first frame of that
        # name): then its pose is MuJoCo's own at the sample, else Pinocchio's at q
        frames = self.robot.model.frames
        first = {}
        for i, f in enumerate(frames):
            first.setdefault(f.name, i)
        self._sole_k = np.flatnonzero(self._is_sole)
        self._sole_sites = all(first[frames[self.contacts[k].f.frame_id].name] == self.contacts[k].f.frame_id
                               for k in self._sole_k)  # fmt: skip
        self._readout_maps()
        self._R3 = np.zeros((3, 3))
        # the sample's contacts read in mjData's own memory where the installed MuJoCo's layout is
        # the one checked (sim.mujoco_layout), into scratch arrays of a capacity that grows
        from .mujoco_layout import raw_layout

        self._layout = raw_layout(mj, self.d)
        self._scratch(64)

    def _scratch(self, n) -> None:
        """The readout's copies of n contacts' fields (geom, efc_address, dim, frame, dist, pos,
        friction): the raw readout fills them from mjData's memory, the bindings' path from their
        views, so that both call the one compiled readout (int32 count, C arrays)."""
        self._con = (np.zeros((n, 2), np.int32), np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros((n, 9)),
                     np.zeros(n), np.zeros((n, 3)), np.zeros((n, 5)))  # fmt: skip

    def _readout_maps(self) -> None:
        """The soles on their sites (``_sole_sites``): their origins, and a full sole's rows, in the
        contacts' pass (:func:`~flatforce.kernels.mujoco.readout`); the equalities' rows from their
        constraint forces (``_eqs``, :func:`~flatforce.kernels.mujoco.equality_rows`); the pads and
        the soles off their sites after it, in Python (``_rest``)."""
        full = [(it, row, kc) for it, row, dim, kc in self._others if it.kind == "sole" and dim == 6] if self._sole_sites else []
        self._full = (self._sole_k.astype(np.int64) if self._sole_sites else np.zeros(0, np.int64), self._sites,
                      np.array([kc for _, _, kc in full], np.int64), np.array([row for _, row, _ in full], np.int64),
                      np.array([np.asarray(it.f.rotation_target, float) for it, _, _ in full]).reshape(-1, 3, 3))  # fmt: skip
        rest = [x for x in self._others if not (x[0].kind == "sole" and x[2] == 6 and self._sole_sites)]
        eqs = [x for x in rest if x[0].kind in ("equality", "tendon")]
        self._rest = [x for x in rest if x[0].kind == "sole"]
        axes = np.zeros((len(eqs), 3, 3))
        for e, (it, _, dim, _) in enumerate(eqs):
            if it.kind != "tendon":
                axes[e, :dim] = np.asarray(it.f.axes, float).reshape(dim, 3)
        self._eqs = (int(self.mujoco.mjtConstraint.mjCNSTR_EQUALITY), self.d.eq_active,
                     np.array([it.eq for it, *_ in eqs], np.int64), np.array([row for _, row, _, _ in eqs], np.int64),
                     np.array([dim for _, _, dim, _ in eqs], np.int64), np.array([it.kind == "tendon" for it, *_ in eqs], bool),
                     axes)  # fmt: skip

    def _rows_of_items(self):
        """(item, first row, rows, contact index or −1) of each item, in the rows' order."""
        out, row, kc = [], 0, 0
        for it, dim in zip(self.items, self._dims):
            c = it.kind in ("point", "sole")
            out.append((it, row, dim, kc if c else -1))
            kc += c
            row += dim
        return out

    def frictionloss_solref(self) -> tuple[float, float]:
        """The joints' ``solreffriction``: the given one, or (0, −b d_w) in MuJoCo's direct format
        (b = damping / d_w) with a_ref = −q̇/h: b = 1/h, or 10⁶/h under ``discrete`` (whose
        a_ref is −b q̇/(1 + h b))."""
        p = self.params
        if p.frictionloss_solref is not None:
            return tuple(float(x) for x in p.frictionloss_solref)
        b = (1e6 if p.integrator == "discrete" else 1.0) / p.timestep
        return (0.0, -b * float(p.frictionloss_solimp[1]))

    # ------------------------------------------------------------------ the environment
    def _environment(self, spec, f) -> _Item:
        mj, p = self.mujoco, self.params
        c = f.contact
        name = f.name
        def body_of(fid):
            j = self.robot.model.frames[fid].parentJoint
            return spec.worldbody if j == 0 else spec.body(self.robot.model.names[j])

        if isinstance(f, FramePosition) and c is not None:
            it = _Item(f, "point", f.rows)
            n = np.asarray(c.normal, float)
            A = f.axes
            p_s = np.linalg.lstsq(A, f.target, rcond=None)[0]  # a point of the surface (the target point)
            fr = self.robot.model.frames[f.frame_id]
            body_of(f.frame_id).add_geom(name=f"ff_{name}_robot", type=mj.mjtGeom.mjGEOM_SPHERE, size=[p.radius, 0, 0],
                                         pos=[float(x) for x in fr.placement.translation], contype=0, conaffinity=0)  # fmt: skip
            spec.worldbody.add_geom(name=f"ff_{name}_env", type=mj.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                                    pos=[float(x) for x in p_s - p.radius * n], quat=_z_to(n), contype=0, conaffinity=0)  # fmt: skip
            mu = c.friction
            if f.dim == 1 and mu is not None and p.sliding_friction == "explicit":  # Coulomb from the loop
                it.sliding, mu = (float(c.friction), int(f.frame_id), n), None
            self._pair_spec(spec, f"ff_{name}_robot", f"ff_{name}_env", mu)
            return it
        if isinstance(f, FramePlacement) and c is not None and c.sole is not None:  # a sole, or a pad
            it = _Item(f, "sole", f.rows)
            fid = f.frame_id
            fr = self.robot.model.frames[fid]
            xmin, xmax, ymin, ymax = c.sole
            h = p.sole_thickness / 2
            it.box = (fr.placement, np.array([(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]), h)  # the settle tilts it
            local = pin.SE3(np.eye(3), np.array([(xmin + xmax) / 2, (ymin + ymax) / 2, h]))
            P = fr.placement * local
            body_of(fid).add_geom(name=f"ff_{name}_robot", type=mj.mjtGeom.mjGEOM_BOX,
                                  size=[(xmax - xmin) / 2, (ymax - ymin) / 2, h], pos=[float(x) for x in P.translation],
                                  quat=wxyz(P.rotation), contype=0, conaffinity=0)  # fmt: skip
            R_t = f.rotation_target
            spec.worldbody.add_geom(name=f"ff_{name}_env", type=mj.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                                    pos=[float(x) for x in f.position_target], quat=wxyz(R_t), contype=0, conaffinity=0)  # fmt: skip
            mu = c.friction
            if is_sliding(f) and p.sliding_friction == "explicit":  # a pad: Coulomb from the loop, at its centre of pressure
                it.sliding, mu = (float(c.friction), int(fid), np.asarray(R_t[:, 2], float)), None
            self._pair_spec(spec, f"ff_{name}_robot", f"ff_{name}_env", mu)
            return it
        if c is not None:
            raise FlatforceError(f"{name}: its contact has no MuJoCo counterpart here (point contacts on frame_position "
                                 f"rows and soles on frame_placement do)")  # fmt: skip
        if isinstance(f, FramePosition):
            it = _Item(f, "equality", f.rows)
            A = f.axes
            site = self.robot.model.frames[f.frame_id].name
            if f.dim == 3:
                p_w = np.linalg.solve(A, f.target)
                spec.worldbody.add_site(name=f"ff_{name}_anchor", pos=[float(x) for x in p_w])
            else:
                free = _complement(A)  # the directions along the plane (two) or the line (one)
                p0 = np.linalg.lstsq(A, f.target, rcond=None)[0]
                b = spec.worldbody.add_body(name=f"ff_{name}_slider", pos=[float(x) for x in p0])
                b.explicitinertial = True
                b.mass = p.slider_mass
                b.ipos = [0.0, 0.0, 0.0]  # set: MjSpec.to_xml writes no <inertial> of a body whose ipos was never set
                b.fullinertia = [1e-9, 1e-9, 1e-9, 0.0, 0.0, 0.0]
                for k, u in enumerate(free):
                    b.add_joint(name=f"ff_{name}_slide{k}", type=mj.mjtJoint.mjJNT_SLIDE, axis=[float(x) for x in u])
                b.add_site(name=f"ff_{name}_anchor")
                it.rail = ([f"ff_{name}_slide{k}" for k in range(len(free))], free, p0)
            self._connect(spec, name, site, f"ff_{name}_anchor")
            return it
        if isinstance(f, FramesCoincide):
            it = _Item(f, "equality", f.rows)
            if np.any(np.abs(f.target) > 0):
                raise FlatforceError(f"{name}: a loop closure with a target offset has no MuJoCo connect here")
            if f.dim < 3:  # a planar loop: a connect ties the third direction too, so it must hold by itself
                model, data = self.robot.model, self.robot.model.createData()
                pin.framesForwardKinematics(model, data, self.robot.q_reference)
                gap = _complement(f.axes) @ (data.oMf[f.id_a].translation - data.oMf[f.id_b].translation)
                if np.abs(gap).max() > 1e-9:
                    raise FlatforceError(f"{name}: a {f.dim}-axis loop closure whose frames are {np.abs(gap).max():.3g} m apart "
                                         f"along the free direction has no MuJoCo connect (a connect ties all three)")  # fmt: skip
            frames = self.robot.model.frames
            self._connect(spec, name, frames[f.id_a].name, frames[f.id_b].name)
            return it
        if isinstance(f, FrameSphere) and f.kinds == ["radius"]:  # a point on a ball: a spatial tendon of fixed length
            it = _Item(f, "tendon", f.rows)
            spec.worldbody.add_site(name=f"ff_{name}_centre", pos=[float(x) for x in f.centre])
            ten = spec.add_tendon(name=f"ff_{name}_tendon")
            ten.wrap_site(f"ff_{name}_centre")
            ten.wrap_site(self.robot.model.frames[f.frame_id].name)
            eq = spec.add_equality(name=f"ff_{name}_eq", type=mj.mjtEq.mjEQ_TENDON, objtype=mj.mjtObj.mjOBJ_TENDON,
                                   name1=f"ff_{name}_tendon")  # fmt: skip
            eq.solref = [float(x) for x in p.solref]
            eq.solimp = [float(x) for x in p.solimp]
            return it  # its length, rho, is set once the model knows the tendon's length at qpos0 (_tendon_lengths)
        kind = type(f).__name__
        raise FlatforceError(f"{name}: {'an' if kind[0] in 'AEIOU' else 'a'} {kind} constraint without contact has no MuJoCo equality here "
                             f"(frame_position rows, frames_coincide loop closures, a frame_sphere's radius and contacts "
                             f"convert)")  # fmt: skip

    def _pair_spec(self, spec, g1, g2, mu):
        p = self.params
        pair = spec.add_pair(geomname1=g1, geomname2=g2)
        pair.condim = 1 if mu is None else 3
        m = 0.0 if mu is None else float(mu)
        pair.friction = [m, m, 0.005, 0.0001, 0.0001]
        pair.solref = [float(x) for x in p.solref]
        pair.solimp = [float(x) for x in p.solimp]
        if mu is not None and p.solreffriction is not None:  # (elliptic cones only, in MuJoCo)
            pair.solreffriction = [float(x) for x in p.solreffriction]

    def _connect(self, spec, name, site1, site2):
        mj, p = self.mujoco, self.params
        eq = spec.add_equality(name=f"ff_{name}_eq", type=mj.mjtEq.mjEQ_CONNECT, objtype=mj.mjtObj.mjOBJ_SITE,
                               name1=site1, name2=site2)  # fmt: skip
        eq.solref = [float(x) for x in p.solref]
        eq.solimp = [float(x) for x in p.solimp]

    def _ids(self):
        mj, m = self.mujoco, self.m
        for it in self.items:
            n = it.f.name
            if it.kind in ("point", "sole"):
                it.robot_geom = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"ff_{n}_robot")
                it.env_geom = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"ff_{n}_env")
            else:
                it.eq = mj.mj_name2id(m, mj.mjtObj.mjOBJ_EQUALITY, f"ff_{n}_eq")
            if it.rail is not None:
                names, axes, p0 = it.rail
                it.rail = ([int(m.joint(x).qposadr[0]) for x in names], [int(m.joint(x).dofadr[0]) for x in names], axes, p0)

    def _tendon_lengths(self) -> None:
        """A ball's tendon held at ρ: MuJoCo's tendon equality reads L = L(qpos0) + a₀, so
        a₀ = ρ − L(qpos0), in the compiled model and in its spec (an export writes the same)."""
        mj, m = self.mujoco, self.m
        for it in self.items:
            if it.kind != "tendon":
                continue
            tid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_TENDON, f"ff_{it.f.name}_tendon")
            a0 = it.f.radius - float(m.tendon_length0[tid])
            m.eq_data[it.eq, 0] = a0
            eq = self.spec.equality(f"ff_{it.f.name}_eq")
            data = list(eq.data)
            data[0] = a0
            eq.data = data

    def gap_rows(self) -> list[tuple[int, list[int], np.ndarray]]:
        """Per contact k: (k, its rows' indices in ``rows``, weights w): its frame's height above its
        surface along the normal is w · φ of those rows [m] (a point: n · A⁺φ; a sole or pad: the
        normal's components on its position rows)."""
        out = []
        for k, it in enumerate(self.contacts):
            first = self.rows.index(it.rows[0])
            idx = list(range(first, first + it.f.dim))
            out.append((k, idx, gap_weights(it.f)))
        return out

    # ------------------------------------------------------------------ a settled start
    def settle(self, q, v, tau, lam, qdd=None, hold=None, lam_dot=None, iterations: int = 6) -> tuple[float, np.ndarray]:
        r"""Preload every constraint with the rigid force ``lam`` (the law's λ on the rows, at the
        state (q, v) under the generalized force ``tau``, with its acceleration ``qdd``), so that
        MuJoCo's soft constraints carry it from the first sample instead of sinking into it.

        MuJoCo's soft row i solves (A + R) f = a_ref − a₀ with a_ref = −B J v − K I (pos − margin)
        (its ``efc_R``, ``efc_KBIP``), so that J q̈ = a_ref − R f.  The rigid solution has f = λ and
        J q̈ = J q̈* (``qdd`` mapped to MuJoCo's coordinates: the constraint's drift, which MuJoCo's
        J q̈ leaves out); both hold when a_ref = R λ + J q̈*, that is

        * a contact's normal row (an elliptic cone's first row, a pyramid's edges' mean,
          :meth:`_normal_rows`): pos − margin = −(R λ + J q̈* + B J v) / (K I), an offset in the
          model, never the state: a contact pair's ``margin`` (a point's), a sole's margin and its
          box tilted about its bottom face's centre so that each corner carries its share of the
          sole's normal force and moments (:meth:`_settle_sole`); J q̈* there is the explicit
          acceleration MuJoCo's solve sees, with implicit joint damping (:meth:`_explicit_acc`);
        * an equality's rows: pos = −(R λ + B J v) / (K I), its anchor site moved by the violation
          it needs (a connect), a tendon's length offset (a ball).  Their fixed point already
          reaches the rigid acceleration (measured at five_bar's start: J q̈ = J q̈* to 1.5e-7 m/s²,
          λ to 4e-8 N), where the contacts' reach it only with the J q̈* term; with the term, an
          equality's J q̈ − J q̈* doubles instead (measured: λ off by 1.6e-3 N);
        * a friction row (no position term: a_ref = −B J v): the creep velocity J v = −(R f + J q̈*)/B,
          its f the solver's own (at the fixed point the rigid one), put into the state: v moves by
          the least-squares δv with those rows' velocities, the normal rows' unchanged and the rows
          ``hold`` (rows × nv, Pinocchio's coordinates: the law's outputs) at rest, δv ~ 1e-5 m/s;
        * with ``lam_dot`` (the rigid λ̇ on the rows), a point's normal row and an equality's rows move
          at the velocity of MuJoCo's discrete tracking solution, J v = −R λ̇ / (K I) − ½ h J q̈*, so
          that the soft row starts on it instead of rising to it (else it lags by a transient of
          solref's time constant); a sole's corners on the rate of their split (:meth:`_sole_rates`).
          The first term makes the offset follow λ; the second takes off
          the semi-implicit step's lead: q₁ = q₀ + h v₁ moves the row's position by h J v₀ + ½ h² J q̈*
          where the rigid motion moves it by h J v₀ (p̈os = J q̈* + J̇v = 0).  Measured on five_bar:
          its run's peak 2.0e-4 → 4.8e-6 N (after the transient 3.5e-6 N); a least-squares
          shooting fit of the start velocity over 30 ms lands within 10 % of −½ h J q̈*.

        I and R depend on the offset (``solimp``), f on the velocity, hence a few passes.

        Returns (the largest |λ_MuJoCo − lam| [N] at the start afterwards, the start's v); its row,
        MuJoCo's force and the rigid one in :attr:`settle_worst`."""
        mj, m, d = self.mujoco, self.m, self.d
        lam = np.asarray(lam, dtype=float)
        v = np.array(v, dtype=float)
        tau_mj = self.smap.force_to_mj(q, tau)
        meas, normal, pen = np.zeros(len(self.rows)), np.zeros(len(self.contacts)), np.zeros(len(self.contacts))
        pairs = {}
        for p in range(m.npair):
            pairs[(int(m.pair_geom1[p]), int(m.pair_geom2[p]))] = p
            pairs[(int(m.pair_geom2[p]), int(m.pair_geom1[p]))] = p
        for _ in range(iterations):
            self.reset(q, v)
            d.qfrc_applied[:] = tau_mj
            mj.mj_forward(m, d)
            st = self._rigid_rows(q, v, qdd)
            row = 0
            for it in self.items:
                target = lam[row : row + it.f.dim]
                rate = None if lam_dot is None else np.asarray(lam_dot, float)[row : row + it.f.dim]
                row += it.f.dim
                if it.kind in ("point", "sole"):
                    self._settle_contact(it, target, q, pairs, st, rate)
                elif it.eq >= 0 and d.eq_active[it.eq]:
                    self._settle_equality(it, target, st, rate)
            if qdd is not None or st.vel:
                v = v + self._creep(q, hold, st)
        if qdd is not None:
            v = self._tangential_newton(q, v, tau_mj, lam, hold)
        self._forces_at(q, v, tau_mj, meas, normal, pen)
        self.reset(q, v)
        active = np.array([any(r in it.rows for it in self.items if it.kind in ("point", "sole") or
                               (it.eq >= 0 and d.eq_active[it.eq])) for r in self.rows])  # fmt: skip
        dev = np.where(active, np.abs(meas - lam), 0.0)
        i = int(np.argmax(dev)) if dev.size else -1
        self.settle_worst = (self.rows[i], float(meas[i]), float(lam[i])) if i >= 0 else None  # (row, MuJoCo's, rigid)
        return float(dev.max(initial=0.0)), v

    #: [m/s, rad/s] the largest velocity change :meth:`_tangential_newton` takes: a creep's (~1e-5)
    MAX_CREEP = 1e-3

    def _tangential_newton(self, q, v, tau_mj, lam, hold, iterations: int = 2, dv: float = 1e-7) -> np.ndarray:
        r"""The velocity the passes leave free, fitted to MuJoCo's forces: after them the
        contacts' rows are off λ by the residual of the creep's least squares (a sole's corners
        each want their own creep; a rigid sole has one twist).  On the velocities that keep the
        outputs' (``hold``) and every contact's normal row (its rate, :meth:`settle`) as they are,
        δv = S z with S the null space of [hold; J_n], z solves G z = −(λ_MuJoCo − λ) on the
        contacts' rows in the least squares, G = ∂λ_MuJoCo/∂z by forward differences (MuJoCo's
        soft friction is affine in the velocity inside its cone); a step is taken only where it
        brings MuJoCo's forces closer and moves v by at most :attr:`MAX_CREEP` (a force MuJoCo
        cannot give, a foot asked to pull, takes none).  Where nothing is free (n = r + outputs, a
        contact without friction) it leaves v as it is.  Measured at the first sample: talos_stand
        9.8e-3 → 1.2e-3 N, solo12_stand 6.2e-5 → 2.3e-5 N (|δv| 5e-6 m/s)."""
        d = self.d
        lam = np.asarray(lam, float)
        rows = np.array([row + j for it, row, dim, kc in self._rows_of_items() if kc >= 0 for j in range(dim)
                         if np.isfinite(lam[row + j])], dtype=int)  # fmt: skip
        if hold is None or not rows.size:
            return v
        meas, normal, pen = np.zeros(len(self.rows)), np.zeros(len(self.contacts)), np.zeros(len(self.contacts))

        def forces(vv):
            self._forces_at(q, vv, tau_mj, meas, normal, pen)
            return meas[rows].copy()

        f0 = forces(v)  # (and MuJoCo's rows at v)
        JT = self._efc_jacobian() @ self.smap.T(q)
        pyr = self._pyramids() if self._pyramidal else {}
        Jn = [JT[self._edges(int(c.efc_address), pyr)].mean(axis=0) for c in (d.contact[i] for i in range(d.ncon))
              if c.efc_address >= 0]  # fmt: skip
        C = np.vstack([np.atleast_2d(hold), np.array(Jn).reshape(-1, JT.shape[1])])
        _, sv, Vt = np.linalg.svd(C)
        rank = int(np.count_nonzero(sv > 1e-10 * sv[0])) if sv.size else 0
        S = Vt[rank:].T
        if not S.shape[1]:
            return v
        for _ in range(iterations):
            G = np.column_stack([(forces(v + dv * S[:, k]) - f0) / dv for k in range(S.shape[1])])
            ok = np.isfinite(f0) & np.isfinite(G).all(axis=1)
            if not ok.any():
                break
            step = S @ np.linalg.lstsq(G[ok], lam[rows][ok] - f0[ok], rcond=1e-10)[0]
            f1 = forces(v + step)
            # a creep's step, and closer: else (a force MuJoCo cannot give, a foot asked to pull) none
            if not np.abs(step).max() <= self.MAX_CREEP or not np.nansum((f1 - lam[rows]) ** 2) < np.nansum((f0 - lam[rows]) ** 2):
                break
            v, f0 = v + step, f1
        return v

    def _forces_at(self, q, v, tau_mj, meas, normal, pen) -> None:
        """MuJoCo's forces on the rows (:meth:`measure`) at the state (q, v) under ``tau_mj``
        (its coordinates), by ``mj_forward``."""
        self.reset(q, v)
        self.d.qfrc_applied[:] = tau_mj
        self.mujoco.mj_forward(self.m, self.d)
        self.measure(q, meas, normal, pen)

    @staticmethod
    def _edges(a, pyr) -> slice:
        """The efc rows of the contact whose first row is ``a``: a pyramid's n_e edges (``pyr``,
        :meth:`_pyramids`), else its first row alone (an elliptic cone's normal; their mean is the
        contact's normal row either way)."""
        return slice(a, a + (pyr[a][0] if a in pyr else 1))

    def _efc_jacobian(self) -> np.ndarray:
        """MuJoCo's constraint Jacobian (nefc × nv), dense whichever layout the model uses."""
        mj, m, d = self.mujoco, self.m, self.d
        Jt, e = np.zeros((m.nv, d.nefc)), np.zeros(m.nv)
        for k in range(m.nv):
            e[k] = 1.0
            mj.mj_mulJacVec(m, d, Jt[k], e)
            e[k] = 0.0
        return Jt.T

    def _rigid_rows(self, q, v, qdd) -> _SettleRows:
        """MuJoCo's constraint rows at the state, for one pass of :meth:`settle`."""
        mj, m, d = self.mujoco, self.m, self.d
        acc = np.zeros(m.nv) if qdd is None else self._acc_to_mj(q, v, qdd)
        Ja, Jx, Jv = np.zeros(d.nefc), np.zeros(d.nefc), np.zeros(d.nefc)
        mj.mj_mulJacVec(m, d, Ja, acc)
        mj.mj_mulJacVec(m, d, Jx, self._explicit_acc(acc))
        mj.mj_mulJacVec(m, d, Jv, d.qvel)
        damp = d.efc_KBIP[:, 1] * Jv
        return _SettleRows(Jv, damp, Jx + damp, {}, 0.5 * self.params.timestep * Ja)  # (the lead: the step's motion)

    def _explicit_acc(self, acc) -> np.ndarray:
        r"""The acceleration MuJoCo's constraint solve sees when the step moves at ``acc``
        (MuJoCo's coordinates) [rad/s², m/s²].  An integrator with implicit joint damping
        (``euler``, ``implicitfast``, ``implicit``) solves the constraints at the explicit
        acceleration a, with the damping at the start velocity, and then moves the state by
        ā = (M + h D)⁻¹ M a (MuJoCo's computation chapter, "implicit-in-velocity update"), so
        a = ā + h M⁻¹ D ā: a soft row's offset carries J h M⁻¹ D ā besides J ā (the half-step
        lead is ā's, the step's motion).  ``discrete`` solves in the damped metric: a = ā.
        (D: the joints' damping, the law's D (q̇ + h q̈*) that step's; ``implicit``'s D also holds
        the Coriolis terms' derivative, left out here: 6e-5 of a on the xArm7, measured.)  Measured on
        xarm7_table (D = 2–10 N·m·s/rad): its first sample's force error 2.1e-2 → 8.4e-3 N, and
        1.7e-6 N without the Coulomb friction of its two joints at rest, whose frictionloss rows
        see h (M⁻¹ D ā)_j too and have no velocity free to settle them (n = r + outputs)."""
        m = self.m
        if self.params.integrator == "discrete" or not np.any(m.dof_damping):
            return acc
        M = np.zeros((m.nv, m.nv))
        self.mujoco.mj_fullM(m, self.d, M)  # (mj_forward has run: qM at the state)
        return acc + self.params.timestep * np.linalg.solve(M, m.dof_damping * acc)

    def _acc_to_mj(self, q, v, qdd) -> np.ndarray:
        """q̈ in MuJoCo's coordinates (:meth:`StateMap.acc_to_mj`), a slider's dofs the rate of
        its frame along its axes."""
        acc = self.smap.acc_to_mj(q, v, qdd)
        rails = [it for it in self.items if it.rail is not None]
        if rails:
            model, data = self.model, self.data
            pin.forwardKinematics(model, data, q, v, qdd)
            for it in rails:
                a = pin.getFrameClassicalAcceleration(model, data, it.f.frame_id, pin.LOCAL_WORLD_ALIGNED).linear
                for k, u in zip(it.rail[1], it.rail[2]):
                    acc[k] = float(u @ a)
        return acc

    def _creep(self, q, hold, st) -> np.ndarray:
        """δv (Pinocchio's coordinates) that gives each friction row of an elliptic contact its
        creep velocity and each row of ``st.vel`` its velocity (see :meth:`settle`), the other
        normal rows' and ``hold``'s velocities unchanged."""
        d = self.d
        if self._pyramidal:
            return self._creep_pyramidal(q, hold, st)
        fric, keep = [], []
        for i in range(d.ncon):
            c = d.contact[i]
            if c.efc_address >= 0 and c.dim > 1:
                keep.append(int(c.efc_address))
                fric.extend(range(c.efc_address + 1, c.efc_address + c.dim))
        if not fric and not st.vel:
            return np.zeros(self.robot.nv)
        fric = np.array(fric, dtype=int)
        keep = np.array([a for a in keep if a not in st.vel], dtype=int)
        given = np.array(sorted(st.vel), dtype=int)
        JT = self._efc_jacobian() @ self.smap.T(q)
        B = d.efc_KBIP[fric, 1]
        now = st.Jv[fric]
        want = -(d.efc_R[fric] * d.efc_force[fric] + st.extra[fric] - B * now) / B  # −(R f + J q̈*)/B
        H = np.zeros((0, JT.shape[1])) if hold is None else np.atleast_2d(hold)
        A = np.vstack([JT[fric], JT[given], JT[keep], H])
        rhs = np.concatenate([want - now, np.array([st.vel[a] for a in given]) - st.Jv[given],
                              np.zeros(len(keep) + H.shape[0])])  # fmt: skip
        return np.linalg.lstsq(A, rhs, rcond=None)[0]

    def _pyramids(self) -> dict:
        """{a contact's first efc row: (its edges' count n_e = 2(dim − 1), its μ_j)} of a pyramidal
        cone's active contacts with friction (MuJoCo's edges J_n ± μ_j J_t,j, pair j at rows 2j, 2j+1)."""
        d, out = self.d, {}
        for i in range(d.ncon):
            c = d.contact[i]
            if c.efc_address >= 0 and c.dim > 1:
                out[int(c.efc_address)] = (2 * (int(c.dim) - 1), np.array(c.friction[: int(c.dim) - 1], float))
        return out

    def _normal_rows(self, a, st) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R, e, ½ h J q̈*) of the normal rows of the contacts whose first efc rows are ``a``:
        an elliptic cone's first row's own; a pyramid's over its n_e edges, whose mean row is the
        normal's (J_n) and which share its position: K I (pos − margin) = −(R̄ f_n / n_e + ē), so
        R = R̄ / n_e and e, ½ h J q̈* the edges' means."""
        a = np.atleast_1d(np.asarray(a, dtype=int))
        d = self.d
        if not self._pyramidal:
            return d.efc_R[a], st.extra[a], st.half[a]
        pyr = self._pyramids()
        edges = [self._edges(int(x), pyr) for x in a]
        return (np.array([d.efc_R[e].mean() / (e.stop - e.start) for e in edges]), np.array([st.extra[e].mean() for e in edges]),
                np.array([st.half[e].mean() for e in edges]))  # fmt: skip

    def _creep_pyramidal(self, q, hold, st) -> np.ndarray:
        r""":meth:`_creep` on a pyramidal cone's edges.  Edges p, m = J_n ± μ J_t of pair j share
        their position term, so their soft rows J_e q̈* = −B J_e v − K I (pos − margin) − R_e f_e
        differ by 2μ J_t (q̈* + B v) = R_m f_m − R_p f_p: the tangent's creep velocity
        J_t v = ((R_m f_m − R_p f_p) / (2μ) − J_t q̈*) / B (f the solver's own, as an elliptic
        cone's); a contact's normal J_n (its edges' mean row) keeps its velocity or takes the
        given one (``st.vel`` at its first edge), an equality's rows as :meth:`_creep`."""
        d = self.d
        pyr = self._pyramids()
        if not pyr and not st.vel:
            return np.zeros(self.robot.nv)
        JT = self._efc_jacobian() @ self.smap.T(q)
        Jx = st.extra - st.damp  # J q̈* (the explicit acceleration)
        rows, rhs = [], []
        for a, (ne, mu) in pyr.items():
            for j in range(ne // 2):
                if not mu[j] > 0.0:  # (a frictionless pair's edges are its normal twice: no tangent to creep along)
                    continue
                pe, me, w = a + 2 * j, a + 2 * j + 1, 2.0 * mu[j]
                now = (st.Jv[pe] - st.Jv[me]) / w
                want = ((d.efc_R[me] * d.efc_force[me] - d.efc_R[pe] * d.efc_force[pe]) / w - (Jx[pe] - Jx[me]) / w) / d.efc_KBIP[pe, 1]
                rows.append((JT[pe] - JT[me]) / w)
                rhs.append(want - now)
        for a in sorted(st.vel):  # (an equality's row, or a contact's normal: its edges' mean)
            rows.append(JT[self._edges(a, pyr)].mean(axis=0))
            rhs.append(st.vel[a] - st.Jv[self._edges(a, pyr)].mean())
        for a in pyr:
            if a not in st.vel:
                rows.append(JT[self._edges(a, pyr)].mean(axis=0))
                rhs.append(0.0)
        H = np.zeros((0, JT.shape[1])) if hold is None else np.atleast_2d(hold)
        A = np.vstack([np.array(rows).reshape(-1, JT.shape[1]), H])
        return np.linalg.lstsq(A, np.concatenate([rhs, np.zeros(H.shape[0])]), rcond=None)[0]

    def _settle_contact(self, it, target, q, pairs, st, rate=None) -> None:
        """A contact pair's margin for its rigid normal force (see :meth:`settle`; a contact's
        normal row: an elliptic cone's first, a pyramid's edges' mean, :meth:`_normal_rows`)."""
        m, d = self.m, self.d
        if it.kind == "point":
            n = np.asarray(it.f.contact.normal, float)
            fn = float(n @ (it.f.axes.T @ target))
        else:
            Fw, _, _, n = it.f.contact_map(q, self.model, self.data)
            pin.framesForwardKinematics(self.model, self.data, q)
            fn = float((self.data.oMf[it.f.frame_id].rotation @ n) @ (Fw @ target)) if Fw.shape[0] == 3 else 0.0
        p = pairs.get((it.env_geom, it.robot_geom))
        if p is None or fn <= 0.0:
            return
        cons = [i for i in range(d.ncon)
                if {int(d.contact[i].geom[0]), int(d.contact[i].geom[1])} == {it.env_geom, it.robot_geom}
                and d.contact[i].efc_address >= 0]  # fmt: skip
        rows = [int(d.contact[i].efc_address) for i in cons]
        if not rows:  # touching exactly, not yet a contact: a first margin to make one
            m.pair_margin[p] = 1e-5
            return
        if it.kind == "sole" and len(rows) >= 3:  # a sole's corners: its moments too (margin and tilt)
            self._settle_sole(it, target, q, p, cons, st, rate)
            return
        f = fn / len(rows)  # the pair's points share its normal force
        R, e, half = self._normal_rows(rows, st)
        if rate is not None and it.kind == "point":
            f_dot = float(n @ (it.f.axes.T @ rate)) / len(rows)
            for a, Ra, ha in zip(rows, R, half):
                st.vel[a] = -Ra * f_dot / (d.efc_KBIP[a, 0] * d.efc_KBIP[a, 2]) - ha
        margins = [d.efc_pos[a] + (Ra * f + ea) / (d.efc_KBIP[a, 0] * d.efc_KBIP[a, 2]) for a, Ra, ea in zip(rows, R, e)]
        m.pair_margin[p] = max(0.0, float(np.mean(margins)))

    def _settle_sole(self, it, target, q, p, cons, st, rate=None) -> None:
        r"""A sole's corners loaded with its rigid normal force f_n and moments τ_x, τ_y (sole frame).

        Corner i at (x_i, y_i) in the sole frame carries f_i with Σ f_i = f_n, Σ y_i f_i = τ_x,
        −Σ x_i f_i = τ_y (A f = b).  It holds when pos_i − margin = −c_i f_i − e_i, c_i = R_i / (K_i I_i)
        and e_i = (J q̈* + B J v)_i / (K_i I_i) (see :meth:`settle`): with the pair's one margin and the box tilted
        about its bottom face's centre, pos_i − margin moves by −m + g·(x_i, y_i), affine in the
        corner; so f is the solution of A f = b whose pos_i + c_i f_i is affine too
        (f = f₀ + N t, N the null space of A: Nᵀ(pos + C f) = 0), and (m, g) fit it exactly."""
        m, d = self.m, self.d
        _, Fc, Tc, _ = it.f.contact_map(q, self.model, self.data)
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf[it.f.frame_id]
        fc, tc = Fc @ target, Tc @ target
        xy = np.array([(oMf.rotation.T @ (d.contact[i].pos - oMf.translation))[:2] for i in cons])
        a = np.array([int(d.contact[i].efc_address) for i in cons])
        ki = d.efc_KBIP[a, 0] * d.efc_KBIP[a, 2]
        R, e, half = self._normal_rows(a, st)
        pos, cw = d.efc_pos[a] + e / ki, R / ki  # (pos: as it stands, plus e)
        A = np.vstack([np.ones(len(a)), xy[:, 1], -xy[:, 0]])
        b = np.array([fc[2], tc[0], tc[1]])
        f = np.linalg.lstsq(A, b, rcond=None)[0]
        if len(a) > 3:
            N = np.linalg.svd(A)[2][3:].T
            f = f + N @ np.linalg.solve(N.T @ (cw[:, None] * N), -N.T @ (pos + cw * f))
        if rate is not None:
            self._sole_rates(Fc @ rate, Tc @ rate, a, A, N if len(a) > 3 else None, cw, R, half, st)
        u = pos + cw * f  # the margin each corner wants, as it stands now
        _, c0, _ = it.box
        B = np.column_stack([np.ones(len(a)), -(xy - c0[:2])])
        mg = np.linalg.lstsq(B, u, rcond=None)[0]
        m.pair_margin[p] = max(0.0, float(mg[0]))
        it.tilt += np.array([mg[2], -mg[1], 0.0])  # a corner at r rises by (ω × r)_z = ω_x r_y − ω_y r_x
        self._place_box(it)

    def _sole_rates(self, fc_dot, tc_dot, a, A, N, cw, R, half, st) -> None:
        r"""A sole's corners' normal rows started on the rigid rate of its normal force and
        moments (``fc_dot``, ``tc_dot``: sole frame, about its origin) [N/s, N m/s], as a point's
        (see :meth:`settle`): the rate of :meth:`_settle_sole`'s split,
        ḟ = (I − N (Nᵀ C N)⁻¹ Nᵀ C) A⁺ ḃ with ḃ = (ḟ_n, τ̇_x, τ̇_y), each corner's velocity
        J v = −R ḟ / (K I) − ½ h J q̈*.  (Measured on talos_stand, 5 mm off its base reference:
        its run's peak 0.22 → 0.13 N.  The friction rows' creep ramp, ṡ = −R ḟ / B, left its peak
        as it was, to 2e-6 N, and raised its first sample 9.8e-3 → 1.03e-2 N: left out.)"""
        d = self.d
        f_dot = np.linalg.lstsq(A, np.array([fc_dot[2], tc_dot[0], tc_dot[1]]), rcond=None)[0]
        if N is not None:
            f_dot = f_dot - N @ np.linalg.solve(N.T @ (cw[:, None] * N), N.T @ (cw * f_dot))
        for ai, fi, Ri, hi in zip(a, f_dot, R, half):
            st.vel[int(ai)] = -Ri * fi / (d.efc_KBIP[ai, 0] * d.efc_KBIP[ai, 2]) - hi

    def _place_box(self, it) -> None:
        """A sole's box on its body, tilted by ``it.tilt`` about its bottom face's centre."""
        placement, c0, h = it.box
        Rw = pin.exp3(it.tilt)
        P = placement * pin.SE3(Rw, c0 + Rw @ np.array([0.0, 0.0, h]))
        g = it.robot_geom
        self.m.geom_pos[g] = P.translation
        self.m.geom_quat[g] = wxyz(P.rotation)
        self.m.geom_sameframe[g] = 0

    def _settle_equality(self, it, target, st, rate=None) -> None:
        """An equality's anchor (a connect) or length offset (a tendon) for its rigid force."""
        mj, m, d = self.mujoco, self.m, self.d
        sel = np.flatnonzero((d.efc_type == mj.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id == it.eq))
        if it.kind == "tendon":
            a = sel[0]
            want = -(d.efc_R[a] * target[0] + st.damp[a]) / (d.efc_KBIP[a, 0] * d.efc_KBIP[a, 2])
            if rate is not None:
                st.vel[a] = -d.efc_R[a] * rate[0] / (d.efc_KBIP[a, 0] * d.efc_KBIP[a, 2]) - st.half[a]
            m.eq_data[it.eq, 0] += d.efc_pos[a] - want
            return
        f = it.f.axes.T @ target  # the world force on the robot's site (a connect's rows)
        a = sel[:3]
        want = -(d.efc_R[a] * f + st.damp[a]) / (d.efc_KBIP[a, 0] * d.efc_KBIP[a, 2])
        if rate is not None:
            for k, x in zip(a, -d.efc_R[a] * (it.f.axes.T @ rate) / (d.efc_KBIP[a, 0] * d.efc_KBIP[a, 2]) - st.half[a]):
                st.vel[int(k)] = float(x)
        shift = d.efc_pos[a] - want  # the anchor (site 2) moves by it: pos = p₁ − p₂
        if it.rail is not None:  # a slider's anchor: only across its plane or line (it slides along them)
            shift = it.f.axes.T @ (it.f.axes @ shift)
        sid = int(m.eq_obj2id[it.eq])
        m.site_pos[sid] += d.site_xmat[sid].reshape(3, 3).T @ shift
        m.site_sameframe[sid] = 0  # (a site the compiler found on its body's frame is placed from the body alone)

    # ------------------------------------------------------------------ state and forces
    def reset(self, q, v) -> None:
        """MuJoCo's state at the Pinocchio state (q, v); sliders placed under their frames."""
        # (a DimensionError naming the size, not the state map's IndexError; a task's phases share its robot)
        (self.task.phases[0].system if self.task is not None else self.system).check_state(q, v)
        mj, m, d = self.mujoco, self.m, self.d
        mj.mj_resetData(m, d)
        qpos, qvel = self.smap.to_mj(q, v)
        d.qpos[:], d.qvel[:] = qpos, qvel
        for it in self.items:
            if it.rail is not None:
                self._place_slider(it, q, v)
        mj.mj_forward(m, d)

    def set_active(self, rows, q, v) -> None:
        """Equalities on while their rows are constraints (a task's phase); a slider that comes
        on is first put under its frame, at its velocity, at the Pinocchio state (q, v)."""
        for it in self.items:
            if it.eq < 0:
                continue
            on = int(all(r in rows for r in it.rows))
            if on and not self.d.eq_active[it.eq] and it.rail is not None:
                self._place_slider(it, q, v)
            self.d.eq_active[it.eq] = on

    def _place_slider(self, it, q, v) -> None:
        model, data, d = self.model, self.data, self.d
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        qa, da, axes, p0 = it.rail
        p = data.oMf[it.f.frame_id].translation
        vel = pin.getFrameVelocity(model, data, it.f.frame_id, pin.LOCAL_WORLD_ALIGNED).linear
        for k, u in enumerate(axes):
            d.qpos[qa[k]], d.qvel[da[k]] = float(u @ (p - p0)), float(u @ vel)

    def measure(self, q, lam, normal, pen, tangential=None) -> int:
        """The constraint forces of the last ``mj_step2`` on the rows (``lam``), each contact's
        normal force [N] (``normal``), deepest penetration [m] (``pen``, ≥ 0) and, when given,
        the magnitude of its tangential force [N] (``tangential``): MuJoCo's active contacts
        summed per declared contact (:func:`~flatforce.kernels.mujoco.contact_forces`), a point's
        rows its force along its axes, a sole's its wrench through its contact map, an
        equality's its constraint force.  Returns how many contacts carry no normal force."""
        d = self.d
        force, torque = self._force, self._torque
        if self._soles and not self._sole_sites:  # the soles' frames at q (else their sites', in the readout)
            self._frame_origins(q)
        tang = self._tang if tangential is None else tangential
        if self._layout is not None:
            unloaded = _k.readout_raw(self._layout, *self._con, self._pyramidal, self._pair_k, self._pair_sign, self._is_sole,
                                      self._origin, force, torque, normal, pen, self._normals, tang, self._prow, self._pk,
                                      self._pax, lam, *self._full, d.site_xpos, d.site_xmat, self._R3, *self._eqs)  # fmt: skip
            if unloaded < 0:  # more contacts than the scratch holds: a larger one, this sample through the bindings
                self._scratch(2 * max(d.ncon, len(self._con[1])))
            else:
                self._rest_rows(q, lam, force, torque)
                return unloaded
        n = d.ncon
        if n:
            if n > len(self._con[1]):
                self._scratch(2 * n)
            con = d.contact  # its fields as arrays over the contacts (one wrapper, not one per contact)
            for dst, src in zip(self._con, (con.geom, con.efc_address, con.dim, con.frame, con.dist, con.pos, con.friction)):
                dst[:n] = src
        unloaded = _k.readout(np.int32(n), *self._con, d.efc_force, self._pyramidal, self._pair_k, self._pair_sign, self._is_sole, self._origin,
                              force, torque, normal, pen, self._normals, tang, self._prow, self._pk, self._pax, lam, *self._full,
                              d.site_xpos, d.site_xmat, self._R3)  # fmt: skip
        if self._eqs[2].size:
            _k.equality_rows(d.efc_type, d.efc_id, d.efc_force, *self._eqs, lam)
        self._rest_rows(q, lam, force, torque)
        return unloaded

    def _rest_rows(self, q, lam, force, torque) -> None:
        """The rows after the compiled pass: a sole off its site, a pad (see :meth:`measure`)."""
        for it, row, dim, kc in self._rest:
            if dim == 6:  # a full sole off its site: its rows in closed form
                _k.sole_rows(self._R[kc], it.f.rotation_target, force[kc], torque[kc], lam[row : row + 6])
            else:  # a pad's rows [z, rx, ry] (or another selection): in the least squares
                _, Fc, Tc, _ = it.f.contact_map(q, self.model, self.data)
                R = self.data.oMf[it.f.frame_id].rotation
                w = np.concatenate([R.T @ force[kc], R.T @ torque[kc]])
                A = np.vstack([Fc, Tc])
                lam[row : row + dim] = np.linalg.solve(A, w) if dim == 6 else np.linalg.lstsq(A, w, rcond=None)[0]
                if it.sliding is not None:  # a pad's centre of pressure r_t = n × τ / f_n (its contacts push along n)
                    n = R[:, 2]
                    fn = float(force[kc] @ n)
                    self.cop[kc] = np.cross(n, torque[kc]) / fn if fn > 0.0 else 0.0

    def _frame_origins(self, q) -> None:
        """The soles' frame origins at q into ``_origin`` (world) [m], their rotations into ``_R``:
        Pinocchio's frames at q, where a sole's frame has no site of its own (else the readout
        takes its site's, MuJoCo's kinematics at q after mj_step1 or mj_forward, and still after
        mj_step2, which moves no body)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        for k, it in enumerate(self.contacts):
            if it.kind == "sole":
                M = self.data.oMf[it.f.frame_id]
                self._origin[k], self._R[k] = M.translation, M.rotation

    def __repr__(self) -> str:
        return f"MujocoPlant({self.robot.name}: {len(self.contacts)} contacts, {len(self.items) - len(self.contacts)} equalities)"
