"""The placement (position and orientation) of a frame: a 6-D contact such as a sole."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin

from ...errors import DimensionError
from ...registry import lazy_spec
from .base import Anchor, HolonomicFunction, Sketch
from .frame_orientation import FrameOrientation
from .frame_position import FramePosition


class FramePlacement(HolonomicFunction, tag="frame_placement"):
    r"""Position (3 world axes) and orientation (log3) of a frame: 6 rows.

    .. math:: f(q) = \big(p(q) - p_{target},\ \log_3(R_{target}^\top R(q))\big)

    Rows ``name.x, name.y, name.z, name.rx, name.ry, name.rz``; forces on them are the
    wrench [N, N·m] (force along world axes at the frame origin, torque in log3 rows).

    Args:
        frame: frame name.
        target: a ``pin.SE3``, or None (identity) — or give ``position`` / ``rotation``.
        contact: a :class:`~flatforce.Contact` when the frame is a sole on the ground (its
            normal is the frame's z axis; give ``sole`` for the centre-of-pressure check).
    """

    @lazy_spec
    def Spec():
        from ...schema import RotationSpec, SpecModel, Vec3
        from ..contacts import Contact

        ContactSpec = Contact.Spec

        class Spec(SpecModel):
            """Frame position (3 world axes) and orientation (log3): 6 rows."""

            type: Literal["frame_placement"]
            name: str
            frame: str
            position: Vec3 = [0.0, 0.0, 0.0]
            rotation: RotationSpec | None = None
            contact: ContactSpec | None = None

        return Spec

    @classmethod
    def from_spec(cls, spec):
        return cls(spec.frame, None, spec.name, spec.position, spec.rotation.value() if spec.rotation else None,
                   spec.contact.build() if spec.contact else None)  # fmt: skip

    def __init__(self, frame: str, target=None, name: str | None = None, position=None, rotation=None,
                 contact=None):  # fmt: skip
        self.frame = frame
        self.name = name or frame
        self.contact = contact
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

    def retarget(self, target) -> HolonomicFunction:
        """A new target position [m] (3 numbers; the orientation target is kept)."""
        import copy

        moved = copy.copy(self)
        moved._position = self._position.retarget(target)
        return moved

    def anchor(self) -> Anchor:
        return self._position.anchor()

    def sketch(self) -> Sketch:
        """A point, and arrows for the three force rows (the torque rows are not drawn)."""
        return self._position.sketch()

    def check_contact(self) -> None:
        if self.contact.normal is not None:
            raise DimensionError(f"{self.name}: a sole contact's normal is its frame's z axis; leave 'normal' out")

    def contact_map(self, q, model, data):
        """World force: rows x, y, z.  In the sole frame: force Rᵀ λ_xyz and, the log3 rows'
        force being a torque in the frame's own axes, torque Jlog3(R_targetᵀ R)ᵀ λ_rot; the
        normal is the sole's z axis."""
        pin.framesForwardKinematics(model, data, q)
        R = data.oMf[self._orientation.frame_id].rotation
        Fw, Fc, Tc = np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6))
        Fw[:, :3] = np.eye(3)
        Fc[:, :3] = R.T
        Tc[:, 3:] = pin.Jlog3(self._orientation.target.T @ R).T
        return Fw, Fc, Tc, np.array([0.0, 0.0, 1.0])
