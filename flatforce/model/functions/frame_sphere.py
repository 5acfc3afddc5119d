"""A frame's origin in spherical coordinates about a centre: a tool on a ball, and charts of it."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import pinocchio as pin

from ...errors import DimensionError
from ...registry import lazy_spec
from .base import LWA, HolonomicFunction, Op

ROWS = ("radius", "azimuth", "elevation")


class FrameSphere(HolonomicFunction, tag="frame_sphere"):
    r"""Spherical coordinates of a frame's origin p about a centre c, in the axes R = [a₁ a₂ a₃]
    (a₃ the polar axis):

        u = Rᵀ (p − c),   radius = |u| − ρ [m],
        azimuth = atan2(u₂, u₁) [rad],   elevation = atan2(u₃, √(u₁² + u₂²)) [rad].

    ``radius`` is a constraint that keeps the point on the sphere of radius ρ (a tool on a ball);
    azimuth and elevation are a chart of that sphere, regular away from its poles (elevation ±π/2):
    a reference chart for a path that keeps clear of them.  The azimuth lies in (−π, π]: give it a
    ``period`` to run past its cut.

    Args:
        frame: frame name; centre: c [m] (world); radius: ρ [m]; axes: the rows a₁, a₂, a₃ of Rᵀ
            (orthonormal, right-handed; default the world axes); rows: any of radius, azimuth,
            elevation, in that order (default all three); name: the rows' prefix (``name.radius``).

    Jacobian ∇f(u)ᵀ Rᵀ J_lin, drift ∇f(u)ᵀ Rᵀ a_p + u̇ᵀ ∇²f(u) u̇ with u̇ = Rᵀ J_lin q̇ and a_p the
    frame's classical acceleration at q̈ = 0, ∇f and ∇²f in closed form.
    """

    @lazy_spec
    def Spec():
        from pydantic import Field

        from ...schema import FunctionSpecModel, Vec3

        class Spec(FunctionSpecModel):
            """Frame origin in spherical coordinates (radius [m], azimuth, elevation [rad]) about a centre."""

            type: Literal["frame_sphere"]
            name: str
            frame: str
            centre: Vec3
            radius: float = Field(0.0, ge=0)
            axes: list[Vec3] | None = None
            rows: list[Literal["radius", "azimuth", "elevation"]] = list(ROWS)

        return Spec

    def __init__(self, frame: str, centre, radius: float = 0.0, axes=None, rows: Sequence[str] = ROWS,
                 name: str | None = None):  # fmt: skip
        self.frame = frame
        self.name = name or frame
        self.centre = np.asarray(centre, dtype=float).reshape(3)
        self.radius = float(radius)
        R = np.eye(3) if axes is None else np.asarray(axes, dtype=float)
        if R.shape != (3, 3) or np.abs(R @ R.T - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
            raise DimensionError(f"{self.name}: axes must be 3 orthonormal, right-handed rows, got {R.tolist()}")
        self.axes = R
        rows = list(rows)
        if not rows or any(r not in ROWS for r in rows) or rows != [r for r in ROWS if r in rows]:
            raise DimensionError(f"{self.name}: rows must be some of {list(ROWS)}, in that order, got {rows}")
        self.kinds = rows

    @property
    def rows(self) -> list[str]:
        return [f"{self.name}.{r}" for r in self.kinds]

    @property
    def value_range(self) -> np.ndarray:
        return np.array([{"radius": 0.0, "azimuth": 2 * np.pi, "elevation": np.pi}[r] for r in self.kinds])

    def select(self, indices: Sequence[int]):
        idx = [int(i) for i in indices]
        if idx == list(range(self.dim)):
            return self
        out = FrameSphere(self.frame, self.centre, self.radius, self.axes, [self.kinds[i] for i in idx], self.name)
        for attr in ("frame_id", "_bound", "nv"):
            if hasattr(self, attr):
                setattr(out, attr, getattr(self, attr))
        if self.period is not None:
            out.period = np.asarray(self.period)[idx] if np.any(np.asarray(self.period)[idx] > 0) else None
        return out

    def _bind(self, robot):
        self.frame_id = robot.frame_id(self.frame, where=self.name)

    def compile(self, frames):
        from ...kernels.rows import KIND_SPHERE

        mask = sum(1 << ROWS.index(k) for k in self.kinds)
        return [Op(KIND_SPHERE, 0, self.dim, frames.slot(self.frame_id), 0,
                   np.concatenate([self.axes.ravel(), self.centre, [self.radius]]), ia=mask)]  # fmt: skip

    def _evaluate(self, model, data, q, v):
        R = self.axes
        u = R @ (data.oMf[self.frame_id].translation - self.centre)
        Ju = R @ pin.getFrameJacobian(model, data, self.frame_id, LWA)[:3]
        au = R @ pin.getFrameClassicalAcceleration(model, data, self.frame_id, LWA).linear
        ud = Ju @ v
        vals, Js, ds = [], [], []
        for kind in self.kinds:
            f, g, H = _jet(kind, u)
            vals.append(f - (self.radius if kind == "radius" else 0.0))
            Js.append(g @ Ju)
            ds.append(g @ au + ud @ H @ ud)
        return np.array(vals), np.array(Js), np.array(ds)


def _jet(kind: str, u: np.ndarray):
    """(f, ∇f, ∇²f) of one spherical coordinate at u (closed form)."""
    x, y, z = u
    if kind == "radius":
        r = float(np.linalg.norm(u))
        g = u / r
        return r, g, (np.eye(3) - np.outer(g, g)) / r
    s2 = x * x + y * y
    if kind == "azimuth":
        g = np.array([-y, x, 0.0]) / s2
        H = np.array([[2 * x * y, y * y - x * x, 0.0], [y * y - x * x, -2 * x * y, 0.0], [0.0, 0.0, 0.0]]) / s2**2
        return float(np.arctan2(y, x)), g, H
    w = np.sqrt(s2)
    R2 = s2 + z * z
    Fz, Fw = w / R2, -z / R2
    Fzz, Fww, Fzw = -2 * z * w / R2**2, 2 * z * w / R2**2, (z * z - w * w) / R2**2
    wx, wy = x / w, y / w
    wxx, wyy, wxy = y * y / w**3, x * x / w**3, -x * y / w**3
    g = np.array([Fw * wx, Fw * wy, Fz])
    H = np.array([[Fww * wx * wx + Fw * wxx, Fww * wx * wy + Fw * wxy, Fzw * wx],
                  [Fww * wx * wy + Fw * wxy, Fww * wy * wy + Fw * wyy, Fzw * wy],
                  [Fzw * wx, Fzw * wy, Fzz]])  # fmt: skip
    return float(np.arctan2(z, w)), g, H
