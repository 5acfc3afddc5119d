r"""The constrained forward dynamics (the plant's equations of motion) of a :class:`~flatforce.ConstrainedSystem`.

.. math::
    M(q)\,\ddot q + H(q, \dot q) = J_\phi^\top \lambda + \tau, \qquad
    J_\phi \ddot q + \dot J_\phi \dot q = -2\omega_b \dot\phi - \omega_b^2 \phi,

the second line being Baumgarte drift control (ω_b [rad/s]; 0 keeps the plain index-1
form φ̈ = 0).  Each evaluation solves the KKT system

    [M  Jφᵀ] [ q̈]   [τ − H]
    [Jφ  0 ] [−λ] = [γ    ]

with M from CRBA, H = nonLinearEffects and only the constraint rows evaluated (the
outputs ψ are evaluated on demand, :meth:`Plant.outputs`).  The plant may be another model
than the controller's (mass errors, constraint offsets): that is how robustness is studied.

The joints' own dynamics (:mod:`.joint_dynamics`) act on the plant: the armature through
CRBA/NLE, the damping as −D q̇, the Coulomb friction as −F_j sign(q̇_j) on a moving joint and, on a
joint at rest (q̇_j = 0 exactly), Coulomb's set-valued law: the joint sticks (a row q̈_j = 0
joins the KKT system, its multiplier f_j the friction torque) while |f_j| ≤ F_j, and slips
against the excess otherwise (an active set over the joints at rest, :meth:`Plant.accel`).  The
modes can be frozen over an integration step (:attr:`Plant.modes`) so that the simulator
isolates each stick, slip and reversal event in time (:mod:`flatforce.sim.simulate`).

It lives with the model, not with the simulator: it is the model's own dynamics (no time
stepping), used by the simulator (:mod:`flatforce.sim`), by the flat system's forward map
(:mod:`flatforce.planning.flatsys`) and fused into the law's step
(:meth:`~flatforce.FlatController.step_and_plant`).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..errors import DimensionError
from .evaluator import Evaluator
from ..kernels.friction import PC_FLT, PC_INT, kkt_general, plant_slipping, plant_stuck_joints, slip_directions, slip_turned
from .joint_dynamics import JointDynamics
from .sliding import REST_ACCEL, slide_rows, sliding_contacts
from ..kernels import layout as L
from ..linalg import linprog, lu_solve

#: [m/s] a sliding contact whose tangential speed is at most this is at rest in the plant: above the
#: rounding a stopped contact is left with (~1e-17), below any RK4 stage state near a reversal (so the
#: law, which takes the same band, and the plant choose ŝ alike at every stage)
REST_SPEED = 1e-12


class FrictionModes:
    """The Coulomb modes of a plant's friction: per Coulomb joint ±1 slipping or 0 stuck; per
    sliding contact 1 slipping or 0 stuck, and the direction (3) it slips in from rest."""

    __slots__ = ("joints", "contacts", "dirs")

    def __init__(self, joints, contacts, dirs):
        self.joints, self.contacts, self.dirs = np.asarray(joints, float), np.asarray(contacts, float), np.asarray(dirs, float)

    def copy(self) -> FrictionModes:
        return FrictionModes(self.joints.copy(), self.contacts.copy(), self.dirs.copy())

    def sticks(self) -> bool:
        """True when some joint or contact is stuck (its mode 0)."""
        return not (self.joints.all() and self.contacts.all())


class PlantState:
    """One evaluation: q̈ (nv) [rad/s², m/s²], λ (r) [N, N·m], φ (r), max |φ| (``violation``)
    and the KKT margin ``rcond`` (rcond₁); the vectors are views of one buffer
    ``buf = (q̈, λ, φ, max |φ|)``."""

    __slots__ = ("buf", "n", "r", "rcond")

    def __init__(self, buf: np.ndarray, n: int, r: int, rcond: float):
        self.buf, self.n, self.r, self.rcond = buf, n, r, rcond

    qdd = property(lambda s: s.buf[: s.n])
    lam = property(lambda s: s.buf[s.n : s.n + s.r])
    phi = property(lambda s: s.buf[s.n + s.r : s.n + 2 * s.r])
    violation = property(lambda s: float(s.buf[s.n + 2 * s.r]))

    def __repr__(self) -> str:
        return f"PlantState(qdd={self.qdd.tolist()}, lam={self.lam.tolist()}, rcond={self.rcond:.3g})"


def _frozen_zeros(shape) -> np.ndarray:
    """A read-only array of zeros (the stick forces of an evaluation where nothing sticks, shared
    from call to call: an evaluation that sticks assigns its own)."""
    z = np.zeros(shape)
    z.flags.writeable = False
    return z


class Plant:
    r"""Constrained forward dynamics (KKT, see the module docstring).

    Args:
        system: the plant's :class:`~flatforce.ConstrainedSystem`.
        baumgarte: drift-control frequency ω_b [rad/s].

    ``plant.accel(q, v, tau)`` → :class:`PlantState`.
    """

    def __init__(self, system, baumgarte: float = 10.0):
        self.system = system
        self.robot = system.robot
        self.model = system.model
        self.baumgarte = float(baumgarte)
        n, r = system.n, system.r
        N = n + r
        self._n, self._r = n, r
        self.n, self.r, self.size = n, r, n + 2 * r + 1  # PlantState.buf = (q̈, λ, φ, max |φ|)
        self._shapes = ((system.robot.nq,), (n,))  # (q, v; τ) as accel takes them without a check

        def extra(pk, nrows):
            pk.dims[L.D_R] = r
            pk.floats(L.F_W1, np.zeros((N, N)))
            pk.floats(L.F_FW, np.zeros(4 * N + 2))

        self.evaluator = Evaluator(self.robot, system.constraints, extra=extra, iw_size=4 * N + 8)
        self.data = self.evaluator.data
        self._outputs: Evaluator | None = None
        self.joint_dynamics = jd = JointDynamics.of(self.model)
        self._D = jd.damping if jd.active else None
        self.coulomb = jd.coulomb  # velocity coordinates with Coulomb friction
        self._Fc = jd.friction[self.coulomb]
        #: the sliding contacts (one-row contacts with μ): Coulomb friction −μ f_n ŝ through J_p
        self.sliding = sliding_contacts(system.constraints)
        self._slots = [self.evaluator.frame_table.slot(c.frame_id) for c in self.sliding]
        self._tangent = [np.eye(3) - np.outer(c.normal, c.normal) for c in self.sliding]
        #: the same as arrays, for the compiled event checks (:meth:`friction_event`, :meth:`freeze`)
        self._slip_slots = np.asarray(self._slots, dtype=np.int64)
        self._slip_normals = np.asarray([c.normal for c in self.sliding], dtype=float).reshape(-1, 3)
        self._J_force = np.zeros((r, n))  # J_eff's buffer (:meth:`_slipping`)
        self._motion: tuple | None = None  # (the packed buffer, contact_motion's views into it)
        self.friction = self._D is not None or bool(self.sliding)
        #: frozen modes (:class:`FrictionModes`), or None: decided at each evaluation (sign of the
        #: velocity while moving, the active set at rest)
        self.modes: FrictionModes | None = None
        #: the modes of the last evaluation, its stick forces (joints [N·m], contacts' tangential
        #: [N]) and the largest ratio of a stick force to its Coulomb bound
        self.last_modes = FrictionModes(np.zeros(self.coulomb.size), np.ones(len(self.sliding)), np.zeros((len(self.sliding), 3)))
        self.stick_force = np.zeros(self.coulomb.size)
        #: the last NumPy KKT solve's x and, where its stick rows were redundant, its null space
        self._kkt_x, self._kkt_null = None, None
        self.contact_stick = np.zeros(len(self.sliding))  # |f_t| / (μ f_n) of a stuck contact
        self.contact_stick_force = np.zeros((len(self.sliding), 3))  # its tangential force [N] (world)
        self.stick_ratio = 0.0
        #: the constraint rows in the KKT solve (None: all); a released contact's rows are out of it, its
        #: λ = 0 and its φ (the gap) still evaluated (:meth:`set_active`, :mod:`flatforce.sim.unilateral`)
        self.active: np.ndarray | None = None
        self.released_sliding = np.zeros(len(self.sliding), bool)  # a released sliding contact: no friction
        self._compiled_slip = self._slip_buffers() if self.sliding and not self.evaluator.python else None
        #: the compiled solve with stuck joints (no stuck contact, compiled rows: :meth:`_stuck_compiled`)
        self._compiled_stuck = None
        if self.coulomb.size and not self.evaluator.python:
            ev = self.evaluator
            self._compiled_stuck = {"cd": np.ascontiguousarray(self.coulomb, np.int64), "W": ev.views[("f", L.F_W1)].reshape(-1),
                                    "FW": ev.views[("f", L.F_FW)]}  # fmt: skip

    def set_active(self, active) -> None:
        """Solve with the constraint rows ``active`` only (indices into the system's rows; None:
        all): the unilateral plant's released contacts carry no force (λ = 0 there) and are not
        held (no row of the KKT system), their φ still reported; ``violation`` is the largest
        |φ| of the active rows."""
        if active is None or len(active) == self._r:
            self.active = None
            self.released_sliding[:] = False
            return
        self.active = np.asarray(sorted(int(i) for i in active), dtype=np.int64)
        self.released_sliding[:] = [c.row not in self.active for c in self.sliding]

    def _slip_buffers(self) -> dict:
        """The sliding contacts packed for :func:`~flatforce.kernels.friction.plant_slipping` (rows,
        frame slots, tilt rows; μ, σ, n, tilt axes) and its buffers."""
        K, ev, N = len(self.sliding), self.evaluator, self._n + self._r
        cint, cflt = np.zeros((K, PC_INT), np.int64), np.zeros((K, PC_FLT))
        for k, c in enumerate(self.sliding):
            cint[k, :3] = c.row, self._slots[k], len(c.tilt_rows)
            cint[k, 3 : 3 + len(c.tilt_rows)] = c.tilt_rows
            cflt[k, :5] = c.mu, c.sigma, *c.normal
            if c.tilt_rows:
                cflt[k, 5 : 5 + 3 * len(c.tilt_rows)] = np.asarray(c.tilt_axes, float).ravel()
        nc = self.coulomb.size
        return {"cint": cint, "cflt": cflt, "cd": np.ascontiguousarray(self.coulomb, np.int64), "JL": ev.views[("f", L.F_JL)],
                "W1": ev.views[("f", L.F_W1)].reshape(N, N), "FW": ev.views[("f", L.F_FW)], "sj": np.zeros(nc),
                "moving": np.zeros(K, bool), "vdir": np.zeros((K, 3)),
                "none": FrictionModes(np.zeros(nc), np.zeros(K), np.zeros((K, 3))),
                "zeros": tuple(_frozen_zeros(s) for s in (nc, 0, K, (K, 3)))}  # fmt: skip

    def _slipping_compiled(self, v, base, M, h) -> PlantState | None:
        """:meth:`_slipping` in one kernel (:func:`~flatforce.kernels.friction.plant_slipping`) where
        nothing sticks and every row is compiled; None where a joint or contact is at rest or a
        frozen mode sticks one (the active set decides: :meth:`_accel_friction`)."""
        b, ev = self._compiled_slip, self.evaluator
        frozen = self.modes is not None
        m = self.modes if frozen else b["none"]
        out = np.empty(self.size)
        st, rc = plant_slipping(v, base, M, h, self.baumgarte, b["cd"], self._Fc, b["JL"], ev.J, ev.drift, ev.value,
                                b["cint"], b["cflt"], REST_SPEED, self.released_sliding, frozen, m.joints, m.contacts,
                                m.dirs, self._J_force, b["W1"], ev.iw, b["FW"], b["sj"], b["moving"], b["vdir"], out)  # fmt: skip
        if st:
            return None
        self.stick_force, self.stick_force_rows, self.contact_stick, self.contact_stick_force = b["zeros"]  # nothing sticks
        self.stick_ratio = 0.0
        self.last_modes = m if frozen else FrictionModes(b["sj"].copy(), b["moving"].astype(float), b["vdir"].copy())
        return PlantState(out, self._n, self._r, rc)

    def _stuck_compiled(self, v, base, M, h, modes, jr, stuck_j, J_force) -> PlantState | None:
        """:meth:`_with_modes` with some joints stuck and no contact stuck, in one kernel
        (:func:`~flatforce.kernels.friction.plant_stuck_joints`: the stuck coordinates removed;
        ``J_force`` the constraint forces' rows, J_eff on the slipping contacts); None where the
        stuck rows and the constraints are dependent (the NumPy solve then picks the forces'
        split)."""
        b, ev, n, r = self._compiled_stuck, self.evaluator, self._n, self._r
        sgn = np.where(jr | stuck_j, 0.0, modes.joints)
        out, f = np.empty(self.size), np.zeros(self.coulomb.size)
        rc = plant_stuck_joints(M, h, base, b["cd"], self._Fc, sgn, stuck_j, ev.J, J_force, ev.drift, ev.value, v,
                                self.baumgarte, b["W"], ev.iw, b["FW"], out, f)  # fmt: skip
        if not rc > 1e-13:
            return None
        K = len(self.sliding)
        self.stick_force, self.stick_force_rows = f, f[stuck_j]
        self.contact_stick, self.contact_stick_force = np.zeros(K), np.zeros((K, 3))
        self.stick_ratio = float((np.abs(f) / self._Fc).max())  # (Coulomb joints exist here: no empty max)
        self.last_modes = modes
        return PlantState(out, n, r, rc)

    @property
    def has_coulomb(self) -> bool:
        """True when some joint or contact has Coulomb friction (modes, events)."""
        return bool(self.coulomb.size or self.sliding)

    def accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> PlantState:
        """q̈ and λ under the generalized force τ (nv) [N·m, N] at (q, v)."""
        try:  # (the compiled solve reads v and τ without a bounds check: a short one would be garbage)
            ok = q.shape == self._shapes[0] and v.shape == tau.shape == self._shapes[1]
        except AttributeError:  # a list
            ok = False
        if not ok:
            q, v, tau = self._checked(q, v, tau)
        ev, model, data = self.evaluator, self.model, self.data
        M = pin.crba(model, data, q)
        h = pin.nonLinearEffects(model, data, q, v)
        ev.pinocchio_pass(q, v)  # after CRBA/NLE, which may reuse data.J
        if self.friction:
            return self._accel_friction(q, v, tau, M, h)
        return self._solve(q, v, tau, M, h)

    def _checked(self, q, v, tau):
        """(q, v, τ) as float arrays, or a DimensionError naming the one of the wrong size."""
        self.system.check_state(q, v)
        tau = np.asarray(tau, dtype=float)
        if tau.shape != self._shapes[1] or not np.isfinite(tau).all():
            raise DimensionError(f"tau must be {self.n} finite numbers (the generalized force, nv), got shape {tau.shape}")
        return np.asarray(q, dtype=float), np.asarray(v, dtype=float), tau

    def _accel_mixed(self, q, v, tau, M, h, J_force=None, G=None, g=None) -> PlantState:
        r"""The KKT solve in NumPy: when some constraint rows are evaluated in NumPy, or with
        friction (the rows already evaluated).  ``J_force`` (r × nv, default Jφ) carries the
        constraint forces (J_eff with sliding friction: the matrix is not symmetric, LU);
        ``G`` (k × nv) adds stick rows G q̈ = ``g``, whose multipliers f (M q̈ + H = τ + J_forceᵀλ
        + Gᵀ f) go to :attr:`stick_force_rows`:

            [M  −J_forceᵀ  −Gᵀ] [q̈]   [τ − H]
            [Jφ      0      0 ] [λ] = [γ    ]
            [G       0      0 ] [f]   [g    ]"""
        ev = self.evaluator
        if J_force is None and G is None:
            ev.evaluate(q, v)
        n, r, wb = self._n, self._r, self.baumgarte
        J = ev.J
        Jf = J if J_force is None else J_force
        k = 0 if G is None else G.shape[0]
        act = self.active
        if act is not None:
            return self._accel_active(act, q, v, tau, M, h, J, Jf, G, g, k)
        if not k:  # compiled: the non-symmetric KKT by LU
            out = np.empty(n + 2 * r + 1)
            N = n + r
            rc = kkt_general(M, J, np.ascontiguousarray(Jf), ev.drift, ev.value, v, wb, tau - h,
                             ev.views[("f", L.F_W1)].reshape(N, N), ev.iw, ev.views[("f", L.F_FW)], out)  # fmt: skip
            self.stick_force_rows = np.zeros(0)
            return PlantState(out, n, r, rc)
        K = np.zeros((n + r + k, n + r + k))
        K[:n, :n], K[:n, n : n + r], K[n : n + r, :n] = M, -Jf.T, J
        if k:
            K[:n, n + r :], K[n + r :, :n] = -G.T, G
        gamma = -ev.drift - 2 * wb * (J @ v) - wb**2 * ev.value
        rhs = np.concatenate([tau - h, gamma, g if k else np.zeros(0)])
        x, rc = lu_solve(K, rhs)
        self._kkt_null = None
        if k and not rc > 1e-13:  # stick rows redundant with the constraints: q̈ is still unique
            U, sv, Vt = np.linalg.svd(K)  # one SVD: the least-squares x and the null space it leaves
            rank = int(np.count_nonzero(sv > 1e-10 * sv[0]))
            x = Vt[:rank].T @ ((U[:, :rank].T @ rhs) / sv[:rank])
            self._kkt_null = Vt[rank:].T  # the solutions x + N z: the forces' indeterminate split
            rc = lu_solve(K[: n + r, : n + r], rhs[: n + r])[1]  # the margin of the constraints themselves
        self._kkt_x = x
        self.stick_force_rows = x[n + r :]
        phi = ev.value
        return PlantState(np.concatenate([x[:n], x[n : n + r], phi, [np.abs(phi).max(initial=0.0)]]), n, r, rc)

    def _accel_active(self, act, q, v, tau, M, h, J, Jf, G, g, k) -> PlantState:
        """:meth:`_accel_mixed` on the active rows only (:meth:`set_active`): the KKT system of
        those rows; λ = 0 on the released ones; x (and the null space of redundant stick rows)
        laid out over all r rows, as :meth:`_feasible_split` reads them."""
        n, r, wb, ev = self._n, self._r, self.baumgarte, self.evaluator
        ra = act.size
        Ja, Jfa = J[act], Jf[act]
        K = np.zeros((n + ra + k, n + ra + k))
        K[:n, :n], K[:n, n : n + ra], K[n : n + ra, :n] = M, -Jfa.T, Ja
        if k:
            K[:n, n + ra :], K[n + ra :, :n] = -G.T, G
        gamma = -ev.drift[act] - 2 * wb * (Ja @ v) - wb**2 * ev.value[act]
        rhs = np.concatenate([tau - h, gamma, g if k else np.zeros(0)])
        xa, rc = lu_solve(K, rhs)
        null = None
        if k and not rc > 1e-13:  # stick rows redundant with the constraints (see _accel_mixed)
            U, sv, Vt = np.linalg.svd(K)
            rank = int(np.count_nonzero(sv > 1e-10 * sv[0]))
            xa = Vt[:rank].T @ ((U[:, :rank].T @ rhs) / sv[:rank])
            null = Vt[rank:].T
            rc = lu_solve(K[: n + ra, : n + ra], rhs[: n + ra])[1]
        keep = np.concatenate([np.arange(n), n + act, np.arange(n + r, n + r + k)])
        x = np.zeros(n + r + k)
        x[keep] = xa
        if null is not None:
            self._kkt_null = np.zeros((n + r + k, null.shape[1]))
            self._kkt_null[keep] = null
        else:
            self._kkt_null = None
        self._kkt_x = x
        self.stick_force_rows = x[n + r :]
        phi = ev.value
        worst = np.abs(phi[act]).max(initial=0.0)
        return PlantState(np.concatenate([x[:n], x[n : n + r], phi, [worst]]), n, r, rc)

    # ------------------------------------------------------------------ friction
    def contact_motion(self):
        """Per sliding contact (J_p (3 × nv), J̇_p q̇ (3), J_ω (3 × nv)), world-aligned, from the
        rows last evaluated."""
        ev = self.evaluator
        cached = self._motion
        if cached is not None and cached[0] is ev.F:  # views into the packed buffer: built once
            return cached[1]
        JL, ACC = ev.views[("f", L.F_JL)], ev.views[("f", L.F_ACC)]
        motion = [(JL[k, :3], ACC[k, :3], JL[k, 3:]) for k in self._slots]
        self._motion = (ev.F, motion)
        return motion

    def evaluate_rows(self, q, v):
        """The compiled rows (and the contact frames' Jacobians) evaluated at (q, q̇): one
        kinematics pass; returns the packed J_L the contacts' J_p are read from."""
        ev = self.evaluator
        ev.pinocchio_pass(q, v)
        ev.kernels.eval_packed(q, v, ev.Jw, ev.X, ev.I, ev.F)
        return ev.views[("f", L.F_JL)]

    def tangential_velocity(self, q, v) -> np.ndarray:
        """v_t (k × 3) [m/s] of the sliding contacts at (q, q̇) (one rows evaluation)."""
        self.evaluate_rows(q, v)
        return np.array([P @ (m[0] @ v) for P, m in zip(self._tangent, self.contact_motion())]).reshape(-1, 3)

    def _accel_friction(self, q, v, tau, M, h) -> PlantState:
        r"""The KKT solve with the joints' damping and Coulomb friction and the sliding contacts'
        Coulomb friction (see the module).

        With the modes frozen (:attr:`modes`) they are used as they are.  Otherwise a moving
        joint slips along sign(q̇_j), a moving contact along v_t/|v_t|, and those at rest (a
        joint with q̇_j = 0 and F_j > 0, a contact with |v_t| ≤ :data:`REST_SPEED`) are decided by
        an active set, slip first: each slips the way it would accelerate without its
        friction (a contact's direction iterated to its own tangential acceleration); then one
        that would accelerate against its ŝ sticks (a joint: a row q̈_j = 0; a contact: rows
        G q̈ = −(J̇_p q̇)_t on its tangent plane), and a stuck one whose stick force passes its
        bound (F_j; μ f_n) slips against it, until the modes are consistent.  For joints alone,
        consistent modes are the KKT point of the convex problem min ½q̈ᵀMq̈ − (τ − H − Dq̇)ᵀq̈ +
        Σ F_j|q̈_j| on Jφq̈ = γ, so q̈ is unique (λ and f may not be, where stuck joints,
        stuck contacts and constraints are redundant: then the split nearest the least-squares
        one that keeps every bound, :meth:`_feasible_split`)."""
        ev = self.evaluator
        ev.kernels.eval_packed(q, v, ev.Jw, ev.X, ev.I, ev.F)
        if ev.python:
            ev.python_rows(q, v)
        base = tau - self._D * v if self._D is not None else np.array(tau, dtype=float)
        if self._compiled_slip is not None and self.active is None:  # nothing sticks: one kernel
            ps = self._slipping_compiled(v, base, M, h)
            if ps is not None:
                return ps
        motion = self.contact_motion()
        K = len(self.sliding)
        moving, vdir = np.zeros(K, bool), np.zeros((K, 3))
        for k in range(K):
            x = self._tangent[k] @ (motion[k][0] @ v)
            speed = math.sqrt(x @ x)
            if speed > REST_SPEED:
                moving[k], vdir[k] = True, x / speed
        if self.modes is not None:
            if self._all_slipping(self.modes):
                return self._slipping(q, v, base, M, h, self.modes, motion, vdir, moving)
            return self._with_modes(q, v, base, M, h, self.modes, motion, vdir, moving)
        modes = FrictionModes(np.sign(v[self.coulomb]), moving.astype(float), vdir.copy())
        jrest, crest = modes.joints == 0, ~moving & ~self.released_sliding
        if not jrest.any() and not crest.any():
            if self._all_slipping(modes):
                return self._slipping(q, v, base, M, h, modes, motion, vdir, moving)
            return self._with_modes(q, v, base, M, h, modes, motion, vdir, moving)
        if K == 0:  # joints alone: the consistent modes are unique (a convex problem): from the last modes,
            for start in (self.last_modes.joints, np.zeros_like(modes.joints)):  # then all those at rest stuck
                warm = modes.copy()
                if start.size == jrest.size:
                    warm.joints[jrest] = start[jrest]
                ps = self._consistent(q, v, base, M, h, warm, motion, vdir, moving, jrest, crest)
                if ps is not None:
                    return ps
        # slip first: those at rest released (no friction), then each along its own acceleration
        ps = self._with_modes(q, v, base, M, h, modes, motion, vdir, moving, released=(jrest, crest))
        modes = self._rest_directions(modes, ps, motion, jrest, crest)
        return self._consistent(q, v, base, M, h, modes, motion, vdir, moving, jrest, crest, strict=False)

    def _consistent(self, q, v, base, M, h, modes, motion, vdir, moving, jrest, crest, strict: bool = True):
        """The active set from ``modes`` until the modes are consistent (see
        :meth:`_accel_friction`); ``strict``: None when it does not settle (the caller starts
        over from slip), else the last evaluation."""
        # released from a stick because its force passed the bound: it slips however slowly it starts
        j_broke, c_broke = np.zeros_like(jrest), np.zeros_like(crest)
        for _ in range(4 * (int(jrest.sum()) + int(crest.sum())) + 4):
            ps = self._with_modes(q, v, base, M, h, modes, motion, vdir, moving)
            qdd = ps.qdd
            j_against = jrest & (modes.joints != 0) & (qdd[self.coulomb] * modes.joints <= 0.0) & ~j_broke
            j_over = (modes.joints == 0) & (np.abs(self.stick_force) > self._Fc * (1.0 + 1e-12))
            c_against, c_turn, c_over = np.zeros_like(crest), np.zeros_like(crest), np.zeros_like(crest)
            new_dirs = modes.dirs.copy()
            for k, c in enumerate(self.sliding):
                if not crest[k]:
                    continue
                if modes.contacts[k]:
                    at = self._tangent[k] @ (motion[k][0] @ qdd + motion[k][1])
                    na = np.linalg.norm(at)
                    if c_broke[k]:
                        pass
                    elif na <= REST_ACCEL or at @ modes.dirs[k] <= 0.0:
                        c_against[k] = True
                    elif np.linalg.norm(at / na - modes.dirs[k]) > 1e-12:
                        c_turn[k], new_dirs[k] = True, at / na
                else:
                    c_over[k] = self.contact_stick[k] > 1.0 + 1e-12
            if not (j_against.any() or j_over.any() or c_against.any() or c_turn.any() or c_over.any()):
                return ps
            modes = modes.copy()
            if j_over.any() or c_over.any():  # release the worst stuck one, against its stick force
                jr = np.where(j_over, np.abs(self.stick_force) / self._Fc, -1.0)
                cr = np.where(c_over, self.contact_stick, -1.0)
                if jr.max(initial=-1.0) >= cr.max(initial=-1.0):
                    i = int(np.argmax(jr))
                    modes.joints[i], j_broke[i] = -np.sign(self.stick_force[i]), True
                else:
                    i = int(np.argmax(cr))
                    ft = self.contact_stick_force[i]
                    modes.contacts[i], modes.dirs[i], c_broke[i] = 1.0, -ft / np.linalg.norm(ft), True
            elif j_against.any() or c_against.any():  # stick one at a time, the worst first: slip is kept
                qs = qdd[self.coulomb] * modes.joints  # where it stays consistent (with a sliding contact
                jw = np.where(j_against, qs, np.inf)  # the modes need not be unique)
                if j_against.any() and (not c_against.any() or jw.min() <= 0.0):
                    modes.joints[int(np.argmin(jw))] = 0.0
                else:
                    modes.contacts[int(np.argmax(c_against))] = 0.0
            else:
                modes.dirs[c_turn] = new_dirs[c_turn]
        return None if strict else ps

    def _rest_directions(self, modes, ps, motion, jrest, crest):
        """The slip-first guess: each at rest slips along its acceleration without friction."""
        modes = modes.copy()
        qdd = ps.qdd
        modes.joints[jrest] = np.sign(qdd[self.coulomb][jrest])
        for k in np.flatnonzero(crest):
            at = self._tangent[k] @ (motion[k][0] @ qdd + motion[k][1])
            na = np.linalg.norm(at)
            modes.contacts[k], modes.dirs[k] = (1.0, at / na) if na > REST_ACCEL else (0.0, np.zeros(3))
        return modes

    def _all_slipping(self, modes) -> bool:
        """True when ``modes`` stick nothing (every Coulomb joint and every held sliding contact
        slips) and the rows are compiled: :meth:`_slipping` then solves them."""
        if self.evaluator.python or (self.coulomb.size and not modes.joints.all()):
            return False
        return not self.sliding or bool(modes.contacts.all()) or bool(np.all((modes.contacts != 0) | self.released_sliding))

    def _slipping(self, q, v, base, M, h, modes, motion, vdir, moving) -> PlantState:
        """:meth:`_with_modes` where nothing sticks (:meth:`_all_slipping`), the frozen piece's
        common case, without its stick rows: τ − F ŝ on the joints, J_eff on the contacts, one
        KKT solve; no stick force."""
        cd = self.coulomb
        tau_eff = base.copy()
        if cd.size:
            tau_eff[cd] -= self._Fc * modes.joints
        ev = self.evaluator
        J_force = ev.J
        if self.sliding:
            J_force = self._J_force
            np.copyto(J_force, ev.J)
            frozen = self.modes is not None
            for k, c in enumerate(self.sliding):
                if self.released_sliding[k]:
                    continue
                Jp, _, Jw = motion[k]
                s = vdir[k] if moving[k] and (not frozen or vdir[k] @ modes.dirs[k] > 0.0) else modes.dirs[k]
                slide_rows(J_force, c, Jp, Jw, s)
            ps = self._accel_mixed(q, v, tau_eff, M, h, J_force=J_force)
        else:
            ps = self._solve(q, v, tau_eff, M, h)
        self.stick_force = np.zeros(cd.size)
        K = len(self.sliding)
        self.contact_stick, self.contact_stick_force = np.zeros(K), np.zeros((K, 3))
        self.stick_ratio = 0.0
        self.last_modes = modes
        return ps

    def _with_modes(self, q, v, base, M, h, modes, motion, vdir, moving, released=None) -> PlantState:
        """The KKT solve with the friction in ``modes``: a slipping joint −F_j ŝ_j, a stuck one a
        row q̈_j = 0; a slipping contact J_eff (ŝ its velocity's direction while it moves, else
        the mode's), a stuck one its tangent rows; ``released`` (joints, contacts at rest):
        neither, frictionless.  Records the modes, the stick forces and their largest ratio to
        the bound."""
        cd, Fc = self.coulomb, self._Fc
        jr = np.zeros(cd.size, bool) if released is None else released[0]
        cr = np.zeros(len(self.sliding), bool) if released is None else released[1]
        stuck_j = (modes.joints == 0) & ~jr
        ev = self.evaluator
        J_force, stuck_c = ev.J, []
        if self.sliding:  # J_eff on the slipping contacts; the stuck ones
            J_force = ev.J.copy()
            for k, c in enumerate(self.sliding):
                if cr[k] or self.released_sliding[k]:
                    continue
                if modes.contacts[k]:  # frozen, it keeps to its half-plane: past v_t = 0 it still opposes dirs
                    Jp, _, Jw = motion[k]
                    frozen = self.modes is not None
                    s = vdir[k] if moving[k] and (not frozen or vdir[k] @ modes.dirs[k] > 0.0) else modes.dirs[k]
                    slide_rows(J_force, c, Jp, Jw, s)
                else:
                    stuck_c.append(k)
        if self._compiled_stuck is not None and self.active is None and not stuck_c and stuck_j.any():
            ps = self._stuck_compiled(v, base, M, h, modes, jr, stuck_j, J_force)  # (no contact stuck: compiled)
            if ps is not None:
                return ps
        tau_eff = base.copy()
        tau_eff[cd] -= Fc * np.where(jr, 0.0, modes.joints)
        rows, rhs, blocks = [], [], []
        for i in np.flatnonzero(stuck_j):
            e = np.zeros(self._n)
            e[cd[i]] = 1.0
            rows.append(e)
            rhs.append(0.0)
        for k in stuck_c:  # a stuck contact: the tangential acceleration's independent rows
            Jp, acc, _ = motion[k]
            U, sv, Vt = np.linalg.svd(self._tangent[k] @ Jp, full_matrices=False)
            keep = sv > 1e-9 * max(1.0, sv.max(initial=0.0))
            B = U[:, keep]  # world tangent directions it can move in
            blocks.append((k, B, len(rows)))
            for d in range(B.shape[1]):
                rows.append(B[:, d] @ Jp)
                rhs.append(-float(B[:, d] @ acc))
        G = np.array(rows).reshape(-1, self._n) if rows else None
        if G is None and not self.sliding and not ev.python:
            ps = self._solve(q, v, tau_eff, M, h)
            f_rows = np.zeros(0)
        else:
            ps = self._accel_mixed(q, v, tau_eff, M, h, J_force=J_force, G=G, g=np.array(rhs))
            f_rows = self.stick_force_rows
        null = self._kkt_null if G is not None else None
        if null is not None and null.shape[1]:  # an indeterminate split: one that keeps every bound, if any
            x = self._feasible_split(null, blocks, stuck_j)
            if x is not None:
                n, r = self._n, self._r
                ps = PlantState(np.concatenate([x[:n], x[n : n + r], ps.phi, [ps.violation]]), n, r, ps.rcond)
                f_rows = self.stick_force_rows = x[n + r :]
        f = np.zeros(cd.size)
        f[stuck_j] = f_rows[: int(stuck_j.sum())]
        self.stick_force = f
        self.contact_stick = np.zeros(len(self.sliding))
        self.contact_stick_force = np.zeros((len(self.sliding), 3))
        ratio = float(np.max(np.abs(f) / Fc, initial=0.0)) if cd.size else 0.0
        for k, B, i0 in blocks:
            ft = B @ f_rows[i0 : i0 + B.shape[1]]
            c = self.sliding[k]
            fn = c.sigma * ps.lam[c.row]
            self.contact_stick_force[k] = ft
            self.contact_stick[k] = np.linalg.norm(ft) / max(c.mu * fn, 1e-300) if fn > 0 else np.inf
            ratio = max(ratio, self.contact_stick[k])
        self.stick_ratio = ratio
        self.last_modes = modes
        return ps

    def _feasible_split(self, null, blocks, stuck_j, sides: int = 16):
        r"""The KKT solution x + N z (N: ``null``, the directions the forces are indeterminate in)
        nearest the least-squares one in ‖z‖₁ that keeps every stuck joint's force within ±F_j and
        every stuck contact's within its cone, |f_t| ≤ μ f_n (inside the inscribed ``sides``-gon
        of a two-dimensional tangent plane: cos(π/16) = 0.981 of it), and its normal force ≥ 0:
        an LP (HiGHS).  None when the least-squares split keeps them already, or none does
        (then a contact breaks away)."""
        n, r = self._n, self._r
        x0 = self._kkt_x
        f0, Nf = x0[n + r :], null[n + r :]
        rows_A, rows_b = [], []  # constraints a·z ≤ b
        nj = int(stuck_j.sum())
        Fc = self._Fc[stuck_j]
        for i in range(nj):
            for sg in (1.0, -1.0):  # ±f_j ≤ F_j
                rows_A.append(sg * Nf[i])
                rows_b.append(Fc[i] - sg * f0[i])
        for k, B, i0 in blocks:
            c = self.sliding[k]
            d = B.shape[1]
            an, bn = c.sigma * null[n + c.row], c.sigma * x0[n + c.row]  # f_n = an·z + bn
            rows_A.append(-an)  # f_n ≥ 0
            rows_b.append(bn)
            ang = 2 * np.pi * np.arange(sides) / sides
            dirs = np.array([[1.0], [-1.0]]) if d == 1 else np.column_stack([np.cos(ang), np.sin(ang)])
            scale = 1.0 if d == 1 else np.cos(np.pi / sides)
            for t in dirs:  # t·f_t ≤ μ cos(π/k) f_n
                rows_A.append(t @ Nf[i0 : i0 + d] - c.mu * scale * an)
                rows_b.append(c.mu * scale * bn - t @ f0[i0 : i0 + d])
        A, b = np.array(rows_A), np.array(rows_b)
        if (b >= -1e-12 * max(1.0, np.abs(b).max())).all():
            return None  # the least-squares split keeps every bound
        p = null.shape[1]
        if p == 1:  # one indeterminate direction: the interval of z that keeps every row, its point nearest 0
            a = A[:, 0]
            tiny = 1e-14 * max(1.0, np.abs(a).max())
            if ((np.abs(a) <= tiny) & (b < 0)).any():
                return None
            up, dn = a > tiny, a < -tiny
            hi = np.min(b[up] / a[up], initial=np.inf)
            lo = np.max(b[dn] / a[dn], initial=-np.inf)
            if lo > hi:
                return None
            return x0 + null[:, 0] * min(max(0.0, lo), hi)
        cost = np.concatenate([np.zeros(p), np.ones(p)])
        I = np.eye(p)
        A_ub = np.vstack([np.hstack([A, np.zeros((A.shape[0], p))]), np.hstack([I, -I]), np.hstack([-I, -I])])
        b_ub = np.concatenate([b, np.zeros(2 * p)])
        res = linprog(cost, A_ub, b_ub, [(None, None)] * p + [(0.0, None)] * p)
        if res.status != 0:
            return None
        return x0 + null @ res.x[:p]

    def friction_event(self, modes, q1, v1) -> bool:
        """An event in a piece integrated with ``modes`` frozen, at its end (q1, v1): a slipping
        joint whose q̇_j reached 0, a slipping contact whose v_t turned against the direction it
        started the piece with, or a stuck one whose stick force passed its bound (at the
        piece's last stage)."""
        if self.stick_ratio > 1.0 + 1e-12:
            return True
        cd = self.coulomb
        if cd.size and np.any((modes.joints != 0) & (modes.joints * v1[cd] <= 0.0)):
            return True
        if self.sliding and modes.contacts.any():  # (compiled: v_t·ŝ ≤ 0 on a slipping contact)
            JL = self.evaluate_rows(q1, v1)
            return slip_turned(v1, JL, self._slip_slots, self._slip_normals, modes.contacts, self.released_sliding, modes.dirs)
        return False

    def freeze(self, q, v) -> FrictionModes:
        """The last evaluation's modes, with a moving contact's direction set to its velocity's
        at (q, q̇): what a piece starting there is integrated with."""
        modes = self.last_modes.copy()
        if self.sliding:  # (compiled: ŝ = v_t/|v_t| where slipping and |v_t| > REST_SPEED)
            JL = self.evaluate_rows(q, v)
            slip_directions(v, JL, self._slip_slots, self._slip_normals, modes.contacts, REST_SPEED, modes.dirs)
        return modes

    def come_to_rest(self, q, v, modes):
        """At an event (q, q̇): the joints and contacts whose slip reached 0 set exactly at rest
        (a contact by the least change of q̇ that zeroes its v_t).  Returns (q̇, joints
        stopped, contacts stopped)."""
        cd = self.coulomb
        v = np.array(v, dtype=float)
        jstop = (modes.joints != 0) & (modes.joints * v[cd] <= 0.0)
        v[cd[jstop]] = 0.0
        cstop = np.zeros(len(self.sliding), bool)
        if self.sliding:
            vt = self.tangential_velocity(q, v)
            cstop = ((modes.contacts != 0) & (np.einsum("kd,kd->k", vt, modes.dirs) <= 0.0) | (modes.contacts == 0)) & ~self.released_sliding
            for k in np.flatnonzero(cstop):
                v = self.stop_contact(k, v)
        return v, jstop, cstop

    def stop_contact(self, k, v):
        """q̇ with contact k's tangential velocity removed (the least change in the M⁻¹-free,
        Euclidean sense along its rows)."""
        Jp = self.contact_motion()[k][0]
        Jt = self._tangent[k] @ Jp
        return v - np.linalg.pinv(Jt) @ (Jt @ v)

    def _solve(self, q, v, tau, M, h) -> PlantState:
        """The KKT solve under τ (compiled rows, or mixed)."""
        ev = self.evaluator
        if ev.python or self.active is not None:
            return self._accel_mixed(q, v, tau, M, h)
        out = np.empty(self._n + 2 * self._r + 1)
        rc = ev.kernels.plant_kkt(q, v, tau, M, h, self.baumgarte, ev.Jw, ev.X, ev.I, ev.F, ev.iw, out)
        if ev.expressions:  # an expression row undefined at q (NaN): its error names the point
            ev.explain(q, v)
        return PlantState(out, self._n, self._r, rc)

    def outputs(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ψ(q), Jψ q̇) of the plant's outputs: the true outputs, for recording."""
        if self._outputs is None:
            self._outputs = Evaluator(self.robot, self.system.outputs)
        ev = self._outputs
        ev.evaluate(q, v)
        return ev.value.copy(), ev.J @ v


def plastic_impact(model, q: np.ndarray, v_minus: np.ndarray, J: np.ndarray, data=None):
    r"""The plastic impact map over the rows J (k × nv) active after a touchdown:

    .. math::
        v^+ = v^- - M^{-1} J^\top (J M^{-1} J^\top)^{-1} J v^-,\qquad
        \Lambda = -(J M^{-1} J^\top)^{-1} J v^-,\qquad
        \Delta KE = \tfrac12 (v^- - v^+)^\top M (v^- - v^+) \ge 0,

    so J v⁺ = 0 and M (v⁺ − v⁻) = Jᵀ Λ (the impulse Λ [N·s, N·m·s] on the rows).  M from CRBA,
    solved by Cholesky (no M⁻¹).  Returns (v⁺, Λ, ΔKE [J])."""
    import scipy.linalg

    data = model.createData() if data is None else data
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    c = scipy.linalg.cho_factor(M)
    MiJt = scipy.linalg.cho_solve(c, J.T)
    Lam = -np.linalg.solve(J @ MiJt, J @ v_minus)
    dv = MiJt @ Lam
    return v_minus + dv, Lam, 0.5 * float(dv @ M @ dv)
