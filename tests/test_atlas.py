"""An atlas of output charts (issue 23): the paper's arm around a ring with the law in the tip's x
or z, chosen along the plan by margin, every chart's reference carried over from the plan in the
ring's polar angle (``configs/paper_ring_atlas.yaml``).

The references: the closed-form ratio of the two charts' margins on a circle; the plan in the
reference chart, which every chart segment must reproduce (the flat parametrization does not
depend on the chart); each segment's error against the closed form of ë + Λ1 ė + Λ0 e = 0 from its
own start; a switch at an error against the first-order jump D_e e + D_ė ė, D by central
differences of the two laws at the planned state."""

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

import flatforce as ff
from flatforce.app.config import load_config
from flatforce.app.job import Job
from flatforce.model.atlas import Select, select_charts, tangent_margin
from flatforce.planning.atlas import chart_errors, segment_closed_form, switch_report

ROOT = Path(__file__).parents[1]
CONFIG = ROOT / "configs" / "paper_ring_atlas.yaml"
FAST = ["simulation.dt=0.002"]  # the control grid 2 ms; the plan grid 10 ms (plan.dt)


@functools.cache
def _built(offset: float = 0.0):
    return Job.from_config(load_config(CONFIG, overrides=FAST + [f"simulation.initial.offset.x={offset}"]))


def _job(offset: float = 0.0):
    job = _built(offset)
    return job, job.simulate()


def test_select_keeps_a_chart_until_another_is_better_by_the_hysteresis():
    t = np.linspace(0.0, 1.0, 101)
    a, b = 1.0 - t, t  # chart 0 falls, chart 1 rises; equal at t = 0.5
    sel = select_charts(t, np.c_[a, b], Select(hysteresis=0.25, floor=0.01))
    # the switch: the first sample where t >= 1.25 (1 - t), t = 5/9
    assert sel == [(0, pytest.approx(0.56)), (1, 1.0)]
    assert select_charts(t, np.c_[a, b], Select(hysteresis=0.0, floor=0.01))[0][1] == pytest.approx(0.51)
    # a minimum dwell holds a chart past its hysteresis point, a floor cuts it short
    bump = np.c_[a, b + 1.0 * (t > 0.1) * (t < 0.2)]  # chart 1 better by > 25 % on (0.12, 0.2) only
    free = select_charts(t, bump, Select(hysteresis=0.25, floor=0.01))
    assert [(c, round(x, 9)) for c, x in free] == [(0, 0.12), (1, 0.2), (0, 0.56), (1, 1.0)]
    held = select_charts(t, bump, Select(hysteresis=0.25, min_dwell=0.3, floor=0.01))
    assert [(c, round(x, 9)) for c, x in held] == [(0, 0.56), (1, 1.0)]  # the bump is inside the dwell
    forced = select_charts(t, np.c_[a, b], Select(hysteresis=5.0, floor=0.295))
    assert forced[0] == (0, pytest.approx(0.71))  # 1 - t < 0.295 from t = 0.71: the floor, not the hysteresis
    with pytest.raises(ff.PhaseError, match=r"no chart covers t = 0\.5 s \(margins \[x\] 0\.02, \[z\] 0\.02"):
        select_charts(t, np.c_[0.02 + 0 * t, 0.02 + 0 * t] + np.c_[np.abs(t - 0.5), np.abs(t - 0.5)],
                      Select(floor=0.025), labels=["x", "z"])  # fmt: skip


def test_tangent_margins_on_a_circle_are_in_the_ratio_of_the_normal():
    """On a circle, coordinate chart k has σ_min ∝ |n_k| (the arm's Jacobian a common factor), so
    m_x / m_z = |sin α| / |cos α| at the polar angle α."""
    job = _built()
    sx, sz = job.task.phases[0].system, job.task.phases[1].system
    for alpha in np.linspace(-1.4, 1.4, 8):
        q = ff.solve_configuration(ff.ConstrainedSystem(sx.robot, sx.constraints, [_angle(job)], sx.actuation),
                                   np.array([alpha]), np.array([0.3, 1.2]))  # fmt: skip
        kx, kz = sx.kinematics(q), sz.kinematics(q)
        ratio = tangent_margin(kx.J_phi, kx.J_psi) / tangent_margin(kz.J_phi, kz.J_psi)
        assert ratio == pytest.approx(abs(np.sin(alpha)) / abs(np.cos(alpha)), rel=1e-9)


def _angle(job):
    return job.task.functions["angle"]


def test_the_ring_atlas_switches_exactly_on_the_plan_and_in_the_run():
    job, res = _job()
    sched = job.info["atlas"]["around"]
    assert [job.task.charts[k] for k in range(len(job.task.phases))] == ["x", "z", "x", "z", "x"]
    assert [p.name for p in job.task.phases] == ["around@x", "around@z", "around@x#2", "around@z#2", "around@x#3"]
    tp, problems = job.check_task()
    assert problems == []
    assert len(tp.switches) == 4 and max(s["max_abs_dtau_bar"] for s in tp.switches) < 1e-9  # measured 2.6e-10 (1 ms; 2 ms here)
    # R-bar kept: one split (the ring's force) in every segment
    assert all(sp.hat_names == ["ring.radius"] for sp in job.controller.splits)
    # every chart segment's plan is the reference chart's plan: the path does not depend on the chart
    assert isinstance(job.controller.reference.outputs["x"], ff.Hermite)  # carried over: exact at the samples
    sx = job.task.phases[0].system
    polar = ff.ConstrainedSystem(sx.robot, sx.constraints, [_angle(job)], sx.actuation)
    angle_ref = job.config.build_reference().outputs["angle"]
    for p in tp.phases:
        assert p.complete
        got = np.array([polar.kinematics(q).psi[0] for q in p.q])
        d = (got - angle_ref(p.t) + np.pi) % (2 * np.pi) - np.pi
        assert np.abs(d).max() < 1e-9, p.t[np.argmax(np.abs(d))]  # measured in the note
    for row, (val, rate, acc) in sched.transfer_residual.items():  # measured 3.7e-13, 1.3e-10, 4.8e-9
        assert val < 1e-11 and rate < 1e-8 and acc < 1e-6, (row, val, rate, acc)
    # the run: every switch continuous, each segment on its closed form, the force tracked
    assert res.completed
    # RK4's state error at dt = 2 ms (~1e-10) times dΔτ̄/de (~200 N·m/m): measured 2.3e-8 here, 1.4e-9 at dt = 1 ms
    assert len(res.switches) == 4 and max(s["max_abs_dtau_bar"] for s in res.switches) < 5e-8
    for seg in segment_closed_form(res, job.task, job.controller.gains):
        assert seg["max_abs_e_minus_closed_form"] < 1e-9, seg
    lam = res.lambda_hat - res.lambda_hat_ref  # RK4's error again: 7.0e-8 N at dt = 2 ms, 4.3e-9 N at 1 ms (dt⁴)
    assert np.nanmax(np.abs(lam)) < 2e-7


def test_a_switch_at_an_error_jumps_as_its_first_order_formula():
    """From e_x(0) = 2 cm: the four switches happen at errors of 1.5e-4 m down to 3e-6 m; each
    jump Δτ̄ matches D_e e + D_ė ė (measured within 4e-4 of it), and after every kick each
    chart's error still follows its own closed form."""
    job, res = _job(0.02)
    tp, _ = job.check_task()
    sched = job.info["atlas"]["around"]
    switch_report(job.controller, sched, tp)
    assert len(res.switches) == len(sched.switches) == 4
    for sw, run in zip(sched.switches, res.switches):
        assert run["t"] == pytest.approx(sw["t"], abs=1e-12)
        pred = np.array(sw["dtau_de_matrix"]) @ run["e_before"] + np.array(sw["dtau_dedot_matrix"]) @ run["e_dot_before"]
        meas = np.array(run["dtau_bar"])
        assert np.linalg.norm(meas) > 1e-5  # a real jump, not rounding
        assert np.linalg.norm(meas - pred) < 5e-3 * np.linalg.norm(meas), (sw["t"], meas, pred)
        assert 0 < sw["kick_gain"] < 20 and sw["margin_after"] >= 1.25 * sw["margin_before"] - 1e-12
    for seg in segment_closed_form(res, job.task, job.controller.gains):
        assert seg["max_abs_e_minus_closed_form"] < 1e-9, seg
    # every chart's error over the whole phase (the CSV's chart_e_ROW): where a chart is active, the law's own e
    errs = chart_errors(res, job.task, job.controller.reference, {"around": job.config.atlas_of("around")})
    for j, row in enumerate(res.names["outputs"]):
        active = ~np.isnan(res.e[:, j])
        assert np.abs(errs[row][active] - res.e[active, j]).max() < 1e-12 and not np.isnan(errs[row]).any()


@pytest.mark.parametrize("config, duration", [("paper_ring_atlas", 0.3), ("paper_ring_atlas", 0.004), ("ur5_sphere", 0.2)])
def test_a_run_that_ends_before_the_first_switch_writes_every_charts_error(tmp_path, config, duration):
    """A run shorter than its atlas' first switch (0.3 s; 0.004 s, under half of the 10 ms plan
    step) never tracks the other charts' rows, so the law's reference holds only its first
    chart's: the CSV's chart_e_ROW of the rows it never tracked take their reference from the
    schedule's carried-over signals. Before, ``flatforce run`` ended in an internal KeyError
    after the simulation, and under half a plan step in an IndexError, writing nothing."""
    import csv

    from flatforce.app.cli import main

    path = ROOT / "configs" / f"{config}.yaml"
    assert main(["run", str(path), "-o", str(tmp_path), "-q", "--no-plot", "--set", f"simulation.duration={duration}"]) == 0
    rows = list(csv.reader((tmp_path / f"{config}.csv").open()))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    charts = [h for h in head if h.startswith("chart_e_")]
    job = Job.from_file(path, [f"simulation.duration={duration}"])
    atlas_rows = {r for name in job.info["atlas"] for c in job.config.atlas_of(name).charts for r in c}
    names = {h[len("chart_e_"):] for h in charts}  # (a chart may name a function: tool_R, its rows tool_R.rx, ...)
    of = lambda n, r: n == r or n.startswith(r + ".")  # noqa: E731
    assert all(any(of(n, r) for n in names) for r in atlas_rows) and all(any(of(n, r) for r in atlas_rows) for n in names)
    assert np.isfinite(data[:, [head.index(h) for h in charts]]).all()
    for h in head:  # the tracked rows: the law's own e
        if h.startswith("e_"):
            assert np.abs(data[:, head.index("chart_" + h)] - data[:, head.index(h)]).max() < 1e-12, h


def test_atlas_config_errors_name_the_field(tmp_path):
    def load(*sets):
        return Job.from_config(load_config(CONFIG, overrides=FAST + list(sets)))

    with pytest.raises(ff.ConfigError, match=r"no chart covers t = .* s \(margins \[x\] .*floor 0\.9"):
        load("phases[0].outputs.select.floor=0.9")
    with pytest.raises(ff.ConfigError, match=r"reference.outputs: x is a row of an atlas chart of phase 'around'"):
        load("reference.outputs.x=0.1")
    with pytest.raises(ff.ConfigError, match=r"atlas chart \[x,z\].*n - r = 2 - 1 = 1"):
        load("phases[0].outputs.atlas=[[x, z], [z]]")
    with pytest.raises(ff.ConfigError, match=r"reference.chart \['x'\] of phase 'around' is singular along the path at "
                                             r"t = 0\.9\d* s \(margin"):  # x is singular where the ring's tangent is vertical
        load("reference.chart=[x]", "reference.outputs={x: {type: sine, amplitude: 0.4, frequency: 0.25}}")


def test_a_task_refuses_an_atlas_it_has_not_had_assembled(arm):
    tip = ff.FramePosition("tip", axes=[[1, 0, 0], [0, 0, 1]], name="tip")
    with pytest.raises(ff.PhaseError, match="expanded by flatforce.assemble_task"):
        ff.Task(arm, [tip], [ff.Phase("p", None, [], ff.Atlas([["tip.x", "tip.z"]]))])
    task = ff.assemble_task(arm, [tip], [ff.Phase("p", None, [], ff.Atlas([["tip.x", "tip.z"]]))])
    assert task.phases[0].output_rows == ["tip.x", "tip.z"] and task.charts == [None]
    two = ff.assemble_task(arm, [tip], [ff.Phase("p", None, [], ff.Atlas([["tip.x", "tip.z"]]).scheduled([(0, 1.0), (0, 2.0)]))])
    assert [p.name for p in two.phases] == ["p@tip.x,tip.z", "p@tip.x,tip.z#2"] and two.switches[0].t == 1.0


def test_a_ur5_tool_over_a_ball_needs_two_coordinate_charts():
    """ur5_sphere: the tool point slides over the top of a ball and down across its equator, where
    (x, y) and (y, z) each turn singular once and (z, x) all along: the atlas takes (y, z), then
    (x, y) over the top, then (y, z) again, with the reference in the ball's own spherical chart.
    Both switches are exact on the plan and in the run (measured 3.2e-11 and 2.6e-12 N·m on the
    plan; 2.9e-11 and 7.2e-10 N·m in a 1 ms run, 1.2e-9 and 1.1e-8 at the 2 ms here: RK4's state
    error times dΔτ̄/de ≈ 470 N·m/m), each segment on its closed form."""
    job = Job.from_config(load_config(CONFIG.parent / "ur5_sphere.yaml", overrides=["simulation.duration=2.8", "simulation.dt=0.002"]))
    charts = job.info["atlas"]["over"]
    assert [charts.labels[c] for c, _ in charts.segments] == ["tool.y,tool.z,tool_R", "tool.x,tool.y,tool_R",
                                                                "tool.y,tool.z,tool_R"]  # fmt: skip
    # no single chart covers the path: each one's margin falls below the floor somewhere
    assert (charts.margins.min(axis=0) < 0.02).all() and charts.margins.max(axis=1).min() > 0.1  # the atlas does
    assert charts.margins[:, 2].max() < 1e-6  # (z, x): the path stays in y = 0, n_y = 0
    tp, problems = job.check_task()
    assert problems == [] and max(s["max_abs_dtau_bar"] for s in tp.switches) < 1e-9
    res = job.simulate()
    assert res.completed and len(res.switches) == 2 and max(s["max_abs_dtau_bar"] for s in res.switches) < 5e-8
    for seg in segment_closed_form(res, job.task, job.controller.gains):
        assert seg["max_abs_e_minus_closed_form"] < 1e-9, seg
    assert np.nanmax(np.abs(res.lambda_hat - res.lambda_hat_ref)) < 1e-8


CRANK = CONFIG.parent / "crank_3r.yaml"


def test_the_crank_hands_its_split_over_by_margin_and_keeps_one_closed_form():
    """crank_3r: a 3R arm, tip pinned, joint 3 passive, joint 1 once round. R-bar = {pin.x} and
    {pin.z} each cross their singular set twice a revolution; the handovers by margin alternate them
    four times. On the plan each handover is exact (measured ≤ 3.6e-15 N·m); from a 0.01 rad start
    the handovers leave q̈* alone, so e follows one closed form across all four (measured 1.3e-12
    rad), and each jump is its first-order formula (within 4.3e-4)."""
    job = Job.from_config(load_config(CRANK, overrides=["simulation.initial.offset.crank=0.01", "simulation.dt=0.002"]))
    sched = job.info["handover"]["round"]
    assert [sp.hat_names for sp in job.controller.splits] == [["pin.z"], ["pin.x"], ["pin.z"], ["pin.x"], ["pin.z"]]
    assert (sched.margins.min(axis=0) < 0.01).all()  # either split alone goes through its singular set
    assert min(seg["min_margin"] for seg in sched.segment_table()) > 0.5  # measured 0.62
    tp, problems = job.check_task()
    assert problems == [] and len(tp.switches) == 4 and max(s["max_abs_dtau_bar"] for s in tp.switches) < 1e-12
    for p in tp.phases:  # the plan reads its reference (the crank past pi is not wrapped away)
        assert np.abs(p.psi_ref[:, 0] - np.array([job.task.phases[0].system.kinematics(q).psi[0] for q in p.q])).max() < 1e-10
    # each newly tracked row holds the force the plan had there
    for k in job.task.margin_handovers:
        row = job.controller.splits[k].hat_names[0]
        planned = tp.phases[k - 1].lam[-1, tp.phases[k - 1].names["constraints"].index(row)]
        assert job.controller.phase_refs[k].forces[row](tp.phases[k].t[0]) == pytest.approx(planned, abs=1e-12)
    res = job.simulate()
    assert res.completed and len(res.switches) == 4
    w, t = 4.0, res.t
    e0, ed0 = res.e[0, 0], res.e_dot[0, 0]
    assert np.abs(res.e[:, 0] - (e0 + (ed0 + w * e0) * t) * np.exp(-w * t)).max() < 1e-9
    switch_report(job.controller, sched, tp)
    for sw, run in zip(sched.switches, res.switches):
        pred = np.array(sw["dtau_de_matrix"]) @ run["e_before"] + np.array(sw["dtau_dedot_matrix"]) @ run["e_dot_before"]
        meas = np.array(run["dtau_bar"])
        assert np.linalg.norm(meas) > 1e-6 and np.linalg.norm(meas - pred) < 5e-3 * np.linalg.norm(meas), (sw["t"], meas, pred)


def test_solve_configuration_keeps_a_joint_output_past_pi():
    """A regression: the chart solve used to wrap every revolute angle into (−π, π] after Newton,
    even the crank's own output, returning ψ − 2π."""
    job = Job.from_config(load_config(CRANK))
    sysm = job.task.phases[0].system
    q = ff.solve_configuration(sysm, np.array([4.5]), job.q0)
    assert sysm.kinematics(q).psi[0] == pytest.approx(4.5, abs=1e-10) and np.abs(sysm.kinematics(q).phi).max() < 1e-10


def test_handover_by_margin_config_errors():
    def load(*sets):
        return Job.from_config(load_config(CRANK, overrides=list(sets)))

    with pytest.raises(ff.ConfigError, match="when: margin chooses the times and the splits"):
        load("phases[0].handover.at=1.0")
    with pytest.raises(ff.ConfigError, match=r"handover.candidates \['pin.y'\]: an R-bar is n - l = 1 of the constraint rows"):
        load("phases[0].handover.candidates=[[pin.y]]")
    with pytest.raises(ff.ConfigError, match=r"handover by margin: no split covers t = .* \(margins \[R-bar pin.x\]"):
        load("phases[0].handover.candidates=[[pin.x]]")


@pytest.mark.parametrize("name, phase, hold", [("crank_3r", "round", "{name: hold, until: {time: 0.4}, constraints: [pin], outputs: [crank]}"),
                                               ("paper_ring_atlas", "around", "{name: hold, until: {time: 0.4}, constraints: [ring], outputs: [angle]}")])  # fmt: skip
def test_a_run_that_ends_before_a_margin_or_atlas_phase_builds(name, phase, hold):
    """A margin handover's or an atlas' phase after a hold phase that outlasts the run: nothing to
    schedule in it, and the job builds and completes (before, it stopped: "handover by margin: the
    plan stopped before it ()" and "the plan of phase 'around' in its reference chart stopped ()");
    over a run that reaches it, the phase is scheduled as before."""
    text = (CONFIG.parent / f"{name}.yaml").read_text().replace("../robots", str(CONFIG.parent.parent / "robots"))
    text = text.replace(f"  - name: {phase}\n", f"  - {hold}\n  - name: {phase}\n").replace("offset: {x: 0.02}", "offset: {angle: 0.02}")
    short = Job.from_config(load_config(text=text, overrides=["simulation.duration=0.3"]))
    assert [p.name for p in short.task.phases] == ["hold", phase] and short.task.phases[1].t_start == 0.4
    res = short.simulate()
    assert res.completed and res.t[-1] == pytest.approx(0.3) and res.switches == []
    key = "handover" if name == "crank_3r" else "atlas"
    assert phase not in short.info[key]
    reached = Job.from_config(load_config(text=text, overrides=["simulation.duration=2.0"]))
    assert phase in reached.info[key] and len(reached.task.phases) > 2  # scheduled: its segments are phases


@pytest.mark.parametrize("name, duration, switches", [("paper_ring_atlas", 2.2, 2), ("ur5_sphere", 2.0, 2), ("crank_3r", 2.0, 2)])
def test_the_chart_cases_run_in_mujoco(name, duration, switches):
    """Each case in MuJoCo too: the ring and the ball are tendons of fixed length there, the pin a
    connect. The law switches at the planned times; MuJoCo's soft constraints hold |φ| to 1e-4 m
    (measured 1.0e-5, 7.1e-7 and 1.5e-5 m over the whole runs)."""
    if sys.version_info < (3, 11):  # mujoco 4 needs Python >= 3.11 (tests/test_mujoco.py); there a missing one fails
        pytest.skip("mujoco 4 needs Python >= 3.11")
    sets = [f"simulation.duration={duration}", "simulation.engine=mujoco"]
    if name == "paper_ring_atlas":
        sets.append("simulation.initial.offset.x=0.0")
    job = Job.from_config(load_config(CONFIG.parent / f"{name}.yaml", overrides=sets))
    res = job.simulate()
    assert res.completed, res.message
    assert [round(s["t"], 9) for s in res.switches] == [round(s.t, 9) for s in job.task.switches][:switches]
    assert np.nanmax(np.abs(res.phi)) < 1e-4
    after = res.t > 0.5  # past the start, where MuJoCo's constraint force rises from 0 (issue 24)
    assert np.nanmax(np.abs(res.lambda_hat - res.lambda_hat_ref)[after]) < 0.5


def test_an_atlas_in_a_later_phase_takes_over_from_the_phase_before():
    """An atlas phase after a plain one (the angle for 0.5 s, then {x, z}): the atlas is planned from
    where the phase before ends, and the switch into it is a chart switch like the others, exact on
    the plan (measured 6.4e-13 N·m)."""
    sets = ["phases=[{name: first, until: {time: 0.5}, constraints: [ring], outputs: [angle]}, {name: around, "
            "constraints: [ring], outputs: {atlas: [[x], [z]], select: {hysteresis: 0.25, min_dwell: 0.1}}}]",
            "simulation.initial.offset={}"]  # fmt: skip
    job = Job.from_config(load_config(CONFIG, overrides=FAST + sets))
    assert [p.name for p in job.task.phases][:2] == ["first", "around@x"] and job.task.phases[1].t_start == 0.5
    tp, problems = job.check_task()
    assert problems == [] and len(tp.switches) == 5 and max(s["max_abs_dtau_bar"] for s in tp.switches) < 1e-9
