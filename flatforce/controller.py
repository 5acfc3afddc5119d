r"""The flatness-based tracking law (2.12) as two linear solves.

Given the state (q, q̇) and the reference ζ = (ψ_ref, λ̂_ref):

1. chart acceleration: with e = ψ − ψ_ref and ė = Jψ q̇ − ψ̇_ref, the wanted
   ξ̈* = (0, ψ̈_ref − Λ1 ė − Λ0 e); solve  [Jφ; Jψ] q̈* = ξ̈* − J̇ q̇  (n × n);
2. dynamics:  b = RNEA(q, q̇, q̈*) = M q̈* + H;
3. split:  solve  [Jφᵀ R̄  P] (λ̄, τ̄) = b − Jφᵀ R̂ λ̂_ref  (n × n).

Then τ = P τ̄ and the predicted contact force is λ = R̄ λ̄ + R̂ λ̂_ref.  No M⁻¹, no
force sensor: the plant, driven by τ̄, has q̈ = q̈*, hence ë + Λ1 ė + Λ0 e = 0 (2.14)
and λ̂ = λ̂_ref (2.13).  Each solve returns its margin rcond₁ (:mod:`flatforce.margins`);
below ``min_margin`` the step raises instead of returning huge torques.

The step runs compiled (:mod:`flatforce.kernels.step`): one Pinocchio pass
(``computeJointJacobians``; J_w and the joint placements read in place, J̇_w formed in the
kernel), a kernel for rows + reference + first solve, RNEA, a kernel for the second solve.  :meth:`law_numpy`
is the same law in NumPy, the compiled path's test oracle (``backend="numpy"``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from .errors import ChartSingularError, DimensionError, GainsError, NonOrthogonalityError
from .evaluator import Evaluator
from .gains import Gains
from .kernels import layout as L
from .kernels.lu import det_sign as _nb_det_sign
from .kernels.lu import lu_solve as _nb_lu_solve
from .kernels.step import control_chart, control_split, control_split_plant, out_layout
from .linalg import det_sign, lu_solve
from .margins import MIN_MARGIN
from .plant import PlantState
from .reference import BoundReference, Reference, ReferenceSample
from .structure import ForceSplit


class ControlOutput:
    r"""One evaluation of the law; every field is a view into one vector owned by this object.

    Attributes:
        tau: generalized force P τ̄ (nv) [N·m, N].
        tau_bar: actuator efforts τ̄ (l).
        lambda_expected: the constraint force the law expects, λ = R̄ λ̄ + R̂ λ̂_ref (r) [N, N·m].
        lambda_bar: λ̄ (n − l), the forces that follow.
        lambda_hat_ref: λ̂_ref (r − n + l), the tracked forces' reference.
        psi, psi_ref, psi_ref_dot, psi_ref_ddot: output ψ, ψ_ref, ψ̇_ref, ψ̈_ref (n − r).
        e, e_dot: e = ψ − ψ_ref and ė = Jψ q̇ − ψ̇_ref.
        qdd: the commanded acceleration q̈* (nv).
        phi: constraint value φ(q) (r).
        rcond_chart, rcond_split: margins of [Jφ; Jψ] and [Jφᵀ R̄  P] (rcond₁).
        det_sign_chart, det_sign_split: the signs of their determinants (±1): a change
            between two evaluations is a crossing of the singular set.
    """

    __slots__ = ("_buf", "_lay")
    _FIELDS = ("tau", "tau_bar", "lambda_expected", "lambda_bar", "lambda_hat_ref", "psi",
               "psi_ref", "psi_ref_dot", "psi_ref_ddot", "e", "e_dot", "qdd", "phi")  # fmt: skip

    def __init__(self, buf: np.ndarray, layout: dict):
        self._buf, self._lay = buf, layout

    @classmethod
    def from_parts(cls, n: int, r: int, l: int, **parts) -> ControlOutput:
        lay, size = out_layout(n, r, l)
        buf = np.empty(size)
        for name, (a, b) in lay.items():
            buf[a:b] = parts[name]
        return cls(buf, lay)

    def _get(self, name):
        a, b = self._lay[name]
        return self._buf[a:b]

    rcond_chart = property(lambda s: float(s._buf[s._lay["rcond_chart"][0]]))
    rcond_split = property(lambda s: float(s._buf[s._lay["rcond_split"][0]]))
    det_sign_chart = property(lambda s: float(s._buf[s._lay["det_sign_chart"][0]]))
    det_sign_split = property(lambda s: float(s._buf[s._lay["det_sign_split"][0]]))

    def as_dict(self) -> dict:
        d = {k: self._get(k).copy() for k in self._FIELDS}
        d["rcond_chart"], d["rcond_split"] = self.rcond_chart, self.rcond_split
        d["det_sign_chart"], d["det_sign_split"] = self.det_sign_chart, self.det_sign_split
        return d

    def __repr__(self) -> str:
        return f"ControlOutput(tau={np.round(self.tau, 6).tolist()}, rcond_chart={self.rcond_chart:.3g}, rcond_split={self.rcond_split:.3g})"


for _name in ControlOutput._FIELDS:  # the vector fields, read-only views of the one buffer
    setattr(ControlOutput, _name, property(lambda s, _n=_name: s._get(_n)))


class ForceFeedback:
    r"""An outer loop on the tracked force rows, for when a force sensor exists:

        λ̂_cmd = λ̂_ref + K_p e + K_i ∫ e dt,   e = λ̂_ref − λ̂_meas,

    with anti-windup: the integral action is clamped to |K_i ∫ e dt| ≤ ``i_max`` [N].

    Stability.  The flat law makes the plant's force a static map of the command,
    λ̂_meas = G λ̂_cmd + d (G = I on the controller's own model; a model error moves G and d),
    and the sensor's sample is one control period T old.  Then
    e_k = (I − G) λ̂_ref − d − G (K_p e_{k−1} + K_i I_{k−1}),  I_k = I_{k−1} + T e_k,
    which converges to e = 0 (the force is tracked despite G ≠ I and d) iff both roots of

        z² − (1 − G K_p − T G K_i) z − G K_p

    lie inside the unit circle (scalar G; each eigenvalue of G for a matrix): for small T K_i,
    |G K_p| < 1 and 0 < T G K_i < 2 (1 + G K_p).  A proportional gain K_p ≥ 1 makes the loop
    oscillate against the sample delay; tests/test_perturbation.py checks the condition.

    Args:
        kp: K_p [1] (scalar or one per tracked row).
        ki: K_i [1/s].
        i_max: the clamp of the integral action [N].
    """

    def __init__(self, kp=0.0, ki=0.0, i_max: float = 1e3):
        self.kp, self.ki, self.i_max = np.asarray(kp, float), np.asarray(ki, float), float(i_max)
        if np.any(self.kp < 0) or np.any(self.ki < 0) or not self.i_max > 0:
            raise GainsError(f"force_feedback: kp, ki must be >= 0 and i_max > 0, got {kp}, {ki}, {i_max}")
        self.reset()

    def reset(self) -> None:
        self.e = self.integral = 0.0
        self.t_last = None

    def update(self, t: float, lam_ref: np.ndarray, lam_meas: np.ndarray) -> None:
        """Take a measurement λ̂_meas at time t [s]."""
        e = np.asarray(lam_ref, float) - np.asarray(lam_meas, float)
        if self.t_last is not None:
            self.integral = self.integral + e * (t - self.t_last)
            if np.any(self.ki > 0):
                cap = self.i_max / np.maximum(self.ki, 1e-300)
                self.integral = np.clip(self.integral, -cap, cap)
        self.e, self.t_last = e, t

    def command(self, lam_ref: np.ndarray) -> np.ndarray:
        """λ̂_cmd for the reference λ̂_ref."""
        return lam_ref + self.kp * self.e + self.ki * self.integral


@runtime_checkable
class Controller(Protocol):
    """What :func:`~flatforce.simulate` needs of a controller: its system (the model it
    uses), its force split (fixed when it is built) and ``ctrl(t, q, v) → ControlOutput``."""

    system: object
    split: ForceSplit

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> ControlOutput: ...


def fixed_split(system) -> ForceSplit | None:
    """The split when it cannot depend on q: rows named by the user, all rows tracked
    (l = n) or none (n − l = r); None when the automatic choice depends on q."""
    rows = system.constraint_rows
    if system.controlled_forces is not None:
        hat = system.controlled_forces
    elif system.n == system.l:
        hat = rows
    elif system.n - system.l == system.r:
        hat = []
    else:
        return None
    rhat = tuple(rows.index(h) for h in hat)
    return ForceSplit(tuple(i for i in range(len(rows)) if i not in rhat), rhat, tuple(rows))


class FlatController:
    r"""Feedback-linearizing position/force tracking controller of Theorem 2.

    Args:
        system: the :class:`~flatforce.ConstrainedSystem` (the controller's model).
        reference: a :class:`~flatforce.Reference` naming one signal per output row and
            per tracked force row (λ̂).
        gains: :class:`~flatforce.Gains` (Λ0, Λ1 SPD).
        split: the R̄/R̂ choice.  Default: fixed by the system when it can be (rows named in
            ``controlled_forces``, l = n, or n − l = r); otherwise the automatic choice at
            ``q_split``, or at the robot's reference posture moved onto φ = 0.  It is fixed
            here, when the controller is built, so the reference's force rows stay fixed.
        min_margin: smallest rcond₁ of the two solves; below it a step raises
            :class:`ChartSingularError` / :class:`NonOrthogonalityError`.
        backend: ``"compiled"`` (default) or ``"numpy"`` (the reference implementation).
        force_feedback: a :class:`ForceFeedback` outer loop on the tracked rows (needs a
            force measurement: ``simulate`` feeds it the plant's forces).

    Call ``ctrl(t, q, v)`` [s, nq, nv] → :class:`ControlOutput`.
    """

    def __init__(
        self,
        system,
        reference: Reference | BoundReference,
        gains: Gains,
        split: ForceSplit | None = None,
        q_split: np.ndarray | None = None,
        min_margin: float = MIN_MARGIN,
        backend: str = "compiled",
        force_feedback: ForceFeedback | None = None,
    ):
        if backend not in ("compiled", "numpy"):
            raise DimensionError(f"backend must be 'compiled' or 'numpy', got {backend!r}")
        self.system = system
        self.force_feedback = force_feedback
        self.gains = gains
        self.m = system.n - system.r
        self.Lambda0, self.Lambda1 = gains.matrices(self.m)
        self.min_margin = float(min_margin)
        self.backend = backend
        self.model = system.model
        if split is None and q_split is not None:
            split = system.force_split(q_split)
        if split is None:
            split = fixed_split(system)
        if split is None:
            from .planning import project_state

            q_ref, _ = project_state(system, system.robot.q_reference)
            split = system.force_split(q_ref)
        n, r, l = system.n, system.r, system.l
        if len(split.rbar) != n - l or len(split.rows) != r:
            raise DimensionError(f"force split has {len(split.rbar)} following rows for n - l = {n - l}")
        self.split = split
        eye = np.eye(r)
        self._Rbar, self._Rhat = eye[:, list(split.rbar)], eye[:, list(split.rhat)]
        self.reference = (
            reference.bind(system.output_rows, split.hat_names) if isinstance(reference, Reference) else reference
        )
        self._lay, self._nout = out_layout(n, r, l)
        self._qdd = self._lay["qdd"]
        self._build()

    # ------------------------------------------------------------------ compiled tables
    def _build(self) -> None:
        sysm, split = self.system, self.split
        n, r, l = sysm.n, sysm.r, sysm.l
        nb, nh, m = n - l, r - n + l, self.m
        rows, ext, terms, spar = self.reference.tables
        P = sysm.actuation.P
        prefactor = nb == 0 and n > 0
        lu2, piv2, rc2, sign2 = np.zeros((n, n)) if prefactor else np.zeros(0), None, 1.0, 1.0
        if prefactor:  # [Jφᵀ R̄  P] = P: factor it once
            lu2 = np.ascontiguousarray(P.T)
            iw = np.zeros(4 * n + 8, dtype=np.int32)
            rc2 = _nb_lu_solve(lu2, np.zeros(n), iw, np.zeros(4 * n + 2))
            piv2 = iw[4 : 4 + n].copy()
            sign2 = float(_nb_det_sign(lu2, piv2))

        def extra(pk, nrows):
            d = pk.dims
            d[L.D_R], d[L.D_M], d[L.D_L], d[L.D_NB], d[L.D_NH] = r, m, l, nb, nh
            d[L.D_NSIG], d[L.D_NTERMS], d[L.D_PREF] = len(ext), len(terms), int(prefactor)
            pk.ints(L.I_SROWS, rows)
            pk.ints(L.I_SEXT, ext)
            pk.ints(L.I_STERMS, terms)
            pk.ints(L.I_RBAR, split.rbar)
            pk.ints(L.I_RHAT, split.rhat)
            pk.floats(L.F_SPAR, spar)
            pk.floats(L.F_REF, np.zeros((3, len(ext))))
            pk.floats(L.F_L0, self.Lambda0)
            pk.floats(L.F_L1, self.Lambda1)
            pk.floats(L.F_PMAT, P)
            pk.floats(L.F_W1, np.zeros((n, n)))
            pk.floats(L.F_FW, np.zeros(4 * n + 2))
            pk.floats(L.F_LU2, lu2)
            pk.floats(L.F_RC2, [rc2, sign2])
            pk.floats(L.F_NT, np.zeros(3 * n + 1))  # Newton of the plan: q̇ = 0, δq, q̇, rcond₁

        self.evaluator = ev = Evaluator(sysm.robot, sysm.constraints + sysm.outputs, extra=extra)
        self.data = ev.data
        if prefactor:
            ev.iw[3 * n + 8 : 4 * n + 8] = piv2
        self._ref_view = ev.views[("f", L.F_REF)]
        self._ref_external = self.reference.external

    # ------------------------------------------------------------------ the step
    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> ControlOutput:
        fb = self.force_feedback
        if self.backend == "numpy":
            st = self.system.kinematics(q, v, self.data, backend="numpy")
            ref = self.reference(t)
            if fb is not None:
                ref.lam = fb.command(ref.lam)
            return self.law_numpy(st, ref)
        if fb is not None:  # λ̂ rows of the reference replaced by the outer loop's command
            S = self.reference.sample(float(t))
            m = self.system.n - self.system.r
            S[0, m:] = fb.command(S[0, m:])
            return self.step(t, q, v, S)
        return self.step(t, q, v)

    def step(self, t: float, q: np.ndarray, v: np.ndarray, ref: np.ndarray | None = None,
             factored: bool = False) -> ControlOutput:  # fmt: skip
        """The compiled step; ``ref`` (3 × rows: value, rate, acceleration of the ψ rows then
        the λ̂ rows) replaces the reference at t when given (plans sample it once).
        ``factored`` (the plan's Newton only): the chart's LU at this q is already in the work
        buffers."""
        out = np.empty(self._nout)
        self.step_into(t, q, v, ref, out, factored)
        return ControlOutput(out, self._lay)

    def step_into(self, t, q, v, ref, out: np.ndarray, factored: bool = False) -> None:
        """:meth:`step` writing the output vector (layout :func:`~flatforce.kernels.step.out_layout`)
        into ``out``, e.g. a row of a plan's table."""
        self._first_solve(t, q, v, ref, factored, out)
        self._second_solve(q, v, out)

    def _second_solve(self, q, v, out) -> None:
        """RNEA at q̈* (in ``out``) and the split solve into ``out``."""
        ev = self.evaluator
        a, b = self._qdd
        self.rnea = tau_dyn = pin.rnea(self.model, self.data, q, v, out[a:b])  # M q̈* + H
        rs = control_split(tau_dyn, ev.I, ev.F, ev.iw, out)
        if rs < self.min_margin:
            raise self._split_error(q, rs)

    def step_and_plant(self, t: float, q: np.ndarray, v: np.ndarray, plant) -> tuple[ControlOutput, PlantState]:
        """:meth:`step` and the plant's forward dynamics under its τ at the same (q, v), for a
        plant that shares this controller's rows (:meth:`Plant.shares_rows_with`): after RNEA
        and CRBA, one kernel does the law's second solve and the plant's KKT solve."""
        out = np.empty(self._nout)
        ev = self._first_solve(t, q, v, None, False, out)
        a, b = self._qdd
        pev = plant.evaluator
        self.rnea = tau_dyn = pin.rnea(self.model, self.data, q, v, out[a:b])
        M = pin.crba(self.model, self.data, q)
        res = np.empty(plant.size)
        rs, rc = control_split_plant(tau_dyn, M, v, plant.baumgarte, ev.I, ev.F, ev.iw, out, pev.I, pev.F, pev.iw, res)
        if rs < self.min_margin:
            raise self._split_error(q, rs)
        return ControlOutput(out, self._lay), PlantState(res, plant.n, plant.r, rc)

    def _first_solve(self, t, q, v, ref, factored, out) -> Evaluator:
        """The rows, the reference, e, ė and the chart solve q̈* into the output vector."""
        ev = self.evaluator
        ev.pinocchio_pass(q, v)
        compiled = not ev.python
        if not compiled:
            from .kernels.step import eval_packed

            eval_packed(q, v, ev.Jw, ev.X, ev.I, ev.F)
            ev.python_rows(q, v)
        flags = (1 if compiled else 0) | (4 if factored else 0)
        if ref is None:
            flags |= 2
            ref = self._ref_view
            for i in self._ref_external:
                ref[:, i] = self.reference.signals[i].derivatives(float(t))
        rc = control_chart(t, q, v, ev.Jw, ev.X, ev.I, ev.F, ev.iw, out, flags, ref)
        if rc < self.min_margin:
            raise self._chart_error(q, rc)
        return ev

    def _chart_error(self, q, rc) -> ChartSingularError:
        return ChartSingularError(
            f"chart [Jphi; Jpsi] singular at q = {np.round(q, 6).tolist()}: "
            f"margin (rcond_1) {rc:.3g} < {self.min_margin:g}",
            rcond=rc,
        )

    def _split_error(self, q, rs) -> NonOrthogonalityError:
        return NonOrthogonalityError(
            f"[Jphi^T Rbar P] singular at q = {np.round(q, 6).tolist()} (following rows "
            f"{self.split.bar_names}, actuators {self.system.actuation.names}): margin (rcond_1) "
            f"{rs:.3g} < {self.min_margin:g}",
            rcond=rs,
        )

    def law_numpy(self, st, ref: ReferenceSample) -> ControlOutput:
        r"""(2.12) in NumPy at a :class:`~flatforce.system.ChartState` and a reference sample:
        the compiled step's oracle."""
        sysm = self.system
        e = st.psi - ref.psi
        ed = st.J_psi @ st.v - ref.dpsi
        xi_dd = np.concatenate([np.zeros(sysm.r), ref.ddpsi - self.Lambda1 @ ed - self.Lambda0 @ e])
        qdd, rc_chart = lu_solve(st.J_chart, xi_dd - st.drift_chart)
        if rc_chart < self.min_margin:
            raise self._chart_error(st.q, rc_chart)
        b = pin.rnea(sysm.model, self.data, st.q, st.v, qdd)
        A = np.hstack([st.J_phi.T @ self._Rbar, sysm.actuation.P])
        rhs = b - st.J_phi.T @ (self._Rhat @ ref.lam)
        x, rc_split = lu_solve(A, rhs)
        if rc_split < self.min_margin:
            raise self._split_error(st.q, rc_split)
        m_bar = sysm.n - sysm.l
        lam_bar, tau_bar = x[:m_bar], x[m_bar:]
        lam = self._Rbar @ lam_bar + self._Rhat @ ref.lam
        return ControlOutput.from_parts(
            sysm.n, sysm.r, sysm.l, tau=sysm.actuation.P @ tau_bar, tau_bar=tau_bar,
            lambda_expected=lam, lambda_bar=lam_bar, lambda_hat_ref=ref.lam, psi=st.psi,
            psi_ref=ref.psi, psi_ref_dot=ref.dpsi, psi_ref_ddot=ref.ddpsi, e=e, e_dot=ed,
            qdd=qdd, phi=st.phi, rcond_chart=rc_chart, rcond_split=rc_split,
            det_sign_chart=det_sign(st.J_chart), det_sign_split=det_sign(A),
        )  # fmt: skip
