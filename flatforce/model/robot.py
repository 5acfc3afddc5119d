"""Robot models: a URDF or an example-robot-data name loaded into Pinocchio.

A :class:`Robot` holds the Pinocchio ``model`` (kinematics and inertias), the names of
its joints and of every configuration / velocity coordinate, and where it came from
(so that visual geometry can be loaded later, only when a viewer needs it).

Units: lengths in m, angles in rad, masses in kg, gravity in m/s².
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError, UnknownNameError
from . import urdf

ROOT_FIXED = "fixed"
ROOT_FREE_FLYER = "free_flyer"
ROOT_JOINT_NAME = "root_joint"


@dataclass(frozen=True)
class JointInfo:
    """Where one joint lives in q and v.

    Attributes:
        name: joint name as in the URDF.
        index: Pinocchio joint index.
        idx_q, nq: slice of the configuration vector q.
        idx_v, nv: slice of the velocity vector v (the tangent space).
        kind: Pinocchio short name (``JointModelRY``, ``JointModelFreeFlyer`` ...).
    """

    name: str
    index: int
    idx_q: int
    nq: int
    idx_v: int
    nv: int
    kind: str

    @property
    def is_scalar(self) -> bool:
        """True for a joint with one coordinate (revolute, prismatic, continuous)."""
        return self.nv == 1

    @property
    def is_free_flyer(self) -> bool:
        return "FreeFlyer" in self.kind


_FF_Q = ("x", "y", "z", "qx", "qy", "qz", "qw")
_FF_V = ("vx", "vy", "vz", "wx", "wy", "wz")


def _coordinate_names(j: JointInfo) -> tuple[list[str], list[str]]:
    if j.is_free_flyer:
        return [f"{j.name}.{s}" for s in _FF_Q], [f"{j.name}.{s}" for s in _FF_V]
    if j.nv == 1 and j.nq == 1:
        return [j.name], [j.name]
    if j.nv == 1 and j.nq == 2:  # continuous joint stored as (cos, sin)
        return [f"{j.name}.cos", f"{j.name}.sin"], [j.name]
    return [f"{j.name}.{k}" for k in range(j.nq)], [f"{j.name}.{k}" for k in range(j.nv)]


@dataclass
class Robot:
    """A Pinocchio model with names, limits and provenance.

    Build with :meth:`from_urdf` or :meth:`from_example_robot_data`.

    Attributes:
        model: the Pinocchio model (``nq`` configuration, ``nv`` tangent coordinates).
        name: a short name for messages and files.
        urdf_path: the URDF it came from (None for a model built in code).
        package_dirs: where mesh ``package://`` paths are resolved.
        root: ``"fixed"`` or ``"free_flyer"``.
        q_reference: a sensible configuration (SRDF posture or neutral), length nq.
        locked_joints: joints removed from the model, with the values they are locked at.
    """

    model: pin.Model
    name: str = "robot"
    urdf_path: Path | None = None
    package_dirs: list[str] = field(default_factory=list)
    root: str = ROOT_FIXED
    q_reference: np.ndarray | None = None
    locked_joints: dict[str, np.ndarray] = field(default_factory=dict)
    _lock_q: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        self.joints: dict[str, JointInfo] = {}
        self.q_names: list[str] = []
        self.v_names: list[str] = []
        for jid in range(1, self.model.njoints):
            jm = self.model.joints[jid]
            info = JointInfo(
                self.model.names[jid], jid, jm.idx_q, jm.nq, jm.idx_v, jm.nv, jm.shortname()
            )
            self.joints[info.name] = info
            qn, vn = _coordinate_names(info)
            self.q_names += qn
            self.v_names += vn
        if self.q_reference is None:
            self.q_reference = pin.neutral(self.model)
        self.q_reference = np.asarray(self.q_reference, dtype=float)

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike,
        package_dirs: Sequence[str | os.PathLike] | None = None,
        root: str = ROOT_FIXED,
        gravity: Sequence[float] | None = None,
        locked_joints: Mapping[str, float | Sequence[float]] | None = None,
        name: str | None = None,
        srdf: str | os.PathLike | None = None,
        posture: str | None = None,
    ) -> Robot:
        """Load a URDF file.

        Args:
            path: the URDF file.
            package_dirs: folders in which ``package://`` mesh paths are resolved
                (default: the URDF's folder and its parents up to two levels).
            root: ``"fixed"`` (the base link is welded to the world) or ``"free_flyer"``
                (a 6-dof floating base, q gets a position and a unit quaternion).
            gravity: gravity vector [m/s²] in the world frame (default [0, 0, -9.81]).
            locked_joints: joints to remove, each locked at a value [rad or m] (e.g. the
                Panda's fingers): the result is Pinocchio's reduced model.
            name: a short name (default: the URDF's robot name).
            srdf, posture: an SRDF file and a named posture in it for :attr:`q_reference`.

        Raises:
            RobotLoadError: missing file, malformed XML, a URDF Pinocchio rejects.
            UnknownNameError: a locked joint that is not in the URDF.
        """
        path = Path(path)
        if root not in (ROOT_FIXED, ROOT_FREE_FLYER):
            raise RobotLoadError(f"root must be 'fixed' or 'free_flyer', got {root!r}")
        if not path.is_file():
            raise RobotLoadError(f"URDF file not found: {path}")
        model, urdf_name = urdf.build_model(path, root == ROOT_FREE_FLYER, ROOT_JOINT_NAME)
        if package_dirs is None:
            package_dirs = [path.parent, path.parent.parent, path.parent.parent.parent]
        q_ref = urdf.reference_posture(model, srdf, posture) if srdf is not None and posture is not None else None
        robot = cls(
            model,
            name=name or urdf_name or path.stem,
            urdf_path=path.resolve(),
            package_dirs=[str(Path(p)) for p in package_dirs],
            root=root,
            q_reference=q_ref,
        )
        if gravity is not None:
            robot.set_gravity(gravity)
        if locked_joints:
            robot = robot.locked(locked_joints)
        return robot

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        root: str | None = None,
        gravity: Sequence[float] | None = None,
        locked_joints: Mapping[str, float | Sequence[float]] | None = None,
    ) -> Robot:
        """Load a robot of the example-robot-data set by its name (``"ur5"``, ``"solo12"`` ...).

        The URDF is read from the installed example-robot-data package; meshes are not
        loaded here (only when a viewer asks for them).  ``root`` defaults to the set's
        own choice (free-flyer for legged robots); :attr:`q_reference` is the SRDF
        reference posture when the set names one (e.g. solo12 ``standing``).
        """
        src = urdf.example_robot_data_files(name)
        if root is None:
            root = ROOT_FREE_FLYER if src.free_flyer else ROOT_FIXED
        robot = cls.from_urdf(src.urdf, package_dirs=src.package_dirs, root=root, gravity=gravity, name=name,
                              srdf=src.srdf, posture=src.posture)  # fmt: skip
        if locked_joints:
            robot = robot.locked(locked_joints)
        return robot

    def locked(self, locked_joints: Mapping[str, float | Sequence[float]]) -> Robot:
        """A reduced robot with the given joints locked at the given values.

        Args:
            locked_joints: joint name → value (a number for a 1-dof joint [rad or m],
                a list of nq numbers otherwise).
        """
        q_lock = self.q_reference.copy()
        ids = []
        values = {}
        for jname, value in locked_joints.items():
            j = self.joint(jname, where="locked_joints")
            val = np.atleast_1d(np.asarray(value, dtype=float))
            if val.size != j.nq:
                raise RobotLoadError(
                    f"locked_joints.{jname}: joint has {j.nq} configuration coordinates, "
                    f"got {val.size} values"
                )
            q_lock[j.idx_q : j.idx_q + j.nq] = val
            ids.append(j.index)
            values[jname] = val
        reduced = pin.buildReducedModel(self.model, ids, q_lock)
        keep = [i for i, n in enumerate(self.q_names) if n.split(".")[0] not in values]
        robot = Robot(
            reduced,
            name=self.name,
            urdf_path=self.urdf_path,
            package_dirs=self.package_dirs,
            root=self.root,
            q_reference=self.q_reference[keep] if len(keep) == reduced.nq else None,
            locked_joints={**self.locked_joints, **values},
        )
        robot._lock_q = q_lock
        return robot

    def with_frames(self, frames: Mapping[str, tuple]) -> Robot:
        """The robot with operational frames added (a tool point, a pad's face): name →
        (parent frame, position [m] in it, rotation in it: a 3×3 matrix, rpy [rad] or a
        quaternion (x, y, z, w), or None), or name → (parent frame, ``pin.SE3``).  Each rides on
        its parent's joint.

        Raises:
            RobotLoadError: a name that is already a frame of the robot.
            UnknownNameError: an unknown parent frame.
        """
        if not frames:
            return self
        model = self.model.copy()
        from .functions.frame_orientation import _rotation

        for name, (parent, *where) in frames.items():
            if len(where) == 1 and isinstance(where[0], pin.SE3):
                placement = where[0]
            else:
                p = np.asarray(where[0], dtype=float).ravel()
                if p.size != 3 or not np.all(np.isfinite(p)):
                    raise RobotLoadError(f"frames.{name}.position: 3 finite numbers [m], got {p.tolist()}")
                placement = pin.SE3(_rotation(where[1] if len(where) > 1 else None, f"frames.{name}.rotation"), p)
            if model.existFrame(name):
                raise RobotLoadError(f"frames.{name}: the robot has a frame of that name already; choose another name")
            pid = frame_index(model, parent, f"frames.{name}.parent")  # (a link's body frame, where a joint shares its name)
            pf = model.frames[pid]
            model.addFrame(pin.Frame(name, pf.parentJoint, pid, pf.placement * placement, pin.FrameType.OP_FRAME))
        return self.with_model(model)

    # ------------------------------------------------------------------ queries
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        """n in the paper: the number of degrees of freedom (tangent dimension)."""
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        return list(self.joints)

    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    @property
    def root_joint(self) -> JointInfo | None:
        """The free-flyer root joint, if any."""
        first = next(iter(self.joints.values()), None)
        return first if first is not None and first.is_free_flyer else None

    @property
    def is_euclidean(self) -> bool:
        """True when q lives in a vector space (nq == nv, no free-flyer / continuous joint)."""
        return self.model.nq == self.model.nv and all(
            "Spherical" not in j.kind and "FreeFlyer" not in j.kind for j in self.joints.values()
        )

    def joint(self, name: str, where: str = "") -> JointInfo:
        """Joint information by name, or an :class:`UnknownNameError` listing the joints."""
        try:
            return self.joints[name]
        except KeyError:
            raise UnknownNameError("joint", name, self.joint_names, where) from None

    def frame_id(self, name: str, where: str = "") -> int:
        """Pinocchio frame index by name, or an :class:`UnknownNameError` listing the frames.

        A URDF may give a link and a joint one name (Unitree's Z1: ``gripperStator``); the name
        then means the link, its body frame, as a user means it.  Several frames of the name and
        none of them a body: an error listing them, naming ``where``."""
        return frame_index(self.model, name, where)

    @property
    def gravity(self) -> np.ndarray:
        return np.array(self.model.gravity.linear)

    def set_gravity(self, g: Sequence[float]) -> None:
        """Set the gravity vector [m/s²] in the world frame."""
        g = np.asarray(g, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise RobotLoadError(f"gravity must be 3 finite numbers, got {g!r}")
        self.model.gravity.linear = g

    def effort_limits(self) -> np.ndarray:
        """Effort limit of every velocity coordinate [N·m or N] (inf where the URDF gives none)."""
        lim = np.array(self.model.effortLimit, dtype=float)
        if lim.size != self.nv:
            return np.full(self.nv, np.inf)
        lim[lim <= 0] = np.inf
        return lim

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def integrate(self, q: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """q ⊕ dv on the configuration manifold (``pin.integrate``)."""
        return pin.integrate(self.model, q, dv)

    def describe(self) -> str:
        """A human-readable summary: nq/nv, joints with their limits, frames."""
        lines = [f"robot {self.name}: nq = {self.nq}, nv = {self.nv}, root = {self.root}"]
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        eff = self.effort_limits()
        for j in self.joints.values():
            rng = ""
            if j.nq == 1:
                rng = f"  q in [{lo[j.idx_q]:.4g}, {hi[j.idx_q]:.4g}]  effort {eff[j.idx_v]:.4g}"
            lines.append(f"  joint {j.name:<28} {j.kind:<22} q[{j.idx_q}] v[{j.idx_v}]{rng}")
        from .joint_dynamics import JointDynamics

        dyn = JointDynamics.of(self.model).describe(self)
        lines.append("  joint dynamics (URDF <dynamics>, armature): " + ("; ".join(dyn) if dyn else "none"))
        lines.append("  frames: " + ", ".join(self.frame_names))
        if self.locked_joints:
            lines.append("  locked: " + ", ".join(self.locked_joints))
        return "\n".join(lines)

    def with_mass_scale(self, scale: float) -> Robot:
        """A copy whose link masses and rotational inertias are multiplied by ``scale``
        (a plant with a model error, for robustness runs)."""
        scale = float(scale)
        if not np.isfinite(scale) or scale <= 0:
            raise RobotLoadError(f"mass scale must be a positive number, got {scale}")
        model = self.model.copy()
        for i in range(model.njoints):
            I = model.inertias[i]
            model.inertias[i] = pin.Inertia(I.mass * scale, I.lever, I.inertia * scale)
        return self.with_model(model)

    def with_model(self, model: pin.Model) -> Robot:
        """The same robot (names, geometry, locked joints) on another model of the same
        structure, e.g. one with other inertias (a perturbed plant)."""
        robot = Robot(
            model, name=self.name, urdf_path=self.urdf_path, package_dirs=self.package_dirs,
            root=self.root, q_reference=self.q_reference, locked_joints=self.locked_joints,
        )  # fmt: skip
        robot._lock_q = self._lock_q
        return robot

    # ---------------------------------------------------------------- geometry
    def load_visual_model(self) -> pin.GeometryModel:
        """The visual geometry (meshes) of the robot, reduced like the model."""
        if self.urdf_path is None:
            raise RobotLoadError(f"robot {self.name!r} was not loaded from a URDF: no geometry")
        return urdf.visual_model(self.urdf_path, self.package_dirs, self.root == ROOT_FREE_FLYER, ROOT_JOINT_NAME,
                                 list(self.locked_joints), self._lock_q)  # fmt: skip


def frame_index(model: pin.Model, name: str, where: str = "") -> int:
    """The index of the frame ``name`` in ``model``: the only one of that name, else the link's
    body frame among them (a URDF may name a link and a joint alike: Unitree's Z1
    ``gripperStator``); none or several non-body ones: an error naming ``where``."""
    same = [i for i, f in enumerate(model.frames) if f.name == name]
    if not same:
        raise UnknownNameError("frame", name, [f.name for f in model.frames], where)
    if len(same) == 1:
        return same[0]
    bodies = [i for i in same if model.frames[i].type == pin.FrameType.BODY]
    if len(bodies) == 1:
        return bodies[0]
    kinds = ", ".join(f"{model.frames[i].type.name} (index {i}, on joint {model.names[model.frames[i].parentJoint]})"
                      for i in same)  # fmt: skip
    raise RobotLoadError(f"{where + ': ' if where else ''}{len(same)} frames are named {name!r} and none is a link's body "
                         f"frame: {kinds}; add a frame of your own under robot.frames (parent, position, rotation) "
                         f"and name that")  # fmt: skip
