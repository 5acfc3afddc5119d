"""Tasks that make and break contact (flatforce.model.task, law.phased, sim.phased,
planning.switching): the closed form in every phase, exact switches, the jump formula of an
incompatible one, and every refusal with its message."""

import json

import numpy as np
import pinocchio as pin
import pytest
import yaml

import flatforce as ff
from flatforce.app.cli import main
from flatforce.app.job import Job
from flatforce.app.results import load_npz
from conftest import ROOT

pytestmark = pytest.mark.xdist_group("phases")  # its module fixtures built once, on one worker

CONFIGS = ROOT / "configs"
ARM = CONFIGS / "arm_touch_press_lift.yaml"
UR5 = CONFIGS / "ur5_touch_slide_lift.yaml"


def critical(t, e0, ed0, w):
    """e(t), ė(t) of ë + 2ω ė + ω² e = 0 from (e0, ė0) at t = 0."""
    c = ed0 + w * e0
    return (e0 + c * t) * np.exp(-w * t), (c - w * (e0 + c * t)) * np.exp(-w * t)


def law_fully_actuated(system, reference, w, t, q, v):
    """τ̄ of (2.12) for l = n (P = I, every constraint row tracked), in NumPy from CRBA,
    nonLinearEffects and the functions' own Jacobians: τ̄ = M q̈* + H − Jφᵀ λ̂_ref with
    [Jφ; Jψ] q̈* = (0, ψ̈_ref − 2ω ė − ω² e) − J̇ q̇ (critical damping ω)."""
    robot = system.robot
    data = robot.model.createData()
    M = pin.crba(robot.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(robot.model, data, q, v)
    st = system.kinematics(q, v, backend="numpy")
    R = np.array([reference.outputs[r].derivatives(t) for r in system.output_rows]).reshape(-1, 3)
    e, ed = st.psi - R[:, 0], st.J_psi @ v - R[:, 1]
    xi = np.concatenate([np.zeros(system.r), R[:, 2] - 2 * w * ed - w * w * e])
    qdd = np.linalg.solve(st.J_chart, xi - st.drift_chart)
    lam = np.array([reference.forces[r].derivatives(t)[0] for r in system.constraint_rows])
    return M @ qdd + h - st.J_phi.T @ lam


def phase_w(job, j):
    """ω of phase j's critically damped gains (Λ0 = ω² I)."""
    return float(np.sqrt(job.controller.controllers[j].Lambda0[0, 0]))


def recorded_jump_equals_the_law(job, res, j):
    """The run's Δτ̄ at the switch into phase j against both phases' laws in NumPy at the
    switch state (the first sample of phase j); returns that Δτ̄."""
    k = int(np.flatnonzero(res.phase == j)[0])
    t, q, v = res.t[k], res.q[k], res.v[k]
    a = law_fully_actuated(job.task.phases[j - 1].system, job.reference, phase_w(job, j - 1), t, q, v)
    b = law_fully_actuated(job.task.phases[j].system, job.reference, phase_w(job, j), t, q, v)
    got = np.array(res.switches[j - 1]["dtau_bar"])
    assert np.abs(got - (b - a)).max() <= 1e-9 * max(np.abs(b - a).max(), 1e-3), (got, b - a)
    return b - a


@pytest.fixture(scope="module")
def arm_run():
    job = Job.from_file(ARM)
    return job, job.simulate()


@pytest.fixture(scope="module")
def ur5_run():
    job = Job.from_file(UR5)
    return job, job.simulate()


@pytest.fixture(scope="module")
def talos_run():
    """Talos: double support, the weight shifted onto the right sole, the left foot lifted 3 cm
    and put back, double support again (issue 17's weight shift, on phases alone)."""
    job = Job.from_file(CONFIGS / "talos_weight_shift.yaml")
    return job, job.simulate()


SOLO_R2 = ["FL_FOOT.x", "FL_FOOT.y", "FL_FOOT.z", "HL_FOOT.x", "HR_FOOT.x", "HR_FOOT.y"]  # R-bar: FR, HL.y, HL.z, HR.z


def solo12_handover_config(path, forces=None):
    """solo12_stand as one phase whose split is handed over at 1 s (R̄ from FL FR HL to FR HL HR,
    as a crawl needs before FL lifts); ``forces`` gives signals for the newly tracked rows (none:
    the job fills in λ_plan at the handover)."""
    raw = yaml.safe_load((CONFIGS / "solo12_stand.yaml").read_text())
    raw["functions"] = raw.pop("constraints") + raw.pop("outputs")
    first = raw.pop("controlled_forces")
    raw["phases"] = [{"name": "stand", "constraints": ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"], "outputs": ["base"],
                      "controlled_forces": first, "handover": {"at": 1.0, "controlled_forces": SOLO_R2}}]  # fmt: skip
    raw["reference"]["forces"].update(forces or {})
    raw["simulation"]["duration"] = 2.0
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.fixture(scope="module")
def solo12_handover_run(tmp_path_factory):
    job = Job.from_file(solo12_handover_config(tmp_path_factory.mktemp("ho") / "ho.yaml"))
    return job, job.simulate()


@pytest.fixture(scope="module")
def crawl_run():
    """solo12's crawl: each foot steps 10 cm once (HR, FR, HL, FL), forces: auto with ramps,
    handovers in the 4-foot phases, re-anchored targets."""
    job = Job.from_file(CONFIGS / "solo12_crawl.yaml")
    return job, job.simulate()


@pytest.fixture(scope="module")
def arm_press_gains_run():
    """The arm with gains of its own in the press phase (ω = 9 rad/s there, 5 elsewhere)."""
    job = Job.from_file(ARM, ["phases[1].gains.natural_frequency=9.0"])
    return job, job.simulate()


@pytest.mark.parametrize("case", ["arm_run", "ur5_run", "arm_press_gains_run", "talos_run", "solo12_handover_run",
                                  "crawl_run"])
def test_every_phase_follows_the_closed_form_and_switches_exactly(case, request):
    job, res = request.getfixturevalue(case)
    assert res.completed, res.message
    names = res.names
    assert names["phases"] == [p.name for p in job.phases] and res.phase[0] == 0 and res.phase[-1] == len(job.phases) - 1
    for j, ph in enumerate(job.phases):
        sel = np.flatnonzero(res.phase == j)
        t = res.t[sel] - res.t[sel[0]]
        assert abs(res.t[sel[0]] - ph.t_start) < 1e-12
        w = phase_w(job, j)
        cols = [names["outputs"].index(r) for r in ph.output_rows]
        inactive = [i for i in range(len(names["outputs"])) if i not in cols]
        assert np.isnan(res.e[np.ix_(sel, inactive)]).all()  # rows that are constraints here
        for i in cols:
            e, ed = critical(t, res.e[sel[0], i], res.e_dot[sel[0], i], w)
            assert np.abs(res.e[sel, i] - e).max() < 1e-9, (ph.name, names["outputs"][i])
            if j + 1 < len(job.phases) and ph.output_rows[cols.index(i)] in job.phases[j + 1].output_rows:
                # a shared row: the next phase starts from where this phase's closed form arrives
                k = np.flatnonzero(res.phase == j + 1)[0]
                e1, ed1 = critical(res.t[k] - res.t[sel[0]], res.e[sel[0], i], res.e_dot[sel[0], i], w)
                assert abs(res.e[k, i] - e1) < 1e-9 and abs(res.e_dot[k, i] - ed1) < 1e-9
        if ph.constraint_rows:
            c = [names["constraints"].index(r) for r in ph.constraint_rows]
            assert np.abs(res.phi[np.ix_(sel, c)]).max() <= 1e-9
            tr = [names["tracked"].index(r) for r in ph.tracked_rows]
            assert np.abs(res.lambda_hat[np.ix_(sel, tr)] - res.lambda_hat_ref[np.ix_(sel, tr)]).max(initial=0.0) < 1e-8
    assert len(res.switches) == len(job.phases) - 1
    for j, sw in enumerate(res.switches, start=1):
        assert abs(sw["t"] - sw["t_planned"]) < 1e-12 and all(abs(x) < 1e-8 for x in sw["lambda_released"].values())
        if job.task.specs[j].handover:  # off the plan a handover jumps by O(the tracking error): 1.7e-4 m here
            assert sw["max_abs_dtau_bar"] < 1e-4, sw
        elif phase_w(job, j - 1) == phase_w(job, j):
            assert sw["max_abs_dtau_bar"] < 1e-6, sw
        else:  # new gains act on the shared rows' residual error: a jump, by the laws' own formula
            jump = recorded_jump_equals_the_law(job, res, j)
            if j == 1:  # e_x(2 s) ~ 2.5e-5 m is left of the initial offset: measurably
                assert np.abs(jump).max() > 1e-5
    tp, problems = job.check_task()
    assert problems == [] and all(s["max_abs_dtau_bar"] < 1e-9 for s in tp.switches) and tp.switches


def test_the_job_api_of_a_phased_config(arm_run):
    """job.phases lists the phases; job.controller(t, q, v) is the law of the phase t is in."""
    job, res = arm_run
    assert [(p.name, p.t_start, p.t_end, p.constraint_rows, p.tracked_rows) for p in job.phases] == [
        ("approach", 0.0, 2.0, [], []), ("press", 2.0, 6.0, ["line"], ["line"]), ("lift", 6.0, 8.0, [], [])]
    k = int(np.searchsorted(res.t, 3.0))
    out = job.controller(res.t[k], res.q[k], res.v[k])
    press = job.controller.controllers[1](res.t[k], res.q[k], res.v[k])
    assert out.tau.shape == (2,) and np.array_equal(out.tau, press.tau)
    assert np.abs(out.tau - res.tau[k]).max() < 1e-12  # the law the run applied at that sample
    assert job.controller(2.0, res.q[k], res.v[k]).lambda_hat_ref.size == 1  # t_s belongs to the new phase


def test_an_unphased_config_written_as_one_phase_is_bit_identical(tmp_path):
    """The phased path adds nothing to a phase's step: paper_full as a one-phase task gives the
    same numbers, bit for bit, as the plain config (and the plain path is today's: the phases
    did not touch it)."""
    plain = Job.from_file(CONFIGS / "paper_full.yaml", ["simulation.duration=2.0"])
    raw = yaml.safe_load((CONFIGS / "paper_full.yaml").read_text())
    raw["robot"]["urdf"] = str(ROOT / "robots" / "two_link_arm.urdf")
    raw["functions"] = raw.pop("constraints") + raw.pop("outputs")
    del raw["controlled_forces"]
    raw["phases"] = [{"name": "all", "constraints": ["line"], "outputs": ["x"]}]
    cfg = tmp_path / "one.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    one = Job.from_file(cfg, ["simulation.duration=2.0"])
    assert one.task is not None and len(one.phases) == 1
    a, b = plain.simulate(), one.simulate()
    for f in ("t", "q", "v", "tau", "tau_bar", "lam", "lambda_hat", "lambda_hat_ref", "psi", "e", "e_dot", "phi"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert a.phase is None and (b.phase == 0).all()


def test_run_writes_the_phase_column_switches_and_per_phase_summary(tmp_path, capsys):
    assert main(["run", str(ARM), "-o", str(tmp_path), "-q", "--set", "simulation.duration=6.5"]) == 0
    out = capsys.readouterr().out
    assert "switch approach -> press at t = 2 s" in out and "phase press" in out
    lines = (tmp_path / "arm_touch_press_lift.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:2] == ["t", "phase"]
    row = dict(zip(header, lines[1].split(",")))  # t = 0: approach, the line is an output
    assert row["phase"] == "0" and row["lambda_line"] == "nan" and row["psi_line"] != "nan"
    row = dict(zip(header, lines[3001].split(",")))  # t = 3: press
    assert row["phase"] == "1" and row["psi_line"] == "nan" and abs(float(row["lambda_line"]) + 5.0) < 1e-8
    doc = json.loads((tmp_path / "arm_touch_press_lift.json").read_text())
    s = doc["summary"]
    assert [w["name"] for w in s["phases"]] == ["approach", "press", "lift"]
    assert [(x["before"], x["after"], x["released"], x["added"]) for x in s["switches"]] == [
        ("approach", "press", [], ["line"]), ("press", "lift", ["line"], [])]
    assert s["phases"][1]["max_abs_phi"] < 1e-9 and s["phases"][1]["contacts"]["line"]["first_violation"] is None
    res, _ = load_npz(tmp_path / "arm_touch_press_lift.npz")
    assert (res.phase == np.repeat([0, 1, 2], [2000, 4000, 501])).all() and len(res.switches) == 2


def test_check_and_plan_of_a_phased_config(tmp_path, capsys):
    assert main(["check", str(UR5)]) == 0
    out = capsys.readouterr().out
    assert "check passed" in out and "switch approach -> press at t = 1.5 s" in out
    assert main(["plan", str(ARM), "-o", str(tmp_path), "--no-plot"]) == 0
    header = (tmp_path / "arm_touch_press_lift_plan.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "phase"] and "lambda_line" in header and "psi_ref_line" in header


def _press_state_at_release(job, res):
    k = int(np.flatnonzero(res.phase == 2)[0])
    return res.t[k], res.q[k], res.v[k]


def test_an_incompatible_release_jumps_by_the_formula(tmp_path, capsys):
    """5 N left on the released row (the second force ramp removed): check names the switch, the
    row and the force; with continuity: warn the run goes on, and the jump of τ̄ it records is
    [Jφᵀ R̄ P]⁻¹ (M [Jφ; Jψ]⁻¹ Δξ̈* + J_Dᵀ λ_D), computed here from CRBA and NumPy Jacobians."""
    sets = ["reference.forces.line.terms[1].end=0.0", "switching.continuity=warn", "simulation.duration=6.5"]
    job = Job.from_file(ARM, sets)
    _, problems = job.check_task()
    assert len(problems) == 2, problems
    assert "switch 'press' -> 'lift' at t = 6 s: rows ['line']: lambda_hat_ref = [-5.0] N" in problems[0]
    assert "tau_bar jumps by" in problems[1]
    res = job.simulate()
    assert res.completed
    sw = res.switches[1]
    t, q, v = _press_state_at_release(job, res)
    press, lift = job.task.phases[1].system, job.task.phases[2].system
    robot = press.robot
    M = pin.crba(robot.model, robot.model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    w = job.config.spec.gains.natural_frequency
    ref = job.reference
    a = press.kinematics(q, v, backend="numpy")
    b = lift.kinematics(q, v, backend="numpy")
    rx, rl = ref.outputs["x"].derivatives(t), ref.outputs["line"].derivatives(t)
    ex, edx = a.psi[0] - rx[0], a.J_psi[0] @ v - rx[1]
    xdd_x = rx[2] - 2 * w * edx - w * w * ex  # the x row: the same wanted acceleration in both phases
    qdd_a = np.linalg.solve(a.J_chart, np.array([0.0, xdd_x]) - a.drift_chart)
    i_line = lift.output_rows.index("line")
    el, edl = b.psi[i_line] - rl[0], b.J_psi[i_line] @ v - rl[1]
    xi_b = np.zeros(2)
    xi_b[lift.output_rows.index("x")] = xdd_x
    xi_b[i_line] = rl[2] - 2 * w * edl - w * w * el
    qdd_b = np.linalg.solve(b.J_chart, xi_b - b.drift_chart)
    lam_d = ref.forces["line"].derivatives(t)[0]
    want = M @ (qdd_b - qdd_a) + a.J_phi[0] * lam_d  # [Jφᵀ R̄ P] = P = I here (l = n)
    got = np.array(sw["dtau_bar"])
    assert abs(lam_d + 5.0) < 1e-12 and np.abs(want).max() > 1.0
    assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max(), (got, want)


def test_strict_run_refuses_an_incompatible_switch(tmp_path, capsys):
    code = main(["run", str(ARM), "-o", str(tmp_path), "-q", "--set", "reference.forces.line.terms[1].end=0.0"])
    assert code == 1
    out = capsys.readouterr().out
    assert "lambda_hat_ref = [-5.0] N at the switch" in out and "run refused" in out
    assert not (tmp_path / "arm_touch_press_lift.csv").exists()


def test_a_late_touchdown_stops_with_partial_results(tmp_path, capsys):
    """The approach not finished at the switch: the plant refuses the new row (off the grid of
    its tolerances) and keeps what it recorded."""
    code = main(["run", str(ARM), "-o", str(tmp_path), "-q", "--no-plot", "--set", "switching.continuity=off",
                 "--set", "reference.outputs.line.terms[0].t0=0.2"])  # fmt: skip
    assert code == 1
    doc = json.loads((tmp_path / "arm_touch_press_lift.json").read_text())["summary"]
    assert doc["stop_reason"] == "touchdown_velocity" and "touchdown of line at J v" in doc["message"]
    assert doc["samples"] == 2000 and doc["t_end"] == pytest.approx(1.999)
    code = main(["run", str(ARM), "-o", str(tmp_path), "-q", "--no-plot", "--set", "switching.continuity=off",
                 "--set", "phases[0].until.time=1.5"])  # fmt: skip
    assert code == 1
    doc = json.loads((tmp_path / "arm_touch_press_lift.json").read_text())["summary"]
    assert doc["stop_reason"] == "touchdown_position" and "|phi| > max_violation" in doc["message"]


def _write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text.replace("../robots", str(ROOT / "robots")))
    return str(p)


@pytest.mark.parametrize("old,new,match", [
    ("outputs: [x, line]}\n  - {name: press", "outputs: [x, lin]}\n  - {name: press",
     "phase 'approach': outputs: unknown function or row 'lin'"),
    ("until: {time: 2.0}", "until: {time: 2.0005}",
     "phase 'press': its switch time 2.0005 s is not on the step grid (dt) of 0.001 s; the nearest grid times are 2 s and 2.001 s"),
    ("until: {time: 6.0}", "until: {time: 2.0}", "phase 'press': until time = 2 s gives the interval [2, 2) s"),
    ("constraints: [line], outputs: [x]", "constraints: [line], outputs: [x, x]", "rows ['x'] are named twice"),
    ("reference:", "plant: {noise: {q: 0.001}}\nreference:", "its running effects (friction, saturation, noise, delay) not yet"),
    ("  - {name: x, type", "  - {name: line, type", "functions: names must be unique; repeated: ['line']"),
])  # fmt: skip
def test_bad_phased_configs_exit_2_with_the_reason(tmp_path, capsys, old, new, match):
    text = ARM.read_text()
    assert old in text
    assert main(["run", _write(tmp_path, text.replace(old, new, 1)), "-o", str(tmp_path), "-q"]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1, err


def test_a_free_phase_of_the_underactuated_arm_is_refused(tmp_path, capsys):
    text = ARM.read_text().replace("actuation: {active: [joint1, joint2]}", "actuation: {active: [joint1]}")
    assert main(["check", _write(tmp_path, text)]) == 2
    assert "phase 'approach': l = 1 < n - r = 2 - 0 = 2: no flat output" in capsys.readouterr().err


def test_controlled_forces_naming_an_output_of_the_phase_is_refused_by_name(arm):
    """A phase's controlled_forces naming a function that is an output there (x while pressing)
    said "controlled_forces names 0 distinct rows"; it names the function and the phase's
    constraint rows now."""
    line = ff.FramePosition("tip", axes=[[0, 0, -1]], target=1.2, name="line")
    x = ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")
    with pytest.raises(ff.PhaseError, match=r"phase 'press': controlled_forces: 'x' is not a constraint of this phase "
                                            r"\(its constraint rows: \['line'\]\)"):  # fmt: skip
        ff.Task(arm, [line, x], [ff.Phase("free", {"time": 1.0}, [], ["x", "line"]),
                                 ff.Phase("press", None, ["line"], ["x"], controlled_forces=["x"])])  # fmt: skip


def test_a_released_row_must_become_an_output(arm):
    line = ff.FramePosition("tip", axes=[[0, 0, -1]], target=1.2, name="line")
    x = ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")
    q2 = ff.JointCoordinate("joint2", name="q2")
    with pytest.raises(ff.PhaseError, match=r"released rows \['line'\] are not outputs of 'free'"):
        ff.Task(arm, [line, x, q2], [ff.Phase("press", {"time": 1.0}, ["line"], ["x"]), ff.Phase("free", None, [], ["x", "q2"])])


def test_one_row_of_a_function_and_the_kept_rbar(arm):
    """A phase names one row of a 3-axis function; R̄ (n − l = 1 for the under-actuated arm)
    is kept across a switch that adds a row, and a named split that changes it is refused."""
    tip = ff.FramePosition("tip", axes=[[1, 0, 0], [0, 1, 0], [0, 0, -1]], target=[0.4, 0.0, 1.2], name="tip")
    task = ff.Task(arm, [tip], [ff.Phase("slide", {"time": 1.0}, ["tip.z"], ["tip.x"]),
                                ff.Phase("hold", None, ["tip.z", "tip.x"], [])], actuated=["joint1"])  # fmt: skip
    assert task.phases[0].constraint_rows == ["tip.z"] and task.switches[0].added == ["tip.x"]
    q = ff.solve_configuration(task.phases[0].system, [-0.1], None, {"joint2": "positive"})
    splits = task.choose_splits([q, q])
    assert splits[0].bar_names == splits[1].bar_names == ["tip.z"] and splits[1].hat_names == ["tip.x"]
    ref = ff.Reference({"tip.x": ff.MinimumJerk(-0.1, 0.0, 0.5)}, {"tip.x": 0.0})  # x - 0.4: 0 at rest from 0.5 s
    rows = tuple(task.phases[1].constraint_rows)
    moved = ff.ForceSplit((rows.index("tip.x"),), (rows.index("tip.z"),), rows)  # R-bar moved onto the new row
    ref_moved = ff.Reference(ref.outputs, {"tip.z": 0.0})
    ctrl = ff.PhasedController(task, ref_moved, ff.Gains.from_frequency(5.0), splits=[splits[0], moved])
    tp = ff.plan(task, ref, np.linspace(0, 2, 201), q_guess=q, branch={"joint2": "positive"})
    problems = ff.check_task(ctrl, tp)
    assert any("R-bar changes from ['tip.z'] to ['tip.x']" in p for p in problems), problems
    auto = ff.PhasedController(task, ref, ff.Gains.from_frequency(5.0), q_starts=[q, q])
    assert ff.check_task(auto, tp) == []
    with pytest.raises(ff.PhaseError, match="unknown function or row 'tip.w'"):
        ff.Task(arm, [tip], [ff.Phase("p", None, ["tip.w"], ["tip.x"])], actuated=["joint1"])


def test_check_names_each_switch_condition(tmp_path, capsys):
    """A touchdown the approach has not finished (reference value and velocity left on the
    line at 2 s), a force that pulls on the unilateral line, a touchdown of a row that was no
    output: one line each, naming the switch or the phase, the rows and the numbers."""
    text = ARM.read_text()
    late = _write(tmp_path, text.replace("t0: 0.0, duration: 2.0", "t0: 0.2, duration: 2.0"))
    assert main(["check", late]) == 1
    out = capsys.readouterr().out
    assert "FAILS switch 'approach' -> 'press' at t = 2 s: rows ['line'] change role with reference value [-0.000856]" in out
    assert "rows ['line'] change role with reference velocity [0.01215]" in out
    assert "rows ['line'] change role with reference acceleration" in out  # and the jump it causes
    assert "tau_bar jumps by" in out
    pull = _write(tmp_path, text.replace("end: -5.0, t0: 2.0", "end: 5.0, t0: 2.0").replace("end: 5.0, t0: 5.0", "end: -5.0, t0: 5.0"))
    assert main(["check", pull]) == 1
    out = capsys.readouterr().out
    assert "FAILS phase 'press' [2, 6] s: contact line: normal force -5 N < 0 from t = 2" in out


def test_warn_runs_an_incompatible_task_and_records_why(tmp_path, capsys):
    code = main(["run", str(ARM), "-o", str(tmp_path), "-q", "--no-plot", "--set", "switching.continuity=warn",
                 "--set", "simulation.duration=6.5", "--set", "reference.forces.line.terms[1].end=0.0"])  # fmt: skip
    assert code == 0
    s = json.loads((tmp_path / "arm_touch_press_lift.json").read_text())["summary"]
    assert any(w.startswith("check: switch 'press' -> 'lift' at t = 6 s: rows ['line']: lambda_hat_ref = [-5.0] N")
               for w in s["warnings"])
    assert s["switches"][1]["max_abs_dtau_bar"] > 1.0 and abs(s["switches"][1]["lambda_released"]["line"] + 5.0) < 1e-6


def test_a_run_started_inside_a_phase(arm_run):
    """ff.simulate of a task from t0 inside a phase starts in that phase: inside the press
    phase it is bit for bit the plain run of the press system; across the release it switches."""
    job, res = arm_run
    k = int(np.searchsorted(res.t, 3.0))
    t0, q, v = res.t[k], res.q[k], res.v[k]
    inside = ff.simulate(job.task, job.controller, q, v, 1.0, 1e-3, t0=t0)
    plain = ff.simulate(job.task.phases[1].system, job.controller.controllers[1], q, v, 1.0, 1e-3, t0=t0)
    assert (inside.phase == 1).all() and inside.switches == []
    for f in ("q", "v", "tau_bar", "lam"):
        assert np.array_equal(getattr(inside, f), getattr(plain, f)), f
    x = inside.names["outputs"].index("x")  # the task's result spans the line row too (NaN here)
    assert np.isnan(inside.e[:, 1 - x]).all() and np.array_equal(inside.e[:, x], plain.e[:, 0])
    across = ff.simulate(job.task, job.controller, q, v, 4.0, 1e-3, t0=t0)
    assert [s["after"] for s in across.switches] == ["lift"] and across.phase[-1] == 2
    assert np.abs(across.q - res.q[k : k + 4001]).max() < 1e-12


def test_auto_split_says_when_no_rbar_can_be_kept(arm):
    """The under-actuated arm (n - l = 1) trading its constraint row for another: no row stays
    a constraint across the switch, so no R-bar can be kept, and check says so."""
    tip = ff.FramePosition("tip", axes=[[1, 0, 0], [0, 0, -1]], target=[0.4, 1.2], name="tip")
    task = ff.Task(arm, [tip], [ff.Phase("on_z", {"time": 1.0}, ["tip.z"], ["tip.x"]),
                                ff.Phase("on_x", None, ["tip.x"], ["tip.z"])], actuated=["joint1"])  # fmt: skip
    ref = ff.Reference({"tip.x": ff.MinimumJerk(-0.1, 0.0, 0.5), "tip.z": 0.0})
    tp = ff.plan(task, ref, np.linspace(0, 1.5, 151), branch={"joint2": "positive"})
    problems = ff.check_task(tp_ctrl := ff.PhasedController(task, ref, ff.Gains.from_frequency(5.0),
                                                            q_starts=[p.q[0] for p in tp.phases]), tp)  # fmt: skip
    assert tp_ctrl.splits[0].bar_names == ["tip.z"] and tp_ctrl.splits[1].bar_names == ["tip.x"]
    assert any("no split can keep it: only no rows stay constraints across the switch, and R-bar needs n - l = 1" in p
               for p in problems), problems


def test_talos_keeps_every_sole_inside_its_rectangle(talos_run):
    """The weight shift's contacts: the right sole carries the whole weight in single support,
    every sole's centre of pressure stays inside its rectangle (the band of 1e-6 N where the left
    sole is unloaded by design), and the left foot was 3 cm up at mid-swing."""
    job, res = talos_run
    s = res.summary(transient=1.0)
    assert s["contacts"]["left_sole"]["first_violation"] is None and s["contacts"]["right_sole"]["first_violation"] is None
    right = res.names["constraints"].index("right_sole.z")
    single = res.phase == 1
    weight = -pin.computeTotalMass(job.task.robot.model) * job.task.robot.model.gravity.linear[2]
    assert abs(res.lam[single, right].mean() - weight) < 1.0  # the dynamics add a little to m g
    k = int(np.searchsorted(res.t, 2.2))
    z = res.names["outputs"].index("left_sole.z")
    assert abs(res.psi[k, z] - 0.03) < 1e-6


def test_the_plastic_impact_map():
    """v⁺ = v⁻ − M⁻¹J'ᵀ(J'M⁻¹J'ᵀ)⁻¹J'v⁻ against pinocchio.impulseDynamics (zero restitution) on
    solo12's four feet; J'v⁺ = 0; the kinetic energy lost is ½ΔvᵀMΔv ≥ 0 and equals KE⁻ − KE⁺;
    a point mass landing on a plane loses exactly its normal velocity."""
    from flatforce.model.dynamics import plastic_impact

    robot = ff.Robot.from_example_robot_data("solo12")
    model, data = robot.model, robot.model.createData()
    q = robot.q_reference
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = np.vstack([pin.getFrameJacobian(model, data, model.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)[:3]
                   for f in ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT")])  # fmt: skip
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    for seed in range(3):
        v = np.random.default_rng(seed).normal(size=model.nv) * 0.3
        vp, impulse, dke = plastic_impact(model, q, v, J)
        assert np.abs(vp - pin.impulseDynamics(model, data, q, v, J, 0.0, 0.0)).max() < 1e-12
        assert np.abs(J @ vp).max() < 1e-12 and np.abs(M @ (vp - v) - J.T @ impulse).max() < 1e-12
        assert dke > 0 and abs(dke - (0.5 * v @ M @ v - 0.5 * vp @ M @ vp)) < 1e-12
    pm = pin.Model()  # a 2 kg point mass on three prismatic joints
    j = 0
    for axis in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ()):
        j = pm.addJoint(j, axis, pin.SE3.Identity(), f"p{j}")
    pm.appendBodyToJoint(j, pin.Inertia(2.0, np.zeros(3), np.zeros((3, 3))), pin.SE3.Identity())
    vp, impulse, dke = plastic_impact(pm, np.zeros(3), np.array([0.3, -0.2, -1.5]), np.array([[0.0, 0.0, 1.0]]))
    assert np.array_equal(vp, [0.3, -0.2, 0.0]) and impulse[0] == pytest.approx(3.0, abs=1e-15)
    assert dke == pytest.approx(0.5 * 2.0 * 1.5**2, abs=1e-15)


def test_a_touchdown_with_velocity_lands_with_a_plastic_impact(tmp_path):
    """The arm's tip reaches the line on time but still coming down at 7.9 mm/s (a sine on the
    approach: 0 at 2 s, rate −π/2 · 5 mm/s): without impact the plant refuses the touchdown;
    with impact: plastic the impulse zeroes the tip's normal velocity, the run goes on, and the
    record says how hard it landed.  The line's row is along −z and the line pushes up: a
    consistent impulse on the row is negative."""
    sets = ["reference.outputs.line.terms[1]={type: sine, amplitude: -0.005, frequency: 0.25}", "simulation.duration=3.0"]
    refused = Job.from_file(ARM, sets + ["switching.continuity=off"]).simulate()
    assert refused.stop_reason == "touchdown_velocity" and "declare impact: plastic" in refused.message
    job = Job.from_file(ARM, sets + ["phases[1].impact=plastic"])
    assert job.check_task()[1] == []  # with impact declared, only the value must be 0 at the touchdown
    res = job.simulate()
    assert res.completed, res.message
    imp = res.switches[0]["impact"]
    k = int(np.flatnonzero(res.phase == 1)[0])
    st = job.task.phases[1].system.kinematics(res.q[k], res.v[k], backend="numpy")
    assert abs(st.J_phi[0] @ res.v[k]) < 1e-12  # the tip stopped along the line's normal
    assert imp["impulse"]["line"] < 0 and imp["kinetic_energy_lost"] > 0 and imp["max_abs_dv"] > 1e-3
    after = res.t > 2.5
    assert np.abs(res.lambda_hat[after] - res.lambda_hat_ref[after]).max() < 1e-8


def test_a_task_under_model_errors(tmp_path):
    """The plant's model errors reach a task (one perturbed system per phase): the real line
    1 cm lower than the law's is 1 cm short at the planned touchdown, and the plant refuses it;
    a 10 % heavier arm sags 4 cm under the law's gravity compensation (ω = 5 rad/s) and is
    refused too; running effects are refused with phases, naming the keys."""
    res = Job.from_file(ARM, ["plant.constraint_offsets={line: 0.01}", "switching.continuity=off"]).simulate()
    assert res.stop_reason == "touchdown_position" and "touchdown of line at phi = -0.01 " in res.message
    assert abs(res.t[-1] - 1.999) < 1e-12 and (res.phase == 0).all()
    heavy = Job.from_file(ARM, ["plant.mass_scale=1.1", "switching.continuity=off"])
    assert heavy.plant.system is not heavy.task and heavy.plant.system.names == heavy.task.names
    res = heavy.simulate()
    assert res.stop_reason == "touchdown_position" and res.switches == []
    assert np.abs(res.e[:, res.names["outputs"].index("line")]).max() > 0.03
    text = ARM.read_text().replace("../robots", str(ROOT / "robots")).replace("reference:", "plant: {saturation: urdf}\nreference:")
    assert main(["check", _write(tmp_path, text)]) == 2


def test_a_handover_takes_the_planned_force(tmp_path, solo12_handover_run):
    """A handover at 1 s: the newly tracked rows take λ_plan(1 s) of the old split (filled in by
    the job when no signal is given), so τ̄ is continuous on the plan; a signal that disagrees
    is named by check with both numbers."""
    job, res = solo12_handover_run
    assert [p.name for p in job.phases] == ["stand", "stand@handover"]
    assert job.controller.splits[1].hat_names == SOLO_R2 and job.controller.splits[0].bar_names != job.controller.splits[1].bar_names
    tp, problems = job.check_task()
    plan0 = tp.phases[0]
    for r in ("FL_FOOT.z", "HR_FOOT.x"):
        assert float(job.reference.forces[r](1.0)) == plan0.lam[-1, plan0.names["constraints"].index(r)]
    assert problems == [] and tp.switches[0]["handover"] and tp.switches[0]["max_abs_dtau_bar"] < 1e-12
    wrong = Job.from_file(solo12_handover_config(tmp_path / "w.yaml", {"FL_FOOT.z": 5.0}), ["switching.continuity=warn"])
    _, problems = wrong.check_task()
    assert any("handover: the newly tracked rows ['FL_FOOT.z'] have lambda_hat_ref [5.0] N against the planned [6.118926] N"
               in p for p in problems), problems


EVENT = ["phases[0].until={contact: line, after: 1.5, timeout: 2.5}", "phases[1].impact=plastic",
         "reference.outputs.line={type: polynomial, coefficients: [-0.1, 0.05]}", "simulation.duration=3.0"]
"""The arm's approach as a touchdown event: the tip descends at 5 cm/s through the line (the
reference keeps going past its nominal 2 s, so a late contact still has one) and lands with a
plastic impact."""


def test_a_touchdown_event_is_detected_when_it_happens():
    """On the law's own model the event comes at the nominal 2 s (to the bisection's 1e-12 s);
    with the real line 1 mm lower it comes 1 mm / 5 cm/s = 20 ms later, detected to 1e-6 s, and
    the run goes on pressing on the real line; with the line 6 cm lower nothing touches by the
    timeout and the run stops saying so."""
    job = Job.from_file(ARM, EVENT)
    assert job.task.events[0].at == pytest.approx(2.0, abs=1e-12) and job.phases[1].t_start == pytest.approx(2.0)
    assert job.check_task()[1] == []
    res = job.simulate()
    assert res.completed and abs(res.switches[0]["t"] - 2.0) < 1e-9
    late = Job.from_file(ARM, EVENT + ["plant.constraint_offsets={line: 0.001}"]).simulate()
    sw = late.switches[0]
    assert late.completed and sw["t_planned"] == pytest.approx(2.0, abs=1e-12) and abs(sw["t"] - 2.02) < 1e-6
    assert sw["impact"]["kinetic_energy_lost"] > 0 and (late.phase[late.t > 2.02] == 1).all()
    assert np.abs(late.phi[late.phase == 1]).max() < 1e-9  # on the real line (the plant's)
    k = int(np.flatnonzero(late.phase == 1)[0])
    assert late.t[k] == sw["t"] and abs(late.t[k + 1] - late.t[k] - 1e-3) < 1e-12  # the grid follows the event
    never = Job.from_file(ARM, EVENT + ["plant.constraint_offsets={line: 0.06}"]).simulate()
    assert never.stop_reason == "touchdown_timeout" and "line has not touched down by the timeout of phase 'approach'" in never.message


def test_a_touchdown_event_needs_a_reference_that_gets_there(tmp_path, capsys):
    text = ARM.read_text().replace("until: {time: 2.0}", "until: {contact: line, after: 0.5, timeout: 1.5}")
    assert main(["check", _write(tmp_path, text)]) == 2
    assert "the reference of line never reaches the surface between after = 0.5 s and timeout = 1.5 s" in capsys.readouterr().err


def test_a_foot_that_lands_somewhere_new(arm):
    """Re-anchored targets: the arm's tip pinned at x = 0.3 on the line, lifted and moved 20 cm,
    pinned again at x = 0.5 (targets: {tip: [0.5, 1.2]} from that phase on).  While the tip is
    free its rows are measured against the target it was released from, so at the second
    touchdown the x output must read 0.2 = 0.5 − 0.3: check accepts it, and rejects a landing
    target the reference does not reach."""
    tip = ff.FramePosition("tip", axes=[[1, 0, 0], [0, 0, -1]], target=[0.3, 1.2], name="tip")
    mj = ff.MinimumJerk
    phases = [ff.Phase("approach", {"time": 1.0}, [], ["tip"]), ff.Phase("hold", {"time": 2.0}, ["tip"], []),
              ff.Phase("move", {"time": 3.5}, [], ["tip"]), ff.Phase("hold2", None, ["tip"], [], targets={"tip": [0.5, 1.2]})]
    task = ff.Task(arm, [tip], phases)
    assert task.phases[3].system.constraints[0].target.tolist() == [0.5, 1.2]
    assert task.phases[2].system.outputs[0].target.tolist() == [0.3, 1.2]  # measured from where it was released
    ref = ff.Reference({"tip.x": mj(0.0, 0.2, 1.5, t0=2.0),
                        "tip.z": ff.Sum([mj(-0.1, 0.0, 1.0), mj(0.0, -0.05, 0.75, t0=2.0), mj(0.0, 0.05, 0.75, t0=2.75)])},
                       {"tip.x": 0.0, "tip.z": 0.0})  # fmt: skip
    ctrl = ff.PhasedController(task, ref, ff.Gains.from_frequency(5.0))
    q0 = ff.solve_configuration(task.phases[0].system, [0.0, -0.1], None, {"joint2": "positive"})
    tp = ff.plan(task, ref, np.linspace(0, 4.5, 451), q_guess=q0, branch={"joint2": "positive"})
    assert ff.check_task(ctrl, tp) == []
    res = ff.simulate(task, ctrl, q0, np.zeros(2), 4.5, 1e-3)
    assert res.completed, res.message
    last = res.phase == 3
    assert np.abs(res.phi[last]).max() < 1e-9 and max(s["max_abs_dtau_bar"] for s in res.switches) < 1e-6
    far = ff.Task(arm, [tip], phases[:3] + [ff.Phase("hold2", None, ["tip"], [], targets={"tip": [0.6, 1.2]})])
    problems = ff.check_task(ff.PhasedController(far, ref, ff.Gains.from_frequency(5.0)), tp)
    assert any("rows ['tip.x'] change role with reference value [-0.1]" in p for p in problems), problems


def test_forces_auto_across_phases_ramps_the_released_sole(tmp_path):
    """reference.forces: auto on the Talos weight shift: per phase and sample the contact LP with
    a ramp bound on the left sole (its normal force ≤ m g (t_s − t)/0.3 s before the release, ≤
    m g (t − t_s)/0.3 s after the touchdown): the left sole's six tracked rows are 0 at both
    switches with no hand-made profile, check passes, the run completes with every contact held."""
    job = Job.from_file(CONFIGS / "talos_weight_shift.yaml", ["reference.forces=auto"])
    left = [f"left_sole.{a}" for a in ("x", "y", "z", "rx", "ry", "rz")]
    for t_s in (1.6, 2.8):
        assert max(abs(float(job.reference.forces[r](t_s))) for r in left) < 1e-6
    fz = job.reference.forces["left_sole.z"]
    assert float(fz(0.5)) > 100.0 and all(float(fz(t)) >= -1e-9 for t in np.linspace(0.0, 1.6, 1601))  # no overshoot
    tp, problems = job.check_task()
    assert problems == [] and max(s["max_abs_dtau_bar"] for s in tp.switches) < 1e-9
    res = job.simulate()
    assert res.completed, res.message
    assert np.nanmax(np.abs(res.lambda_hat - res.lambda_hat_ref)) < 1e-8


def test_a_shape_preserving_spline_compiles_like_scipy():
    """Spline.pchip (the task distribution's signal): the compiled rows give scipy's values and
    derivatives, and a kinked, non-negative profile stays non-negative between its samples."""
    t = np.linspace(0.0, 1.0, 11)
    val = np.maximum(0.0, 5.0 - 8.0 * np.clip(t - 0.4, 0, None)) * (t <= 1.0)
    sig = ff.Spline.pchip(t, val)
    bound = ff.Reference({"x": sig}).bind(["x"], [])
    fine = np.linspace(0.0, 1.0, 997)
    ref = bound(fine)
    want = sig.derivatives(fine)
    assert np.abs(ref.psi[:, 0] - want[0]).max() < 1e-12 and np.abs(ref.dpsi[:, 0] - want[1]).max() < 1e-10
    assert np.abs(ref.ddpsi[:, 0] - want[2]).max() < 1e-7 * max(1.0, np.abs(want[2]).max())
    assert ref.psi.min() >= -1e-12


def test_the_crawl_steps_every_foot_and_moves_the_base(crawl_run):
    """One crawl cycle in flatforce's plant: every foot released and landed at 0 N at its new
    target, 10 cm ahead; the base ends 10 cm forward; every contact held (check and run)."""
    job, res = crawl_run
    names = [p.name for p in job.phases]
    assert names[:4] == ["shift_HR", "swing_HR", "shift_FR", "shift_FR@handover"] and names[-1] == "stand"
    assert [s["released"][0][:2] for s in res.switches if s["released"]] == ["HR", "FR", "HL", "FL"]
    assert abs(res.q[-1, 0] - 0.10) < 1e-4 and abs(res.q[-1, 1]) < 1e-4  # the base: 10 cm forward, centred
    last = res.phase == len(job.phases) - 1
    for f, x in (("FL", 0.2946), ("FR", 0.2946), ("HL", -0.0946), ("HR", -0.0946)):
        assert job.task.phases[-1].system.constraints[[c.name for c in job.task.phases[-1].system.constraints].index(f"{f}_FOOT")].target[0] == pytest.approx(x)
    assert np.abs(res.phi[last]).max() < 1e-9
    s = res.summary(transient=1.0)
    assert all(c["first_violation"] is None for c in s["contacts"].values())
    # the ramps are continuous: the LP fades a ramping contact's margins out with its force (no regime
    # switch at a ramp's start); measured 0.195 N per 2 ms step at most (the ramp's own slope), 0.031 N m on τ̄
    feet_z = [res.names["constraints"].index(f"{f}_FOOT.z") for f in ("FL", "FR", "HL", "HR")]
    steps = np.abs(np.diff(res.lam[:, feet_z], axis=0))
    assert np.nanmax(steps) < 0.3 and np.abs(np.diff(res.tau_bar, axis=0)).max() < 0.05
    tp, problems = job.check_task()
    assert problems == [] and max(x["max_abs_dtau_bar"] for x in tp.switches) < 1e-6


# The same crawl in MuJoCo (it completes, no foot slips more than 1 mm, every foot lands within
# 20 ms of its plan in the planned order, the base ends within 1 cm of the own plant's) is checked
# on notebooks/07_walking.ipynb's run of it (tests/test_notebooks.py), not run twice.


def test_at_switch_takes_where_the_foot_lands(crawl_run):
    """targets: at_switch: the crawl's HR foot, re-anchored where it is at the planned touchdown
    (its old target plus its swing reference; the normal row kept on the ground), lands on the
    same target the config spells out."""
    from flatforce.app.config import load_config

    text = (CONFIGS / "solo12_crawl.yaml").read_text()
    explicit = "targets: {HR_FOOT: [-0.0946, -0.16891, 0.019103]}"
    assert explicit in text
    a = crawl_run[0]
    cfg = load_config(text=text.replace(explicit, "targets: {HR_FOOT: at_switch}"))
    b = cfg.build_task(reference=cfg.build_reference())  # the task as a Job builds it (the targets need no plan)
    k = [p.name for p in a.phases].index("shift_FR")
    ta = [c for c in a.task.phases[k].system.constraints if c.name == "HR_FOOT"][0].target
    tb = [c for c in b.phases[k].system.constraints if c.name == "HR_FOOT"][0].target
    assert np.abs(ta - tb).max() < 1e-12


def test_a_run_that_ends_before_a_handover_needs_no_force_for_it():
    """solo12_crawl for 0.3 s, inside its first phase: the handovers' forces (planned from the
    phase before each, the first into shift_FR@handover at 1.85 s) are never used, and the job
    builds and completes (before, it stopped: "the handover into 'shift_FR@handover' has no
    planned force: the plan stopped before it ()")."""
    job = Job.from_file(CONFIGS / "solo12_crawl.yaml", ["simulation.duration=0.3"])
    assert [p.name for p in job.task.phases][3] == "shift_FR@handover" and job.task.phases[3].t_start == 1.85
    res = job.simulate()
    assert res.completed and res.t[-1] == 0.3 and res.switches == []


def test_an_impact_that_would_pull_stops_the_run():
    """The arm's tip reaching the line on time but moving away from it (the sine's rate the other
    way): the plastic impact would need the line to pull, and the run stops saying so."""
    sets = ["reference.outputs.line.terms[1]={type: sine, amplitude: 0.005, frequency: 0.25}", "simulation.duration=2.5",
            "phases[1].impact=plastic", "switching.continuity=off"]  # fmt: skip
    res = Job.from_file(ARM, sets).simulate()
    assert res.stop_reason == "inconsistent_impact" and "would pull: line: normal force" in res.message


def test_forces_auto_says_when_the_base_is_not_over_the_support(tmp_path, capsys):
    """The crawl without its sideways base shifts: a support triangle can no longer hold the base
    (measured: in FL's swing), and the LP says in which phase, when, and which contact binds."""
    import re

    text = re.sub(r"    base.y: .*\n", "    base.y: 0.0\n", (CONFIGS / "solo12_crawl.yaml").read_text())
    assert main(["check", _write(tmp_path, text)]) == 2
    err = capsys.readouterr().err  # measured: phase 'swing_FL' at t = 5.51 s, HR_FOOT binding (-0.005 N)
    assert re.search(r"reference\.forces: forces: auto: phase '\w+': no force distribution keeps every contact at "
                     r"t = [\d.]+ s: contact \w+_FOOT binds \(best margin -[\d.e-]+ N\)", err), err

def test_a_surface_one_centimetre_lower_is_reached_20_ms_late():
    """The issue's case: a surface 1 cm lower than the model, approached at 0.5 m/s (ψ_ref =
    −0.1 − 0.4 t + 0.225 t², 0 at 2 s with rate 0.5 m/s): the touchdown is detected 19.8 ms late
    at the root of ψ_ref = 0.01 (the free arm tracks its reference exactly), to 1e-6 s (measured
    8e-13 s), and the run goes on."""
    sets = ["phases[0].until={contact: line, after: 1.5, timeout: 2.5}", "phases[1].impact=plastic",
            "reference.outputs.line={type: polynomial, coefficients: [-0.1, -0.4, 0.225]}", "simulation.duration=3.0",
            "plant.constraint_offsets={line: 0.01}"]  # fmt: skip
    res = Job.from_file(ARM, sets).simulate()
    t_exact = (0.4 + np.sqrt(0.16 + 4 * 0.225 * 0.11)) / (2 * 0.225)
    assert res.completed and abs(res.switches[0]["t"] - t_exact) < 1e-6 and 0.019 < t_exact - 2.0 < 0.021


def test_a_task_whose_law_ignores_the_friction_its_plant_has():
    """arm_touch_press_lift with μ = 0.3 on its line: the law compensates the sliding friction in
    the press phase (λ̂ = λ̂_ref to 1e-8 N), and with ``compensation.sliding_friction: false`` the law
    models the line frictionless while the plant keeps it (the same phases): the press force is
    then off by over 0.1 N (measured 0.44 N and 3.4 cm)."""
    sets = ["functions[0].contact.friction=0.3"]
    errs = []
    for extra in ([], ["compensation.sliding_friction=false"]):
        job = Job.from_file(ARM, sets + extra)
        assert job.task.functions["line"].contact.friction == 0.3  # the plant's task
        assert [c.name for c in job.controller.controllers[1].sliding] == ([] if extra else ["line"])
        res = job.simulate()
        assert res.completed, res.message
        press = res.phase == 1
        errs.append(np.abs(res.lambda_hat - res.lambda_hat_ref)[press].max())
    assert errs[0] < 1e-8 and errs[1] > 0.1, errs


def test_a_phased_check_tests_the_sliding_contacts_and_skips_their_reversals():
    """check on a task: a press phase sliding at μ = 6 fails the Painlevé test (ratio −0.652 at
    t = 3 s, where the tip reverses), named with its phase; a determinant's sign change across a
    planned reversal is no crossing, anywhere else it is one."""
    from flatforce.planning.friction import SlidingAlongPlan, sign_changes

    job = Job.from_file(ARM, ["functions[0].contact.friction=6.0"])
    _, problems = job.check_task()
    assert len(problems) == 1 and problems[0].startswith("phase 'press' [2, 6] s: sliding line: Painleve ratio -0.652"), problems
    t = np.linspace(0.0, 1.0, 11)
    sign = np.array([1.0] * 4 + [-1.0] * 4 + [1.0] * 3)  # changes between samples 3-4 and 7-8
    rev = SlidingAlongPlan.__new__(SlidingAlongPlan)
    rev.reversals = [(0.35, 1.0)]  # a reversal between t = 0.3 and 0.4
    assert sign_changes(sign, t).tolist() == [3, 7] and sign_changes(sign, t, [rev]).tolist() == [7]
