"""A 1-dof joint coordinate as a row of φ or ψ."""

from __future__ import annotations

from typing import Literal

import numpy as np

from ...errors import DimensionError
from ...registry import lazy_spec
from .base import HolonomicFunction, Op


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


class JointCoordinate(HolonomicFunction, tag="joint"):
    r"""A 1-dof joint coordinate:  f(q) = θ_joint − c  (Jacobian a unit row, drift 0).

    Args:
        joint: joint name (revolute, prismatic or continuous).
        target: c [rad or m].
    """

    @lazy_spec
    def Spec():
        from ...schema import FunctionSpecModel

        class Spec(FunctionSpecModel):
            """A 1-dof joint coordinate: f = θ − target [rad or m]."""

            type: Literal["joint"]
            name: str
            joint: str
            target: float = 0.0

        return Spec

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
        from ...kernels.rows import KIND_JOINT

        return [Op(KIND_JOINT, 0, 1, 0, self._j.nq, [self.target], ia=self._j.idx_q, ib=self._j.idx_v)]

    def offset(self, delta: float) -> JointCoordinate:
        return JointCoordinate(self.joint, self.target + float(delta), self.name)
