r"""The flatness-based tracking law (2.12) as two linear solves.

Given the state (q, q̇) and the reference ζ = (ψ_ref, λ̂_ref):

1. chart acceleration: with e = ψ − ψ_ref and ė = Jψ q̇ − ψ̇_ref, the wanted
   ξ̈* = (0, ψ̈_ref − Λ1 ė − Λ0 e); solve  [Jφ; Jψ] q̈* = ξ̈* − J̇ q̇  (n × n);
2. dynamics:  b = RNEA(q, q̇, q̈*) = M q̈* + H;
3. split:  solve  [Jφᵀ R̄  P] (λ̄, τ̄) = b − Jφᵀ R̂ λ̂_ref  (n × n).

Then τ = P τ̄ and the predicted contact force is λ = R̄ λ̄ + R̂ λ̂_ref.  No M⁻¹, no
force sensor: the plant, driven by τ̄, has q̈ = q̈*, hence ë + Λ1 ė + Λ0 e = 0 (2.14)
and λ̂ = λ̂_ref (2.13).  Each solve is an LU factorisation whose reciprocal condition
number (LAPACK ``gecon``, 1-norm) is returned so callers can watch the controller's
health; below ``singular_tol`` the step raises instead of returning huge torques.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from .errors import ChartSingularError, DimensionError, NonOrthogonalityError
from .gains import Gains
from .reference import BoundReference, Reference, ReferenceSample
from .structure import ForceSplit


@dataclass
class ControlOutput:
    r"""One evaluation of the law.

    Attributes:
        tau: generalized force P τ̄ (nv) [N·m, N].
        tau_bar: actuator efforts τ̄ (l).
        lambda_expected: predicted constraint force λ = R̄ λ̄ + R̂ λ̂_ref (r) [N, N·m].
        lambda_bar: λ̄ (n − l), the forces that follow.
        lambda_hat_ref: λ̂_ref (r − n + l), the tracked forces' reference.
        psi, psi_ref, psi_ref_dot: output, its reference and ψ̇_ref; error e = ψ − ψ_ref, e_dot = ė.
        qdd: the commanded acceleration q̈* (nv).
        phi: constraint value φ(q) (r).
        rcond_chart, rcond_split: health of [Jφ; Jψ] and [Jφᵀ R̄  P] (1-norm reciprocal
            condition estimates, 1 = perfect, 0 = singular).
    """

    tau: np.ndarray
    tau_bar: np.ndarray
    lambda_expected: np.ndarray
    lambda_bar: np.ndarray
    lambda_hat_ref: np.ndarray
    psi: np.ndarray
    psi_ref: np.ndarray
    psi_ref_dot: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    qdd: np.ndarray
    phi: np.ndarray
    rcond_chart: float
    rcond_split: float


def _lu_solve(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Solve A x = b by LU (LAPACK getrf/getrs) and return (x, 1-norm reciprocal condition
    estimate from gecon); a singular A gives (NaN, 0)."""
    if A.shape[0] == 0:
        return np.zeros(0), 1.0
    lu, piv, info = lapack.dgetrf(A)
    if info != 0:
        return np.full(A.shape[0], np.nan), 0.0
    rcond, _ = lapack.dgecon(lu, np.abs(A).sum(axis=0).max(), norm="1")
    x, _ = lapack.dgetrs(lu, piv, b)
    return x, float(rcond)


class FlatController:
    r"""Feedback-linearizing position/force tracking controller of Theorem 2.

    Args:
        system: the :class:`~flatforce.ConstrainedSystem` (the controller's model).
        reference: a :class:`~flatforce.Reference` naming one signal per output row and
            per tracked force row (λ̂).
        gains: :class:`~flatforce.Gains` (Λ0, Λ1 SPD).
        split: the R̄/R̂ choice; default: the system's ``controlled_forces`` or, when
            ``"auto"``, the choice at ``q_split`` (or at the first state the controller
            sees), then frozen (:attr:`split`).
        singular_tol: reciprocal condition below which a step raises
            :class:`ChartSingularError` / :class:`NonOrthogonalityError`.

    Call ``ctrl(t, q, v)`` → :class:`ControlOutput`.
    """

    def __init__(
        self,
        system,
        reference: Reference | BoundReference,
        gains: Gains,
        split: ForceSplit | None = None,
        q_split: np.ndarray | None = None,
        singular_tol: float = 1e-9,
    ):
        self.system = system
        self.gains = gains
        m = system.n - system.r
        self.lambda0, self.lambda1 = gains.matrices(m)
        self.singular_tol = float(singular_tol)
        self._reference_spec = reference
        self.reference: BoundReference | None = None
        self.data = system.model.createData()
        self.split: ForceSplit | None = None
        if split is not None:
            self._set_split(split)
        elif q_split is not None:
            self._set_split(system.force_split(q_split))
        elif system.controlled_forces is not None or system.n - system.l in (0, system.r):
            # the split does not depend on q: fix it (and bind the reference) now; its
            # rank is checked at every step by the solve's condition number
            rows = system.constraint_rows
            if system.controlled_forces is not None:
                hat = system.controlled_forces
            else:
                hat = rows if system.n == system.l else []
            rhat = tuple(rows.index(h) for h in hat)
            self._set_split(ForceSplit(tuple(i for i in range(len(rows)) if i not in rhat), rhat, tuple(rows)))

    def _set_split(self, split: ForceSplit) -> None:
        sysm = self.system
        if len(split.rbar) != sysm.n - sysm.l or len(split.rows) != sysm.r:
            raise DimensionError(
                f"force split has {len(split.rbar)} following rows for n - l = {sysm.n - sysm.l}"
            )
        self.split = split
        Jt_sel = np.eye(sysm.r)
        self._Rbar, self._Rhat = Jt_sel[:, list(split.rbar)], Jt_sel[:, list(split.rhat)]
        ref = self._reference_spec
        self.reference = (
            ref.bind(sysm.output_rows, split.hat_names) if isinstance(ref, Reference) else ref
        )

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> ControlOutput:
        if self.split is None:
            self._set_split(self.system.force_split(q))
        state = self.system.kinematics(q, v, self.data)
        return self.law(state, self.reference(t))

    def law(self, st, ref: ReferenceSample) -> ControlOutput:
        r"""(2.12) at a :class:`~flatforce.system.ChartState` and a reference sample."""
        sysm = self.system
        e = st.psi - ref.psi
        ed = st.J_psi @ st.v - ref.dpsi
        xi_dd = np.concatenate([np.zeros(sysm.r), ref.ddpsi - self.lambda1 @ ed - self.lambda0 @ e])
        qdd, rc_chart = _lu_solve(st.J_chart, xi_dd - st.drift_chart)
        if rc_chart < self.singular_tol:
            raise ChartSingularError(
                f"chart [Jphi; Jpsi] singular at q = {np.round(st.q, 6).tolist()}: "
                f"reciprocal condition {rc_chart:.3g} < {self.singular_tol:g}",
                rcond=rc_chart,
            )
        b = pin.rnea(sysm.model, self.data, st.q, st.v, qdd)
        A = np.hstack([st.J_phi.T @ self._Rbar, sysm.actuation.P])
        rhs = b - st.J_phi.T @ (self._Rhat @ ref.lam)
        x, rc_split = _lu_solve(A, rhs)
        if rc_split < self.singular_tol:
            raise NonOrthogonalityError(
                f"[Jphi^T Rbar P] singular at q = {np.round(st.q, 6).tolist()} (following rows "
                f"{self.split.bar_names}, actuators {sysm.actuation.names}): reciprocal condition "
                f"{rc_split:.3g} < {self.singular_tol:g}",
                rcond=rc_split,
            )
        m_bar = sysm.n - sysm.l
        lam_bar, tau_bar = x[:m_bar], x[m_bar:]
        lam = self._Rbar @ lam_bar + self._Rhat @ ref.lam
        return ControlOutput(
            sysm.actuation.P @ tau_bar, tau_bar, lam, lam_bar, np.array(ref.lam), st.psi,
            np.array(ref.psi), np.array(ref.dpsi), e, ed, qdd, st.phi, rc_chart, rc_split,
        )  # fmt: skip
