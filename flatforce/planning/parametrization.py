r"""The flat parametrization (Theorem 2): every state and input from (ψ(t), λ̂(t)).

For each time t of a grid:

1. q(t): solve ξ(q) = (φ(q), ψ(q)) = (0, ψ_ref(t)) by Newton on the manifold
   (steps through ``pin.integrate``), warm-started from the previous time;
2. q̇(t) = [Jφ; Jψ]⁻¹ (0, ψ̇_ref);
3. q̈, τ̄, λ̄: the controller's law at zero error — the same code as the closed loop,
   so the controller at e = 0 *is* the plan.

:func:`initial_state` gives a consistent start on φ = 0 for ψ(0) and a branch
(:func:`~flatforce.model.chart.solve_configuration`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import DimensionError, PhaseError, SingularityError
from ..kernels import layout as L
from ..kernels.newton import predict
from ..law.controller import FlatController
from ..law.gains import Gains
from ..law.phased import PhasedController
from ..law.reference import Reference
from ..linalg import lu_solve
from ..margins import MIN_MARGIN
from ..model.chart import solve_configuration, wrap
from ..model.task import Task


@dataclass
class Plan:
    r"""The flat parametrization sampled at times t (T samples).

    Attributes:
        t (T,) [s]; q (T, nq); v, a (T, nv); tau (T, nv); tau_bar (T, l);
        lam (T, r) constraint forces; psi_ref (T, n − r); lambda_hat_ref (T, r − n + l);
        rcond_chart, rcond_split (T,) the controller's health along the plan;
        det_sign_chart, det_sign_split (T,) the signs of the two determinants (a change
        between samples: a crossing of the singular set);
        names: row and coordinate names; complete: False when a singularity or an
        infeasible point cut the plan short (``message`` says where); phase (T,): of a task's
        merged plan (:class:`~flatforce.planning.switching.TaskPlan`), each sample's phase.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    tau_bar: np.ndarray
    lam: np.ndarray
    psi_ref: np.ndarray
    lambda_hat_ref: np.ndarray
    rcond_chart: np.ndarray
    rcond_split: np.ndarray
    det_sign_chart: np.ndarray | None = None
    det_sign_split: np.ndarray | None = None
    names: dict = field(default_factory=dict)
    complete: bool = True
    message: str = ""
    phase: np.ndarray | None = None


def initial_state(
    system,
    reference: Reference,
    t0: float = 0.0,
    psi_offset: Sequence[float] | None = None,
    psi: Sequence[float] | None = None,
    velocity: str = "reference",
    q_guess=None,
    branch=None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""A consistent initial state (q0, v0): φ(q0) = 0 and Jφ v0 = 0.

    Args:
        reference: gives ψ_ref(t0) and ψ̇_ref(t0).
        psi_offset: initial error e(0) = ψ(0) − ψ_ref(t0) (default 0); or give ``psi``.
        velocity: ``"reference"`` (ψ̇(0) = ψ̇_ref(t0), so ė(0) = 0) or ``"zero"``.
    """
    ref = _bind_outputs(system, reference)(t0)
    target = ref.psi.copy() if psi is None else np.asarray(psi, dtype=float)
    if psi_offset is not None:
        target = target + np.asarray(psi_offset, dtype=float)
    q = solve_configuration(system, target, q_guess, branch)
    if velocity == "zero":
        return q, np.zeros(system.n)
    if velocity != "reference":
        raise DimensionError(f"velocity must be 'reference' or 'zero', got {velocity!r}")
    st = system.kinematics(q)
    v = np.linalg.solve(st.J_chart, np.concatenate([np.zeros(system.r), ref.dpsi]))
    return q, v


def _bind_outputs(system, reference: Reference):
    """Bind only the output signals (forces are irrelevant to kinematics)."""
    return Reference(reference.outputs, {}).bind(system.output_rows, [])


def plan(
    system,
    reference: Reference,
    times: Sequence[float],
    q_guess: np.ndarray | None = None,
    branch: Mapping[str, str] | None = None,
    split=None,
    tol: float = 1e-12,
    min_margin: float = MIN_MARGIN,
) -> Plan:
    r"""The flat parametrization of ``reference`` on the time grid ``times``.

    ``system`` may be a :class:`~flatforce.Task` (``split``: one per phase, or None): the
    result is then a :class:`~flatforce.planning.switching.TaskPlan`, phase by phase.

    The reference is evaluated once over the whole grid; per sample, Newton on the
    manifold from the predictor q ⊕ (q̇ h + ½ q̈ h²), q̇ from the chart, then the compiled
    control step at e = 0.  If a time is singular or infeasible, the plan stops there
    (``complete = False``, ``message`` names the time and the reason).
    """
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size == 0 or np.any(np.diff(times) <= 0) or not np.all(np.isfinite(times)):
        raise DimensionError("plan times must be a non-empty increasing 1-D array")
    if isinstance(system, Task):
        return _plan_task(system, reference, times, q_guess, branch, split, min_margin)
    ref_out = _bind_outputs(system, reference)
    q = solve_configuration(system, ref_out(times[0]).psi, q_guess, branch)
    ctrl = FlatController(system, reference, Gains.critical(1.0), split=split, q_split=None if split else q,
                          min_margin=min_margin)
    robot = system.robot
    n, r = system.n, system.r
    m = n - r
    samples = ctrl.reference.sample(times)  # (T, 3, rows): ψ rows, then λ̂ rows
    ev = ctrl.evaluator
    lay = ctrl._lay
    T = times.size
    out_all = np.zeros((T, ctrl._nout))
    Q = np.zeros((T, robot.nq))
    V = np.zeros((T, n))
    complete, message = True, ""
    v = a = np.zeros(n)
    target, rate = np.zeros(n), np.zeros(n)
    periods = np.concatenate([np.zeros(r), system.output_periods])  # a wrapping output's residual modulo its period
    newton = _Newton(robot, ev, tol) if not ev.python else None  # a NumPy row: the Python Newton
    euclidean, d = robot.is_euclidean, np.zeros(n)
    qa, qb = lay["qdd"]
    k_done = 0
    for k, t in enumerate(times):
        S = samples[k]
        if k > 0:
            q_pred = np.empty_like(q)
            predict(q, v, a, t - times[k - 1], euclidean, d, q_pred)
            q = q_pred if euclidean else robot.integrate(q, d)
        if newton is not None:
            q, v, res, rc = newton.solve(q, S, t, out_all[k])
            if ev.expressions:  # an expression row undefined where the Newton ended (NaN): its error names the point
                ev.explain(q, v)
        else:
            target[r:], rate[r:] = S[0, :m], S[1, :m]
            q, res = _newton_evaluator(robot, ev, q, target, tol, np.zeros(n), periods=periods)
            v, rc = lu_solve(ev.J, rate.copy())
        if not res <= 1e3 * tol:  # (a NaN residual too)
            complete, message = False, f"t = {t:.6g} s: Newton did not converge (residual {res:.3g})"
            break
        try:
            if rc < ctrl.min_margin:
                raise ctrl._chart_error(q, rc)
            if newton is not None and newton.charted:  # the first solve came with the Newton
                ctrl._second_solve(q, v, out_all[k])
            else:
                ctrl.step_into(t, q, v, S, out_all[k], newton is not None and newton.factored)
        except SingularityError as exc:
            complete, message = False, f"t = {t:.6g} s: {exc}"
            break
        a = out_all[k, qa:qb]
        Q[k], V[k] = q, v
        k_done = k + 1

    def col(name):
        lo, hi = lay[name]
        return out_all[:k_done, lo:hi]

    names = {**system.names(), "tracked": ctrl.split.hat_names}
    return Plan(
        times[:k_done], Q[:k_done], V[:k_done], col("qdd"), col("tau"), col("tau_bar"),
        col("lambda_expected"), col("psi_ref"), col("lambda_hat_ref"), col("rcond_chart")[:, 0],
        col("rcond_split")[:, 0], col("det_sign_chart")[:, 0], col("det_sign_split")[:, 0], names,
        complete, message,
    )  # fmt: skip


def _plan_task(task, reference, times, q_guess, branch, splits, min_margin):
    """:func:`plan` of a :class:`~flatforce.Task`: a :class:`TaskPlan` (``splits``: one per
    phase, or None), with the law's splits at each phase's start."""
    first = task.phases[0]
    ref0 = Reference({r: reference.outputs[r] for r in first.output_rows if r in reference.outputs})
    q0 = solve_configuration(first.system, _bind_outputs(first.system, ref0)(times[0]).psi, q_guess, branch)
    ctrl = PhasedController(task, reference, Gains.critical(1.0), splits=splits,
                            q_starts=None if splits else phase_starts(task, reference, q0), min_margin=min_margin)  # fmt: skip
    return plan_task(ctrl, times, q_guess=q0, min_margin=min_margin)


@dataclass
class TaskPlan:
    """The plan of each phase (``phases[k]``, a :class:`~flatforce.Plan` on [t_k, t_{k+1}]), and
    one record per switch (:func:`check_task`); ``complete`` False when a phase's plan stopped."""

    task: Task
    phases: list[Plan]
    switches: list[dict] = field(default_factory=list)
    complete: bool = True
    message: str = ""

    def merged(self) -> Plan:
        """One :class:`~flatforce.Plan` over the task: the row fields on every row of the task
        (NaN where inactive); at a switch time the new phase's sample; ``phase`` (T,) and
        ``names["phases"]`` say which phase each sample is in."""
        task, parts = self.task, self.phases
        keep = [np.ones(p.t.size, bool) for p in parts]
        for j in range(len(parts) - 1):
            if parts[j].t.size and parts[j + 1].t.size and parts[j].t[-1] >= parts[j + 1].t[0]:
                keep[j][-1] = False
        rows = {"constraints": task.rows("constraints"), "outputs": task.rows("outputs"),
                "tracked": [x for x in task._row_of if any(x in p.names["tracked"] for p in parts)]}  # fmt: skip
        T = int(sum(k.sum() for k in keep))
        plain = {}
        for f in ("t", "q", "v", "a", "tau", "tau_bar", "rcond_chart", "rcond_split", "det_sign_chart", "det_sign_split"):
            plain[f] = np.concatenate([getattr(p, f)[k] for p, k in zip(parts, keep)])
        rowf = {}
        for f, key in (("lam", "constraints"), ("psi_ref", "outputs"), ("lambda_hat_ref", "tracked")):
            arr, i = np.full((T, len(rows[key])), np.nan), 0
            for p, k in zip(parts, keep):
                c = int(k.sum())
                for j, name in enumerate(p.names[key]):
                    arr[i : i + c, rows[key].index(name)] = getattr(p, f)[k, j]
                i += c
            rowf[f] = arr
        names = {**parts[0].names, **rows, "phases": task.names}
        out = Plan(plain["t"], plain["q"], plain["v"], plain["a"], plain["tau"], plain["tau_bar"], rowf["lam"],
                   rowf["psi_ref"], rowf["lambda_hat_ref"], plain["rcond_chart"], plain["rcond_split"],
                   plain["det_sign_chart"], plain["det_sign_split"], names, self.complete, self.message,
                   np.concatenate([np.full(int(k.sum()), j, np.int64) for j, k in enumerate(keep)]))  # fmt: skip
        return out


def phase_starts(task: Task, reference, q0) -> list[np.ndarray] | None:
    """The configuration at each phase's start, on its constraints, at ψ_ref(t_k) (Newton from
    the previous one, :func:`~flatforce.solve_configuration`); None when every phase's split
    is fixed without it (l = n, n − l = r, or named rows)."""
    if all(p.system.fixed_split() is not None for p in task.phases):
        return None
    qs, q = [np.asarray(q0, dtype=float)], np.asarray(q0, dtype=float)
    for p in task.phases[1:]:
        missing = [r for r in p.output_rows if r not in reference.outputs]
        if missing:
            raise PhaseError(f"phase {p.name!r}: no signal for the output rows {missing} (reference.outputs)")
        psi = np.array([reference.outputs[r].derivatives(p.t_start)[0] for r in p.output_rows])
        q = solve_configuration(p.system, psi, q)
        qs.append(q)
    return qs


def plan_task(controller: PhasedController, times, q_guess=None, branch=None, min_margin: float = 0.0) -> TaskPlan:
    """The flat parametrization of every phase of ``controller.task`` (its splits, its
    reference) on the grid ``times`` [s]: phase k on the grid times inside [t_k, t_{k+1}],
    both ends included, from where phase k − 1 ended."""
    task = controller.task
    times = np.asarray(times, dtype=float)
    plans, q, complete, message = [], q_guess, True, ""
    for k, ph in enumerate(task.phases):
        lo, hi = ph.t_start, min(ph.t_end, times[-1])
        if lo > times[-1]:
            break
        inner = times[(times > lo + 1e-12) & (times < hi - 1e-12)]
        tk = np.concatenate([[lo], inner, [hi] if hi > lo else []])
        ref = controller.phase_refs[k]
        p = plan(ph.system, ref, tk, q_guess=q, branch=branch if k == 0 else None, split=controller.splits[k],
                 min_margin=min_margin)  # fmt: skip
        plans.append(p)
        if not p.complete:
            complete, message = False, f"phase {ph.name!r}: {p.message}"
            break
        q = p.q[-1]
    return TaskPlan(task, plans, [], complete, message)


class _Newton:
    r"""Newton on ξ(q) = ξ* and then q̇ = [Jφ; Jψ]⁻¹ (0, ψ̇*), compiled: per iterate one
    position pass and one kernel (:func:`~flatforce.kernels.newton.newton_point`) that
    evaluates the rows, the residual and one LU of the chart, used for the step or, at
    convergence, for the velocity.  Full steps while the residual falls (from a good
    predictor: one step); otherwise steps halved down to 1e-4 from the best point, and a
    chart too singular for LU (rcond₁ ≤ 1e-12) hands over to the least-squares Newton of
    :func:`_newton_evaluator`."""

    def __init__(self, robot, ev, tol, max_iter=30):
        self.robot, self.ev, self.tol, self.max_iter = robot, ev, tol, max_iter
        nt, n = ev.views[("f", L.F_NT)], robot.nv
        self.dq, self.v = nt[n : 2 * n], nt[2 * n : 3 * n]
        self.zero = np.zeros(robot.nv)
        self.euclidean = robot.is_euclidean
        self.factored = self.charted = False
        self.no_out = np.zeros(0)

    def _point(self, q, S, tol):
        """(residual, rcond₁, converged, next iterate q ⊕ δq) at q."""
        ev = self.ev
        ev.pinocchio_pass(q)
        q_next = np.empty_like(q)
        nrm, rc, converged = ev.kernels.newton_point(q, ev.Jw, ev.X, ev.I, ev.F, ev.iw, S, tol, self.euclidean, q_next,
                                          0.0, self.no_out)  # fmt: skip
        if not (converged or self.euclidean):
            q_next = self.robot.integrate(q, self.dq)
        return nrm, rc, converged, q_next

    def solve(self, q, S, t, out):
        """(q, q̇, residual, rcond₁ of the chart at q) from the start q, for the reference
        sample S (3 × rows: ψ rows first) at time t.  When the full-step Newton converges,
        the control step's first solve is done too, into ``out`` (``self.charted``)."""
        ev, tol, eu = self.ev, self.tol, self.euclidean
        Jw, X, I, F, iw = ev.Jw, ev.X, ev.I, ev.F, ev.iw
        newton_point = ev.kernels.newton_point
        bare = ev.in_place  # the pass is one Pinocchio call
        self.factored = self.charted = False
        prev, good = np.inf, q
        for _ in range(self.max_iter):
            if bare:
                pin.computeJointJacobians(ev.model, ev.data, q)
            else:
                ev.pinocchio_pass(q)
            q_next = np.empty_like(q)
            nrm, rc, converged = newton_point(q, Jw, X, I, F, iw, S, tol, eu, q_next, t, out)
            if converged:
                self.factored = self.charted = True  # and the chart's LU at q is in the buffers
                return q, self.v.copy(), nrm, rc
            if not (nrm < prev and rc > 1e-12):
                break
            prev, good = nrm, q
            q = q_next if eu else self.robot.integrate(q, self.dq)
        return self._damped(good if nrm >= prev else q, S)

    def _damped(self, q, S):
        """Newton with step halving from the best point (and least squares when singular)."""
        robot, tol = self.robot, self.tol
        best, best_q, best_dq, step = np.inf, q, None, 1.0
        for _ in range(4 * self.max_iter):
            nrm, rc, converged, _ = self._point(q, S, tol)
            if converged:
                self.factored = True
                return q, self.v.copy(), nrm, rc
            if nrm < best:
                if not rc > 1e-12:
                    return self._least_squares(q, S)
                best, best_q, best_dq, step = nrm, q, self.dq.copy(), 1.0
            else:  # no decrease: halve the step from the best point
                step *= 0.5
                if step < 1e-4:
                    break
            q = robot.integrate(best_q, step * best_dq)
        nrm, rc, _, _ = self._point(best_q, S, np.inf)  # the velocity at the best point
        self.factored = True
        return best_q, self.v.copy(), nrm, rc

    def _least_squares(self, q, S):
        """The Python least-squares Newton from q, then the velocity (a near-singular chart)."""
        ev, n = self.ev, self.robot.nv
        r = int(ev.I[L.D_R])
        target = np.concatenate([np.zeros(r), S[0, : n - r]])
        rate = np.concatenate([np.zeros(r), S[1, : n - r]])
        q, nrm = _newton_evaluator(self.robot, ev, q, target, self.tol, self.zero)
        v, rc = lu_solve(ev.J, rate)
        return q, v, nrm, rc


def _newton_evaluator(robot, ev, q, target, tol, zero, max_iter=30, periods=None):
    """Newton on ξ(q) = target with the compiled evaluator; (q, residual norm).  ``periods`` (one
    per row of ξ, 0 where a row does not wrap): a wrapping output's residual modulo its period."""
    per = np.zeros(target.size) if periods is None else periods
    ev.evaluate(q, zero)
    err = wrap(ev.value - target, per)
    nrm = np.linalg.norm(err)
    for _ in range(max_iter):
        if nrm < tol:
            break
        dq, rc = lu_solve(ev.J, -err)
        if not rc > 1e-12:
            dq = np.linalg.lstsq(ev.J, -err, rcond=1e-12)[0]
        step = 1.0
        while step > 1e-4:
            q_new = robot.integrate(q, step * dq)
            ev.evaluate(q_new, zero)
            err_new = wrap(ev.value - target, per)
            nrm_new = np.linalg.norm(err_new)
            if nrm_new < nrm:
                break
            step *= 0.5
        else:
            ev.evaluate(q, zero)  # leave the evaluator at the returned q
            break
        q, err, nrm = q_new, err_new, nrm_new
    return q, nrm
