"""The orientation of a frame against a target rotation, in log3 coordinates."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin

from ...errors import DimensionError
from ...registry import lazy_spec
from .base import LOCAL, HolonomicFunction, _axes_matrix, Op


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


def _c_coeffs(th2: float) -> tuple[float, float]:
    """c(θ) = 1/θ² − cot(θ/2)/(2θ) and c'(θ)/θ, with their series below θ = 0.2."""
    if th2 < 0.04:
        c = 1 / 12 + th2 / 720 + th2**2 / 30240 + th2**3 / 1209600
        dc_over_th = 1 / 360 + th2 / 7560 + th2**2 / 201600 + th2**3 / 5987520
        return c, dc_over_th
    th = np.sqrt(th2)
    cot = 1.0 / np.tan(th / 2)
    return 1 / th2 - cot / (2 * th), -2 / th2**2 + cot / (2 * th**3) + 1 / (4 * th2 * np.sin(th / 2) ** 2)


def jlog3(e: np.ndarray) -> np.ndarray:
    r"""The inverse right Jacobian Jlog3 = I + ½[e]× + c(θ)[e]×² at e = log3(R) (d/dt log3 R =
    Jlog3 ω), c(θ) = 1/θ² − cot(θ/2)/(2θ) with its series below θ = 0.2.  Not ``pin.Jlog3``:
    pin 4.1's loses up to 2.7e-9 relative around θ = 2e-4 rad (measured against the exact
    inverse of the right Jacobian), where a sole's or a tool's orientation error lives."""
    c, _ = _c_coeffs(float(e @ e))
    S = pin.skew(e)
    return np.eye(3) + 0.5 * S + c * (S @ S)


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
    c, dc_over_th = _c_coeffs(float(e @ e))
    S, Sd = pin.skew(e), pin.skew(e_dot)  # [e]x, [ė]x (np.cross is slow on 3-vectors)
    e_x_w, ed_x_w = S @ w, Sd @ w
    return 0.5 * ed_x_w + dc_over_th * float(e @ e_dot) * (S @ e_x_w) + c * (Sd @ e_x_w + S @ ed_x_w)


class FrameOrientation(HolonomicFunction, tag="frame_orientation"):
    r"""Orientation of a frame relative to a target rotation, in log3 coordinates.

    .. math:: f(q) = \log_3\!\big(R_{target}^\top R_{frame}(q)\big) \in \mathbb{R}^3

    Jacobian  J = Jlog3(R_err) J_ω  (J_ω the frame's angular Jacobian in its own LOCAL
    frame); drift  J̇v = Jlog3(R_err) α_local + (d/dt Jlog3) ω, exact (α_local the
    angular acceleration at q̈ = 0, ω the local angular velocity; see :func:`jlog3_rate`).  Rows ``name.rx/ry/rz``
    [rad]; a constraint force on them is a torque [N·m].  Valid away from |f| = π.

    Axis selection: with ``axes`` (1–3 unit vectors a_i) the rows are a_i · (R_target e), the
    components of the rotation error about world axes (for small errors, the tilt about a_i),
    or with ``local=True`` a_i · e, about the target frame's own axes.  E.g. a tool flat on a
    table: ``axes=[[1, 0, 0], [0, 1, 0]]`` constrains the two tilts and leaves the rotation about
    the normal free.  Rows ``name.rx, .ry, .rz`` (world or local axes) or ``name.r0 ...``.

    Args:
        frame: frame name.
        target: 3×3 rotation, roll-pitch-yaw [rad], or quaternion (x, y, z, w).
        axes: the selected components (default all three, local and world alike).
        local: select about the target frame's axes instead of the world's.
    """

    @lazy_spec
    def Spec():
        from ...schema import RotationSpec, FunctionSpecModel, Vec3

        class Spec(FunctionSpecModel):
            """Frame orientation vs a target rotation, log3 coordinates [rad]."""

            type: Literal["frame_orientation"]
            name: str
            frame: str
            target: RotationSpec | None = None
            axes: list[Vec3] | None = None
            local: bool = False

        return Spec

    @classmethod
    def from_spec(cls, spec):
        return cls(spec.frame, spec.target.value() if spec.target else None, spec.name, spec.axes, spec.local)

    def __init__(self, frame: str, target=None, name: str | None = None, axes=None, local: bool = False):
        self.frame = frame
        self.name = name or frame
        self.target = _rotation(target, self.name)
        self.local = bool(local)
        self.axes = None
        if axes is not None:
            A, suffix = _axes_matrix(axes, self.name)
            self.axes = A
            self._suffix = [".r" + s[1:] if s else "" for s in suffix]  # .rx / .r0 ..., or the name alone
            # the selection of e: world axes a_i · (R_t e), or local ones a_i · e
            self._S = A if self.local else A @ self.target

    @property
    def rows(self) -> list[str]:
        if self.axes is None:
            return [f"{self.name}.rx", f"{self.name}.ry", f"{self.name}.rz"]
        return [self.name + s for s in self._suffix]

    def _bind(self, robot):
        self.frame_id = robot.frame_id(self.frame, where=self.name)

    @property
    def value_range(self) -> np.ndarray:
        """2π per row: the components of log3 lie in [−π, π]."""
        return np.full(self.dim, 2 * np.pi)

    def _evaluate(self, model, data, q, v):
        R_err = self.target.T @ data.oMf[self.frame_id].rotation
        e = pin.log3(R_err)
        Jl = jlog3(e)
        J = Jl @ pin.getFrameJacobian(model, data, self.frame_id, LOCAL)[3:]
        w = pin.getFrameVelocity(model, data, self.frame_id, LOCAL).angular
        alpha = pin.getFrameAcceleration(model, data, self.frame_id, LOCAL).angular
        drift = Jl @ alpha + jlog3_rate(e, Jl @ w, w)
        if self.axes is None:
            return e, J, drift
        S = self._S
        return S @ e, S @ J, S @ drift

    def compile(self, frames):
        from ...kernels.rows import KIND_ORIENTATION

        if self.axes is None:
            return [Op(KIND_ORIENTATION, 0, 3, frames.slot(self.frame_id), 0, self.target.ravel(), ia=0b111)]
        return [Op(KIND_ORIENTATION, 0, self.dim, frames.slot(self.frame_id), 0,
                   np.concatenate([self.target.ravel(), self._S.ravel()]), ia=0, ib=1)]  # fmt: skip


