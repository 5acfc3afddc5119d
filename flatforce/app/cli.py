"""The ``flatforce`` command: run, check, plan, inspect, robots.

Exit codes: 0 success; 1 a run stopped early or a check failed (results are still
written); 2 bad input (one line naming the key and the problem, no traceback).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..errors import FlatforceError

EXIT_OK, EXIT_STOPPED, EXIT_INPUT = 0, 1, 2


def _robots_dir() -> Path | None:
    for cand in (Path.cwd() / "robots", Path(__file__).resolve().parents[1] / "robots"):
        if cand.is_dir():
            return cand
    return None


def _out_dir(args, job) -> Path:
    return Path(args.output) if args.output else Path(job.config.spec.output.dir)


def _fmt_summary(s: dict) -> str:
    lines = [f"  stop reason             : {s['stop_reason']}" + (f" ({s['message']})" if s["message"] else "")]
    lines.append(f"  simulated               : {s['t_end']:.4g} s, {s['samples']} samples, {s['wall_time']:.2f} s wall")
    e_after = s["max_abs_e_after_transient"]
    lines.append(f"  max |e| after {s['transient']:g} s      : "
                 + ("no samples after the transient" if e_after is None else f"{e_after:.3e}"))
    for row, v in s["rms_e"].items():
        lines.append(f"  rms e[{row}]".ljust(26) + f": {v:.3e}")
    lam_after = s["max_abs_lambda_hat_error_after_transient"]
    lines.append(f"  max |lambda_hat - ref|  : {s['max_abs_lambda_hat_error']:.3e} whole run, "
                 + ("no samples after the transient" if lam_after is None else f"{lam_after:.3e} after {s['transient']:g} s"))
    lines.append(f"  max |phi|               : {s['max_abs_phi']:.3e}")
    lines.append(f"  min margin chart / split: {s['min_rcond_chart']:.3e} / {s['min_rcond_split']:.3e}")
    for name, c in s.get("contacts", {}).items():
        extra = f", min friction margin {c['min_friction_margin']:.4g} N" if "min_friction_margin" in c else ""
        bad = "" if c["first_violation_t"] is None else f"  VIOLATED ({c['first_violation']}) from t = {c['first_violation_t']:.4g} s"
        lines.append(f"  contact {name}".ljust(26) + f": min normal force {c['min_normal_force']:.4g} N{extra}{bad}")
    mj = s.get("mujoco")
    if mj:
        fe = mj["force_error"]
        lines.append(f"  force vs rigid prediction: {fe['whole_run']:.3e} whole run, "
                     + ("no samples after the transient" if fe["after_transient"] is None else f"{fe['after_transient']:.3e} after {s['transient']:g} s"))
        for name in mj["max_penetration"]:
            off = mj["liftoff"][name]
            slip = mj["slip"][name]
            sl = s.get("sliding", {}).get(name)
            slides = ", frictionless (slides)" if sl is None else f", slides with Coulomb friction mu {sl['mu']:g} ({sl['model']})"
            lines.append(f"  contact {name}".ljust(26) + f": max penetration {mj['max_penetration'][name]:.3g} m"
                         + (slides if slip is None else f", slip {slip:.3g} m")
                         + (f", LIFTS OFF {len(off)} time(s), first at t = {off[0][0]:.4g} s" if off else ""))
        for td in mj.get("touchdowns", []):
            got = "never" if td["first_load"] is None else f"{td['first_load']:.4g} s ({td['delay'] * 1e3:+.1f} ms)"
            lines.append(f"  touchdown {td['contact']}".ljust(26) + f": planned {td['planned']:.4g} s, first load {got}")
    for name, sl in s.get("sliding", {}).items():
        ratio = "" if sl.get("friction_ratio") is None else f", |f_t|/(mu f_n) {sl['friction_ratio']:.3g} while sliding"
        lines.append(f"  sliding {name}".ljust(26) + f": mu {sl['mu']:g} ({sl['model']}), {len(sl['reversals'])} reversal(s), "
                     f"stuck {sl['stuck_time']:.3g} s, max |d tau_bar| at a reversal {sl['max_abs_dtau_reversal']:.3g}{ratio}")
    if s.get("friction_events"):
        lines.append("  friction events".ljust(26) + f": {s['friction_events']} (stick, slip, reversal, breakaway; in the .json)")
    for a in s.get("adaptations", []):
        holds = ", ".join(f"{row} = {val:.4g}" for row, val in a["holds"].items())
        what = f"without {', '.join(a['lost'])}" if a["lost"] else "on every contact again"
        lines.append(f"  law re-formed t = {a['t']:.4g} s".ljust(26) + f": {what}; tracked {', '.join(a['tracked']) or 'none'}"
                     + (f"; holds {holds}" if holds else ""))  # fmt: skip
    for w in s.get("warnings", []):
        lines.append(f"  WARNING {w}")
    return "\n".join(lines)


def _print_distribution(job) -> None:
    d = job.info.get("distribution")
    if d is not None:
        k = int(np.argmin(d.margin))
        print(f"forces: auto ({d.solver}): lambda_hat_ref for {d.rows} on {d.t.size} samples; smallest contact "
              f"margin {d.margin[k]:.4g} N at t = {d.t[k]:.4g} s ({d.binding[k]} binding)")  # fmt: skip


def _first_run(args, warm_up: bool = False, mujoco: bool = False):
    """Say why a first run is slow (the kernels compile, once); with ``warm_up`` and when the
    command was started from the shell, compile the simulation's kernels in a second process
    meanwhile (:mod:`flatforce.app.warm`; ``mujoco``: MuJoCo's): returns that process, or None."""
    from ..kernels import cache_is_cold

    if not cache_is_cold():
        return None
    print("compiling kernels (first run only) ...", flush=True)
    if warm_up and getattr(args, "shell", False):
        from .warm import start

        return start(mujoco=mujoco)
    return None


def _engine(path, overrides) -> str:
    """The plant a run will use (``simulation.engine``: the last override that sets it, else the
    config's), read before the job is built; "own" when the config cannot say (the job's own
    error comes later)."""
    for x in reversed(overrides):
        key, _, value = x.partition("=")
        if key.strip() == "simulation.engine":
            return value.strip()
    try:
        import yaml  # (not the config module: this runs before the heavy imports)

        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
        sim = (yaml.load(Path(path).read_text(encoding="utf-8"), Loader=loader) or {}).get("simulation") or {}
        return str(sim.get("engine", "own"))
    except Exception:  # (a config the job will refuse, naming why; a guess only: the warm-up's kernels)
        return "own"


def _write_run(args, job, result, out, npz) -> dict:
    """The files a run derives from its saved result ``npz``: the CSV (with every atlas row's
    chart error), the figure, the JSON report; the report (its ``summary``, its ``files``
    {kind: path})."""
    from ..files import atomic_write_text
    from .results import result_columns, save_figure, save_json, table_csv

    files = {}
    summary = result.summary(transient=job.config.spec.output.transient)
    header, cols = result_columns(result)
    if job.info.get("atlas"):  # every atlas row's error over its phase, whichever chart is active (chart_e_ROW)
        from ..planning.atlas import chart_errors

        for row, e in chart_errors(result, job.task, job.controller.reference,
                                   {n: job.config.atlas_of(n) for n in job.info["atlas"]}, job.info["atlas"]).items():  # fmt: skip
            header.append(f"chart_e_{row}")
            cols.append(e)
    files["csv"] = str(atomic_write_text(out / f"{job.name}.csv", table_csv(header, cols)))
    files["npz"] = str(npz)
    if not args.no_plot:
        from ..view.plotting import figure_result

        fig = figure_result(result, title=job.name)
        files["png"] = str(save_figure(out / f"{job.name}.png", fig))
        import matplotlib.pyplot as plt

        plt.close(fig)
    doc = {"name": job.name, "config": job.config.raw, "structure": job.structure0.as_dict(),
           "summary": summary, "files": files}  # fmt: skip
    if result.friction_events:  # (t [s], joint or contact, stick | slip | reversal | breakaway)
        doc["friction_events"] = [list(e) for e in result.friction_events]
    d = job.info.get("distribution")
    if d is not None:
        doc["force_distribution"] = {"solver": d.solver, "rows": d.rows, "min_margin": float(d.margin.min()),
                                     "t_min_margin": float(d.t[int(np.argmin(d.margin))])}  # fmt: skip
    if job.info.get("atlas") or job.info.get("handover"):  # the schedule, each switch as run, each chart's closed form
        from ..planning.atlas import segment_closed_form

        task = job.task
        doc["schedules"] = job.atlas_report()  # {phase: {kind: atlas | handover, segments, switches, ...}}
        if job.info.get("atlas"):
            doc["chart_switches"] = [{**sw, "chart_before": task.charts[task.names.index(sw["before"])],
                                      "chart_after": task.charts[task.names.index(sw["after"])]}
                                     for sw in result.switches if task.charts[task.names.index(sw["after"])] is not None]  # fmt: skip
            doc["chart_segments"] = segment_closed_form(result, task, job.controller.gains)
        if job.info.get("handover"):
            doc["handover_switches"] = [sw for sw in result.switches if task.names.index(sw["after"]) in task.margin_handovers]
    files["json"] = str(out / f"{job.name}.json")
    save_json(out / f"{job.name}.json", doc)
    return doc


def cmd_run(args) -> int:
    from .job import Job
    from .results import save_npz

    overrides = list(args.set or ()) + ([f"simulation.engine={args.engine}"] if getattr(args, "engine", None) else [])
    warm_up = _first_run(args, warm_up=True, mujoco=_engine(args.config, overrides) == "mujoco")
    job = Job.from_file(args.config, overrides)
    if warm_up is not None:  # the chart solve here while the warm-up ends, then its kernels from the cache
        from .warm import finish, prime

        prime(job, plot=not args.no_plot)
        finish(warm_up)
    print(f"flatforce run {job.name}: {job.system}" + (" in MuJoCo" if job.config.spec.simulation.engine == "mujoco" else ""))
    print(str(job.structure0))
    _print_joint_dynamics(job)
    _print_distribution(job)
    problems = []
    if job.task is not None:
        _print_phases(job)
        mode = job.config.spec.switching.continuity
        if mode != "off":
            _, problems = job.check_task()
            if problems and mode == "strict":
                for line in problems:
                    print(f"  {line}")
                print(f"run refused: {len(problems)} problem(s) in the phases and switches (switching.continuity: "
                      f"strict; 'warn' runs anyway)")  # fmt: skip
                return EXIT_STOPPED
    result = job.simulate(progress=not args.quiet)
    result.warnings = [f"check: {line}" for line in problems] + result.warnings
    out = _out_dir(args, job)
    out.mkdir(parents=True, exist_ok=True)
    npz = save_npz(out / f"{job.name}.npz", result, {"config": job.config.raw, "name": job.name, "config_path": str(job.config.path)})
    try:  # the result first: what the columns, the figure and the report derive from, kept if one of them fails
        doc = _write_run(args, job, result, out, npz)
    except Exception:
        print(f"flatforce: the run's result is in {npz}; writing what derives from it failed:", file=sys.stderr)
        raise
    summary, files = doc["summary"], doc["files"]
    print("summary:")
    print(_fmt_summary(summary))
    if result.phase is not None:
        _print_switches(result.switches, planned=False)
        if "chart_segments" in doc:
            for seg in doc["chart_segments"]:
                print(f"  chart [{seg['chart']}] of {seg['phase']:<14} max |e - closed form| {seg['max_abs_e_minus_closed_form']:.3e}, "
                      f"max |e| {seg['max_abs_e']:.3e}")  # fmt: skip
        for ph in summary["phases"]:
            e = ph["max_abs_e_after_transient"]
            print(f"  phase {ph['name']:<12} max |e| after {summary['transient']:g} s "
                  + ("-" if e is None else f"{e:.3e}") + f", max |lambda_hat - ref| {ph['max_abs_lambda_hat_error']:.3e}, "
                  f"max |phi| {ph['max_abs_phi']:.3e}")  # fmt: skip
    print("wrote " + ", ".join(files.values()))
    if getattr(args, "html", None) or getattr(args, "meshcat", False):
        _viz_after_run(args, job, result)
    return EXIT_OK if result.completed else EXIT_STOPPED


def _print_phases(job) -> None:
    """A task's phases: interval, rows and tracked forces, one line each; the phases the run
    ends before."""
    print("phases:")
    for p in job.phases:
        print(f"  {p.name:<12} [{p.t_start:g}, {p.t_end:g}] s  constraints {', '.join(p.constraint_rows) or '-'}; "
              f"outputs {', '.join(p.output_rows) or '-'}; tracked {', '.join(p.tracked_rows) or '-'}")  # fmt: skip
    late = job.task.unreached(job.config.spec.simulation.duration)
    if late:
        print(f"  not reached: {', '.join(late)} (simulation.duration = {job.config.spec.simulation.duration:g} s ends before)")


def _print_atlas(report: dict) -> None:
    """Per atlas phase: its chart segments and switches, the transfer residuals, dwell warnings."""
    for name, a in report.items():
        if a["kind"] == "atlas":
            print(f"atlas of phase {name!r}: charts {', '.join('[' + c + ']' for c in a['charts'])}; reference in "
                  f"[{', '.join(a['reference_chart'])}]")  # fmt: skip
        else:
            print(f"handover by margin in phase {name!r}: splits {', '.join('[' + c + ']' for c in a['charts'])}")
        word = "chart" if a["kind"] == "atlas" else "split"
        for seg in a["segments"]:
            best = "-" if seg["best_alternative"] is None else f"{seg['best_alternative']:.3g}"
            print(f"  {word} [{seg['chart']}] [{seg['t_start']:.6g}, {seg['t_end']:.6g}] s: least margin "
                  f"{seg['min_margin']:.3g} at {seg['at']:.6g} s (best alternative there {best})")  # fmt: skip
        for sw in a["switches"]:
            sens = (f", max |d tau_bar| {sw['max_abs_dtau_bar']:.3e}, d(d tau_bar)/de {sw['dtau_de']:.3g}, "
                    f"/d(e_dot) {sw['dtau_dedot']:.3g}") if "dtau_de" in sw else ""  # fmt: skip
            kick = f", kick gain {sw['kick_gain']:.3g} 1/s" if "kick_gain" in sw else ""
            print(f"  switch [{sw['before']}] -> [{sw['after']}] at t = {sw['t']:.6g} s: margins {sw['margin_before']:.3g} -> "
                  f"{sw['margin_after']:.3g}{kick}, after a dwell of {sw['dwell']:.4g} s{sens}")  # fmt: skip
        res = ", ".join(f"{r} {v[0]:.2e}/{v[1]:.2e}/{v[2]:.2e}" for r, v in a["transfer_residual"].items())
        if res:
            print(f"  carried-over references, largest error between samples (value/rate/acceleration): {res}")
        for w in a["warnings"]:
            print(f"  WARNING {w}")


def _print_switches(switches, planned: bool) -> None:
    """One line per switch (a MuJoCo run's records hold only the times and rows)."""
    for s in switches:
        lam = ", ".join(f"{r} {v:.3g} N" for r, v in s.get("lambda_released", {}).items())
        when = f"t = {s['t']:g} s" if planned else f"t = {s['t']:.6g} s (planned {s['t_planned']:g})"
        jump = f", max |d tau_bar| {s['max_abs_dtau_bar']:.3e}" if "max_abs_dtau_bar" in s else ""
        print(f"  switch {s['before']} -> {s['after']} at {when}: released {s['released'] or '-'}, added "
              f"{s['added'] or '-'}{jump}" + (f", lambda before release {lam}" if lam else ""))


def _viz_after_run(args, job, result):
    _show(args, result, job.system, job.config.name)


def _show(args, result, system, title):
    """The viewer's outputs a command asked for: ``--html FILE`` and/or ``--meshcat``."""
    from ..view import viz

    if args.html:
        print(f"wrote {viz.export_html(result, system, args.html, title=title, speed=args.speed)}")
    if args.meshcat:
        viz.play_live(result, system, speed=args.speed, zmq_url=args.zmq_url)


def _structure_along(p, along):
    """Closest approach of the plan to each singular set: the smallest margin (rcond₁, the
    controller's own measure, recorded by the plan) and when; a sign change of a determinant
    between two samples (the controller's LU factors, as a run sees them) is a crossing.
    ``along``: the sliding contacts along the plan (where one reverses, [J_effᵀ R̄  P] jumps)."""
    from ..planning.friction import sign_changes

    worst = {}
    for key, margin, sign in (("chart", p.rcond_chart, p.det_sign_chart),
                              ("nonorthogonality", p.rcond_split, p.det_sign_split)):  # fmt: skip
        k = int(np.argmin(margin))
        entry = [float(margin[k]), float(p.t[k]), None]
        flips = sign_changes(sign, p.t, along if key == "nonorthogonality" else ())
        if flips.size:
            i = int(flips[0])
            entry = [0.0, float(p.t[i + 1]), (float(p.t[i]), float(p.t[i + 1]))]
        worst[key] = entry
    return worst


def cmd_check(args) -> int:
    from .job import Job

    _first_run(args)
    job = Job.from_file(args.config, args.set or ())
    if job.task is not None:
        return _check_task(job)
    print(f"flatforce check {job.name}: {job.system}")
    print("at the initial state:")
    print(str(job.structure0))
    _print_distribution(job)
    threshold = job.config.spec.simulation.min_margin
    wraps = _print_wrapping(job)
    p = job.plan()
    ok = p.complete and wraps
    print(f"along the planned reference ({len(p.t)} samples over {p.t[-1] if len(p.t) else 0:.4g} s):")
    if not p.complete:
        print(f"  plan stopped: {p.message}")
    if len(p.t):
        from ..planning.friction import sliding_along

        along = sliding_along(job.system, p)
        worst = _structure_along(p, along)
        for key, (val, t, crossing) in worst.items():
            flag = "ok" if val >= threshold else "FAILS"
            ok &= val >= threshold
            where = f"crosses between t = {crossing[0]:.4g} and {crossing[1]:.4g} s" if crossing else f"at t = {t:.4g} s"
            print(f"  closest approach, {key:<17}: margin {val:.3e} {where}  {flag}")
        ok &= _print_feasibility(job, p)
        ok &= _print_sliding(along)
    print("check " + ("passed" if ok else f"FAILED (threshold {threshold:g} on the margins; contacts and efforts >= 0)"))
    return EXIT_OK if ok else EXIT_STOPPED


def _wrap_problems(system, outputs, t) -> list[str]:
    """Per angle output of ``system`` without a ``period`` (an atan2 expression, a log3 row) whose
    reference (``outputs``: row → signal, sampled at the times ``t``) leaves its range (−P/2, P/2]:
    one line naming the row, the time and the period to give it."""
    from ..law.reference import Reference

    rng = system.output_ranges
    idx = np.flatnonzero((rng > 0) & ~(system.output_periods > 0))
    if not idx.size or not len(t):
        return []
    rows = system.output_rows
    psi = np.atleast_2d(Reference({r: outputs[r] for r in rows if r in outputs}, {}).bind(rows, [])(t).psi).reshape(len(t), -1)
    out = []
    for i in idx:
        bad = np.flatnonzero(np.abs(psi[:, i]) > rng[i] / 2 + 1e-12)
        if bad.size:
            k = int(bad[0])
            out.append(f"output {rows[i]}: its reference {psi[k, i]:.6g} at t = {t[k]:.4g} s leaves the row's range "
                       f"(-{rng[i] / 2:.6g}, {rng[i] / 2:.6g}]: give the output period: {float(rng[i])!r} (its error is "
                       f"then taken modulo the period)")  # fmt: skip
    return out


def _print_wrapping(job) -> bool:
    """:func:`_wrap_problems` of an unphased config along its plan's times, one failing line each;
    True when there is none."""
    lines = _wrap_problems(job.system, job.reference.outputs, job.plan_times())
    for line in lines:
        print(f"  {line}  FAILS")
    return not lines


def _print_sliding(along) -> bool:
    """One line per sliding contact along the plan (``along``: reversals with τ̄'s jump, the
    Painlevé ratio); True when none fails."""
    from ..planning.friction import PAINLEVE_MIN

    ok = True
    for sl in along:
        jumps = ", ".join(f"t = {t:.4g} s |d tau_bar| {d:.3g}" for t, d in sl.reversals[:4]) or "none"
        probs = sl.problems()
        print(f"  sliding {sl.name}: mu {sl.mu:g}, friction up to {np.abs(sl.friction).max(initial=0.0):.4g} N, "
              f"min Painleve ratio {sl.painleve.min():.4g} (> {PAINLEVE_MIN:g}), reversals: {jumps}"
              + ("  FAILS" if probs else ""))  # fmt: skip
        for line in probs:
            print(f"    {line}")
        ok &= not probs
    return ok


def _check_task(job) -> int:
    """``check`` of a phased config: every phase along its plan, every switch; one line per problem."""
    print(f"flatforce check {job.name}: {job.system}")
    print("at the initial state:")
    print(str(job.structure0))
    _print_phases(job)
    tp, problems = job.check_task()
    t_all = job.plan_times()
    for k, ph in enumerate(job.task.phases):  # an angle output past its cut without a period, phase by phase
        t = t_all[(t_all >= ph.t_start - 1e-12) & (t_all <= ph.t_end + 1e-12)]
        problems = problems + [f"phase {ph.name!r}: {line}" for line in _wrap_problems(ph.system, job.reference.outputs, t)]
    n = sum(p.t.size for p in tp.phases)
    print(f"along the planned reference ({n} samples over {len(tp.phases)} phases):")
    for k, p in enumerate(tp.phases):
        if p.t.size:
            print(f"  phase {job.task.phases[k].name:<12} margins chart {p.rcond_chart.min():.3e}, split "
                  f"{p.rcond_split.min():.3e}")  # fmt: skip
    _print_switches(tp.switches, planned=True)
    _print_atlas(job.atlas_report(tp))
    for line in problems:
        print(f"  FAILS {line}")
    tol = job.config.switch_tolerance()
    print("check " + ("passed" if not problems else
                      f"FAILED: {len(problems)} problem(s) (margins >= {job.config.spec.simulation.min_margin:g}; "
                      f"switch tolerances: force {tol.force:g}, value {tol.value:g}, velocity {tol.velocity:g}, "
                      f"acceleration {tol.acceleration:g}, tau_jump {tol.tau_jump:g})"))  # fmt: skip
    return EXIT_OK if not problems else EXIT_STOPPED


def _feasibility(job, p):
    """The contact margins (:mod:`flatforce.model.contacts`) and the effort margins along a plan."""
    from ..model.contacts import effort_margins

    contacts = job.system.contacts.margins(p.t, p.q, p.lam) if job.system.contacts else []
    return contacts, effort_margins(job.system, p.tau_bar)


def _print_feasibility(job, p) -> bool:
    """One line per contact and per actuator over limit; True when all are feasible."""
    from ..model.contacts import EFFORT_ROUNDING

    contacts, efforts = _feasibility(job, p)
    ok = True
    for m in contacts:
        msg = m.message()
        if msg is None:
            worst = ", ".join(f"{c} {np.min(v):.4g}" for c, v in m.margins.items())
            print(f"  contact {m.name}: ok (smallest margins: {worst})")
        else:
            print(f"  contact {msg}  FAILS")
            ok = False
    for name, margin in efforts.items():
        bad = np.flatnonzero(margin < -EFFORT_ROUNDING)
        if bad.size:
            k = int(np.argmin(margin))
            print(f"  effort {name}: |tau| exceeds the URDF limit by {-margin[k]:.4g} from t = {p.t[bad[0]]:.4g} s  FAILS")
            ok = False
    return ok


def cmd_plan(args) -> int:
    from .job import Job
    from ..files import atomic_write_text
    from .results import plan_columns, save_figure, table_csv

    _first_run(args)
    job = Job.from_file(args.config, args.set or ())
    p = job.plan()
    if job.task is not None:
        return _plan_task(args, job, p)
    out = _out_dir(args, job)
    out.mkdir(parents=True, exist_ok=True)
    header, cols = plan_columns(p)
    contacts, efforts = _feasibility(job, p)
    for m in contacts:
        for cond, values in m.margins.items():
            header.append(f"margin_{m.name}_{cond}")
            cols.append(values)
    for name, values in efforts.items():
        header.append(f"margin_effort_{name}")
        cols.append(values)
    from ..planning.friction import sliding_along

    sliding = sliding_along(job.system, p)
    for sl in sliding:  # the sliding direction and the friction force the law compensates
        for d, axis in enumerate("xyz"):
            header.append(f"slip_dir_{sl.name}.{axis}")
            cols.append(sl.direction[:, d])
        header += [f"friction_{sl.name}", f"painleve_{sl.name}"]
        cols += [sl.friction, sl.painleve]
    csv = atomic_write_text(out / f"{job.name}_plan.csv", table_csv(header, cols))
    print(f"flatforce plan {job.name}: {len(p.t)} samples" + ("" if p.complete else f"; stopped: {p.message}"))
    lims = job.system.actuator_limits()
    flags = 0
    for k, name in enumerate(p.names["actuators"]):
        peak = np.abs(p.tau_bar[:, k]).max(initial=0.0)
        if peak > lims[k]:
            t_over = p.t[np.argmax(np.abs(p.tau_bar[:, k]) > lims[k])]
            print(f"  WARNING torque {name}: max |tau| = {peak:.4g} N m exceeds the URDF effort limit {lims[k]:.4g} (first at t = {t_over:.4g} s)")
            flags += 1
    in_contact = {row for f in job.system.constraints if f.contact is not None for row in f.rows}
    for i, row in enumerate(p.names["constraints"]):
        if row in in_contact:  # a declared contact is checked as a whole below
            continue
        s = np.sign(p.lam[:, i])
        change = np.flatnonzero(s[1:] * s[:-1] < 0)
        if change.size:
            print(f"  WARNING force {row}: changes sign {change.size} time(s), first at t = {p.t[change[0] + 1]:.4g} s "
                  f"(a unilateral contact would separate)")  # fmt: skip
            flags += 1
    for m in contacts:
        msg = m.message()
        if msg is not None:
            print(f"  WARNING contact {msg}")
            flags += 1
    for sl in sliding:
        for t, d in sl.reversals:
            print(f"  reversal {sl.name}: t = {t:.4g} s, tau_bar jumps by {d:.4g} (Coulomb friction turns with the slip)")
        for line in sl.problems():
            print(f"  WARNING sliding {line}")
            flags += 1
    files = [str(csv)]
    if not args.no_plot:
        from ..view.plotting import figure_plan

        fig = figure_plan(p, title=f"{job.name}: flat parametrization", effort_limits=lims, contacts=contacts)
        files.append(str(save_figure(out / f"{job.name}_plan.png", fig)))
    print(f"  {flags} warning(s); wrote " + ", ".join(files))
    return EXIT_OK if p.complete else EXIT_STOPPED


def _plan_task(args, job, tp) -> int:
    """``plan`` of a phased config: the merged plan to CSV (a ``phase`` column, NaN where a row
    is inactive) and PNG (phases shaded), the problems of :func:`_check_task` as warnings."""
    from ..files import atomic_write_text
    from ..planning.switching import check_task
    from .results import plan_columns, save_figure, table_csv

    problems = check_task(job.controller, tp, job.config.switch_tolerance(), job.config.spec.simulation.min_margin)
    p = tp.merged()
    out = _out_dir(args, job)
    out.mkdir(parents=True, exist_ok=True)
    header, cols = plan_columns(p)
    csv = atomic_write_text(out / f"{job.name}_plan.csv", table_csv(header, cols))
    print(f"flatforce plan {job.name}: {len(p.t)} samples over {len(tp.phases)} phases" + ("" if tp.complete else f"; stopped: {tp.message}"))
    _print_switches(tp.switches, planned=True)
    _print_atlas(job.atlas_report(tp))
    for line in problems:
        print(f"  WARNING {line}")
    files = [str(csv)]
    if not args.no_plot:
        from ..view.plotting import figure_plan

        fig = figure_plan(p, title=f"{job.name}: flat parametrization", effort_limits=job.task.phases[0].system.actuator_limits())
        files.append(str(save_figure(out / f"{job.name}_plan.png", fig)))
    print(f"  {len(problems)} warning(s); wrote " + ", ".join(files))
    return EXIT_OK if tp.complete else EXIT_STOPPED


def cmd_export_mujoco(args) -> int:
    """``flatforce export-mujoco CONFIG -o model.xml``: the MuJoCo plant's model as MJCF."""
    from ..files import atomic_write_text
    from ..sim.mujoco_export import exact_xml
    from .config import load_config
    from .job import mujoco_plant_of

    cfg = load_config(args.config, overrides=list(args.set or ()) + ["simulation.mujoco.collisions=true"])  # the meshes too
    plant = mujoco_plant_of(cfg)  # the model alone: no start, no plan
    xml = exact_xml(plant.spec, plant.m)  # MuJoCo's writer, its numbers again at full precision
    explicit = [it.f.name for it in plant.contacts if it.sliding is not None]
    note = (f"sliding contacts {explicit} are frictionless pairs here: flatforce applies their Coulomb force "
            f"from its loop (simulation.mujoco.sliding_friction: explicit); export with --set "
            f"simulation.mujoco.sliding_friction=native for MuJoCo's own friction on them") if explicit else ""  # fmt: skip
    if note:  # said in the file too, where a MuJoCo user reads it
        i = xml.index(">", xml.index("<mujoco")) + 1
        xml = xml[:i] + f"\n  <!-- flatforce: {note.replace('--set ', '')} -->" + xml[i:]  # ("--" may not be in a comment)
    path = atomic_write_text(Path(args.output), xml)
    print(f"wrote {path}: {plant.m.nbody - 1} bodies, {plant.m.njnt} joints, {plant.m.nsite} sites, "
          f"{len(plant.contacts)} contact pairs, {plant.m.neq} equalities")  # fmt: skip
    if note:
        print(f"  {note}")
    return EXIT_OK


def cmd_actuators(args) -> int:
    import json

    from ..planning.actuators import advise_actuators
    from .job import Job

    job = Job.from_file(args.config, args.set or ())
    if job.task is not None:
        raise FlatforceError("actuators: the adviser ranks one constraint set; a phased config has several "
                             "(run it on one phase's constraints and outputs)")  # fmt: skip
    p = job.plan()
    choices = advise_actuators(job.system, p, count=args.count, top=args.top)
    if args.json:
        print(json.dumps([c.as_dict() for c in choices], indent=2))
        return EXIT_OK
    L = args.count or job.system.l
    print(f"flatforce actuators {job.name}: sets of {L} actuated joints along the planned reference "
          f"({len(p.t)} samples over {p.t[-1]:.4g} s), best first")  # fmt: skip
    for c in choices:
        where = (f"crosses the singular set {len(c.crossings)} time(s), first between t = {c.crossings[0][0]:.4g} "
                 f"and {c.crossings[0][1]:.4g} s" if c.crossings else f"smallest margin {c.min_margin:.3e} at t = {c.t_min:.4g} s")  # fmt: skip
        print(f"  {', '.join(c.actuators):<40} {where}")
    return EXIT_OK


def cmd_sweep(args) -> int:
    from .sweep import sweep

    res = sweep(args.config, grid=args.grid or (), random=args.random or (), samples=args.samples, seed=args.seed,
                workers=args.workers, backend=args.backend, address=args.address, out=args.output,
                overrides=args.set or ())  # fmt: skip
    stopped = [r for r in res.rows if r.get("stop_reason") != "completed"]
    print(f"flatforce sweep: {len(res.rows)} runs ({res.skipped} already in {res.out}), {len(stopped)} stopped early")
    for r in stopped[:10]:
        print(f"  {r['run']} {dict((k, r.get(k)) for k in res.keys)}: {r['stop_reason']} {r.get('message', '')}")
    print("wrote " + ", ".join(res.files.values()))
    return EXIT_OK


def _load_robot(spec: str):
    from ..model.robot import Robot

    path = Path(spec)
    if path.suffix.lower() == ".urdf" or path.exists():
        return Robot.from_urdf(path)
    return Robot.from_example_robot_data(spec)


def _print_joint_dynamics(job) -> None:
    """What the law and the plant model of the joints' own dynamics (one line per joint that has
    some), and how the law compensates them."""
    from ..model.joint_dynamics import JointDynamics

    sysm = job.system.phases[0].system if job.task is not None else job.system
    lines = JointDynamics.of(sysm.model).describe(sysm.robot)
    if not lines:
        print("joint dynamics: none modelled")
        return
    ctrl = job.controller.controllers[0] if job.task is not None else job.controller
    how = ("not compensated by the law (compensation.joint_dynamics: false)" if ctrl.joint_dynamics.active is False
           else f"compensated: D (qdot + {ctrl.damping_timestep:g} s qdd*) + F s, rest speed {ctrl.rest_speed:g}")
    print(f"joint dynamics ({len(lines)} joints, {how}):")
    for line in lines[:8]:
        print(f"  {line}")
    if len(lines) > 8:
        print(f"  ... and {len(lines) - 8} more")


def cmd_inspect(args) -> int:
    robot = _load_robot(args.robot)
    print(robot.describe())
    return EXIT_OK


def cmd_robots(args) -> int:
    from ..model.urdf import example_robot_data_names

    d = _robots_dir()
    print("robots/ (URDF files):")
    for f in sorted(d.glob("*.urdf")) if d else []:
        print(f"  {f}")
    print("example-robot-data names:")
    print("  " + ", ".join(example_robot_data_names()))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="flatforce", description="Flatness-based position/force control of constrained robots.")
    ap.add_argument("--debug", action="store_true", help="show Python tracebacks")
    sub = ap.add_subparsers(dest="command", required=True)

    def config_cmd(name, help_):
        p = sub.add_parser(name, help=help_)
        p.add_argument("config", help="YAML config file")
        p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", help="override a config value (repeatable; a row name as written: reference.forces.HR_FOOT.z=-3)")
        return p

    p = config_cmd("run", "simulate a config and write CSV, NPZ, PNG and JSON results")
    p.add_argument("-o", "--output", help="results folder (default: output.dir of the config)")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG figure")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument("--html", metavar="FILE", help="also write a standalone HTML animation")
    p.add_argument("--meshcat", action="store_true", help="play the result in a live meshcat viewer")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed factor for --meshcat")
    p.add_argument("--zmq-url", help="connect to a running meshcat server (e.g. tcp://127.0.0.1:6000) instead of starting one")
    p.add_argument("--engine", choices=["own", "mujoco"], help="the plant: flatforce's rigid one (default) or MuJoCo's soft contacts")
    p.set_defaults(func=cmd_run)
    p = config_cmd("export-mujoco", "write the config's MuJoCo model (robot, contacts, equalities) as MJCF")
    p.add_argument("-o", "--output", required=True, help="the .xml file to write")
    p.set_defaults(func=cmd_export_mujoco)
    p = config_cmd("check", "structure at the initial state and along the planned reference")
    p.set_defaults(func=cmd_check)
    p = config_cmd("plan", "flat parametrization of the reference to CSV and PNG")
    p.add_argument("-o", "--output", help="results folder")
    p.add_argument("--no-plot", action="store_true")
    p.set_defaults(func=cmd_plan)
    p = config_cmd("actuators", "rank the sets of actuated joints by their non-orthogonality margin along the plan")
    p.add_argument("--count", type=int, help="number of actuators L (default: the config's)")
    p.add_argument("--top", type=int, help="show the K best")
    p.add_argument("--json", action="store_true", help="a JSON list of {actuators, min_margin, t_min, crossings}")
    p.set_defaults(func=cmd_actuators)
    p = config_cmd("sweep", "many runs of a config over grids and random draws, one table")
    p.add_argument("--grid", action="append", metavar="KEY=V1,V2,...", help="values of a key (repeatable; all combinations)")
    p.add_argument("--random", action="append", metavar="KEY=normal(MU,SIGMA)|uniform(A,B)", help="a random key (repeatable)")
    p.add_argument("--samples", type=int, default=1, help="random draws per grid combination")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, help="processes or Dask workers (default: the CPU count)")
    p.add_argument("--backend", choices=["local", "dask"], default="local")
    p.add_argument("--address", help="a running Dask scheduler (tcp://host:port); default: a LocalCluster on 127.0.0.1")
    p.add_argument("-o", "--output", help="results folder (default: OUTPUT_DIR/NAME_sweep)")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("inspect", help="joints, frames, nq/nv and limits of a robot")
    p.add_argument("robot", help="URDF path or example-robot-data name")
    p.set_defaults(func=cmd_inspect)
    p = sub.add_parser("robots", help="the robots in robots/ and the example-robot-data names")
    p.set_defaults(func=cmd_robots)
    p = sub.add_parser("view", help="replay a result file (.npz)")
    p.add_argument("result", help="a RESULT.npz written by flatforce run")
    p.add_argument("--html", metavar="FILE", help="write a standalone HTML animation")
    p.add_argument("--meshcat", action="store_true", help="play in a live meshcat viewer")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--zmq-url", help="connect to a running meshcat server instead of starting one")
    p.set_defaults(func=cmd_view)
    return ap


def cmd_view(args) -> int:
    """``flatforce view RESULT.npz [--html FILE] [--meshcat]``: the result file and the config
    stored in it are read here; the viewer gets the result and the system."""
    import yaml

    from .config import load_config
    from .results import load_npz

    result, extra = load_npz(args.result)
    if "config" not in extra:
        raise FlatforceError(f"{args.result} holds no config: write it with flatforce run")
    cfg = load_config(text=yaml.safe_dump(extra["config"]))
    cfg_path = extra.get("config_path")
    if cfg_path and cfg_path != "None":
        cfg.path = Path(cfg_path)
    if not args.html and not args.meshcat:
        raise FlatforceError("view: give --html FILE and/or --meshcat")
    _show(args, result, cfg.build_task() if cfg.phased else cfg.build_system(), cfg.name)
    return 0


def main(argv=None) -> int:
    """The ``flatforce`` command; ``argv`` None reads the shell's arguments (the console script,
    ``python -m flatforce``), a list is an in-process call (tests, scripts)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.shell = argv is None
    try:
        return args.func(args)
    except FlatforceError as exc:
        if args.debug:
            raise
        print(f"flatforce: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("flatforce: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a results folder that cannot be written, a full disk ...
        if args.debug:
            raise
        print(f"flatforce: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:  # an internal error: say so, in one line, unless --debug
        if args.debug:
            raise
        print(f"flatforce: internal error ({type(exc).__name__}): {exc} (run with --debug for a traceback)", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
