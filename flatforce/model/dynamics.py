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

import numpy as np
import pinocchio as pin

from .evaluator import Evaluator
from .joint_dynamics import JointDynamics
from ..kernels import layout as L
from ..linalg import lu_solve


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
        #: frozen Coulomb modes over :attr:`coulomb` (+1/−1 slipping, 0 stuck), or None: decided
        #: at each evaluation from q̇ (sign while moving, the active set at rest)
        self.modes: np.ndarray | None = None
        #: the modes and the stick torques f [N·m] of the last evaluation, and max |f_j| / F_j
        self.last_modes = np.sign(np.zeros(self.coulomb.size))
        self.stick_force = np.zeros(self.coulomb.size)
        self.stick_ratio = 0.0

    def accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> PlantState:
        """q̈ and λ under the generalized force τ (nv) [N·m, N] at (q, v)."""
        ev, model, data = self.evaluator, self.model, self.data
        M = pin.crba(model, data, q)
        h = pin.nonLinearEffects(model, data, q, v)
        ev.pinocchio_pass(q, v)  # after CRBA/NLE, which may reuse data.J
        if self._D is not None:
            return self._accel_joint_dynamics(q, v, tau, M, h)
        if ev.python:
            return self._accel_mixed(q, v, tau, M, h)
        out = np.empty(self._n + 2 * self._r + 1)
        rc = ev.kernels.plant_kkt(q, v, tau, M, h, self.baumgarte, ev.Jw, ev.X, ev.I, ev.F, ev.iw, out)
        return PlantState(out, self._n, self._r, rc)

    def _accel_mixed(self, q, v, tau, M, h, stuck=None) -> PlantState:
        """The same KKT solve when some constraint rows are evaluated in NumPy (or are
        already, ``stuck`` not None); ``stuck`` adds a row q̈_j = 0 per velocity coordinate j
        in it, whose multipliers (the stick torques f, M q̈ + H = τ + Jφᵀλ + Σ f_j e_j) go
        to :attr:`stick_force_rows`."""
        ev = self.evaluator
        if stuck is None:
            ev.evaluate(q, v)
            stuck = ()
        elif ev.python:
            ev.python_rows(q, v)
        n, r, wb = self._n, self._r, self.baumgarte
        k = len(stuck)
        J = ev.J
        K = np.zeros((n + r + k, n + r + k))
        K[:n, :n], K[:n, n : n + r], K[n : n + r, :n] = M, J.T, J
        for i, j in enumerate(stuck):
            K[n + r + i, j] = K[j, n + r + i] = 1.0
        gamma = -ev.drift - 2 * wb * (J @ v) - wb**2 * ev.value
        rhs = np.concatenate([tau - h, gamma, np.zeros(k)])
        x, rc = lu_solve(K, rhs)
        if k and not rc > 1e-13:  # stuck joints redundant with the constraints: q̈ is still unique
            x = np.linalg.lstsq(K, rhs, rcond=None)[0]
            rc = lu_solve(K[: n + r, : n + r], rhs[: n + r])[1]  # the margin of the constraints themselves
        self.stick_force_rows = -x[n + r :]
        phi = ev.value
        return PlantState(np.concatenate([x[:n], -x[n : n + r], phi, [np.abs(phi).max(initial=0.0)]]), n, r, rc)

    def _accel_joint_dynamics(self, q, v, tau, M, h) -> PlantState:
        r"""The KKT solve with the joints' damping and Coulomb friction (see the module).

        With the modes frozen (:attr:`modes`) they are used as they are.  Otherwise a moving
        joint slips along sign(q̇_j), and the joints at rest (q̇_j = 0, F_j > 0) are decided by
        an active set, slip first: each at rest slips the way it would accelerate without its
        friction; then a slipping one whose q̈_j turns against its ŝ_j sticks (a row q̈_j = 0),
        and a stuck one whose stick torque passes F_j slips against the excess
        (ŝ_j = −sign f_j), until the modes are consistent.  Consistent modes are the KKT point
        of the convex problem min ½q̈ᵀMq̈ − (τ − H − Dq̇)ᵀq̈ + Σ F_j|q̈_j| on Jφq̈ = γ, so q̈ is
        the unique Coulomb solution (λ and f may not be, where stuck joints and constraints
        are redundant: then the least-squares ones)."""
        cdofs, Fc = self.coulomb, self._Fc
        base = tau - self._D * v
        frozen = self.modes is not None
        modes = self.modes if frozen else np.sign(v[cdofs])
        if not cdofs.size or (modes != 0).all():
            return self._with_modes(q, v, base, M, h, modes)
        if frozen:
            return self._with_modes(q, v, base, M, h, modes)
        rest = modes == 0
        free = modes.copy()  # the joints at rest without their friction: which way would they go?
        ps = self._with_modes(q, v, base, M, h, free, released=rest)
        modes = np.where(rest, np.sign(ps.qdd[cdofs]), modes)
        for _ in range(2 * int(rest.sum()) + 2):
            ps = self._with_modes(q, v, base, M, h, modes)
            qdd_c, f = ps.qdd[cdofs], self.stick_force
            against = rest & (modes != 0) & (qdd_c * modes <= 0.0)
            over = (modes == 0) & (np.abs(f) > Fc * (1.0 + 1e-12))
            if not against.any() and not over.any():
                break
            if over.any():
                k = int(np.argmax(np.where(over, np.abs(f) / Fc, -1.0)))
                modes = modes.copy()
                modes[k] = -np.sign(f[k])
            else:
                modes = np.where(against, 0.0, modes)
        return ps

    def _with_modes(self, q, v, base, M, h, modes, released=None) -> PlantState:
        """The KKT solve with the Coulomb coordinates in ``modes`` (±1 slipping: −F_j ŝ_j in
        the force; 0 stuck: a row q̈_j = 0; ``released``: neither, frictionless), recording the
        modes, the stick torques and their largest ratio |f_j| / F_j."""
        cdofs, Fc = self.coulomb, self._Fc
        tau_eff = base.copy()
        tau_eff[cdofs] -= Fc * modes
        stuck = (modes == 0) if released is None else (modes == 0) & ~released
        self.last_modes = modes
        f = np.zeros(cdofs.size)
        if not stuck.any():
            ps = self._solve(q, v, tau_eff, M, h)
        else:
            ev = self.evaluator
            ev.kernels.eval_packed(q, v, ev.Jw, ev.X, ev.I, ev.F)
            ps = self._accel_mixed(q, v, tau_eff, M, h, stuck=list(cdofs[stuck]))
            f[stuck] = self.stick_force_rows
        self.stick_force = f
        self.stick_ratio = float(np.max(np.abs(f) / Fc, initial=0.0)) if cdofs.size else 0.0
        return ps

    def _solve(self, q, v, tau, M, h) -> PlantState:
        """The KKT solve under τ (compiled rows, or mixed)."""
        ev = self.evaluator
        if ev.python:
            return self._accel_mixed(q, v, tau, M, h)
        out = np.empty(self._n + 2 * self._r + 1)
        rc = ev.kernels.plant_kkt(q, v, tau, M, h, self.baumgarte, ev.Jw, ev.X, ev.I, ev.F, ev.iw, out)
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
