r"""Holonomic functions: the rows of φ(q) (constraints) and ψ(q) (outputs).

Every kind has one interface, read from a single Pinocchio kinematics pass
(:func:`kinematics_pass`):

* ``rows`` — one name per row (``line``, ``foot_FL.z``, ``tool.rx`` ...);
* ``evaluate(model, data, q, v)`` → ``(value, jacobian, drift)`` with
  value f(q) (m,), Jacobian J = ∂f/∂q (m × nv, w.r.t. the tangent space, Pinocchio's
  convention) and drift J̇v = q̇ᵀ ℋ q̇ (m,), the part of f̈ that does not depend on q̈:

      f̈ = J q̈ + J̇ q̇.

A function is a specification until :meth:`HolonomicFunction.bind` resolves its frame
and joint names on a robot; binding returns a new object, so one specification can
serve two robots (a controller's model and a perturbed plant).

Units: positions in m, orientations in rad (log3 coordinates), joint coordinates in
rad or m; the matching constraint force λᵢ is in N, N·m, or N / N·m for joints.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin

from .errors import DimensionError, FlatforceError
from .expressions import Expression

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL
_WORLD_AXES = {(1.0, 0.0, 0.0): "x", (0.0, 1.0, 0.0): "y", (0.0, 0.0, 1.0): "z"}


def kinematics_pass(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> None:
    """The one kinematics pass every function reads from.

    Placements, velocities and zero-acceleration (bias) accelerations of all joints,
    joint Jacobians in the world frame, and frame placements.
    """
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data)
    pin.updateFramePlacements(model, data)


class HolonomicFunction:
    """Base of all holonomic functions f(q) ∈ ℝᵐ.  Subclasses implement ``_evaluate``."""

    name: str = ""
    _bound: bool = False

    @property
    def rows(self) -> list[str]:
        """Row names, one per row of f."""
        raise NotImplementedError

    @property
    def dim(self) -> int:
        return len(self.rows)

    def bind(self, robot) -> HolonomicFunction:
        """A copy with its names resolved on ``robot`` (a :class:`flatforce.Robot`)."""
        bound = copy.copy(self)
        bound._bind(robot)
        bound._bound = True
        bound.nv = robot.nv
        return bound

    def _bind(self, robot) -> None:
        raise NotImplementedError

    def evaluate(self, model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray):
        """(value (m,), Jacobian (m × nv), drift J̇v (m,)); needs :func:`kinematics_pass` first."""
        if not self._bound:
            raise FlatforceError(f"function {self.name!r} is not bound to a robot (call bind)")
        return self._evaluate(model, data, q, v)

    def _evaluate(self, model, data, q, v):
        raise NotImplementedError

    def compile(self, frames):
        """The ops of the compiled evaluator (:mod:`flatforce.evaluator`) for these rows, on the
        shared frame table; None (the default) evaluates this function with NumPy instead."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, rows={self.rows})"


def _axes_matrix(axes, name: str) -> tuple[np.ndarray, list[str]]:
    """Unit world directions (k × 3) and their row suffixes."""
    if axes is None:
        axes = np.eye(3)
    a = np.atleast_2d(np.asarray(axes, dtype=float))
    if a.ndim != 2 or a.shape[1] != 3 or not 1 <= a.shape[0] <= 3:
        raise DimensionError(f"{name}: axes must be 1 to 3 vectors of 3 numbers, got shape {a.shape}")
    norms = np.linalg.norm(a, axis=1)
    if np.any(~np.isfinite(a)) or np.any(norms < 1e-12):
        raise DimensionError(f"{name}: axes must be finite and non-zero, got {a.tolist()}")
    a = a / norms[:, None]
    if np.linalg.matrix_rank(a, tol=1e-9) < a.shape[0]:
        raise DimensionError(f"{name}: axes {a.tolist()} are linearly dependent")
    if a.shape[0] == 1:
        return a, [""]
    suffixes = []
    for i, row in enumerate(a):
        key = tuple(float(abs(x)) for x in np.round(row, 12))
        suffixes.append(_WORLD_AXES.get(key, str(i)))
    if len(set(suffixes)) < len(suffixes):
        suffixes = [str(i) for i in range(len(suffixes))]
    return a, ["." + s for s in suffixes]


def _target_vector(target, k: int, name: str) -> np.ndarray:
    t = np.asarray(target, dtype=float).ravel()
    if t.size == 1:
        t = np.full(k, float(t[0]))
    if t.size != k or not np.all(np.isfinite(t)):
        raise DimensionError(f"{name}: target must be 1 or {k} finite numbers, got {np.ravel(target).tolist()}")
    return t


class _AxisRows(HolonomicFunction):
    """Rows a_i · (something) − c_i along unit world directions (shared by point kinds)."""

    def _init_axes(self, axes, target) -> None:
        self.axes, self._suffix = _axes_matrix(axes, self.name)
        self.target = _target_vector(target, len(self.axes), self.name)

    @property
    def rows(self) -> list[str]:
        return [self.name + s for s in self._suffix]


class FramePosition(_AxisRows):
    r"""Position of a frame's origin along 1–3 world axes.

    .. math:: f_i(q) = a_i \cdot p_{frame}(q) - c_i

    Args:
        frame: frame name.
        axes: unit world directions a_i (rows of a k × 3 array; normalised here);
            default the three world axes.
        target: c_i [m], one number or one per row.
        name: row name (single row) or prefix (``name.x`` ...).

    Jacobian A·J_lin (world-aligned), drift A·(classical acceleration at q̈ = 0).
    A constraint force λᵢ of this row is a force [N] along a_i at the frame origin.
    """

    def __init__(self, frame: str, axes=None, target=0.0, name: str | None = None):
        self.frame = frame
        self.name = name or frame
        self._init_axes(axes, target)

    def _bind(self, robot):
        self.frame_id = robot.frame_id(self.frame, where=self.name)

    def _evaluate(self, model, data, q, v):
        p = data.oMf[self.frame_id].translation
        J = pin.getFrameJacobian(model, data, self.frame_id, LWA)[:3]
        acc = pin.getFrameClassicalAcceleration(model, data, self.frame_id, LWA).linear
        A = self.axes
        return A @ p - self.target, A @ J, A @ acc

    def compile(self, frames):
        from .evaluator import Op
        from .kernels.rows import KIND_POSITION

        return [Op(KIND_POSITION, 0, self.dim, frames.slot(self.frame_id), 0,
                   np.concatenate([self.axes.ravel(), self.target]))]  # fmt: skip


def _rotation(target, name: str) -> np.ndarray:
    """A rotation from a 3×3 matrix, roll-pitch-yaw (3) or a quaternion (x, y, z, w)."""
    if target is None:
        return np.eye(3)
    if isinstance(target, pin.Quaternion):
        return target.toRotationMatrix()
    a = np.asarray(target, dtype=float)
    if a.shape == (3, 3):
        if not np.allclose(a.T @ a, np.eye(3), atol=1e-9) or np.linalg.det(a) < 0:
            raise DimensionError(f"{name}: target is not a rotation matrix: {a.tolist()}")
        return a
    if a.shape == (3,):
        return pin.rpy.rpyToMatrix(a)
    if a.shape == (4,):
        nrm = np.linalg.norm(a)
        if nrm < 1e-12:
            raise DimensionError(f"{name}: zero quaternion")
        return pin.Quaternion(*(a[[3, 0, 1, 2]] / nrm)).toRotationMatrix()
    raise DimensionError(
        f"{name}: orientation target must be a 3x3 matrix, rpy (3) or quaternion xyzw (4), "
        f"got shape {a.shape}"
    )


def jlog3_rate(e: np.ndarray, e_dot: np.ndarray, w: np.ndarray) -> np.ndarray:
    r"""(d/dt Jlog3(R(t))) ω, the second-order term of d²/dt² log3(R(t)) for Ṙ = R[ω]×.

    With e = log3(R), θ = |e| and the inverse right Jacobian
    Jlog3 = I + ½[e]× + c(θ)[e]×²,  c(θ) = 1/θ² − cot(θ/2)/(2θ):

        d/dt(Jlog3) ω = ½ ė × ω + ċ e × (e × ω) + c (ė × (e × ω) + e × (ė × ω)),
        ċ = (c'(θ)/θ) eᵀė,  ė = Jlog3 ω.

    Equal to ``pin.Hlog3(R, ω) @ ω`` where that is defined; unlike it (NaN at and near
    the identity in pin 4.1) this uses the series of c and c'/θ for θ < 0.2, so it is
    exact at R = I too (where the term vanishes).
    """
    th2 = float(e @ e)
    if th2 < 0.04:
        c = 1 / 12 + th2 / 720 + th2**2 / 30240 + th2**3 / 1209600
        dc_over_th = 1 / 360 + th2 / 7560 + th2**2 / 201600 + th2**3 / 5987520
    else:
        th = np.sqrt(th2)
        cot = 1.0 / np.tan(th / 2)
        c = 1 / th2 - cot / (2 * th)
        dc_over_th = -2 / th2**2 + cot / (2 * th**3) + 1 / (4 * th2 * np.sin(th / 2) ** 2)
    S, Sd = pin.skew(e), pin.skew(e_dot)  # [e]x, [ė]x (np.cross is slow on 3-vectors)
    e_x_w, ed_x_w = S @ w, Sd @ w
    return 0.5 * ed_x_w + dc_over_th * float(e @ e_dot) * (S @ e_x_w) + c * (Sd @ e_x_w + S @ ed_x_w)


class FrameOrientation(HolonomicFunction):
    r"""Orientation of a frame relative to a target rotation, in log3 coordinates.

    .. math:: f(q) = \log_3\!\big(R_{target}^\top R_{frame}(q)\big) \in \mathbb{R}^3

    Jacobian  J = Jlog3(R_err) J_ω  (J_ω the frame's angular Jacobian in its own LOCAL
    frame); drift  J̇v = Jlog3(R_err) α_local + (d/dt Jlog3) ω, exact (α_local the
    angular acceleration at q̈ = 0, ω the local angular velocity; see :func:`jlog3_rate`).  Rows ``name.rx/ry/rz``
    [rad]; a constraint force on them is a torque [N·m].  Valid away from |f| = π.

    Args:
        frame: frame name.
        target: 3×3 rotation, roll-pitch-yaw [rad], or quaternion (x, y, z, w).
    """

    def __init__(self, frame: str, target=None, name: str | None = None):
        self.frame = frame
        self.name = name or frame
        self.target = _rotation(target, self.name)

    @property
    def rows(self) -> list[str]:
        return [f"{self.name}.rx", f"{self.name}.ry", f"{self.name}.rz"]

    def _bind(self, robot):
        self.frame_id = robot.frame_id(self.frame, where=self.name)

    def _evaluate(self, model, data, q, v):
        R_err = self.target.T @ data.oMf[self.frame_id].rotation
        e = pin.log3(R_err)
        Jl = pin.Jlog3(R_err)
        J = Jl @ pin.getFrameJacobian(model, data, self.frame_id, LOCAL)[3:]
        w = pin.getFrameVelocity(model, data, self.frame_id, LOCAL).angular
        alpha = pin.getFrameAcceleration(model, data, self.frame_id, LOCAL).angular
        drift = Jl @ alpha + jlog3_rate(e, Jl @ w, w)
        return e, J, drift

    def compile(self, frames):
        from .evaluator import Op
        from .kernels.rows import KIND_ORIENTATION

        return [Op(KIND_ORIENTATION, 0, 3, frames.slot(self.frame_id), 0, self.target.ravel(), ia=0b111)]


class FramePlacement(HolonomicFunction):
    r"""Position (3 world axes) and orientation (log3) of a frame: 6 rows.

    .. math:: f(q) = \big(p(q) - p_{target},\ \log_3(R_{target}^\top R(q))\big)

    Rows ``name.x, name.y, name.z, name.rx, name.ry, name.rz``; forces on them are the
    wrench [N, N·m] (force along world axes at the frame origin, torque in log3 rows).

    Args:
        frame: frame name.
        target: a ``pin.SE3``, or None (identity) — or give ``position`` / ``rotation``.
    """

    def __init__(self, frame: str, target=None, name: str | None = None, position=None, rotation=None):
        self.frame = frame
        self.name = name or frame
        if isinstance(target, pin.SE3):
            position, rotation = target.translation, target.rotation
        elif target is not None:
            raise DimensionError(f"{self.name}: target must be a pin.SE3 (or use position/rotation)")
        pos = np.zeros(3) if position is None else position
        self._position = FramePosition(frame, np.eye(3), pos, self.name)
        self._orientation = FrameOrientation(frame, rotation, self.name)

    @property
    def rows(self) -> list[str]:
        return self._position.rows + self._orientation.rows

    def _bind(self, robot):
        self._position = self._position.bind(robot)
        self._orientation = self._orientation.bind(robot)

    def _evaluate(self, model, data, q, v):
        f1, J1, d1 = self._position._evaluate(model, data, q, v)
        f2, J2, d2 = self._orientation._evaluate(model, data, q, v)
        return np.concatenate([f1, f2]), np.vstack([J1, J2]), np.concatenate([d1, d2])

    def compile(self, frames):
        ops = self._position.compile(frames) + self._orientation.compile(frames)
        ops[1].row = 3
        return ops


class FramesCoincide(_AxisRows):
    r"""Two frame origins that coincide (a loop closure, or a foot on a point).

    .. math:: f(q) = A\,\big(p_a(q) - p_b(q)\big) - c

    Args:
        frame_a, frame_b: frame names (frame_b may be ``"universe"`` for the world).
        axes: world directions (default all three): fewer rows for a planar closure.
        target: offset c [m] (default 0).

    The force λ of these rows acts on frame_a along +A (and −A on frame_b) [N].
    """

    def __init__(self, frame_a: str, frame_b: str, axes=None, target=0.0, name: str | None = None):
        self.frame_a, self.frame_b = frame_a, frame_b
        self.name = name or f"{frame_a}-{frame_b}"
        self._init_axes(axes, target)

    def _bind(self, robot):
        self.id_a = robot.frame_id(self.frame_a, where=self.name)
        self.id_b = robot.frame_id(self.frame_b, where=self.name)

    def _evaluate(self, model, data, q, v):
        A = self.axes
        p = data.oMf[self.id_a].translation - data.oMf[self.id_b].translation
        J = (
            pin.getFrameJacobian(model, data, self.id_a, LWA)[:3]
            - pin.getFrameJacobian(model, data, self.id_b, LWA)[:3]
        )
        acc = (
            pin.getFrameClassicalAcceleration(model, data, self.id_a, LWA).linear
            - pin.getFrameClassicalAcceleration(model, data, self.id_b, LWA).linear
        )
        return A @ p - self.target, A @ J, A @ acc

    def compile(self, frames):
        from .evaluator import Op
        from .kernels.rows import KIND_DIFFERENCE

        return [Op(KIND_DIFFERENCE, 0, self.dim, frames.slot(self.id_a), frames.slot(self.id_b),
                   np.concatenate([self.axes.ravel(), self.target]))]  # fmt: skip


def _scalar_joint(robot, joint: str, where: str):
    j = robot.joint(joint, where=where)
    if j.nv != 1:
        raise DimensionError(f"{where}: joint {joint!r} has {j.nv} velocity coordinates; only 1-dof joints are scalar coordinates")
    return j


def joint_angle(j, q: np.ndarray) -> float:
    """The scalar coordinate of a 1-dof joint [rad or m] (continuous joints: atan2(sin, cos))."""
    if j.nq == 2:
        return float(np.arctan2(q[j.idx_q + 1], q[j.idx_q]))
    return float(q[j.idx_q])


class JointCoordinate(HolonomicFunction):
    r"""A 1-dof joint coordinate:  f(q) = θ_joint − c  (Jacobian a unit row, drift 0).

    Args:
        joint: joint name (revolute, prismatic or continuous).
        target: c [rad or m].
    """

    def __init__(self, joint: str, target: float = 0.0, name: str | None = None):
        self.joint = joint
        self.name = name or joint
        self.target = float(target)

    @property
    def rows(self) -> list[str]:
        return [self.name]

    def _bind(self, robot):
        self._j = _scalar_joint(robot, self.joint, self.name)

    def _evaluate(self, model, data, q, v):
        J = np.zeros((1, self.nv))
        J[0, self._j.idx_v] = 1.0
        return np.array([joint_angle(self._j, q) - self.target]), J, np.zeros(1)

    def compile(self, frames):
        from .evaluator import Op
        from .kernels.rows import KIND_JOINT

        return [Op(KIND_JOINT, 0, 1, 0, self._j.nq, [self.target], ia=self._j.idx_q, ib=self._j.idx_v)]


class ExpressionFunction(HolonomicFunction):
    r"""A scalar expression in joint names:  f(q) = expr(θ), e.g. the paper's (3.15)

        φ(q) = cos θ₁ + cos(θ₁ + θ₂) − L.

    Parsed safely (:class:`flatforce.expressions.Expression`); Jacobian ∇f placed at the
    joints' velocity indices, drift θ̇ᵀ ∇²f θ̇, both exact.

    Args:
        expr: the expression text; names are 1-dof joint names, parameters or ``pi``/``e``.
        parameters: named numbers used in the text.
    """

    def __init__(self, expr: str, parameters: Mapping[str, float] | None = None, name: str | None = None):
        self.expr = str(expr)
        self.parameters = dict(parameters or {})
        self.name = name or "expr"

    @property
    def rows(self) -> list[str]:
        return [self.name]

    def _bind(self, robot):
        scalar = [n for n, j in robot.joints.items() if j.nv == 1]
        self._expression = Expression(self.expr, scalar, self.parameters)
        self._joints = [robot.joint(n) for n in self._expression.used]
        self._iv = np.array([j.idx_v for j in self._joints], dtype=int)

    def _evaluate(self, model, data, q, v):
        values = {j.name: joint_angle(j, q) for j in self._joints}
        jet = self._expression.jet(values)
        J = np.zeros((1, self.nv))
        J[0, self._iv] = jet.g
        dth = v[self._iv]
        return np.array([jet.f]), J, np.array([dth @ jet.h @ dth])


def stack_rows(functions: Sequence[HolonomicFunction]) -> list[str]:
    """All row names of a list of functions, in order."""
    return [row for f in functions for row in f.rows]


def evaluate_all(functions, model, data, q, v, nv: int):
    """Stack (value, Jacobian, drift) of several bound functions (after the kinematics pass)."""
    if not functions:
        return np.zeros(0), np.zeros((0, nv)), np.zeros(0)
    parts = [f.evaluate(model, data, q, v) for f in functions]
    return (
        np.concatenate([p[0] for p in parts]),
        np.vstack([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
    )
