"""Two frame origins that coincide: a loop closure, or a point held to another body."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin

from ...registry import lazy_spec
from .base import LWA, AxisRows, Sketch, Op


class FramesCoincide(AxisRows, tag="frames_coincide"):
    r"""Two frame origins that coincide (a loop closure, or a foot on a point).

    .. math:: f(q) = A\,\big(p_a(q) - p_b(q)\big) - c

    Args:
        frame_a, frame_b: frame names (frame_b may be ``"universe"`` for the world).
        axes: world directions (default all three): fewer rows for a planar closure.
        target: offset c [m] (default 0).

    The force λ of these rows acts on frame_a along +A (and −A on frame_b) [N].
    """

    @lazy_spec
    def Spec():
        from ...schema import FunctionSpecModel, Vec3

        class Spec(FunctionSpecModel):
            """Two frame origins coinciding (loop closure): f = A (p_a − p_b) − target [m]."""

            type: Literal["frames_coincide"]
            name: str
            frame_a: str
            frame_b: str
            axes: list[Vec3] | None = None
            target: float | list[float] = 0.0

        return Spec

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
        from ...kernels.rows import KIND_DIFFERENCE

        return [Op(KIND_DIFFERENCE, 0, self.dim, frames.slot(self.id_a), frames.slot(self.id_b),
                   np.concatenate([self.axes.ravel(), self.target]))]  # fmt: skip

    def sketch(self) -> Sketch:
        """A marker at frame_a, and an arrow along each aᵢ (the force on frame_a)."""
        return Sketch(self.id_a, "point", None, tuple((i, self.id_a, self.axes[i]) for i in range(self.dim)))
