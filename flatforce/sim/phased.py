r"""Simulation of a :class:`~flatforce.Task`: the plant's constraint set switches with the phases.

Every phase's plant, integrator, recorder and stop policy are assembled before the first step
(one :class:`~flatforce.sim.simulate.Run` per phase, recorders sized to the phase's samples),
so a switch allocates nothing of the run: it hands the state to the next phase's run.  A
switch time must lie on the step grid (and on the control grid with a zero-order hold).

At a switch t_s, with the state (q, q̇) reached by the old phase:

1. both laws are evaluated at (t_s, q, q̇): max |Δτ̄| is recorded, and the old plant's force on
   the released rows D under the old law, λ_D(t_s⁻);
2. the plant drops D, and adds the rows A only when |φ_A(q)| ≤ ``max_violation`` and
   |J_A q̇| ≤ ``max_velocity_violation``; otherwise the run stops with ``touchdown_position``
   or ``touchdown_velocity`` and keeps what it recorded — unless the new phase declares
   ``impact: plastic``: then q̇ jumps by the plastic impact map over every row active after the
   switch (the impulse and the kinetic energy lost are recorded; an impulse that would pull on a
   contact stops the run with ``inconsistent_impact``);
3. the new phase's run takes over; its first sample is the one at t_s.

The result spans every row of the task: a row's columns hold NaN in the phases where the row
is not active (not a constraint, not an output, not tracked).
"""

from __future__ import annotations

import time as _time

import numpy as np

from ..errors import DimensionError, PhaseError
from ..model.task import Task, switch_steps
from ..model.dynamics import plastic_impact
from .result import (STOP_COMPLETED, STOP_INCONSISTENT_IMPACT, STOP_TOUCHDOWN_POSITION, STOP_TOUCHDOWN_TIMEOUT,
                     STOP_TOUCHDOWN_VELOCITY, SimulationResult)
from .recorder import progress_bar
from .stops import Stop

_ROW_FIELDS = {  # result field → the names key of its columns
    "lam": "constraints", "lambda_expected": "constraints", "phi": "constraints",
    "psi": "outputs", "psi_ref": "outputs", "e": "outputs", "e_dot": "outputs",
    "lambda_hat": "tracked", "lambda_hat_ref": "tracked",
}  # fmt: skip
_PLAIN_FIELDS = ("t", "q", "v", "tau", "tau_bar", "rcond_chart", "rcond_split", "det_sign_chart", "det_sign_split")


def simulate_task(task: Task, controller, q, v, steps, dt, hold, t0, make_run, record_every, progress,
                  max_violation, max_velocity_violation) -> SimulationResult:  # fmt: skip
    """The run of a task (see the module); ``make_run(system, controller, steps, samples)``
    assembles one phase's :class:`~flatforce.sim.simulate.Run`."""
    ctrls = getattr(controller, "controllers", None)
    if getattr(controller, "task", None) is None or ctrls is None or len(ctrls) != len(task.phases):
        raise PhaseError(f"a task's plant needs the task's controller (a PhasedController of its {len(task.phases)} "
                         f"phases), got a {type(controller).__name__}")  # fmt: skip
    if [p.name for p in controller.task.phases] != task.names:
        raise PhaseError(f"the controller's phases {controller.task.names} are not the plant's {task.names}")
    if task.events:
        if hold:
            raise PhaseError("a task with touchdown events needs the control at every RK4 stage (no control_period)")
        return _simulate_events(task, controller, ctrls, q, v, steps, dt, t0, make_run, record_every, progress,
                                max_violation, max_velocity_violation)  # fmt: skip
    j0 = task.phase_index(t0)  # the phase the run starts in, then one per switch it reaches
    ks = [k for _, k in switch_steps(task, t0, dt, hold, steps)]
    bounds = list(zip([0] + ks, ks + [steps]))
    phases = list(range(j0, j0 + len(bounds)))
    runs = []
    for j, (ka, kb) in zip(phases, bounds):
        last = j == phases[-1]
        samples = len(range(ka + (-ka) % record_every, kb + (1 if last else 0), record_every))
        runs.append(make_run(task.phases[j].system, ctrls[j], kb - ka, samples))
    bar = progress_bar(progress, steps, f"simulate {task.robot.name}")
    wall = _time.perf_counter()
    stop, message, switches, done = STOP_COMPLETED, "", [], 0
    try:
        for i, (ka, kb) in enumerate(bounds):
            run = runs[i]
            run.t_now, run.t_end = t0 + ka * dt, t0 + kb * dt
            done = i + 1
            try:
                if i:
                    rec, v = _switch(task, phases[i], runs[i - 1], run, t0 + ka * dt, q, v, max_violation,
                                     max_velocity_violation)  # fmt: skip
                    carry_contacts(runs[i - 1], run, t0 + ka * dt, q, v)
                    switches.append(rec)
                q, v = run.advance(t0, ka, kb, q, v, i == len(bounds) - 1, bar)
            except BaseException as exc:
                stop, message = run.stopped(exc)
                break
    finally:
        if bar is not None:
            bar.close()
    return _merge_reached(task, controller, runs[:done], phases[:done], stop, message, wall, dt, switches)


def _merge_reached(task, controller, reached, phases, stop, message, wall0, dt, switches):
    """One result of the runs of the phases a run reached, in order (the last stopped with
    ``stop``, the others completed), ``wall0`` the wall clock at its start."""
    parts = [r.result(stop if i == len(reached) - 1 else STOP_COMPLETED, "", 0.0) for i, r in enumerate(reached)]
    return merge(task, parts, phases, stop, message, _time.perf_counter() - wall0, dt, switches, controller)


def _simulate_events(task, controller, ctrls, q, v, steps, dt, t0, make_run, record_every, progress, max_violation,
                     max_velocity):  # fmt: skip
    """A task run whose phases may end at touchdown events: each phase from the actual time its
    predecessor ended (an event inside a step, or the first step time at or after a time-based
    end), every run sized for its longest possible phase before the first step."""
    t_end = t0 + steps * dt
    planned = controller.task  # its events carry the nominal times (a perturbed plant's task is a copy)
    if planned is not task:
        task.set_event_times({k: e.at for k, e in planned.events.items() if e.at is not None})
    j0 = task.phase_index(t0)
    earliest, latest, reach = [0.0] * len(task.phases), [0.0] * len(task.phases), []
    for j in range(j0, len(task.phases)):
        ph, spec = task.phases[j], task.specs[j]
        prev = task.events.get(j - 1)
        start_min = t0 if j == j0 else (prev.after if prev else ph.t_start)
        if start_min >= t_end - 1e-12:
            break
        start_max = t0 if j == j0 else (prev.timeout if prev else ph.t_start)
        if j in task.events:
            end_max = task.events[j].timeout
        elif spec.until is None:
            end_max = t_end
        elif "duration" in spec.until:
            end_max = start_max + float(spec.until["duration"])
        else:
            end_max = float(spec.until["time"])
        earliest[j], latest[j] = start_min, min(end_max, t_end)
        reach.append(j)
    runs = {}
    for j in reach:
        cap = int(np.ceil((latest[j] - earliest[j]) / dt)) + 3
        runs[j] = make_run(task.phases[j].system, ctrls[j], cap, cap // record_every + 2)
    heights = {j: task.event_height(j) for j in task.events}  # the plant's own function: the real surface
    bar = progress_bar(progress, steps, f"simulate {task.robot.name}")
    wall = _time.perf_counter()
    stop, message, switches, done, phases = STOP_COMPLETED, "", [], 0, []
    t_cur = t0
    try:
        for i, j in enumerate(reach):
            run = runs[j]
            run.t_now, run.t_end = t_cur, latest[j]
            phases.append(j)
            done = i + 1
            try:
                if i:
                    rec, v = _switch(task, j, runs[reach[i - 1]], run, t_cur, q, v, max_violation, max_velocity)
                    carry_contacts(runs[reach[i - 1]], run, t_cur, q, v)
                    rec["t_planned"] = planned.switches[j - 1].t
                    switches.append(rec)
                spec = task.specs[j]
                last = i == len(reach) - 1
                if j in task.events and t_cur < t_end:
                    e = task.events[j]
                    kmax = int(np.ceil((min(e.timeout, t_end) - t_cur) / dt - 1e-9))
                    t_ev, q, v = run.advance_to_event(t_cur, kmax, q, v, heights[j], e.after, bar)
                    if t_ev is None:
                        if e.timeout <= t_end:
                            raise Stop(STOP_TOUCHDOWN_TIMEOUT, f"t = {t_cur + kmax * dt:.6g} s: {e.row} has not touched "
                                                               f"down by the timeout of phase {task.phases[j].name!r}")  # fmt: skip
                        break
                    t_cur = t_ev
                    continue
                if spec.until is None or last:
                    end = t_end
                elif "duration" in spec.until:
                    end = t_cur + float(spec.until["duration"])
                else:
                    end = float(spec.until["time"])
                k1 = int(np.floor((min(end, t_end) - t_cur) / dt + 1e-9)) if last else \
                    max(1, int(np.ceil((end - t_cur) / dt - 1e-9)))  # fmt: skip
                q, v = run.advance(t_cur, 0, k1, q, v, last, bar)
                t_cur = t_cur + k1 * dt
            except BaseException as exc:
                stop, message = run.stopped(exc)
                break
    finally:
        if bar is not None:
            bar.close()
    return _merge_reached(task, controller, [runs[j] for j in phases[:done]], phases[:done], stop, message, wall, dt,
                          switches)  # fmt: skip


def _switch(task, j, old, new, t, q, v, max_violation, max_velocity) -> dict:
    """Step 1-2 of a switch into phase j at t (see the module): the record, or a stop."""
    sw = task.switches[j - 1]
    out_old = old.controller(t, q, v)
    tau_old = out_old.tau_bar.copy()
    ps = old.plant.accel(q, v, out_old.tau)
    rows_old = old.system.constraint_rows
    lam_d = {r: float(ps.lam[rows_old.index(r)]) for r in sw.released}
    rec = {"t_planned": sw.t, "t": t, "before": sw.before, "after": sw.after, "released": list(sw.released),
           "added": list(sw.added), "lambda_released": lam_d,
           "e_before": out_old.e.tolist(), "e_dot_before": out_old.e_dot.tolist()}  # the old law's error there  # fmt: skip
    if sw.added:
        st = new.system.kinematics(q, v)
        rows_new = new.system.constraint_rows
        idx = [rows_new.index(r) for r in sw.added]
        phi, vel = st.phi[idx], st.J_phi[idx] @ v
        rec["phi_added"] = dict(zip(sw.added, phi.tolist()))
        rec["velocity_added"] = dict(zip(sw.added, vel.tolist()))
        i = int(np.argmax(np.abs(phi)))
        if abs(phi[i]) > max_violation:
            raise Stop(STOP_TOUCHDOWN_POSITION, f"t = {t:.6g} s: touchdown of {sw.added[i]} at phi = {phi[i]:.3g} "
                                                f"(|phi| > max_violation = {max_violation:g}) entering phase {sw.after!r}")  # fmt: skip
        i = int(np.argmax(np.abs(vel)))
        if abs(vel[i]) > max_velocity:
            if task.specs[j].impact != "plastic":
                raise Stop(STOP_TOUCHDOWN_VELOCITY, f"t = {t:.6g} s: touchdown of {sw.added[i]} at J v = {vel[i]:.3g} "
                                                    f"(|J v| > max_velocity_violation = {max_velocity:g}) entering phase "
                                                    f"{sw.after!r} (declare impact: plastic to let it land)")  # fmt: skip
            v = _impact(task, j, new, t, q, v, st.J_phi, rec)
    out_new = new.controller(t, q, v)
    rec["max_abs_dtau_bar"] = float(np.abs(out_new.tau_bar - tau_old).max(initial=0.0))
    rec["dtau_bar"] = (out_new.tau_bar - tau_old).tolist()
    return rec, v


def _impact(task, j, new, t, q, v, J, rec):
    """The plastic impact into phase j over every row active after it: v⁺, the impulse on the
    rows, the kinetic energy lost; a stop when the impulse would pull on a contact."""
    v_plus, impulse, dke = plastic_impact(task.model, q, v, J, new.plant.data)
    rows = new.system.constraint_rows
    rec["impact"] = {"impulse": dict(zip(rows, impulse.tolist())), "kinetic_energy_lost": dke,
                     "max_abs_dv": float(np.abs(v_plus - v).max())}  # fmt: skip
    if new.contacts:
        bad = new.contacts.violation(q, impulse, new.contact_tol)
        if bad is not None:
            raise Stop(STOP_INCONSISTENT_IMPACT, f"t = {t:.6g} s: the impact entering phase {task.phases[j].name!r} "
                                                 f"would pull: {bad.replace(' N ', ' N s ')}")  # fmt: skip
    return v_plus


def carry_contacts(old, new, t=None, q=None, v=None) -> None:
    """The unilateral plant (``on_contact_loss: continue | adapt``) across a switch at (t, q, v): a
    contact released in the old phase that the new one declares stays released (and armed: it
    touches down when it comes back to its surface); once a contact was lost, ``continue`` clips
    the new phase's τ̄ to the effort limits too, ``adapt`` re-forms the new phase's law on the
    contacts that hold, before its first sample.  Nothing is recorded: the release is the old
    phase's event (the re-formation is in ``adaptations``)."""
    if old.clip is not None and new.mode is not None:
        new.clip = new.system.actuator_limits()
    if old.uni is not None and new.uni is not None:
        new.uni.carry(old.uni)
        if new.mode == "adapt" and new.uni.lost and t is not None:
            new.react(t, q, v)


def _union(task: Task, controller) -> dict:
    tracked = {x for s in controller.splits for x in s.hat_names}
    return {"constraints": task.rows("constraints"), "outputs": task.rows("outputs"),
            "tracked": [x for x in task._row_of if x in tracked]}  # fmt: skip


def merge(task: Task, parts: list[SimulationResult], phases: list[int], stop, message, wall, dt, switches,
          controller) -> SimulationResult:  # fmt: skip
    """One result over the phases' results (``parts[i]`` of phase ``phases[i]``): plain fields
    stacked; row fields on the task's rows, NaN where a row is not active; the phase of each
    sample; the switch records."""
    rows = _union(task, controller)
    T = sum(p.t.size for p in parts)
    out = {}
    for f in _PLAIN_FIELDS:
        out[f] = np.concatenate([getattr(p, f) for p in parts]) if parts else np.zeros(0)
    for f, key in _ROW_FIELDS.items():
        arr = np.full((T, len(rows[key])), np.nan)
        i = 0
        for p in parts:
            k = p.t.size
            for c, name in enumerate(p.names[key]):
                arr[i : i + k, rows[key].index(name)] = getattr(p, f)[:, c]
            i += k
        out[f] = arr
    phase = np.concatenate([np.full(p.t.size, j, dtype=np.int64) for j, p in zip(phases, parts)]) if parts else np.zeros(0, np.int64)
    names = {**parts[0].names, **rows, "phases": task.names} if parts else {"phases": task.names, **rows}
    charts = list(getattr(task, "charts", [None] * len(task.names)))
    if any(c is not None for c in charts):  # an atlas: each phase's chart and the charts' names
        names["charts"], names["chart_names"] = charts, list(dict.fromkeys(c for c in charts if c is not None))
    res = SimulationResult(**out, names=names, stop_reason=stop, message=message, wall_time=wall, dt=dt, phase=phase,
                           switches=switches)  # fmt: skip
    res.warnings = [w for p in parts for w in p.warnings]
    res.friction_events = [e for p in parts for e in p.friction_events]
    res.contact_events = [e for p in parts for e in p.contact_events]  # the unilateral plant's (continue, adapt)
    res.adaptations = [a for p in parts for a in p.adaptations]  # each phase's re-formations (adapt)
    res.impacts = [e for p in parts for e in p.impacts]
    if parts and all(getattr(p, "tau_applied", None) is not None for p in parts):
        res.tau_applied = np.concatenate([p.tau_applied for p in parts])
    for p in parts:  # a contact sliding in several phases: its reversals and stuck time added up
        for name, rep in p.sliding.items():
            acc = res.sliding.setdefault(name, {**rep, "reversals": [], "stuck_time": 0.0, "max_abs_dtau_reversal": 0.0})
            acc["reversals"] += rep["reversals"]
            acc["stuck_time"] += rep["stuck_time"]
            acc["max_abs_dtau_reversal"] = max(acc["max_abs_dtau_reversal"], rep["max_abs_dtau_reversal"])
    res.contacts = _merge_contacts([p.contacts for p in parts])
    res.phase_contacts = [{} for _ in task.phases]
    for j, p in zip(phases, parts):
        res.phase_contacts[j] = p.contacts
    return res


def _merge_contacts(per_phase: list[dict]) -> dict:
    """Per contact, the smallest margins over the phases it is active in, and its first violation."""
    out: dict = {}
    for c in per_phase:
        for name, s in c.items():
            if name not in out:
                out[name] = dict(s)
                continue
            m = out[name]
            for key, val in s.items():
                if key.startswith("min_"):
                    m[key] = min(m.get(key, np.inf), val)
            if m["first_violation_t"] is None and s["first_violation_t"] is not None:
                m["first_violation_t"], m["first_violation"] = s["first_violation_t"], s["first_violation"]
    return out


def check_task_inputs(task, controller, effects):
    """What a task's run does not support yet, refused with the reason."""
    if effects is not None and effects.active:
        raise DimensionError("a task's plant takes model errors (mass_scale, com_offset, constraint_offsets, "
                             "constraint_tilt), not running effects (friction, saturation, noise, delay) yet")  # fmt: skip
    if getattr(controller, "force_feedback", None) is not None:
        raise DimensionError("a force-feedback loop is not supported for a task yet")


