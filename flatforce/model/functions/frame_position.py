"""The position of a frame's origin along world axes (a point on a plane, a line or fixed)."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin

from ...errors import DimensionError
from ...registry import lazy_spec
from .base import LWA, Anchor, AxisRows, Sketch, Op


class FramePosition(AxisRows, tag="frame_position"):
    r"""Position of a frame's origin along 1–3 world axes.

    .. math:: f_i(q) = a_i \cdot p_{frame}(q) - c_i

    Args:
        frame: frame name.
        axes: unit world directions a_i (rows of a k × 3 array; normalised here);
            default the three world axes.
        target: c_i [m], one number or one per row.
        name: row name (single row) or prefix (``name.x`` ...).
        contact: a :class:`~flatforce.Contact` when the point touches the environment: three
            axes (a point contact, friction optional: the cone is checked) or one axis along
            the normal (a sliding contact; with ``friction`` μ, Coulomb sliding friction −μ f_n ŝ
            acts on it: :mod:`flatforce.model.sliding`).

    Jacobian A·J_lin (world-aligned), drift A·(classical acceleration at q̈ = 0).
    A constraint force λᵢ of this row is a force [N] along a_i at the frame origin.
    """

    @lazy_spec
    def Spec():
        from ...schema import FunctionSpecModel, Vec3
        from ..contacts import Contact

        ContactSpec = Contact.Spec

        class Spec(FunctionSpecModel):
            """Frame origin along world axes: f = a·p − target [m]."""

            type: Literal["frame_position"]
            name: str
            frame: str
            axes: list[Vec3] | None = None
            target: float | list[float] = 0.0
            contact: ContactSpec | None = None

        return Spec

    def __init__(self, frame: str, axes=None, target=0.0, name: str | None = None, contact=None):
        self.frame = frame
        self.name = name or frame
        self.contact = contact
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
        from ...kernels.rows import KIND_POSITION

        return [Op(KIND_POSITION, 0, self.dim, frames.slot(self.frame_id), 0,
                   np.concatenate([self.axes.ravel(), self.target]))]  # fmt: skip

    def anchor(self) -> Anchor:
        return Anchor(self.frame_id, 0, self.axes, self.target)

    def sketch(self) -> Sketch:
        """A plane a·p = c through the point (one row), a line along a₁ × a₂ (two), a point (three);
        an arrow along each aᵢ."""
        A, k = self.axes, self.dim
        if k == 1:
            shape, direction = "plane", A[0]
        elif k == 2:
            shape, direction = "line", np.cross(A[0], A[1])
        else:
            shape, direction = "point", None
        return Sketch(self.frame_id, shape, direction, tuple((i, self.frame_id, A[i]) for i in range(k)))

    def check_contact(self) -> None:
        c = self.contact
        if c.sole is not None:
            raise DimensionError(f"{self.name}: a sole needs a frame_placement constraint, not a frame_position")
        if c.normal is None:
            raise DimensionError(f"{self.name}: a point contact needs its normal (the world direction the environment pushes in)")
        n = np.asarray(c.normal)
        if self.dim == 1:
            if abs(abs(float(self.axes[0] @ n)) - 1.0) > 1e-9:
                raise DimensionError(f"{self.name}: a one-row contact is a sliding contact: its axis {self.axes[0].tolist()} "
                                     f"must be along the normal {list(c.normal)}")  # fmt: skip
        elif self.dim != 3:
            raise DimensionError(f"{self.name}: a contact needs 3 axes (a point) or 1 along the normal (sliding), got {self.dim}")

    def contact_map(self, q, model, data):
        """f = Σ λᵢ aᵢ = Aᵀ λ in the world, the normal's frame; no torque (a point)."""
        return self.axes.T, self.axes.T, None, np.asarray(self.contact.normal, dtype=float)

    def contact_wrench(self, lam, q, model, data):
        """f = Σ λᵢ aᵢ in the world for every sample at once (the map does not depend on q)."""
        return lam @ self.axes, None, None
