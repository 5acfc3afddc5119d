r"""Contacts: how the forces of a constraint act, and whether they are physically possible.

The flat law tracks any force reference exactly, also one that pulls on the ground.  A
constraint that is a contact declares it (:class:`Contact`, YAML ``contact:``), and its
forces are checked against the contact's conditions:

* the world force of the contact, assembled from its rows, f = Σᵢ λᵢ aᵢ (so the check does
  not depend on how the rows are signed or oriented);
* **unilateral**:  n·f ≥ 0  (n: the world direction in which the environment can push);
* **friction** (μ given):  μ n·f − ‖f − (n·f) n‖ ≥ 0, the exact circular Coulomb cone;
* for a 6-D sole (a ``frame_placement`` with ``sole``), in the sole frame (z its normal),
  with the wrench (f, τ) at the frame origin:

  - **centre of pressure** p = (−τ_y / f_z, τ_x / f_z) inside [x_min, x_max] × [y_min, y_max];
  - **yaw** τ_z within its Coulomb bound [τ_min, τ_max] (Caron, Pham, Nakamura 2015,
    "Stability of surface contacts for humanoid robots"), at the sole's centre c with
    half-sizes X, Y and τ_c = τ − c × f:

        τ_max =  μ (X + Y) f_z − |Y f_x + μ τ_x| − |X f_y + μ τ_y|
        τ_min = −μ (X + Y) f_z + |Y f_x − μ τ_x| + |X f_y − μ τ_y|

    (exact for Coulomb pyramids |f_x|, |f_y| ≤ μ f_z at the four corners).

Each condition's margin is reported in its unit (N, m, N·m): ≥ 0 is feasible.  The sole's
torque rows are log3 rows, so their force is the torque τ = Jlog3(R_err)ᵀ λ_rot in the
frame's own axes (the generalized force Jᵀλ of those rows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import DimensionError
from ..kernels.contacts import point_violation
from ..registry import lazy_spec

NORMAL, FRICTION, COP, YAW = "normal", "friction", "cop", "yaw"
CONDITIONS = {NORMAL: ("normal force", "N", "unilateral"), FRICTION: ("friction margin", "N", "friction cone"),
              COP: ("centre-of-pressure margin", "m", "sole"), YAW: ("yaw-torque margin", "N m", "yaw friction")}  # fmt: skip


@dataclass(frozen=True)
class Contact:
    """How a constraint's forces act on the robot.

    Args:
        normal: the world direction in which the environment can push the robot (normalised);
            for a sole leave it out: the normal is the sole frame's z axis.
        friction: the Coulomb coefficient μ ≥ 0; None for a unilateral contact without friction.
            On a three-row point or a sole the cone is a feasibility check (the contact sticks);
            on a one-row sliding contact it is Coulomb sliding friction −μ f_n ŝ, in the law
            and the plants (:mod:`flatforce.model.sliding`).
        sole: (x_min, x_max, y_min, y_max) [m] of a rectangular sole in the sole frame (a 6-D
            ``frame_placement`` contact).
    """

    normal: tuple[float, float, float] | None = None
    friction: float | None = None
    sole: tuple[float, float, float, float] | None = None

    @lazy_spec
    def Spec():
        """The config spec of a contact (``contact:`` of a function): normal, friction, sole."""
        from typing import Annotated

        from pydantic import Field

        from ..schema import SoleSpec, SpecModel, Vec3

        class ContactSpec(SpecModel):
            """A contact: the world normal in which the environment pushes, the Coulomb friction
            coefficient (none: unilateral without friction), and for a 6-D sole its rectangle."""

            normal: Vec3 | None = None
            friction: Annotated[float, Field(ge=0)] | None = None
            sole: SoleSpec | None = None

            def build(self):
                sole = None if self.sole is None else (*self.sole.x, *self.sole.y)
                return Contact(self.normal, self.friction, sole)

        return ContactSpec

    def __post_init__(self):
        if self.normal is not None:
            n = np.asarray(self.normal, dtype=float).ravel()
            if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-12:
                raise DimensionError(f"contact normal must be 3 finite numbers, not all zero, got {np.ravel(self.normal).tolist()}")
            object.__setattr__(self, "normal", tuple(float(x) for x in n / np.linalg.norm(n)))
        if self.friction is not None:
            mu = float(self.friction)
            if not np.isfinite(mu) or mu < 0:
                raise DimensionError(f"contact friction must be a finite number >= 0, got {self.friction}")
            object.__setattr__(self, "friction", mu)
        if self.sole is not None:
            s = np.asarray(self.sole, dtype=float).ravel()
            if s.shape != (4,) or not np.all(np.isfinite(s)) or s[0] >= s[1] or s[2] >= s[3]:
                raise DimensionError(f"contact sole must be x: [x_min, x_max], y: [y_min, y_max] with min < max, got {np.ravel(self.sole).tolist()}")
            object.__setattr__(self, "sole", tuple(float(x) for x in s))

    @property
    def conditions(self) -> list[str]:
        """The conditions checked for this contact."""
        out = [NORMAL] + ([FRICTION] if self.friction is not None else [])
        if self.sole is not None:
            out += [COP] + ([YAW] if self.friction is not None else [])
        return out


def _cop_yaw(f, tau, sole, mu):
    """Centre-of-pressure and yaw margins (T,) of local wrenches f, τ (T × 3) on a sole."""
    xmin, xmax, ymin, ymax = sole
    fz = f[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        px, py = -tau[:, 1] / fz, tau[:, 0] / fz
        cop = np.minimum.reduce([px - xmin, xmax - px, py - ymin, ymax - py])
    cop = np.where(fz > 0, cop, -np.inf)
    if mu is None:
        return cop, None
    cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
    X, Y = 0.5 * (xmax - xmin), 0.5 * (ymax - ymin)
    c = np.array([cx, cy, 0.0])
    tc = tau - np.cross(c, f)
    fx, fy = f[:, 0], f[:, 1]
    tmax = mu * (X + Y) * fz - np.abs(Y * fx + mu * tc[:, 0]) - np.abs(X * fy + mu * tc[:, 1])
    tmin = -mu * (X + Y) * fz + np.abs(Y * fx - mu * tc[:, 0]) + np.abs(X * fy - mu * tc[:, 1])
    yaw = np.minimum(tmax - tc[:, 2], tc[:, 2] - tmin)
    return cop, yaw


@dataclass
class ContactMargins:
    """The margins (T,) of one contact along a trajectory, per condition (see the module)."""

    name: str
    contact: Contact
    t: np.ndarray
    margins: dict[str, np.ndarray] = field(default_factory=dict)
    force: np.ndarray | None = None  # (T, 3) world force

    def first_violation(self, tol: float = 0.0):
        """(condition, first time, worst value) of the first violated condition, or None.  With a
        band ``tol`` > 0 [N] (a task's releases and touchdowns), a sample whose normal force is
        within the band is unloaded: its friction, centre of pressure and yaw are not checked."""
        first = None
        unloaded = self.margins[NORMAL] <= tol if tol > 0 else None
        for cond, m in self.margins.items():
            if unloaded is not None and cond != NORMAL:
                m = np.where(unloaded, np.inf, m)
            bad = np.flatnonzero(~(m >= -tol))
            if bad.size and (first is None or self.t[bad[0]] < first[1]):
                first = (cond, float(self.t[bad[0]]), float(np.min(np.where(np.isfinite(m), m, -np.inf))))
        return first

    def summary(self, tol: float = 0.0) -> dict:
        v = self.first_violation(tol)
        out = {"min_normal_force": float(np.min(self.margins[NORMAL])) if self.t.size else float("nan")}
        if FRICTION in self.margins:
            out["min_friction_margin"] = float(np.min(self.margins[FRICTION])) if self.t.size else float("nan")
        for cond in (COP, YAW):
            if cond in self.margins:
                out[f"min_{cond}_margin"] = float(np.min(self.margins[cond])) if self.t.size else float("nan")
        out["first_violation_t"] = None if v is None else v[1]
        out["first_violation"] = None if v is None else v[0]
        return out

    def message(self, when: bool = True, tol: float = 0.0) -> str | None:
        """One line for the first violated condition, e.g. ``HR_FOOT: normal force -3.0 N < 0
        from t = 0 s (unilateral)`` (without the time for ``when=False``); None when every
        condition holds."""
        v = self.first_violation(tol)
        if v is None:
            return None
        cond, t0, worst = v
        what, unit, kind = CONDITIONS[cond]
        since = f" from t = {t0:.4g} s" if when else ""
        return f"{self.name}: {what} {worst:.4g} {unit} < 0{since} ({kind})"


class ContactModel:
    """The declared contacts of a system and how to check its forces λ (r rows) against them.

    Point contacts are checked in one matrix product F = G λ over all of them; soles need the
    sole frame's rotation at q (one frame placement per sole).
    """

    def __init__(self, system):
        self.system = system
        self.model = system.robot.model
        self.data = self.model.createData()
        self.items = []  # (function, first row, contact)
        row = 0
        for f in system.constraints:
            c = getattr(f, "contact", None)
            if c is not None:
                self.items.append((f, row, c))
            row += f.dim

        # point contacts at once: F = G λ (3 per contact), normals, friction
        points = [(f, row, c) for f, row, c in self.items if c.sole is None and c.normal is not None]
        self._points = points
        self._G = np.zeros((3 * len(points), system.r))
        for k, (f, row, c) in enumerate(points):
            self._G[3 * k : 3 * k + 3, row : row + f.dim] = f.axes.T
        self._N = np.array([c.normal for _, _, c in points]).reshape(-1, 3)
        # a one-row (sliding) contact's friction is a force, not a cone to stay inside
        self._mu = np.array([-1.0 if c.friction is None or f.dim == 1 else c.friction for f, _, c in points])
        self._out = np.zeros(1)
        self._soles = [(f, row, c) for f, row, c in self.items if (f, row, c) not in points]

    def __bool__(self) -> bool:
        return bool(self.items)

    def violation(self, q, lam, tol: float = 0.0) -> str | None:
        """The first violated condition at one state (q, λ), as a message, or None: the cheap
        check a run makes at every sample (points in one product, soles one by one).  ``tol``
        [N] is the band a margin may fall below 0 by (a phased task's releases and
        touchdowns, where the normal force is 0 by design)."""
        if self._points:
            code = point_violation(self._G, self._N, self._mu, lam, self._out, tol)
            if code >= 0:
                name, value = self._points[code // 2][0].name, self._out[0]
                if code % 2 == 0:
                    return f"{name}: normal force {value:.4g} N < 0 (unilateral)"
                return f"{name}: friction margin {value:.4g} N < 0 (friction cone)"
        for f, row, c in self._soles:
            msg = self._sole_violation(f, row, c, q, lam, tol)
            if msg is not None:
                return msg
        return None

    def _sole_violation(self, f, row, c, q, lam, tol) -> str | None:
        """:meth:`margins` of one sole (or pad) at one state, in scalars: the same conditions in
        the same order, the first violated one's message (as :meth:`ContactMargins.message` with
        ``when=False``) or None.  A run's per-sample check: 20 µs a sole on Talos against 200 µs
        through the arrays of :meth:`margins` (its two soles were 43 % of talos_weight_shift's run
        in the own plant; measured)."""
        (fx, fy, fz), (tx, ty, tz) = f.local_wrench(lam[row : row + f.dim], q, self.model, self.data)
        mu = None if f.dim == 1 or getattr(f, "is_pad", False) else c.friction
        m = {NORMAL: fz}
        if mu is not None:
            m[FRICTION] = mu * fz - math.sqrt(fx * fx + fy * fy)
        xmin, xmax, ymin, ymax = c.sole
        if fz > 0:
            px, py = -ty / fz, tx / fz
            m[COP] = min(px - xmin, xmax - px, py - ymin, ymax - py)
        else:
            m[COP] = -math.inf
        if mu is not None:
            cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
            X, Y = 0.5 * (xmax - xmin), 0.5 * (ymax - ymin)
            t0, t1, t2 = tx - cy * fz, ty + cx * fz, tz - (cx * fy - cy * fx)  # τ − c × f, c = (cx, cy, 0)
            tmax = mu * (X + Y) * fz - abs(Y * fx + mu * t0) - abs(X * fy + mu * t1)
            tmin = -mu * (X + Y) * fz + abs(Y * fx - mu * t0) + abs(X * fy - mu * t1)
            m[YAW] = min(tmax - t2, t2 - tmin)
        unloaded = tol > 0 and fz <= tol
        for cond, value in m.items():
            if unloaded and cond != NORMAL:
                continue
            if not value >= -tol:
                what, unit, kind = CONDITIONS[cond]
                worst = value if math.isfinite(value) else -math.inf
                return f"{f.name}: {what} {worst:.4g} {unit} < 0 ({kind})"
        return None

    @property
    def names(self) -> list[str]:
        return [f.name for f, _, _ in self.items]

    def margins(self, t, q, lam, only=None) -> list[ContactMargins]:
        """The margins of every contact at the samples (t (T,), q (T × nq), λ (T × r))."""
        t, q, lam = np.atleast_1d(np.asarray(t, float)), np.atleast_2d(q), np.atleast_2d(lam)
        out = []
        for f, row, c in only or self.items:
            fw, fl, tl = f.contact_wrench(lam[:, row : row + f.dim], q, self.model, self.data)
            sliding = f.dim == 1 or getattr(f, "is_pad", False)  # (flatforce.model.sliding.is_sliding)
            mu = None if sliding else c.friction  # sliding: Coulomb's force, no cone to check
            if fl is None:
                n = np.asarray(c.normal)
                fn = fw @ n
                ft = np.linalg.norm(fw - fn[:, None] * n, axis=1)
            else:  # a sole: its own z axis is the normal
                fn, ft = fl[:, 2], np.linalg.norm(fl[:, :2], axis=1)
            m = {NORMAL: fn}
            if mu is not None:
                m[FRICTION] = mu * fn - ft
            if c.sole is not None:
                cop, yaw = _cop_yaw(fl, tl, c.sole, mu)
                m[COP] = cop
                if yaw is not None:
                    m[YAW] = yaw
            out.append(ContactMargins(f.name, c, t, m, fw))
        return out


def gap_weights(f) -> np.ndarray:
    """Weights w (f.dim) so that w · φ_f(q) is the height [m] of the contact's frame above its
    surface along the normal (> 0: apart): a point or sliding contact n · A⁺ φ (A its axes); a
    sole or pad the normal's components (its target's z axis) on its position rows."""
    if f.contact.sole is None and hasattr(f, "axes") and f.contact.normal is not None:
        return np.asarray(np.asarray(f.contact.normal, float) @ np.linalg.pinv(f.axes), float)
    n = np.asarray(f.rotation_target[:, 2], float)
    axis = {"x": 0, "y": 1, "z": 2}
    return np.array([n[axis[r.rsplit(".", 1)[1]]] if r.rsplit(".", 1)[1] in axis else 0.0 for r in f.rows])


#: [N·m or N] the rounding an effort may pass its limit by and still count as within it: the
#: force distribution's LP puts an effort on its limit, and the plan's recomputed τ̄ lands within
#: ~1e-13 of it on either side
EFFORT_ROUNDING = 1e-9


def effort_margins(system, tau_bar: np.ndarray) -> dict[str, np.ndarray]:
    """limit − |τ̄_k| [N·m or N] per actuator (T,), against the URDF effort limits
    (:meth:`~flatforce.ConstrainedSystem.actuator_limits`)."""
    lim = system.actuator_limits()
    return {name: lim[k] - np.abs(tau_bar[:, k]) for k, name in enumerate(system.actuation.names)}
