r"""Joint dynamics: viscous damping D, Coulomb friction F and rotor armature of each joint.

A URDF declares them per joint in ``<dynamics damping="…" friction="…"/>``; Pinocchio loads them
into ``model.damping`` [N·m·s/rad or N·s/m], ``model.friction`` [N·m or N] and
``model.armature`` [kg·m² or kg].  With them the equations of motion read

.. math::
    (M(q) + \operatorname{diag} a)\,\ddot q + H(q, \dot q) + D \dot q + F \hat s
    = J_\phi^\top \lambda + P \bar\tau,

with ŝ_j = sign(q̇_j) while joint j moves and, at rest, any value in [−1, 1] (Coulomb's
set-valued law: the joint sticks while the friction it needs stays within ±F_j).  Pinocchio's
CRBA and RNEA already include the armature, so M and H of the law and of the plant carry it
once ``model.armature`` is set; D and F are what this module adds.

The law compensates them (:class:`~flatforce.FlatController`): b = RNEA(q, q̇, q̈*) +
D (q̇ + h q̈*) + F ŝ, with h the step of a plant that takes damping and friction implicitly, at
the velocity its step ends with (MuJoCo: h = its timestep; h = 0 for flatforce's own plant,
which is continuous), and

    ŝ_j = sign(w_j)  if |w_j| > rest_speed,  else  sign(q̈*_j),     w = q̇ + h q̈*

— at rest the direction the law itself commands, which is the plant's only consistent Coulomb
mode (``shared/notes/friction.md`` §1.4: ŝ = 0 at rest sticks at every
reversal).  With h > 0 it is the Coulomb mode of a velocity step: a plant that sticks a joint
when its end velocity would be 0 and otherwise applies −F sign(q̇_{t+h}) (MuJoCo's
``frictionloss`` with :class:`~flatforce.sim.mujoco_plant.MujocoParams`' default solver
parameters) realizes q̈* exactly under it, also in the step where the joint reverses.  The own
plant applies them with a stick mode (:mod:`flatforce.model.dynamics`).

``robot: {joint_dynamics: urdf | none | {joint: {damping, friction, armature}}}`` in a config
(:func:`with_joint_dynamics` in Python) keeps the URDF's values, removes all three, or overrides
named joints (``all`` for every joint but a free-flyer).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import DimensionError, UnknownNameError

#: The three quantities, as Pinocchio's model attributes.
FIELDS = ("damping", "friction", "armature")


@dataclass(frozen=True)
class JointDynamics:
    r"""The joint dynamics of a model, per velocity coordinate (nv each): damping D [N·m·s/rad],
    Coulomb friction F [N·m] and armature [kg·m²] (N·s/m, N and kg on a prismatic joint)."""

    damping: np.ndarray
    friction: np.ndarray
    armature: np.ndarray

    @classmethod
    def of(cls, model) -> JointDynamics:
        """The values a Pinocchio model carries (copies)."""
        return cls(*(np.array(getattr(model, f), dtype=float) for f in FIELDS))

    @property
    def active(self) -> bool:
        """True when the law has something to add to RNEA: some damping or Coulomb friction."""
        return bool(np.any(self.damping) or np.any(self.friction))

    @property
    def coulomb(self) -> np.ndarray:
        """The velocity coordinates with Coulomb friction (F_j > 0)."""
        return np.flatnonzero(self.friction > 0.0)

    def describe(self, robot) -> list[str]:
        """One line per joint that has damping, friction or armature (for ``inspect`` and a
        run's header); empty when none has."""
        lines = []
        for j in robot.joints.values():
            sl = slice(j.idx_v, j.idx_v + j.nv)
            vals = [float(np.max(getattr(self, f)[sl], initial=0.0)) for f in FIELDS]
            if any(vals):
                lines.append(f"{j.name}: damping {vals[0]:g}, friction {vals[1]:g}, armature {vals[2]:g}")
        return lines


def rest_sign(v: np.ndarray, qdd: np.ndarray, rest_speed: float, h: float = 0.0) -> np.ndarray:
    """ŝ of the law: the sign of w = q̇ + h q̈* (the velocity a step of h ends with; h = 0: q̇)
    above ``rest_speed``, the sign of the commanded q̈* below it."""
    w = v + h * qdd
    return np.where(np.abs(w) > rest_speed, np.sign(w), np.sign(qdd))


def with_joint_dynamics(robot, spec="urdf"):
    """The robot with its joint dynamics set: ``"urdf"`` keeps what the model was loaded with;
    ``"none"`` sets damping, friction and armature to 0; a mapping ``{joint or "all":
    {damping, friction, armature}}`` overrides the named ones (the others keep the URDF's).
    Returns ``robot`` itself when nothing changes, else a copy on a new model."""
    if spec is None or (isinstance(spec, str) and spec == "urdf"):
        return robot
    model = robot.model.copy()
    if isinstance(spec, str):
        if spec != "none":
            raise DimensionError(f"joint_dynamics: 'urdf', 'none' or {{joint: {{damping, friction, armature}}}}, got {spec!r}")
        for f in FIELDS:
            getattr(model, f)[:] = 0.0
    elif isinstance(spec, Mapping):
        joints = robot.joints
        for name, vals in spec.items():
            if name != "all" and name not in joints:
                raise UnknownNameError("joint", name, sorted(joints), where="joint_dynamics")
            unknown = set(vals) - set(FIELDS)
            if unknown:
                raise DimensionError(f"joint_dynamics.{name}: unknown key(s) {sorted(unknown)}; give {list(FIELDS)}")
            targets = [j for j in joints.values() if not j.is_free_flyer] if name == "all" else [joints[name]]
            for f, x in vals.items():
                if x is None:
                    continue
                x = float(x)
                if not np.isfinite(x) or x < 0:
                    raise DimensionError(f"joint_dynamics.{name}.{f}: a finite number >= 0, got {x}")
                arr = getattr(model, f)
                for j in targets:
                    if j.is_free_flyer:
                        raise DimensionError(f"joint_dynamics.{name}: a free-flyer has no joint dynamics")
                    arr[j.idx_v : j.idx_v + j.nv] = x
    else:
        raise DimensionError(f"joint_dynamics: 'urdf', 'none' or a mapping, got {type(spec).__name__}")
    return robot.with_model(model)
