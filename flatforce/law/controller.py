r"""The flatness-based tracking law (2.12) as two linear solves.

Given the state (q, q̇) and the reference ζ = (ψ_ref, λ̂_ref):

1. chart acceleration: with e = ψ − ψ_ref and ė = Jψ q̇ − ψ̇_ref, the wanted
   ξ̈* = (0, ψ̈_ref − Λ1 ė − Λ0 e); solve  [Jφ; Jψ] q̈* = ξ̈* − J̇ q̇  (n × n);
2. dynamics:  b = RNEA(q, q̇, q̈*) = M q̈* + H, plus the joints' own dynamics when the model
   has them: b += D (q̇ + h q̈*) + F ŝ (:mod:`flatforce.model.joint_dynamics`);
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

import numpy as np
import pinocchio as pin

from ..errors import ChartSingularError, DimensionError, NonOrthogonalityError
from ..kernels import layout as L
from ..kernels.friction import control_split_ext, control_split_plant_ext
from ..kernels.lu import det_sign as _nb_det_sign
from ..kernels.lu import lu_solve as _nb_lu_solve
from ..kernels.step import control_split, control_split_plant, out_layout
from ..linalg import det_sign, lu_solve
from ..margins import MIN_MARGIN
from ..model.chart import project_state, wrap
from ..model.dynamics import REST_SPEED, PlantState
from ..model.evaluator import Evaluator
from ..model.joint_dynamics import JointDynamics, rest_sign
from ..model.sliding import REST_ACCEL, effective_jacobian, frame_motion, slip_direction, sliding_contacts
from ..model.structure import ForceSplit
from .feedback import ForceFeedback
from .gains import Gains
from .protocol import ControlOutput
from .reference import BoundReference, Reference, ReferenceSample


def initial_split(system, split: ForceSplit | None = None, q_split: np.ndarray | None = None,
                  slip_directions=None) -> ForceSplit:  # fmt: skip
    """R̄/R̂ for a controller, fixed when it is built: ``split`` when given; else the automatic
    choice at ``q_split`` (kept regular for the sliding contacts' ``slip_directions`` too:
    :meth:`~flatforce.ConstrainedSystem.force_split`); else the split the system fixes by itself
    (:meth:`~flatforce.ConstrainedSystem.fixed_split`); else the automatic choice at the
    robot's reference posture moved onto φ = 0."""
    if split is None and q_split is not None:
        split = system.force_split(q_split, slip_directions=slip_directions)
    if split is None:
        split = system.fixed_split()
    if split is None:
        q_ref, _ = project_state(system, system.robot.q_reference)
        split = system.force_split(q_ref)
    n, l, r = system.n, system.l, system.r
    if len(split.rbar) != n - l or len(split.rows) != r:
        raise DimensionError(f"force split has {len(split.rbar)} following rows for n - l = {n - l}")
    return split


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
        slip_directions: {sliding contact: directions ŝ (k × 3)} the automatic choice keeps
            [J_effᵀ R̄ P] regular for as well (a config's job passes the plan's).
        min_margin: smallest rcond₁ of the two solves; below it a step raises
            :class:`ChartSingularError` / :class:`NonOrthogonalityError`.
        backend: ``"compiled"`` (default) or ``"numpy"`` (the reference implementation).
        force_feedback: a :class:`ForceFeedback` outer loop on the tracked rows (needs a
            force measurement: ``simulate`` feeds it the plant's forces).
        rest_speed: below this joint speed [rad/s, m/s] the Coulomb friction is compensated in
            the direction of the commanded q̈* instead of sign(q̇) (0: only at exact rest, right
            for flatforce's own plant; a noisy or soft plant such as MuJoCo wants ~1e-3).
        damping_timestep: h [s] of a plant that takes joint damping and friction at the
            velocity its step ends with (MuJoCo's timestep): they are compensated as
            D (q̇ + h q̈*) and F sign(q̇ + h q̈*) (0: D q̇ and F sign(q̇), a continuous plant).

    The model's joint dynamics (``model.damping``, ``model.friction``; the armature is in
    Pinocchio's RNEA already) are compensated: b = RNEA + D (q̇ + h q̈*) + F ŝ
    (:mod:`flatforce.model.joint_dynamics`).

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
        rest_speed: float = 0.0,
        damping_timestep: float = 0.0,
        slip_directions=None,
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
        for what, x in (("rest_speed", rest_speed), ("damping_timestep", damping_timestep)):
            if not np.isfinite(x) or x < 0:
                raise DimensionError(f"{what} must be a finite number >= 0, got {x}")
        self.rest_speed, self.damping_timestep = float(rest_speed), float(damping_timestep)
        self.joint_dynamics = jd = JointDynamics.of(self.model)
        self._jd = (jd.damping, jd.friction) if jd.active else None  # None: RNEA alone (no joint dynamics)
        #: the sliding contacts (one-row contacts with μ): J_eff in the force columns
        self.sliding = sliding_contacts(system.constraints)
        self._ext = self._jd is not None or bool(self.sliding)  # the split with friction terms
        # a contact is at rest at or below the plant's rest speed (its v_t rounds to ~1e-17 there)
        self._slide_rest = max(self.rest_speed, REST_SPEED)
        self.split = split = initial_split(system, split, q_split, slip_directions)
        n, r, l = system.n, system.r, system.l
        eye = np.eye(r)
        self._Rbar, self._Rhat = eye[:, list(split.rbar)], eye[:, list(split.rhat)]
        self.reference = (
            reference.bind(system.output_rows, split.hat_names) if isinstance(reference, Reference) else reference
        )
        self._lay, self._nout = out_layout(n, r, l)
        self._shapes = ((system.robot.nq,), (n,))  # (q, v) as __call__ takes them without a check
        self._qdd = self._lay["qdd"]
        self._build()

    # ------------------------------------------------------------------ compiled tables
    def _build(self) -> None:
        """Once, when the controller is built: the tables the step's kernels read — the fused
        rows of φ then ψ (the chart), the reference's signal terms, Λ0 and Λ1, R̄/R̂ and P —
        and, when n = l (R̄ empty, so [Jφᵀ R̄  P] = P is constant), the LU factors of P, so that
        step 3 of the law is a back substitution."""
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
            pk.floats(L.F_PER, np.asarray(sysm.output_periods, dtype=float).reshape(m))  # wrapping outputs' periods
            if self._jd is not None:  # the joints' dynamics: (D, F, h, rest speed)
                d[L.D_JDYN] = 1
                pk.floats(L.F_JDYN, np.concatenate([*self._jd, [self.damping_timestep, self.rest_speed]]))
            ns = len(self.sliding)
            if ns:  # the sliding contacts: rows and frame slots (filled below), μσ, n, rest speed and acceleration
                d[L.D_NSL] = ns
                pk.ints(L.I_SLIDE, np.zeros((ns, L.SI_COLS)))
                pk.floats(L.F_SLIDE, [[c.mu * c.sigma, *c.normal, self._slide_rest, REST_ACCEL, 0.0, 0.0, 0.0, 0.0,
                                       *_tilt_columns(c)] for c in self.sliding])  # fmt: skip
                pk.floats(L.F_JSAVE, np.zeros((L.SL_ROWS * ns, n)))

        self.evaluator = ev = Evaluator(sysm.robot, sysm.constraints + sysm.outputs, extra=extra)
        self.data = ev.data
        if self.sliding:
            ev.views[("i", L.I_SLIDE)][:] = [[c.row, ev.frame_table.slot(c.frame_id), len(c.tilt_rows),
                                              *(list(c.tilt_rows) + [0, 0])[:2]] for c in self.sliding]  # fmt: skip
        if prefactor:
            ev.iw[3 * n + 8 : 4 * n + 8] = piv2
        self._ref_view = ev.views[("f", L.F_REF)]
        self._ref_external = self.reference.external

    @property
    def slip_reversals(self) -> int:
        """How many times the compiled law's sliding directions have turned back so far (every
        evaluation counts, stages and plans included): where it changes, [J_effᵀ R̄  P] jumps, and
        a sign change of its determinant there is no crossing of a singular set."""
        if not self.sliding:
            return 0
        return int(self.evaluator.views[("f", L.F_SLIDE)][:, 9].sum())

    # ------------------------------------------------------------------ the step
    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> ControlOutput:
        try:  # (the compiled step reads v without a bounds check: a short one would be garbage)
            ok = q.shape == self._shapes[0] and v.shape == self._shapes[1]
        except AttributeError:  # a list
            ok = False
        if not ok:  # a list, or a wrong size: a DimensionError naming it, not Pinocchio's
            self.system.check_state(q, v)
            q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        if self.backend == "numpy":
            st = self.system.kinematics(q, v, self.data, backend="numpy")
            ref = self.reference(t)
            if self.force_feedback is not None:
                ref.lam = self.force_feedback.command(ref.lam)
            return self.law_numpy(st, ref)
        return self.step(t, q, v, self._commanded(t))

    def _commanded(self, t: float) -> np.ndarray | None:
        """The reference sample at t with the λ̂ rows replaced by the force-feedback loop's
        command, or None (no loop: the step evaluates the reference itself)."""
        fb = self.force_feedback
        if fb is None:
            return None
        S = self.reference.sample(float(t))
        S[0, self.m :] = fb.command(S[0, self.m :])
        return S

    def step(self, t: float, q: np.ndarray, v: np.ndarray, ref: np.ndarray | None = None,
             factored: bool = False) -> ControlOutput:  # fmt: skip
        """The compiled step, for (q, v) float arrays of the model's sizes, unchecked (calling the
        law, ``ctrl(t, q, v)``, checks them); ``ref`` (3 × rows: value, rate, acceleration of the ψ rows then
        the λ̂ rows) replaces the reference at t when given (plans sample it once).
        ``factored`` (the plan's Newton only): the chart's LU at this q is already in the work
        buffers."""
        out = np.empty(self._nout)
        self.step_into(t, q, v, ref, out, factored)
        return ControlOutput(out, self._lay)

    def reusable_output(self) -> ControlOutput | None:
        """An output whose buffer :meth:`step_into` can fill at every call, the same values as
        ``self(t, q, v)`` gives (a loop that keeps no output past its sample saves the new one
        per call); None where the call does more than the compiled step (the NumPy backend, a
        force-feedback loop's command)."""
        if self.backend == "numpy" or self.force_feedback is not None or type(self).__call__ is not FlatController.__call__:
            return None  # (a subclass's own call: not this step's)
        return ControlOutput(np.empty(self._nout), self._lay)

    def step_into(self, t, q, v, ref, out: np.ndarray, factored: bool = False) -> None:
        """:meth:`step` writing the output vector (layout :func:`~flatforce.kernels.step.out_layout`)
        into ``out``, e.g. a row of a plan's table."""
        self._first_solve(t, q, v, ref, factored, out)
        self._second_solve(q, v, out)

    def _second_solve(self, q, v, out) -> None:
        """Steps 2 and 3 of the law: b = RNEA(q, q̇, q̈*) = M q̈* + H (q̈* in ``out``), then
        [Jφᵀ R̄  P] (λ̄, τ̄) = b − Jφᵀ R̂ λ̂_ref into ``out``."""
        ev = self.evaluator
        a, b = self._qdd
        self.rnea = tau_dyn = pin.rnea(self.model, self.data, q, v, out[a:b])  # M q̈* + H
        if self._ext:  # + D (q̇ + h q̈*) + F ŝ, and J_eff in the force columns
            rs = control_split_ext(tau_dyn, v, ev.I, ev.F, ev.iw, out)
        else:
            rs = control_split(tau_dyn, ev.I, ev.F, ev.iw, out)
        if rs < self.min_margin:
            raise self._split_error(q, rs)

    def step_and_plant(self, t: float, q: np.ndarray, v: np.ndarray, plant) -> tuple[ControlOutput, PlantState]:
        """:meth:`step` and the plant's forward dynamics under its τ at the same (q, v), for a
        plant that shares this controller's rows (:meth:`shares_rows_with`): after RNEA
        and CRBA, one kernel does the law's second solve and the plant's KKT solve."""
        out = np.empty(self._nout)
        ev = self._first_solve(t, q, v, self._commanded(t), False, out)
        a, b = self._qdd
        pev = plant.evaluator
        self.rnea = tau_dyn = pin.rnea(self.model, self.data, q, v, out[a:b])
        M = pin.crba(self.model, self.data, q)
        res = np.empty(plant.size)
        # with joint dynamics the plant takes H = b − M q̈*: the same joint dynamics, with the law's ŝ
        kernel = control_split_plant_ext if self._ext else control_split_plant
        rs, rc = kernel(tau_dyn, M, v, plant.baumgarte, ev.I, ev.F, ev.iw, out, pev.I, pev.F, pev.iw, res)
        if rs < self.min_margin:
            raise self._split_error(q, rs)
        return ControlOutput(out, self._lay), PlantState(res, plant.n, plant.r, rc)

    def shares_rows_with(self, plant) -> bool:
        """True when ``plant`` can reuse this step's rows (:meth:`step_and_plant`): the plant of
        this controller's own model (the same system object), every row compiled on both sides.
        With joint dynamics or sliding contacts, only when the law compensates them as the own
        plant applies them (``rest_speed`` and ``damping_timestep`` 0): the plant then takes the
        law's ŝ (of each joint, and of each sliding contact in J_eff), which is the direction of
        the velocity while moving and, at rest, of the commanded acceleration — a consistent
        Coulomb mode of the plant (its only one for joint friction alone)."""
        matched = (self._jd is None and not self.sliding) or (self.rest_speed == 0.0 and self.damping_timestep == 0.0)
        return (plant.system is self.system and self.backend == "compiled" and not self.evaluator.python
                and not plant.evaluator.python and matched)  # fmt: skip

    def _first_solve(self, t, q, v, ref, factored, out) -> Evaluator:
        """Step 1 of the law: the rows φ, ψ and their J, J̇q̇ (one Pinocchio pass), the reference
        at t, e and ė, and the chart solve [Jφ; Jψ] q̈* = ξ̈* − J̇q̇ into the output vector."""
        ev = self.evaluator
        ev.pinocchio_pass(q, v)
        compiled = not ev.python
        if not compiled:
            ev.kernels.eval_packed(q, v, ev.Jw, ev.X, ev.I, ev.F)
            ev.python_rows(q, v)
        flags = (1 if compiled else 0) | (4 if factored else 0)
        if ref is None:
            flags |= 2
            ref = self._ref_view
            for i in self._ref_external:
                ref[:, i] = self.reference.signals[i].derivatives(float(t))
        rc = ev.kernels.control_chart(t, q, v, ev.Jw, ev.X, ev.I, ev.F, ev.iw, out, flags, ref)
        if rc < self.min_margin:
            if ev.expressions:  # an expression row undefined at q (NaN): its error names the point
                ev.explain(q, v)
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
        r"""(2.12) in NumPy at a :class:`~flatforce.model.system.ChartState` and a reference sample:
        the compiled step's oracle."""
        sysm = self.system
        e = wrap(st.psi - ref.psi, sysm.output_periods)  # a wrapping output's error modulo its period
        ed = st.J_psi @ st.v - ref.dpsi
        xi_dd = np.concatenate([np.zeros(sysm.r), ref.ddpsi - self.Lambda1 @ ed - self.Lambda0 @ e])
        qdd, rc_chart = lu_solve(st.J_chart, xi_dd - st.drift_chart)
        if rc_chart < self.min_margin:
            raise self._chart_error(st.q, rc_chart)
        # the sliding contacts' J_p and J̇_p q̇ from the kinematics pass of st (q̈ = 0), before RNEA moves it
        motions = [frame_motion(sysm.model, self.data, c.frame_id) for c in self.sliding]
        b = pin.rnea(sysm.model, self.data, st.q, st.v, qdd).copy()
        if self._jd is not None:
            D, F = self._jd
            h = self.damping_timestep
            b += D * (st.v + h * qdd) + F * rest_sign(st.v, qdd, self.rest_speed, h)
        J_force = st.J_phi
        if self.sliding:  # J_eff in the force columns
            s_list = [slip_direction(m[0], m[1], c.normal, st.v, qdd, self._slide_rest)[0]
                      for c, m in zip(self.sliding, motions)]  # fmt: skip
            J_force = effective_jacobian(self.sliding, st.J_phi, motions, s_list)
        A = np.hstack([J_force.T @ self._Rbar, sysm.actuation.P])
        rhs = b - J_force.T @ (self._Rhat @ ref.lam)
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


def _tilt_columns(c) -> list[float]:
    """A sliding contact's μ τ_j of its tilt rows (2 × 3, zeros for a point) for F_SLIDE."""
    out = np.zeros((2, 3))
    if c.tilt_rows:
        out[: len(c.tilt_rows)] = c.mu * np.asarray(c.tilt_axes, float)
    return out.ravel().tolist()
