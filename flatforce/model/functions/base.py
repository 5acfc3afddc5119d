r"""The interface every holonomic function has, and the registry of kinds.

A holonomic function f(q) ∈ ℝᵐ is read from a single Pinocchio kinematics pass
(:func:`kinematics_pass`):

* ``rows`` — one name per row (``line``, ``foot_FL.z``, ``tool.rx`` ...);
* ``evaluate(model, data, q, v)`` → ``(value, jacobian, drift)`` with
  value f(q) (m,), Jacobian J = ∂f/∂q (m × nv, w.r.t. the tangent space, Pinocchio's
  convention) and drift J̇v = q̇ᵀ ℋ q̇ (m,), the part of f̈ that does not depend on q̈:

      f̈ = J q̈ + J̇ q̇.

A function is a specification until :meth:`HolonomicFunction.bind` resolves its frame
and joint names on a robot; binding returns a new object, so one specification can
serve two robots (a controller's model and a perturbed plant).

**One place per kind.**  A kind is one class in its own module of this package.  Besides
``rows``, ``_bind`` and ``_evaluate`` it declares, in that one place:

* ``class …(HolonomicFunction, tag="frame_position")`` and its pydantic ``Spec`` (a
  :class:`~flatforce.registry.lazy_spec`): its YAML ``type`` and keys (config reads :data:`KINDS`);
* ``from_spec`` (default: the spec's keys as keyword arguments);
* ``compile(frames)``: its ops in the compiled evaluator (or None: NumPy);
* ``offset(delta)``: how a plant model error moves its target;
* ``sketch()`` / ``anchor()``: what the viewer draws and where its reference path runs.

Units: positions in m, orientations in rad (log3 coordinates), joint coordinates in
rad or m; the matching constraint force λᵢ is in N, N·m, or N / N·m for joints.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ...errors import DimensionError, FlatforceError
from ...registry import Kind, Registry

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL
_WORLD_AXES = {(1.0, 0.0, 0.0): "x", (0.0, 1.0, 0.0): "y", (0.0, 0.0, 1.0): "z"}

KINDS = Registry("holonomic function")
"""The registered kinds: YAML ``type`` tag → class."""


def kinematics_pass(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> None:
    """The one kinematics pass every function reads from.

    Placements, velocities and zero-acceleration (bias) accelerations of all joints,
    joint Jacobians in the world frame, and frame placements.
    """
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data)
    pin.updateFramePlacements(model, data)


class Op:
    """One compiled op: ``kind`` (``KIND_*``), rows relative to its function, frame slots,
    float parameters and two ints (orientation row mask, joint indices)."""

    __slots__ = ("kind", "row", "nrows", "fa", "fb", "params", "ia", "ib")

    def __init__(self, kind, row, nrows, fa=0, fb=0, params=(), ia=0, ib=0):
        self.kind, self.row, self.nrows, self.fa, self.fb = kind, row, nrows, fa, fb
        self.params = np.asarray(params, dtype=float).ravel()
        self.ia, self.ib = ia, ib


@dataclass(frozen=True)
class Sketch:
    """What the viewer draws for a constraint (after :meth:`HolonomicFunction.bind`).

    Attributes:
        frame_id: the frame whose origin carries the surface or marker.
        shape: ``"plane"`` (normal ``direction``), ``"line"`` (along ``direction``) or ``"point"``.
        direction: a unit world vector, or None for a point.
        arrows: one ``(row, frame_id, direction)`` per force row drawn as an arrow: the row's
            index within the function, the frame the force acts on, and the unit world
            direction of +λ.
    """

    frame_id: int
    shape: str
    direction: np.ndarray | None
    arrows: tuple[tuple[int, int, np.ndarray], ...]


@dataclass(frozen=True)
class Anchor:
    """Rows ``A p_frame − c`` of a function (its rows ``first … first + len(c) − 1``) that pin a
    frame origin along world axes A (k × 3) at c [m]."""

    frame_id: int
    first: int
    axes: np.ndarray
    target: np.ndarray


class HolonomicFunction(Kind):
    """Base of all holonomic functions f(q) ∈ ℝᵐ.  Subclasses implement ``rows``, ``_bind``
    and ``_evaluate``; a subclass defined with ``tag=`` is a YAML kind (see the module)."""

    name: str = ""
    registry = KINDS
    contact = None  # a flatforce.Contact when the constraint is a contact
    period = None  # per-row periods (dim,) of an output that wraps, 0 where a row does not (see periodic)
    spec_only = frozenset({"type", "period"})
    _bound: bool = False

    @property
    def rows(self) -> list[str]:
        """Row names, one per row of f."""
        raise NotImplementedError

    @property
    def dim(self) -> int:
        return len(self.rows)

    def periodic(self, period) -> HolonomicFunction:
        """A copy whose rows wrap as outputs: ``period`` [m or rad] (an angle: 2π), one number for
        every row or one per row (None: that row does not wrap).  The law takes such a row's error
        e = ψ − ψ_ref modulo its period, into [−P/2, P/2), and so do the chart's Newton solves:
        its reference may run past ±π (a full revolution)."""
        given = list(period) if isinstance(period, (list, tuple, np.ndarray)) else [period]
        p = np.array([0.0 if x is None else float(x) for x in given])
        if p.size == 1:
            p = np.full(self.dim, float(p[0]))
        if p.size != self.dim or not np.all(np.isfinite(p)) or np.any(p < 0):
            raise DimensionError(f"{self.name}: period must be one number > 0 or one per row ({self.dim}: "
                                 f"{self.rows}, null for a row that does not wrap), got {np.ravel(period).tolist()}")  # fmt: skip
        out = copy.copy(self)
        out.period = p if np.any(p > 0) else None
        return out

    @property
    def value_range(self) -> np.ndarray:
        """The width of each row's range of values (dim,) where it is bounded by construction (an
        angle in (−π, π]: 2π), else 0.  A row without a period whose value jumps by more than
        half of it between two samples went through its cut: the run stops, naming it."""
        return np.zeros(self.dim)

    @property
    def periods(self) -> np.ndarray:
        """The rows' periods (dim,), 0 for a row that does not wrap."""
        return np.zeros(self.dim) if self.period is None else np.asarray(self.period, dtype=float)

    def bind(self, robot) -> HolonomicFunction:
        """A copy with its names resolved on ``robot`` (a :class:`flatforce.Robot`)."""
        bound = copy.copy(self)
        bound._bind(robot)
        bound._bound = True
        bound.nv = robot.nv
        if bound.contact is not None:
            bound.check_contact()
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
        """The ops of the compiled evaluator (:mod:`flatforce.model.evaluator`) for these rows, on the
        shared frame table; None (the default) evaluates this function with NumPy instead."""
        return None

    def select(self, indices: Sequence[int]) -> HolonomicFunction:
        """The function restricted to some of its rows (their indices, in order), with the
        same row names: a phase of a :class:`~flatforce.Task` may use one row of it
        (``HR_FOOT.z``).  Every kind can be used whole; a kind whose rows can be taken apart
        overrides this (the point kinds along world axes).

        Raises:
            DimensionError: a strict subset of a kind whose rows cannot be taken apart.
        """
        idx = [int(i) for i in indices]
        if idx == list(range(self.dim)):
            return self
        raise DimensionError(
            f"{self.name}: a {type(self).__name__} is used whole; its rows {self.rows} cannot be "
            f"taken apart (name the function, or use a frame_position / frames_coincide function per row)"
        )

    def retarget(self, target) -> HolonomicFunction:
        """A copy with another target (a foot that lands somewhere new: a task phase's
        ``targets``), names and rows unchanged.

        Raises:
            FlatforceError: for a kind with no additive target (the default).
        """
        raise FlatforceError(f"{self.name}: a {type(self).__name__} has no target to re-anchor "
                             f"(frame_position, frames_coincide and frame_placement positions do)")  # fmt: skip

    def offset(self, delta: float) -> HolonomicFunction:
        """A copy whose rows are moved by δ [m or rad]: f_plant = f − δ (a plant model error).

        Raises:
            FlatforceError: for a kind with no additive target (the default).
        """
        raise FlatforceError(
            f"a {type(self).__name__} has no additive target to offset "
            f"(offset one of: {', '.join(t for t, k in KINDS.items() if k.offset is not HolonomicFunction.offset)})"
        )

    def tilt(self, R: np.ndarray) -> HolonomicFunction:
        """A copy whose world axes are turned by the rotation R (a tilted surface; a plant
        model error).

        Raises:
            FlatforceError: for a kind without world axes (the default).
        """
        raise FlatforceError(f"a {type(self).__name__} has no world axes to tilt (tilt frame_position or frames_coincide rows)")

    def check_contact(self) -> None:
        """Raise when :attr:`contact` does not fit this function's rows (the default: a kind
        that cannot be a contact)."""
        raise DimensionError(
            f"{self.name}: a {type(self).__name__} cannot be a contact (contacts are frame_position "
            "rows (a point) or a frame_placement (a sole))"
        )

    def contact_map(self, q, model, data):
        """The contact's wrench as linear maps of its rows' λ at one configuration q:
        (F_world, F_c, T_c, n_c) with the world force F_world λ, the force F_c λ and torque
        T_c λ (None for a point) in the frame the contact's normal n_c is given in (the world
        for a point, the sole frame for a sole); each map is 3 × dim.  The force
        distribution's LP is built on these maps."""
        raise NotImplementedError

    def contact_wrench(self, lam, q, model, data):
        """The contact's force from its rows' λ (T × dim) at the configurations q (T × nq):
        (world force (T × 3), and for a sole the force and torque in the sole frame (T × 3
        each), else None, None), by :meth:`contact_map` at each sample."""
        force, fl, tl = (np.zeros((lam.shape[0], 3)) for _ in range(3))
        for k in range(lam.shape[0]):
            Fw, Fc, Tc, _ = self.contact_map(q[k], model, data)
            force[k], fl[k], tl[k] = Fw @ lam[k], Fc @ lam[k], Tc @ lam[k]
        return force, fl, tl

    def sketch(self) -> Sketch | None:
        """What the viewer draws for this function as a constraint (None: nothing)."""
        return None

    def anchor(self) -> Anchor | None:
        """Its rows that pin a frame origin along world axes (None: no such rows)."""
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


class AxisRows(HolonomicFunction):
    """Rows a_i · (something) − c_i along unit world directions (shared by the point kinds)."""

    def _init_axes(self, axes, target) -> None:
        self.axes, self._suffix = _axes_matrix(axes, self.name)
        self.target = _target_vector(target, len(self.axes), self.name)

    @property
    def rows(self) -> list[str]:
        return [self.name + s for s in self._suffix]

    def select(self, indices: Sequence[int]) -> HolonomicFunction:
        """The rows a_i · (…) − c_i for the given i only, names kept (``HR_FOOT.z``).  Of a
        contact, the normal row alone stays a (frictionless, sliding) contact; other strict
        subsets carry none."""
        idx = [int(i) for i in indices]
        if idx == list(range(self.dim)):
            return self
        sub = copy.copy(self)
        sub.axes, sub.target = self.axes[idx], self.target[idx]
        sub._suffix = [self._suffix[i] for i in idx]
        c, sub.contact = self.contact, None
        if c is not None and c.normal is not None and len(idx) == 1:
            if abs(abs(float(sub.axes[0] @ np.asarray(c.normal))) - 1.0) < 1e-9:  # the normal row alone
                from ..contacts import Contact

                sub.contact = Contact(c.normal)  # a sliding contact: unilateral, no friction force
        return sub

    def offset(self, delta: float) -> HolonomicFunction:
        moved = copy.copy(self)
        moved.target = self.target + float(delta)
        return moved

    def retarget(self, target) -> HolonomicFunction:
        """The rows a_i · (…) − c_i with new targets c_i [m] (one per row)."""
        moved = copy.copy(self)
        moved.target = _target_vector(target, self.dim, self.name)
        return moved

    def tilt(self, R: np.ndarray) -> HolonomicFunction:
        """The rows a_i · (…) − c_i with a_i turned to R a_i (targets kept)."""
        turned = copy.copy(self)
        turned.axes = self.axes @ np.asarray(R).T
        c = self.contact
        if c is not None and c.normal is not None:  # the surface's normal turns with it
            from ..contacts import Contact

            turned.contact = Contact(tuple(np.asarray(R) @ np.asarray(c.normal)), c.friction, c.sole)
        return turned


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
