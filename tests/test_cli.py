"""The flatforce command, in-process through main(argv): runs, checks, plans, bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from flatforce.app.cli import main
from conftest import ROOT

CONFIGS = ROOT / "configs"
OMEGA = 5.0


def read_csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, i] for i, h in enumerate(header)}


def closed_form(t, e0, ed0, w=OMEGA):
    return (e0 + (ed0 + w * e0) * t) * np.exp(-w * t)


@pytest.mark.parametrize("name", ["paper_full", "paper_under"])
def test_paper_configs_end_to_end(name, tmp_path, capsys):
    code = main(["run", str(CONFIGS / f"{name}.yaml"), "-o", str(tmp_path), "-q"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "stop reason             : completed" in out
    for ext in ("csv", "npz", "png", "json"):
        assert (tmp_path / f"{name}.{ext}").stat().st_size > 1000
    c = read_csv(tmp_path / f"{name}.csv")
    t = c["t"]
    assert t[-1] == pytest.approx(10.0) and len(t) == 10001
    # the config: e(0) = 0.1 m at rest, x_ref = 0.3 + 0.4 sin(2π 0.25 t) -> ė(0) = -0.2π
    e_cf = closed_form(t, 0.1, -0.4 * 2 * np.pi * 0.25)
    assert np.abs(c["e_x"] - e_cf).max() < 1e-6
    assert np.abs(c["e_x"] - (c["psi_x"] - c["psi_ref_x"])).max() < 1e-9
    assert np.abs(c["phi_line"]).max() < 1e-9
    if name == "paper_full":
        assert np.abs(c["lambda_line"] - c["lambda_ref_line"]).max() < 1e-6
        assert np.abs(c["lambda_ref_line"] - (5 + 2 * np.sin(2 * np.pi * 0.5 * t))).max() < 1e-8
    else:
        assert "lambda_ref_line" not in c and np.all(c["tau_bar_joint1"] != 0)
        assert "tau_bar_joint2" not in c  # passive joints have no torque column
        assert np.abs(c["lambda_line"] - c["lambda_expected_line"]).max() < 1e-6
    doc = json.loads((tmp_path / f"{name}.json").read_text())
    s = doc["summary"]
    assert s["stop_reason"] == "completed"
    assert s["max_abs_e_after_transient"] == pytest.approx(np.abs(e_cf[t >= 2.0]).max(), rel=1e-3)
    assert doc["structure"]["n"] == 2 and doc["config"]["name"] == name


def test_ur5_table_config_runs(tmp_path):
    code = main(["run", str(CONFIGS / "ur5_table.yaml"), "-o", str(tmp_path), "-q", "--no-plot",
                 "--set", "simulation.duration=1.0"])  # fmt: skip
    assert code == 0
    c = read_csv(tmp_path / "ur5_table.csv")
    assert np.abs(c["lambda_table"] - c["lambda_ref_table"]).max() < 1e-6
    assert np.abs(c["phi_table"]).max() < 1e-9
    assert abs(c["e_tool.y"][0] - 0.02) < 1e-9  # the configured initial offset
    assert not (tmp_path / "ur5_table.png").exists()


def test_check_passes_and_fails(tmp_path, capsys):
    assert main(["check", str(CONFIGS / "paper_under.yaml")]) == 0
    assert "check passed" in capsys.readouterr().out
    # on the joint2 < 0 branch a reference through x = 0.98 m crosses the non-orthogonal set
    code = main(["check", str(CONFIGS / "paper_under.yaml"),
                 "--set", "simulation.initial.branch.joint2=negative",
                 "--set", "simulation.initial.offset.x=0.0",
                 "--set", "reference.outputs.x={type: minimum_jerk, start: 0.3, end: 1.1, duration: 5}"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 1
    assert "nonorthogonality" in out and "FAILS" in out


def test_plan_flags_sign_changes_and_torque_limits(tmp_path, capsys):
    code = main(["plan", str(CONFIGS / "paper_full.yaml"), "-o", str(tmp_path),
                 "--set", "reference.forces.line={type: sine, amplitude: 2.0, frequency: 0.5}",
                 "--set", "robot.urdf=" + str(make_weak_arm(tmp_path))])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert "WARNING force line: changes sign" in out
    assert "WARNING torque joint2" in out and "exceeds the URDF effort limit 5" in out
    c = read_csv(tmp_path / "paper_full_plan.csv")
    assert len(c["t"]) == 2001 and (tmp_path / "paper_full_plan.png").exists()


def make_weak_arm(tmp_path):
    text = (ROOT / "robots" / "two_link_arm.urdf").read_text().replace('effort="200"', 'effort="5"')
    p = tmp_path / "weak_arm.urdf"
    p.write_text(text)
    return p


def test_early_stop_keeps_partial_results(tmp_path, capsys):
    code = main(["run", str(CONFIGS / "paper_under.yaml"), "-o", str(tmp_path), "-q", "--no-plot",
                 "--set", "simulation.initial.branch.joint2=negative",
                 "--set", "simulation.initial.offset.x=0.0",
                 "--set", "simulation.min_margin=0.01",
                 "--set", "simulation.duration=4",
                 "--set", "reference.outputs.x={type: minimum_jerk, start: 0.3, end: 1.1, duration: 3}"])  # fmt: skip
    assert code == 1
    doc = json.loads((tmp_path / "paper_under.json").read_text())
    assert doc["summary"]["stop_reason"] == "non_orthogonal"
    c = read_csv(tmp_path / "paper_under.csv")
    assert 100 < len(c["t"]) < 4001 and c["t"][-1] == pytest.approx(doc["summary"]["t_end"])


def test_a_run_keeps_its_result_when_what_derives_from_it_fails(tmp_path, capsys, monkeypatch):
    """The result file (npz: every record and the config) is written before the CSV, the figure
    and the report; when one of those fails (here the CSV's columns, as the chart errors of a
    short atlas run once did) the run says where its result is, and the npz loads."""
    from flatforce.app import results

    def broken(result):
        raise RuntimeError("planted")

    monkeypatch.setattr(results, "result_columns", broken)
    code = main(["run", str(CONFIGS / "paper_full.yaml"), "-o", str(tmp_path), "-q", "--no-plot", "--set", "simulation.duration=0.2"])
    err = capsys.readouterr().err
    assert code == 3 and "internal error (RuntimeError): planted" in err
    assert f"the run's result is in {tmp_path / 'paper_full.npz'}" in err
    res = np.load(tmp_path / "paper_full.npz")
    assert res["t"][-1] == pytest.approx(0.2) and not (tmp_path / "paper_full.csv").exists()


def test_a_crossing_stops_the_run_where_check_finds_it(tmp_path, capsys):
    """joint2 actuated alone on the paper's arm: the reference crosses x = 0, where
    [Jphi^T P] is singular, between two samples whose margins both stay above the threshold.
    The determinant's sign change stops the run (exit 1, partial results) inside the
    interval that check reports."""
    args = ["--set", "actuation.active=[joint2]"]
    assert main(["check", str(CONFIGS / "paper_under.yaml"), *args]) == 1
    out = capsys.readouterr().out
    line = next(l for l in out.splitlines() if "nonorthogonality" in l)
    t0, t1 = (float(x) for x in line.split("between t = ")[1].split(" s")[0].split(" and "))
    code = main(["run", str(CONFIGS / "paper_under.yaml"), *args, "-o", str(tmp_path), "-q", "--no-plot"])
    assert code == 1
    s = json.loads((tmp_path / "paper_under.json").read_text())["summary"]
    assert s["stop_reason"] == "non_orthogonal" and "changed sign between t = " in s["message"]
    assert t0 <= s["t_end"] <= t1 + 1e-9
    c = read_csv(tmp_path / "paper_under.csv")
    assert c["t"][-1] == pytest.approx(s["t_end"]) and s["min_rcond_split"] > 1e-6  # no margin stop


def test_inspect_and_robots(capsys):
    assert main(["inspect", str(ROOT / "robots" / "two_link_arm.urdf")]) == 0
    out = capsys.readouterr().out
    assert "nq = 2, nv = 2" in out and "joint2" in out and "tip" in out
    assert main(["inspect", "ur5"]) == 0
    assert "wrist_3_joint" in capsys.readouterr().out
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert "two_link_arm.urdf" in out and "solo12" in out


def test_python_dash_m():
    r = subprocess.run([sys.executable, "-m", "flatforce", "inspect", "nope-robot"], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().startswith("flatforce: error: unknown example-robot-data robot 'nope-robot'")
    assert "Traceback" not in r.stderr


BASE = (CONFIGS / "paper_full.yaml").read_text()


def write(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(text.replace("../robots/two_link_arm.urdf", str(ROOT / "robots" / "two_link_arm.urdf")))
    return p


BAD = [
    ("robot: [1, 2", "malformed YAML at line"),
    (BASE + "\nextra_key: 1\n", "extra_key (line 25): unknown key"),
    (BASE.replace("two_link_arm.urdf", "missing_arm.urdf"), "URDF file not found"),
    (BASE.replace("frame: tip, axes: [[1", "frame: tipp, axes: [[1"), "outputs[0] (x): x: unknown frame 'tipp'"),
    (BASE.replace("active: [joint1, joint2]", "active: [joint1, joint9]"), "actuated: unknown joint 'joint9'"),
    (BASE.replace("controlled_forces: auto", "controlled_forces: [wall]"), "unknown constraint row 'wall'"),
    (BASE.replace("forces:  {line:", "forces:  {wall:"), "signals for rows that are not tracked force rows"),
    (BASE.replace("axes: [[1, 0, 0]]}", "axes: [[1, 0, 0], [0, 1, 0]]}"), "outputs have 2 rows"),
    (BASE.replace("active: [joint1, joint2]", "active: []"), "l = 0 actuators"),
    (BASE.replace("gains: {natural_frequency: 5.0, damping_ratio: 1.0}", "gains: {Lambda0: [[1, 2], [2, 1]], Lambda1: 1}"), "gains"),
    (BASE.replace("gains: {natural_frequency: 5.0, damping_ratio: 1.0}", "gains: {Lambda0: [[-1]], Lambda1: [[1]]}"), "Lambda0 is not positive definite"),
    (BASE.replace("dt: 0.001", "dt: -0.001"), "simulation.dt (line 21): Input should be greater than 0"),
    (BASE.replace("dt: 0.001", "dt: 0"), "simulation.dt"),
    (BASE.replace("dt: 0.001", "dt: 1.0e-9"), "steps exceeds the limit"),
    (BASE.replace("duration: 10.0", "duration: .nan"), "simulation.duration (line 20): Input should be a finite number"),
    (BASE.replace("amplitude: 0.4", "amplitude: .inf"), "finite number"),
    (BASE.replace("{offset: {x: 0.1}, branch: {joint2: positive}, v: zero}", "{outputs: {x: 3.0}}"), "no configuration with phi = 0"),
    (BASE.replace("{name: line, type: frame_position, frame: tip, axes: [[0, 0, -1]], target: 1.2}",
                  "{name: line, type: expression, expr: \"__import__('os').system('touch PWNED')\"}"), "call of anything but a plain function name"),
    (BASE.replace("type: sine, offset: 0.3", "type: sinus, offset: 0.3"), "unknown type 'sinus'"),
    # a union's members: the one the value was meant for speaks, not "Input should be 'auto'" (forces: auto | {row: signal})
    (BASE.replace("{line: {type: sine, offset: 5.0, amplitude: 2.0, frequency: 0.5}}", "{line: abc}"),
     "reference.forces.line (line 17): Input should be a valid number"),
    (BASE.replace("{line: {type: sine, offset: 5.0, amplitude: 2.0, frequency: 0.5}}", "autox"),
     "reference.forces (line 17): Input should be 'auto'"),
    (BASE.replace("{line: {type: sine, offset: 5.0,", "{line: {type: sine, offst: 5.0,"), "reference.forces.line.offst (line 17): unknown key"),
    (BASE.replace("{x: {type: sine, offset: 0.3,", "{x: {offset: 0.3,"), "reference.outputs.x (line 16): {'offset': 0.3, "
     "'amplitude': 0.4, 'frequency': 0.25} has no 'type' (one of constant, hermite, minimum_jerk, polynomial, sine, spline, "
     "sum); or give a number"),
    (BASE.replace("{name: line, type: frame_position, frame: tip,", "{name: line, frame: tip,"),
     "has no 'type' (one of expression, frame_orientation, frame_placement, frame_position, frame_sphere, frames_coincide, "
     "joint)\n"),  # (a function: no "or give a number", which a signal may)
    (BASE.replace("{x: {type: sine, offset: 0.3, amplitude: 0.4, frequency: 0.25}}", "{x: [0.3, 0.4]}"),
     "reference.outputs.x (line 16): [0.3, 0.4] is not a signal: give a number or a mapping with a type (one of constant, "),
    (BASE.replace("gains: {natural_frequency: 5.0, damping_ratio: 1.0}", "gains: fast"),
     "gains (line 18): Input should be a valid dictionary\n"),  # (not '... or instance of GainsSpec': the schema's class)
    ("robot: !!python/object/apply:os.system ['touch PWNED']\n", "could not determine a constructor for the tag"),
]


@pytest.mark.parametrize("text, match", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, monkeypatch, text, match):
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(write(tmp_path, text)), "-o", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("flatforce: error: ") and err.count("\n") == 1, err
    assert match in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "PWNED").exists()
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_configs_are_read_as_pyyamls_pure_python_safe_loader_reads_them():
    """The config loader (libyaml's parser where PyYAML has it, under PyYAML's safe constructor)
    gives every shipped config's data exactly as the pure-Python ``yaml.SafeLoader`` does, and
    is a safe loader (no tags, no code: the python tag above is refused)."""
    import yaml

    from flatforce.app.config import _SAFE, safe_load

    assert issubclass(_SAFE, yaml.constructor.SafeConstructor)
    files = sorted(CONFIGS.glob("*.yaml"))
    assert len(files) > 10
    for f in files:
        text = f.read_text()
        assert safe_load(text) == yaml.load(text, Loader=yaml.SafeLoader), f.name


def test_singular_initial_state_is_an_input_error(tmp_path, capsys):
    under = (CONFIGS / "paper_under.yaml").read_text().replace("../robots", str(ROOT / "robots"))
    text = under.replace("{offset: {x: 0.1}, branch: {joint2: positive}, v: zero}",
                         "{outputs: {x: 0.9797958971132712}, branch: {joint2: negative}}")  # sin(θ1+θ2) = 0
    p = tmp_path / "u.yaml"
    p.write_text(text)
    assert main(["run", str(p), "-o", str(tmp_path), "-q"]) == 2
    err = capsys.readouterr().err
    assert "initial state is singular" in err and "non-orthogonality" in err


def test_set_overrides_and_their_errors(tmp_path, capsys):
    code = main(["run", str(CONFIGS / "paper_full.yaml"), "-o", str(tmp_path), "-q", "--no-plot",
                 "--set", "simulation.duration=0.5", "--set", "name=short", "--set", "constraints[0].target=1.1"])  # fmt: skip
    assert code == 0
    doc = json.loads((tmp_path / "short.json").read_text())
    assert doc["config"]["simulation"]["duration"] == 0.5
    assert doc["config"]["constraints"][0]["target"] == 1.1
    assert main(["run", str(CONFIGS / "paper_full.yaml"), "--set", "constraints[3].target=1"]) == 2
    assert "constraints[3] does not exist" in capsys.readouterr().err
    assert main(["run", str(CONFIGS / "paper_full.yaml"), "--set", "novalue"]) == 2
    assert "--set takes key.path=value" in capsys.readouterr().err


def test_atomic_write_never_leaves_a_truncated_file(tmp_path, monkeypatch):
    from flatforce import files as results

    target = tmp_path / "r.csv"
    results.atomic_write_text(target, "old,complete\n")

    def boom(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(results.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        results.atomic_write_text(target, "new," * 100000)
    assert target.read_text() == "old,complete\n"
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]  # no temporary left behind


def test_expression_config_equals_frame_position_config(tmp_path):
    """The paper's (3.15) written as an expression gives the same run as the frame row."""
    common = ["-q", "--no-plot", "--set", "simulation.duration=2"]
    assert main(["run", str(CONFIGS / "paper_full.yaml"), "-o", str(tmp_path / "a"), *common]) == 0
    expr = "{name: line, type: expression, expr: 'cos(joint1) + cos(joint1 + joint2) - L', parameters: {L: 1.2}}"
    out = "{name: x, type: expression, expr: 'sin(joint1) + sin(joint1 + joint2)'}"
    assert main(["run", str(CONFIGS / "paper_full.yaml"), "-o", str(tmp_path / "b"), *common,
                 "--set", f"constraints[0]={expr}", "--set", f"outputs[0]={out}"]) == 0  # fmt: skip
    a, b = read_csv(tmp_path / "a" / "paper_full.csv"), read_csv(tmp_path / "b" / "paper_full.csv")
    for col in ("q_joint1", "q_joint2", "tau_bar_joint1", "tau_bar_joint2", "lambda_line", "e_x"):
        assert np.abs(a[col] - b[col]).max() < 1e-9, col


def test_unwritable_output_is_a_clear_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code = main(["run", str(CONFIGS / "paper_full.yaml"), "-o", str(blocker / "sub"), "-q", "--no-plot",
                 "--set", "simulation.duration=0.1"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("flatforce: error: ") and "Traceback" not in err


def test_solo12_stand_config(tmp_path):
    """The legged config: base height error decays as (e0 + ω e0 t) e^{-ωt}, ω = 6, e0 = 1 cm,
    the six tracked foot-force rows equal their references."""
    code = main(["run", str(CONFIGS / "solo12_stand.yaml"), "-o", str(tmp_path), "-q", "--no-plot",
                 "--set", "simulation.duration=1.0"])  # fmt: skip
    assert code == 0
    c = read_csv(tmp_path / "solo12_stand.csv")
    e_cf = 0.01 * (1 + 6.0 * c["t"]) * np.exp(-6.0 * c["t"])
    assert np.abs(c["e_base.z"] - e_cf).max() < 1e-6
    assert np.abs(c["lambda_HR_FOOT.z"] - 6.13).max() < 1e-6
    assert np.abs(c["lambda_ref_HR_FOOT.y"] - c["lambda_HR_FOOT.y"]).max() < 1e-6
    assert np.abs(c["phi_FL_FOOT.z"]).max() < 1e-9
    assert "tau_bar_root_joint.vx" not in c  # the floating base is not actuated


def test_plant_constraint_offset_moves_the_real_line(tmp_path, capsys):
    """plant.constraint_offsets.line = 0.01: the plant's tip rides on z = -1.21 (φ_plant = 0),
    the controller's model line is 1 cm higher; a rotation row cannot be offset."""
    code = main(["run", str(CONFIGS / "paper_full.yaml"), "-o", str(tmp_path), "-q", "--no-plot",
                 "--set", "simulation.duration=0.5", "--set", "plant.constraint_offsets.line=0.01",
                 "--set", "simulation.initial={q: [-0.6, 1.8]}"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    c = read_csv(tmp_path / "paper_full.csv")
    z_tip = -(np.cos(c["q_joint1"]) + np.cos(c["q_joint1"] + c["q_joint2"]))
    assert np.abs(c["phi_line"]).max() < 1e-9  # recorded φ is the plant's
    assert np.abs(z_tip + 1.21).max() < 1e-9
    import flatforce as ff

    paper = ff.Robot.from_urdf(ROOT / "robots" / "two_link_arm.urdf")
    tilt = ff.ConstrainedSystem(paper, [ff.FrameOrientation("tip", axes=[[0, 1, 0]], name="R")],
                                [ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")])  # fmt: skip
    with pytest.raises(ff.FlatforceError, match=r"constraint_offsets.R: a FrameOrientation has no additive target.*frame_position"):
        ff.perturbed_plant(tilt, constraint_offsets={"R": 0.01})
    original = ff.FramePosition("tip", axes=[[0, 0, -1]], target=1.2, name="line")
    moved = original.offset(0.01)
    assert moved.target.tolist() == [1.21] and original.target.tolist() == [1.2]  # a copy
    # every kind that can be offset moves its value by -delta at the same q
    q = np.array([0.3, -0.7])
    for f in (ff.JointCoordinate("joint1", 0.2), ff.FramesCoincide("tip", "universe", target=[0.1, 0, 0.2]),
              ff.ExpressionFunction("cos(joint1) - L", {"L": 0.5}, name="c"), original):
        before, after = (g.bind(paper) for g in (f, f.offset(0.01)))
        data = paper.model.createData()
        ff.model.functions.kinematics_pass(paper.model, data, q, np.zeros(2))
        np.testing.assert_allclose(after.evaluate(paper.model, data, q, np.zeros(2))[0],
                                   before.evaluate(paper.model, data, q, np.zeros(2))[0] - 0.01, atol=1e-15)
