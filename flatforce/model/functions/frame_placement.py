"""The placement (position and orientation) of a frame: a 6-D contact such as a sole, or some of
its rows (a pad flat on a table: its height and two tilts)."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin

from ...errors import DimensionError
from ...registry import lazy_spec
from .base import Anchor, HolonomicFunction, Sketch
from .frame_orientation import FrameOrientation, _c_coeffs, _rotation, jlog3
from .frame_position import FramePosition


ROWS = ("x", "y", "z", "rx", "ry", "rz")
PAD = (2, 3, 4)  # rows z, rx, ry: a pad flat on a plane


class FramePlacement(HolonomicFunction, tag="frame_placement"):
    r"""Position (3 world axes) and orientation (log3) of a frame: 6 rows, or the ``rows`` chosen.

    .. math:: f(q) = \big(p(q) - p_{target},\ \log_3(R_{target}^\top R(q))\big)

    Rows ``name.x, name.y, name.z, name.rx, name.ry, name.rz``; forces on them are the
    wrench [N, N·m] (force along world axes at the frame origin, torque in log3 rows: about
    the frame's own axes at the target).  ``rows`` keeps some of them, in this order: a flat
    pad on a table is ``[z, rx, ry]`` (its height and two tilts; it slides in x, y and turns
    about its normal).

    Args:
        frame: frame name.
        target: a ``pin.SE3``, or None (identity) — or give ``position`` / ``rotation``.
        contact: a :class:`~flatforce.Contact` when the frame is a sole on the ground (its
            normal is the frame's z axis; give ``sole`` for the centre-of-pressure check).  On
            ``rows: [z, rx, ry]`` (the target's z axis along a world axis) with ``friction`` it
            is a sliding pad: Coulomb friction −μ f_n ŝ acts at its centre of pressure
            (:mod:`flatforce.model.sliding`).
        rows: the rows kept (names among x, y, z, rx, ry, rz; default all six).
    """

    @lazy_spec
    def Spec():
        from ...schema import RotationSpec, FunctionSpecModel, Vec3
        from ..contacts import Contact

        ContactSpec = Contact.Spec

        class Spec(FunctionSpecModel):
            """Frame position (3 world axes) and orientation (log3): 6 rows."""

            type: Literal["frame_placement"]
            name: str
            frame: str
            position: Vec3 = [0.0, 0.0, 0.0]
            rotation: RotationSpec | None = None
            contact: ContactSpec | None = None
            rows: list[Literal["x", "y", "z", "rx", "ry", "rz"]] | None = None

        return Spec

    @classmethod
    def from_spec(cls, spec):
        return cls(spec.frame, None, spec.name, spec.position, spec.rotation.value() if spec.rotation else None,
                   spec.contact.build() if spec.contact else None, spec.rows)  # fmt: skip

    def __init__(self, frame: str, target=None, name: str | None = None, position=None, rotation=None,
                 contact=None, rows=None):  # fmt: skip
        self.frame = frame
        self.name = name or frame
        self.contact = contact
        if isinstance(target, pin.SE3):
            position, rotation = target.translation, target.rotation
        elif target is not None:
            raise DimensionError(f"{self.name}: target must be a pin.SE3 (or use position/rotation)")
        keep = list(ROWS) if rows is None else [str(r) for r in rows]
        bad = [r for r in keep if r not in ROWS]
        if bad or not keep or len(set(keep)) < len(keep):
            raise DimensionError(f"{self.name}: rows must be distinct names among {list(ROWS)}, got {keep}")
        self.selection = tuple(sorted(ROWS.index(r) for r in keep))  # indices among x, y, z, rx, ry, rz
        pos = np.zeros(3) if position is None else np.asarray(position, dtype=float).ravel()
        if pos.size != 3 or not np.all(np.isfinite(pos)):
            raise DimensionError(f"{self.name}: position must be 3 finite numbers [m], got {pos.tolist()}")
        self.position_target = pos
        self.rotation_target = _rotation(rotation, self.name)
        self._split()

    def _split(self) -> None:
        """The position rows (world axes) and the orientation rows (the target's own axes) kept."""
        ip = [i for i in self.selection if i < 3]
        io = [i - 3 for i in self.selection if i >= 3]
        self._position = self._orientation = None
        if ip:
            self._position = FramePosition(self.frame, np.eye(3)[ip], self.position_target[ip], self.name)
            self._position._suffix = ["." + ROWS[i] for i in ip]
        if io:
            axes = None if len(io) == 3 else np.eye(3)[io]
            self._orientation = FrameOrientation(self.frame, self.rotation_target, self.name, axes, local=axes is not None)
            if axes is not None:
                self._orientation._suffix = ["." + ROWS[3 + i] for i in io]

    @property
    def value_range(self) -> np.ndarray:
        """0 for the position rows, 2π for the log3 rows."""
        return np.concatenate([x.value_range for x in self._parts])

    @property
    def _parts(self):
        return [x for x in (self._position, self._orientation) if x is not None]

    @property
    def rows(self) -> list[str]:
        return [r for x in self._parts for r in x.rows]

    def _bind(self, robot):
        self.frame_id = robot.frame_id(self.frame, where=self.name)
        if self._position is not None:
            self._position = self._position.bind(robot)
        if self._orientation is not None:
            self._orientation = self._orientation.bind(robot)

    def _evaluate(self, model, data, q, v):
        out = [x._evaluate(model, data, q, v) for x in self._parts]
        if len(out) == 1:
            return out[0]
        (f1, J1, d1), (f2, J2, d2) = out
        return np.concatenate([f1, f2]), np.vstack([J1, J2]), np.concatenate([d1, d2])

    def compile(self, frames):
        ops, row = [], 0
        for x in self._parts:
            for op in x.compile(frames):
                op.row = row
                ops.append(op)
            row += x.dim
        return ops

    def retarget(self, target) -> HolonomicFunction:
        """A new target position [m] (3 numbers; the orientation target is kept)."""
        import copy

        t = np.asarray(target, dtype=float).ravel()
        if t.size != 3 or not np.all(np.isfinite(t)):
            raise DimensionError(f"{self.name}: a new target position must be 3 finite numbers [m], got {t.tolist()}")
        moved = copy.copy(self)
        moved.position_target = t
        if self._position is not None:
            moved._position = self._position.retarget(t[[i for i in self.selection if i < 3]])
        return moved

    def anchor(self) -> Anchor | None:
        return self._position.anchor() if self._position is not None else None

    def sketch(self) -> Sketch | None:
        """A point, and arrows for the force rows (the torque rows are not drawn)."""
        return self._position.sketch() if self._position is not None else None

    @property
    def is_pad(self) -> bool:
        """Rows z, rx, ry about a target whose z axis is ±world z (its normal row is the z row): a
        pad on a plane, which may slide along it and turn about its normal."""
        return self.selection == PAD and abs(abs(self.rotation_target[2, 2]) - 1.0) < 1e-9

    def check_contact(self) -> None:
        if self.contact.normal is not None:
            raise DimensionError(f"{self.name}: a sole contact's normal is its frame's z axis; leave 'normal' out")
        if self.selection == tuple(range(6)):
            return
        if self.selection != PAD:
            raise DimensionError(f"{self.name}: a contact on a frame_placement keeps all six rows (a sole) or "
                                 f"[z, rx, ry] (a pad on a plane), got rows {[ROWS[i] for i in self.selection]}")  # fmt: skip
        nz = self.rotation_target[:, 2]
        if not self.is_pad:
            raise DimensionError(f"{self.name}: a pad (rows [z, rx, ry]) needs its target's z axis along world z "
                                 f"(its normal row is the z row), got z axis {np.round(nz, 9).tolist()}")  # fmt: skip
        if self.contact.sole is None:
            raise DimensionError(f"{self.name}: a pad (rows [z, rx, ry]) needs its 'sole' rectangle: its tilt rows "
                                 f"are its centre of pressure")  # fmt: skip

    def contact_map(self, q, model, data):
        """World force: rows x, y, z.  In the sole frame: force Rᵀ λ_xyz and, the log3 rows'
        force being a torque in the frame's own axes, torque Jlog3(R_targetᵀ R)ᵀ λ_rot; the
        normal is the sole's z axis.  (The columns of the rows kept.)"""
        pin.framesForwardKinematics(model, data, q)
        R = data.oMf[self.frame_id].rotation
        Fw, Fc, Tc = np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6))
        Fw[:, :3] = np.eye(3)
        Fc[:, :3] = R.T
        Tc[:, 3:] = jlog3(pin.log3(self.rotation_target.T @ R)).T
        sel = list(self.selection)
        return Fw[:, sel], Fc[:, sel], Tc[:, sel], np.array([0.0, 0.0, 1.0])

    def contact_wrench(self, lam, q, model, data):
        """As the base's (world force, sole-frame force and torque at each sample), by
        :meth:`local_wrench` (equal to rounding; on Talos 16 µs a sample against 52 µs, measured):
        the world force is the x, y, z rows' λ."""
        T = lam.shape[0]
        full = np.zeros((T, 6))
        full[:, list(self.selection)] = lam
        fl, tl = np.zeros((T, 3)), np.zeros((T, 3))
        for k in range(T):
            fl[k], tl[k] = self.local_wrench(lam[k], q[k], model, data)
        return full[:, :3], fl, tl

    def local_wrench(self, lam, q, model, data) -> tuple[tuple[float, ...], tuple[float, ...]]:
        r"""(F_c λ, T_c λ) of :meth:`contact_map` at one configuration, in scalars: the force
        f = Rᵀ λ_xyz [N] and the torque τ = Jlog3ᵀ λ_rot = λ_rot − ½ e × λ_rot + c(θ) e × (e × λ_rot)
        [N·m] (Jlog3 = I + ½[e]× + c[e]×², e = log3(R_targetᵀ R); [e]×ᵀ = −[e]×) in the sole
        frame, the joints' placements and this frame's alone updated: the per-sample contact
        check (equal to the maps' products to rounding)."""
        full = [0.0] * 6
        for i, x in zip(self.selection, np.asarray(lam, float).tolist()):
            full[i] = x
        pin.forwardKinematics(model, data, q)
        R = pin.updateFramePlacement(model, data, self.frame_id).rotation
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
        a, b, cz = full[:3]
        f = (r00 * a + r10 * b + r20 * cz, r01 * a + r11 * b + r21 * cz, r02 * a + r12 * b + r22 * cz)
        ex, ey, ez = pin.log3(self.rotation_target.T @ R).tolist()
        c, _ = _c_coeffs(ex * ex + ey * ey + ez * ez)
        lx, ly, lz = full[3:]
        ux, uy, uz = ey * lz - ez * ly, ez * lx - ex * lz, ex * ly - ey * lx  # e × λ_rot
        wx, wy, wz = ey * uz - ez * uy, ez * ux - ex * uz, ex * uy - ey * ux  # e × (e × λ_rot)
        return f, (lx - 0.5 * ux + c * wx, ly - 0.5 * uy + c * wy, lz - 0.5 * uz + c * wz)
