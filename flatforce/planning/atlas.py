r"""An atlas scheduled on the plan: chart margins, switch times, every chart's reference carried over.

The phase is planned in its reference chart (the chart its reference is given in, regular along
the path).  On the plan's samples (the control grid) each chart c of the atlas gives

    m_c = σ_min(Jψ_c T)                                  (the tangent margin, :mod:`~flatforce.model.atlas`)
    ψ_c,ref = ψ_c(q),  ψ̇_c,ref = Jψ_c v,  ψ̈_c,ref = Jψ_c a + J̇ψ_c v     (the transfer)

and the switch times follow from the margins (:func:`~flatforce.model.atlas.select_charts`).  The
transfer is joined by a quintic Hermite (:class:`~flatforce.Hermite`): C² and exact at the samples,
so at a switch time (a sample) both charts' references describe the same planned state and the two
laws agree there (|Δτ̄| = 0 up to the Newton tolerance).  Between samples the Hermite's error is
measured at the midpoints, against the plan there (``transfer_residual``).

A switch off the plan jumps (issue 23's note, §1.4): Δ(λ̄, τ̄) = [Jφᵀ R̄ P]⁻¹ M Δq̈*, first order in
the error unless the reference is at rest.  :func:`switch_report` measures it at each planned switch:
∂Δτ̄/∂e and ∂Δτ̄/∂ė by central differences of both laws along the surface, and the *kick gain*
κ = ‖DH⁻¹ ∂ė′/∂e‖ [1/s] (H the transition map old chart → new chart: an error e in the old chart
leaves the new chart with ė′ ≈ DH ė + D²H[e, ṙ]).  A dwell shorter than 4/ω is warned about: the
error does not contract between switches unless κ ≪ ω or the dwell is several 1/ω.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import FlatforceError, PhaseError
from ..law.signals import Hermite
from ..model.atlas import Atlas, select_charts, tangent_basis, tangent_margin
from ..model.chart import solve_configuration
from ..model.system import ChartState, ConstrainedSystem


@dataclass
class AtlasSchedule:
    """The schedule of one atlas phase.

    Attributes:
        phase: the phase as given; labels: each chart's name; reference_rows: the reference chart;
        t (T,) [s]: the plan's samples; margins (T, C): each chart's tangent margin there;
        segments: [(chart, t_end)] in time order; signals: {row: Hermite} of every carried-over
        row; transfer_residual: {row: (value, rate, acceleration)}, the largest Hermite error at the
        midpoints between samples; switches: one dict per switch (t, before, after, their margins,
        the best alternative, the kick gain); warnings: dwell warnings.
    """

    phase: str
    labels: list[str]
    reference_rows: list[str]
    t: np.ndarray
    margins: np.ndarray
    segments: list[tuple[int, float]]
    signals: dict = field(default_factory=dict)
    transfer_residual: dict = field(default_factory=dict)
    switches: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def segment_table(self) -> list[dict]:
        """Per chart segment: chart, [t_start, t_end] [s], the least active margin and the best
        alternative's margin at that time."""
        out, t0 = [], float(self.t[0])
        for c, t1 in self.segments:
            inside = (self.t >= t0 - 1e-12) & (self.t <= t1 + 1e-12)
            m = self.margins[inside]
            i = int(np.argmin(m[:, c]))
            other = np.delete(m[i], c)
            out.append({"chart": self.labels[c], "t_start": t0, "t_end": float(t1), "min_margin": float(m[i, c]),
                        "at": float(self.t[inside][i]),
                        "best_alternative": float(other.max()) if other.size else None})  # fmt: skip
            t0 = float(t1)
        return out

    def as_dict(self) -> dict:
        return {"phase": self.phase, "charts": self.labels, "reference_chart": self.reference_rows,
                "segments": self.segment_table(), "switches": self.switches, "warnings": self.warnings,
                "transfer_residual": {r: list(v) for r, v in self.transfer_residual.items()}}  # fmt: skip


@dataclass
class _Union:
    """Phase k's constraints and every atlas row in one evaluator: one kinematics pass a sample."""

    evaluator: object
    r: int
    n: int
    output_rows: list[str]
    output_periods: np.ndarray

    def kinematics(self, q, v):
        ev, r = self.evaluator, self.r
        ev.evaluate(q, v)
        return ChartState(q, v, ev.value[:r].copy(), ev.J[:r].copy(), ev.drift[:r].copy(), ev.value[r:].copy(),
                          ev.J[r:].copy(), ev.drift[r:].copy())  # fmt: skip


def chart_systems(task, k: int, atlas: Atlas):
    """(every chart's rows in one evaluator, one system per chart, each chart's rows in the
    first) on phase k's constraints."""
    from ..model.evaluator import Evaluator

    ph = task.phases[k]
    rows = list(dict.fromkeys(r for c in atlas.charts for r in c))
    try:
        funcs = task.functions_at(k, rows)
    except FlatforceError as exc:
        raise PhaseError(f"phase {task.origin[k]!r}: atlas {[list(c) for c in atlas.charts]}: {exc}") from None
    cons = ph.system.constraints
    union = _Union(Evaluator(task.robot, cons + funcs), ph.system.r, task.n, [x for f in funcs for x in f.rows],
                   np.concatenate([f.periods for f in funcs]))  # fmt: skip
    out, idx = [], []
    for c, chart in enumerate(atlas.charts):
        try:
            out.append(ConstrainedSystem(task.robot, ph.system.constraints, task.functions_at(k, chart), task.actuation))
        except FlatforceError as exc:
            raise PhaseError(f"phase {task.origin[k]!r}: atlas chart [{atlas.label(c)}]: {exc}") from None
        idx.append([union.output_rows.index(r) for r in out[-1].output_rows])
    return union, out, idx


def schedule_atlas(task, k: int, plan, atlas: Atlas, mid=None, omega: float | None = None) -> AtlasSchedule:
    """The schedule of phase k of ``task`` (planned in its reference chart: ``plan``, its samples
    on the control grid) over ``atlas``; ``mid``: the plan between its samples (for the transfer
    residuals); ``omega`` [rad/s]: the gains' slowest natural frequency (the dwell warning)."""
    name = task.origin[k]
    union, systems, idx = chart_systems(task, k, atlas)
    t, q, v, a = plan.t, plan.q, plan.v, plan.a
    C, T = len(systems), t.size
    labels = [atlas.label(c) for c in range(C)]
    margins = np.empty((T, C))
    series = np.empty((3, T, len(union.output_rows)))  # ψ, ψ̇, ψ̈ of every atlas row along the plan
    for i in range(T):
        kin = union.kinematics(q[i], v[i])
        series[:, i] = kin.psi, kin.J_psi @ v[i], kin.J_psi @ a[i] + kin.drift_psi
        T_i = tangent_basis(kin.J_phi, union.n)
        for c in range(C):
            margins[i, c] = np.linalg.svd(kin.J_psi[idx[c]] @ T_i, compute_uv=False)[-1]
    _check_reference_chart(task, k, plan, atlas)
    segments = select_charts(t, margins, atlas.select, labels=labels)
    sched = AtlasSchedule(name, labels, list(atlas.reference_rows), t, margins, segments)
    periods = union.output_periods
    for j, row in enumerate(union.output_rows):
        if row in atlas.reference_rows:
            continue  # the reference chart keeps the user's signal
        val = np.unwrap(series[0, :, j], period=periods[j]) if periods[j] > 0 else series[0, :, j]  # past a cut
        sched.signals[row] = Hermite(t, val, series[1, :, j], series[2, :, j])
    if mid is not None and mid.t.size:
        worst = np.zeros((3, len(union.output_rows)))
        for i in range(mid.t.size):
            kin = union.kinematics(mid.q[i], mid.v[i])
            want = np.stack([kin.psi, kin.J_psi @ mid.v[i], kin.J_psi @ mid.a[i] + kin.drift_psi])
            for j, row in enumerate(union.output_rows):
                if row in sched.signals:
                    d = sched.signals[row].derivatives(mid.t[i]) - want[:, j]
                    if periods[j] > 0:
                        d[0] = (d[0] + periods[j] / 2) % periods[j] - periods[j] / 2
                    worst[:, j] = np.maximum(worst[:, j], np.abs(d))
        sched.transfer_residual = {row: tuple(float(x) for x in worst[:, j])
                                   for j, row in enumerate(union.output_rows) if row in sched.signals}  # fmt: skip
    t_prev = float(t[0])
    for j, (c, t_s) in enumerate(segments[:-1]):
        i = int(np.argmin(np.abs(t - t_s)))
        nxt = segments[j + 1][0]
        others = [x for x in range(C) if x != c]
        kick = _kick_gain(systems[c], systems[nxt], q[i], v[i], series[1, i, idx[c]], series[:2, i][:, idx[nxt]])
        sched.switches.append({"t": float(t_s), "phase": name, "before": labels[c], "after": labels[nxt],
                               "margin_before": float(margins[i, c]), "margin_after": float(margins[i, nxt]),
                               "best_alternative": float(max(margins[i, x] for x in others)),
                               "dwell": float(t_s - t_prev), "kick_gain": kick})  # fmt: skip
        if omega is not None and j > 0 and t_s - t_prev < 4.0 / omega:
            sched.warnings.append(f"phase {name!r}: chart [{labels[c]}] is held for {t_s - t_prev:.4g} s from "
                                  f"{t_prev:.6g} s, less than 4/omega = {4.0 / omega:.4g} s: the error may not contract "
                                  f"between switches (kick gain {kick:.3g} 1/s)")  # fmt: skip
        t_prev = float(t_s)
    return sched


def _check_reference_chart(task, k: int, plan, atlas: Atlas) -> None:
    """The reference chart must be regular along the path: its tangent margin ≥ the floor at every
    sample, else the error names the first sample that is not."""
    ref = task.phases[k].system  # the phase as planned: its outputs are the reference chart
    floor = atlas.select.floor
    for i in range(plan.t.size):
        kin = ref.kinematics(plan.q[i])
        m = tangent_margin(kin.J_phi, kin.J_psi)
        if not m >= floor:
            raise PhaseError(f"reference.chart {list(atlas.reference_rows)} of phase {task.origin[k]!r} is singular along the "
                             f"path at t = {plan.t[i]:.6g} s (margin {m:.3g} < floor {floor:g}): give the reference in a "
                             f"chart that is regular along the whole path")  # fmt: skip


def _kick_gain(old: ConstrainedSystem, new: ConstrainedSystem, q, v, rate_old, ref_new, eps: float = 1e-6) -> float:
    """κ = ‖DH⁻¹ K‖₂ [1/s]: an error ε e_j in the old chart at rest relative to its reference
    (ė = 0) leaves the new chart with e′ ≈ DH ε e_j and ė′ ≈ K ε e_j (central differences)."""
    m = old.n - old.r
    psi_old = old.kinematics(q).psi
    DH, K = np.empty((m, m)), np.empty((m, m))
    for j in range(m):
        cols = []
        for sgn in (1.0, -1.0):
            target = psi_old.copy()
            target[j] += sgn * eps
            qp = solve_configuration(old, target, q)
            kin = old.kinematics(qp)
            A = np.vstack([kin.J_phi, kin.J_psi])
            vp = np.linalg.solve(A, np.concatenate([np.zeros(old.r), rate_old]))  # on the surface, ė = 0
            kn = new.kinematics(qp, vp)
            cols.append((kn.psi - ref_new[0], kn.J_psi @ vp - ref_new[1]))
        DH[:, j] = (cols[0][0] - cols[1][0]) / (2 * eps)
        K[:, j] = (cols[0][1] - cols[1][1]) / (2 * eps)
    try:
        return float(np.linalg.norm(np.linalg.solve(DH, K), 2))
    except np.linalg.LinAlgError:
        return float("inf")


def switch_report(controller, schedule: AtlasSchedule, tplan, eps: float = 1e-6) -> None:
    """Add to each switch of ``schedule`` the jump's sensitivity to error at the planned state:
    ``dtau_de_matrix`` and ``dtau_dedot_matrix`` (l × (n − r)), ∂Δτ̄/∂e and ∂Δτ̄/∂ė [N·m per
    output unit, per output unit/s] in the old chart's rows (central differences of both laws at
    the state moved along the surface), ``dtau_de``/``dtau_dedot`` their largest entries, and
    ``max_abs_dtau_bar`` of both laws at the planned state itself.  To first order a switch at an
    error (e, ė) jumps by Δτ̄ ≈ D_e e + D_ė ė."""
    task = controller.task
    for sw in schedule.switches:
        k = next((i for i, s in enumerate(task.switches) if abs(s.t - sw["t"]) < 1e-9 and task.origin[i] == sw["phase"]),
                 None)  # fmt: skip
        if k is None or k >= len(tplan.phases) or not tplan.phases[k].t.size:
            continue
        p = tplan.phases[k]
        q, v, t = p.q[-1], p.v[-1], sw["t"]
        old, law_a, law_b = task.phases[k].system, controller.controllers[k], controller.controllers[k + 1]

        def jump(qq, vv):
            return law_b.step(t, qq, vv).tau_bar - law_a.step(t, qq, vv).tau_bar

        sw["max_abs_dtau_bar"] = float(np.abs(jump(q, v)).max(initial=0.0))
        kin = old.kinematics(q)
        A = np.vstack([kin.J_phi, kin.J_psi])
        m = old.n - old.r
        De, Dd = np.empty((law_a.system.l, m)), np.empty((law_a.system.l, m))
        for j in range(m):
            d = []
            for sgn in (1.0, -1.0):
                target = kin.psi.copy()
                target[j] += sgn * eps
                qp = solve_configuration(old, target, q)
                kp = old.kinematics(qp)  # the error e_j with ė = 0: on the surface, at the planned output rate
                d.append(jump(qp, np.linalg.solve(np.vstack([kp.J_phi, kp.J_psi]), np.r_[np.zeros(old.r), kin.J_psi @ v])))
            De[:, j] = (d[0] - d[1]) / (2 * eps)
            dv = np.linalg.solve(A, np.r_[np.zeros(old.r), np.eye(m)[j] * eps])
            Dd[:, j] = (jump(q, v + dv) - jump(q, v - dv)) / (2 * eps)
        sw["dtau_de"], sw["dtau_dedot"] = float(np.abs(De).max()), float(np.abs(Dd).max())
        sw["dtau_de_matrix"], sw["dtau_dedot_matrix"] = De.tolist(), Dd.tolist()


def segment_closed_form(result, task, gains) -> list[dict]:
    """Per chart segment of a task's run: the largest |e − e_closed| [output units] over the
    segment, e_closed the solution of ë + Λ1 ė + Λ0 e = 0 from the segment's first sample
    (x = (e, ė), x(t) = expm(A (t − t_s)) x(t_s), A = [[0, I], [−Λ0, −Λ1]]); each chart's error
    follows its own design dynamics even though a switch kicks the physical error."""
    from scipy.linalg import expm

    rows = result.names["outputs"]
    out = []
    for k, ph in enumerate(task.phases):
        if task.charts[k] is None:
            continue
        sel = np.flatnonzero(result.phase == k)
        if sel.size < 2:
            continue
        idx = [rows.index(r) for r in ph.output_rows]
        m = len(idx)
        L0, L1 = (ph.gains or gains).matrices(m)
        A = np.block([[np.zeros((m, m)), np.eye(m)], [-L0, -L1]])
        t = result.t[sel] - result.t[sel[0]]
        x0 = np.concatenate([result.e[sel[0], idx], result.e_dot[sel[0], idx]])
        dt = t[1] - t[0]
        step = expm(A * dt)  # the run's grid is uniform inside a segment
        x, worst = x0.copy(), 0.0
        for i in range(1, sel.size):
            x = step @ x if abs((t[i] - t[i - 1]) - dt) < 1e-12 else expm(A * t[i]) @ x0
            worst = max(worst, float(np.abs(result.e[sel[i], idx] - x[:m]).max()))
        out.append({"phase": ph.name, "chart": task.charts[k], "t_start": float(result.t[sel[0]]),
                    "t_end": float(result.t[sel[-1]]), "max_abs_e_minus_closed_form": worst,
                    "max_abs_e": float(np.abs(result.e[sel][:, idx]).max())})  # fmt: skip
    return out


def split_margins(system, q: np.ndarray, candidates) -> np.ndarray:
    """m(R̄) = σ_min(Nᵀ Jφᵀ R̄) / σ_max(Nᵀ Jφᵀ) (N the left null basis of P) of each candidate R̄
    (a list of constraint-row indices) at q: 0 on the split's singular set det[Jφᵀ R̄ P] = 0, 1 at
    best; it does not depend on how the rows are scaled together, only on the rows chosen."""
    K = system.actuation.null.T @ system.kinematics(q).J_phi.T  # (n − l) × r
    top = np.linalg.svd(K, compute_uv=False)[0]
    return np.array([np.linalg.svd(K[:, list(c)], compute_uv=False)[-1] / top for c in candidates])


def schedule_handover(task, k: int, plan, handover) -> tuple[AtlasSchedule, list[tuple[list[str], float]]]:
    """The handovers by margin of phase k of ``task`` along its plan (its samples on the control
    grid): (the schedule as an :class:`AtlasSchedule` whose charts are the candidate R̄ sets, the
    segments as [(tracked rows, t_end)]).

    Raises:
        PhaseError: a candidate that is not n − l of the phase's constraint rows, more than 64
            candidates (name them), a sample where no candidate reaches the floor."""
    from itertools import combinations

    from ..model.atlas import Select

    system = task.phases[k].system
    rows, nb, name = system.constraint_rows, task.n - task.l, task.origin[k]
    if handover.candidates is None:
        cands = list(combinations(range(len(rows)), nb))
        if len(cands) > 64:
            raise PhaseError(f"phase {name!r}: handover by margin: {len(cands)} candidate splits of {nb} rows among {rows}; "
                             f"name at most 64 under handover.candidates")  # fmt: skip
    else:
        cands = []
        for c in handover.candidates:
            bad = [r for r in c if r not in rows]
            if bad or len(c) != nb:
                raise PhaseError(f"phase {name!r}: handover.candidates {list(c)}: an R-bar is n - l = {nb} of the "
                                 f"constraint rows {rows}" + (f"; unknown {bad}" if bad else ""))  # fmt: skip
            cands.append(tuple(rows.index(r) for r in c))
    labels = ["R-bar " + ",".join(rows[i] for i in c) for c in cands]
    margins = np.array([split_margins(system, q, cands) for q in plan.q])
    sel = Select(hysteresis=handover.hysteresis, min_dwell=handover.min_dwell, floor=handover.floor)
    segments = select_charts(plan.t, margins, sel, labels=labels, what=f"phase {name!r}: handover by margin: no split")
    sched = AtlasSchedule(name, labels, [], plan.t, margins, segments)
    t_prev = float(plan.t[0])
    for j, (c, t_s) in enumerate(segments[:-1]):
        i = int(np.argmin(np.abs(plan.t - t_s)))
        nxt = segments[j + 1][0]
        sched.switches.append({"t": float(t_s), "phase": name, "before": labels[c], "after": labels[nxt],
                               "margin_before": float(margins[i, c]), "margin_after": float(margins[i, nxt]),
                               "best_alternative": float(np.delete(margins[i], c).max()), "dwell": float(t_s - t_prev)})  # fmt: skip
        t_prev = float(t_s)
    hat = [([r for i, r in enumerate(rows) if i not in cands[c]], t_end) for c, t_end in segments]
    return sched, hat


def chart_errors(result, task, reference, atlases: dict, schedules: dict | None = None) -> dict[str, np.ndarray]:
    """{row: e (T,)}: the error of every atlas row over its whole atlas phase, active chart or not
    (ψ_c(q) − ψ_c,ref(t), wrapped where periodic; NaN outside the phase): how each chart would
    have seen the run.  ``atlases`` {phase as given: :class:`~flatforce.model.atlas.Atlas`};
    ``schedules`` {phase: :class:`AtlasSchedule`} carries the reference of the charts the law
    never switched into (a short run keeps only the rows it tracks in ``reference``)."""
    signals = {r: sg for sch in (schedules or {}).values() for r, sg in sch.signals.items()}
    signals.update(reference.outputs)
    out = {}
    for name, atlas in atlases.items():
        ks = [k for k, o in enumerate(task.origin) if o == name]
        sel = np.flatnonzero(np.isin(result.phase, ks))
        if not sel.size:
            continue
        union, _, _ = chart_systems(task, ks[0], atlas)
        e = np.full((result.t.size, len(union.output_rows)), np.nan)
        for i in sel:
            e[i] = union.kinematics(result.q[i], result.v[i]).psi
        for j, row in enumerate(union.output_rows):
            ref = signals[row](result.t[sel])
            d = e[sel, j] - ref
            per = union.output_periods[j]
            e[sel, j] = (d + per / 2) % per - per / 2 if per > 0 else d
            out[row] = e[:, j]
    return out
