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

It lives with the model, not with the simulator: it is the model's own dynamics (no time
stepping), used by the simulator (:mod:`flatforce.sim`), by the flat system's forward map
(:mod:`flatforce.planning.flatsys`) and fused into the law's step
(:meth:`~flatforce.FlatController.step_and_plant`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .evaluator import Evaluator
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

    def accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> PlantState:
        """q̈ and λ under the generalized force τ (nv) [N·m, N] at (q, v)."""
        ev, model, data = self.evaluator, self.model, self.data
        M = pin.crba(model, data, q)
        h = pin.nonLinearEffects(model, data, q, v)
        ev.pinocchio_pass(q, v)  # after CRBA/NLE, which may reuse data.J
        if ev.python:
            return self._accel_mixed(q, v, tau, M, h)
        out = np.empty(self._n + 2 * self._r + 1)
        rc = ev.kernels.plant_kkt(q, v, tau, M, h, self.baumgarte, ev.Jw, ev.X, ev.I, ev.F, ev.iw, out)
        return PlantState(out, self._n, self._r, rc)

    def _accel_mixed(self, q, v, tau, M, h) -> PlantState:
        """The same KKT solve when some constraint rows are evaluated in NumPy."""
        ev = self.evaluator
        ev.evaluate(q, v)
        n, r, wb = self._n, self._r, self.baumgarte
        J = ev.J
        K = np.zeros((n + r, n + r))
        K[:n, :n], K[:n, n:], K[n:, :n] = M, J.T, J
        gamma = -ev.drift - 2 * wb * (J @ v) - wb**2 * ev.value
        x, rc = lu_solve(K, np.concatenate([tau - h, gamma]))
        phi = ev.value
        return PlantState(np.concatenate([x[:n], -x[n:], phi, [np.abs(phi).max(initial=0.0)]]), n, r, rc)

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
