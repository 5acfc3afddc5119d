r"""The checks of a task's phases and switches along its plan
(:class:`~flatforce.planning.parametrization.TaskPlan`, phase by phase).

**A compatible switch** k → k+1 at t_s, with D the released and A the added rows:

1. every row of D becomes an output (structural, :class:`~flatforce.Task`) and every row of A
   was an output of phase k;
2. R̄ is kept: R̄_{k+1} = R̄_k, so D ⊂ R̂_k and A enters R̂_{k+1};
3. λ̂_ref of D and of A is 0 at t_s;
4. the references of the rows of D and A have value, velocity and acceleration 0 at t_s.

Then [Jφ; Jψ] is the same matrix up to a row permutation and [Jφᵀ R̄  P] the same matrix, and

    Δ(λ̄, τ̄) = [Jφᵀ R̄  P]⁻¹ (M [Jφ; Jψ]⁻¹ Δξ̈* + J_Dᵀ λ_D − J_Aᵀ λ̂_ref,A) = 0:

τ̄ is continuous.  The check evaluates both phases' laws (the task's own gains) at the planned
state at t_s and records max |Δτ̄| [N·m or N].  Per phase it checks the rank conditions all
along (the plan's margins and determinant signs), the contacts with a tolerance band (the
normal force is 0 by design at planned releases and touchdowns), and the effort limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SingularityError
from ..law.phased import PhasedController
from ..margins import MIN_MARGIN
from ..model.contacts import EFFORT_ROUNDING, effort_margins
from .friction import sign_changes, sliding_along
from .parametrization import Plan, TaskPlan


@dataclass(frozen=True)
class SwitchTolerance:
    """How close to 0 the switch conditions must hold: reference value [m, rad], velocity,
    acceleration, λ̂_ref [N, N·m], the jump max |Δτ̄| [N·m, N]; ``contact`` [N] is the band
    the contact margins may fall below 0 by."""

    value: float = 1e-6
    velocity: float = 1e-6
    acceleration: float = 1e-6
    force: float = 1e-6
    tau_jump: float = 1e-6
    contact: float = 1e-6


def _rows_ref(reference, rows, t, forces=False):
    """(value, rate, acceleration) (3 × k) of the reference signals of ``rows`` at t."""
    sig = reference.forces if forces else reference.outputs
    return np.array([sig[r].derivatives(float(t)) for r in rows]).reshape(-1, 3).T


def check_task(controller: PhasedController, tplan: TaskPlan, tol: SwitchTolerance = SwitchTolerance(),
               min_margin: float = MIN_MARGIN) -> list[str]:
    """The problems of a task along its plan, one line each (empty: every phase and switch
    holds); fills ``tplan.switches`` with one record per planned switch."""
    task, ref = controller.task, controller.reference
    problems: list[str] = []
    if not tplan.complete:
        problems.append(f"plan stopped: {tplan.message}")
    for k, p in enumerate(tplan.phases):
        problems += _phase_problems(task, k, p, min_margin, tol)
    tplan.switches = []
    for sw in task.switches:
        k = sw.index
        if k + 1 >= len(tplan.phases) or not tplan.phases[k].t.size:
            break
        rec, probs = _switch_check(controller, ref, sw, tplan.phases[k], tol)
        tplan.switches.append(rec)
        problems += probs
    return problems


def _retargeted(task, k, rows) -> np.ndarray:
    """Per row, the new target minus the one the row had as an output of phase k (0 when the
    target is kept): an added row's output must equal it at the touchdown."""
    def targets(funcs):
        out = {}
        for f in funcs:
            t = getattr(f, "target", None)
            if t is None and hasattr(f, "position_target"):  # a frame_placement: its position rows', 0 for its log3 ones
                t = np.concatenate([f.position_target, np.zeros(3)])[list(f.selection)]
            if t is not None:
                out.update(zip(f.rows, np.atleast_1d(t)))
        return out

    old = targets(task.phases[k].system.outputs)
    new = targets(task.phases[k + 1].system.constraints)
    return np.array([new.get(r, 0.0) - old.get(r, 0.0) if r in new and r in old else 0.0 for r in rows])


def _phase_problems(task, k, p: Plan, min_margin, tol) -> list[str]:
    ph = task.phases[k]
    out = []
    where = f"phase {ph.name!r} [{ph.t_start:g}, {p.t[-1] if p.t.size else ph.t_start:g}] s"
    if not p.t.size:
        return [f"{where}: no planned sample"]
    along = sliding_along(ph.system, p)  # a sliding contact's reversal: [J_effᵀ R̄ P] jumps, no crossing
    for what, margin, sign, skip in (("chart [Jphi; Jpsi]", p.rcond_chart, p.det_sign_chart, ()),
                                     ("[Jphi^T Rbar P] (non-orthogonality)", p.rcond_split, p.det_sign_split, along)):  # fmt: skip
        i = int(np.argmin(margin))
        if margin[i] < min_margin:
            out.append(f"{where}: {what} margin {margin[i]:.3e} < {min_margin:g} at t = {p.t[i]:.4g} s")
        flips = sign_changes(sign, p.t, skip)
        if flips.size:
            out.append(f"{where}: {what} crosses its singular set between t = {p.t[flips[0]]:.4g} and {p.t[flips[0] + 1]:.4g} s")
    out += [f"{where}: sliding {msg}" for sl in along for msg in sl.problems()]  # Painlevé, several contacts
    if ph.system.contacts:
        for m in ph.system.contacts.margins(p.t, p.q, p.lam):
            msg = m.message(tol=tol.contact)
            if msg is not None:
                out.append(f"{where}: contact {msg}")
    for name, margin in effort_margins(ph.system, p.tau_bar).items():
        i = int(np.argmin(margin))
        if margin[i] < -EFFORT_ROUNDING:
            out.append(f"{where}: effort {name}: |tau| exceeds the URDF limit by {-margin[i]:.4g} at t = {p.t[i]:.4g} s")
    return out


def _switch_check(controller, ref, sw, p_before: Plan, tol: SwitchTolerance):
    """The record and the problems of one switch, at the planned state at its time."""
    k, t = sw.index, sw.t
    split_a, split_b = controller.splits[k], controller.splits[k + 1]
    head = f"switch {sw.before!r} -> {sw.after!r} at t = {t:g} s"
    probs = []
    before_outputs = controller.task.phases[k].output_rows
    not_out = [r for r in sw.added if r not in before_outputs]
    if not_out:
        probs.append(f"{head}: added rows {not_out} were not outputs of {sw.before!r} (the chart changes, not only its row order)")
    handover = controller.task.specs[k + 1].handover  # a re-split: R̄ may change (checked below)
    if not handover and sorted(split_a.bar_names) != sorted(split_b.bar_names):
        task = controller.task
        stay = [r for r in task.phases[k].constraint_rows if r in task.phases[k + 1].constraint_rows]
        nb = task.n - task.l
        why = (f"no split can keep it: only {stay or 'no rows'} stay constraints across the switch, and R-bar needs "
               f"n - l = {nb}" if len(stay) < nb else
               "keep the following rows: released rows must be tracked before, added rows tracked after")  # fmt: skip
        probs.append(f"{head}: R-bar changes from {split_a.bar_names} to {split_b.bar_names} ({why})")
    for rows in (sw.released, sw.added):
        tracked = [r for r in rows if r in ref.forces]
        if tracked:
            lam = _rows_ref(ref, tracked, t, forces=True)[0]
            bad = np.abs(lam) > tol.force
            if bad.any():
                probs.append(f"{head}: rows {[r for r, b in zip(tracked, bad) if b]}: lambda_hat_ref = "
                             f"{np.round(lam[bad], 9).tolist()} N at the switch (must be 0 within {tol.force:g})")  # fmt: skip
    impact = controller.task.specs[k + 1].impact == "plastic"  # a touchdown with velocity, by design
    moved = [r for r in sw.released + sw.added if r in ref.outputs]
    if moved:
        R = _rows_ref(ref, moved, t)
        R[0] -= _retargeted(controller.task, k, moved)  # a new target: the output must arrive at it
        conds = (("value", tol.value),) if impact else (("value", tol.value), ("velocity", tol.velocity),
                                                        ("acceleration", tol.acceleration))  # fmt: skip
        for i, (what, lim) in enumerate(conds):
            bad = np.abs(R[i]) > lim
            if bad.any():
                probs.append(f"{head}: rows {[r for r, b in zip(moved, bad) if b]} change role with reference {what} "
                             f"{np.round(R[i][bad], 9).tolist()} (must be 0 within {lim:g})")  # fmt: skip
    q, v = p_before.q[-1], p_before.v[-1]
    a = controller.controllers[k].step(t, q, v)
    try:
        b = controller.controllers[k + 1].step(t, q, v)
    except SingularityError as exc:
        probs.append(f"{head}: the law of {sw.after!r} is singular at the planned state: {exc}")
        return {"t": t, "before": sw.before, "after": sw.after, "released": list(sw.released), "added": list(sw.added),
                "max_abs_dtau_bar": float("inf"), "dtau_bar": [], "lambda_released": {}, "compatible": False,
                "impact": False, "handover": controller.task.specs[k + 1].handover}, probs  # fmt: skip
    dtau = b.tau_bar - a.tau_bar
    jump = float(np.abs(dtau).max(initial=0.0))
    if jump > tol.tau_jump and not impact:
        probs.append(f"{head}: tau_bar jumps by {jump:.4g} (max |d tau_bar| > {tol.tau_jump:g}; d tau_bar = "
                     f"{np.round(dtau, 6).tolist()})")  # fmt: skip
    rows_a = controller.task.phases[k].constraint_rows
    if handover:
        new_rows = [r for r in split_b.hat_names if r not in split_a.hat_names]
        if new_rows:
            planned = np.array([a.lambda_expected[rows_a.index(r)] for r in new_rows])
            given = _rows_ref(controller.phase_refs[k + 1], new_rows, t, forces=True)[0]
            bad = np.abs(given - planned) > tol.force
            if bad.any():
                probs.append(f"{head}: handover: the newly tracked rows {[r for r, b_ in zip(new_rows, bad) if b_]} have "
                             f"lambda_hat_ref {np.round(given[bad], 6).tolist()} N against the planned "
                             f"{np.round(planned[bad], 6).tolist()} N (must agree within {tol.force:g})")  # fmt: skip
    rec = {"t": t, "before": sw.before, "after": sw.after, "released": list(sw.released), "added": list(sw.added),
           "max_abs_dtau_bar": jump, "dtau_bar": dtau.tolist(),
           "lambda_released": {r: float(a.lambda_expected[rows_a.index(r)]) for r in sw.released},
           "compatible": not probs, "impact": impact, "handover": handover}  # fmt: skip
    return rec, probs
