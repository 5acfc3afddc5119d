"""The small things a new user ran into (issue 8): each gets a clear answer now."""

import json
import os
import re

import numpy as np
import pytest

import flatforce as ff

from flatforce.app.cli import main
from conftest import ROOT

CONFIGS = ROOT / "configs"


def _config(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_every_problem_is_shown_one_per_line(tmp_path, capsys):
    text = (CONFIGS / "paper_full.yaml").read_text()
    text = text.replace("simulation:\n", "simulation:\n  colour: red\n").replace("dt: 0.001", "dt: -1")
    assert main(["check", str(_config(tmp_path, text))]) == 2
    err = capsys.readouterr().err
    assert "2 problems:" in err
    assert re.search(r"simulation\.colour \(line \d+\): unknown key", err)
    assert re.search(r"simulation\.dt \(line \d+\): Input should be greater than 0", err)


def test_empty_file_says_so(tmp_path, capsys):
    assert main(["check", str(_config(tmp_path, "# nothing here\n"))]) == 2
    assert "the file is empty" in capsys.readouterr().err


def test_rpy_in_degrees():
    """rpy: [180, 0, 0] (degrees as radians) is refused with a pointer to rpy_deg."""
    from flatforce.schema import RotationSpec

    with pytest.raises(ValueError, match="for degrees write rpy_deg"):
        RotationSpec(rpy=[180, 0, 0])
    np.testing.assert_allclose(RotationSpec(rpy_deg=[90, 0, 45]).value(), [np.pi / 2, 0, np.pi / 4])


def test_results_respect_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        assert main(["plan", str(CONFIGS / "paper_full.yaml"), "-o", str(tmp_path), "--no-plot",
                     "--set", "simulation.duration=0.5"]) == 0  # fmt: skip
    finally:
        os.umask(old)
    assert (os.stat(tmp_path / "paper_full_plan.csv").st_mode & 0o777) == 0o644


def test_summary_when_the_run_ends_before_the_transient(tmp_path, capsys):
    code = main(["run", str(CONFIGS / "paper_full.yaml"), "-o", str(tmp_path), "--no-plot",
                 "--set", "simulation.duration=0.5"])  # fmt: skip
    assert code == 0
    captured = capsys.readouterr()
    assert "no samples after the transient" in captured.out
    assert json.loads((tmp_path / "paper_full.json").read_text())["summary"]["max_abs_e_after_transient"] is None
    assert "step/s" not in captured.err and "it/s" not in captured.err  # no progress bar off a terminal


def test_set_reaches_keys_with_dots(capsys):
    """--set 'reference.forces["HR_FOOT.z"]=-3' (a row name with a dot): the issue's pulling
    foot from the command line; check fails on it."""
    from flatforce.app.config import set_path

    data = {"reference": {"forces": {"HR_FOOT.z": 6.13}}}
    set_path(data, 'reference.forces["HR_FOOT.z"]', "-3")
    set_path(data, "reference.forces['a.b']", "1")
    assert data["reference"]["forces"] == {"HR_FOOT.z": -3, "a.b": 1}
    assert main(["check", str(CONFIGS / "solo12_stand.yaml"), "--set", 'reference.forces["HR_FOOT.z"]=-3']) == 1
    assert "HR_FOOT: normal force -3 N < 0 from t = 0 s (unilateral)" in capsys.readouterr().out


def test_set_reaches_a_row_name_as_written(capsys):
    """--set reference.forces.HR_FOOT.z=-3, as a user types it: the row HR_FOOT.z (the mapping has
    that key), a new row beside rows with dots (HR_FOOT.x), a key inside a row (its sine's
    amplitude); names without dots nest as before, and the bracket form still works."""
    from flatforce.app.config import load_config, set_path

    data = {"reference": {"forces": {"HR_FOOT.z": 6.13, "HR_FOOT.y": {"type": "sine", "amplitude": 0.5}}},
            "robot": {"joint_dynamics": {"joint1": {"damping": 1.0}}}}  # fmt: skip
    set_path(data, "reference.forces.HR_FOOT.z", "-3")
    set_path(data, "reference.forces.HR_FOOT.x", "1")
    set_path(data, "reference.forces.HR_FOOT.y.amplitude", "0.7")
    set_path(data, "robot.joint_dynamics.joint1.damping", "2.0")
    set_path(data, "robot.joint_dynamics.joint2.friction", "0.5")
    assert data["reference"]["forces"] == {"HR_FOOT.z": -3, "HR_FOOT.y": {"type": "sine", "amplitude": 0.7}, "HR_FOOT.x": 1}
    assert data["robot"] == {"joint_dynamics": {"joint1": {"damping": 2.0}, "joint2": {"friction": 0.5}}}
    cfg = load_config(CONFIGS / "solo12_stand.yaml", overrides=["reference.forces.HR_FOOT.z=-3"])
    assert cfg.raw["reference"]["forces"]["HR_FOOT.z"] == -3 and "HR_FOOT" not in cfg.raw["reference"]["forces"]
    assert main(["check", str(CONFIGS / "solo12_stand.yaml"), "--set", "reference.forces.HR_FOOT.z=-3"]) == 1
    assert "HR_FOOT: normal force -3 N < 0 from t = 0 s (unilateral)" in capsys.readouterr().out


def test_a_frame_name_a_link_and_a_joint_share_means_the_link():
    """Unitree's Z1 names a link and its joint gripperStator: the name means the link's body frame
    (it ended in Pinocchio's 'Several frames match the filter'); two frames of one name, neither a
    body: an error that lists them and names the key."""
    import pinocchio as pin

    from flatforce.model.robot import frame_index

    z1 = ff.Robot.from_example_robot_data("z1")
    fid = ff.FramePosition("gripperStator", name="g").bind(z1).frame_id
    assert z1.model.frames[fid].name == "gripperStator" and z1.model.frames[fid].type == pin.FrameType.BODY
    m = pin.Model()
    for kind in (pin.FrameType.OP_FRAME, pin.FrameType.SENSOR):  # (Pinocchio keeps one frame per name and type)
        m.addFrame(pin.Frame("tool", 0, 0, pin.SE3.Identity(), kind))
    with pytest.raises(ff.RobotLoadError, match=r"outputs\[0\]: 2 frames are named 'tool' and none is a link's body frame: "
                                                r"OP_FRAME \(index 1"):
        frame_index(m, "tool", "outputs[0]")


def test_the_package_exports_job_and_lists_only_its_own_names():
    assert ff.Job.from_file and ff.load_config and "Job" in dir(ff) and "Job" in ff.__all__
    assert not {"TYPE_CHECKING", "annotations"} & set(dir(ff))


def test_the_mujoco_benchmark_runs_every_shipped_config():
    """benchmarks/bench_mujoco.py's table is of every config in configs/ (read from its source,
    not imported): a config added later is benchmarked in MuJoCo too."""
    import ast

    src = (ROOT / "benchmarks" / "bench_mujoco.py").read_text()
    node = next(n for n in ast.parse(src).body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "CONFIGS")
    listed = ast.literal_eval(node.value)
    assert len(listed) == len(set(listed)) and set(listed) == {p.stem for p in (ROOT / "configs").glob("*.yaml")}


def test_the_law_called_with_a_wrong_state_names_it(arm_full_system):
    """A library call of the law (ctrl(t, q, v)) with q of the wrong size raised Pinocchio's
    ValueError from computeJointJacobians, and a short v was read past its end by the compiled
    step (a chart 'singular' at a regular q); both name the sizes now, and lists are taken as
    the arrays they hold (the same τ̄, bit for bit)."""
    ref = ff.Reference({"x": ff.Sine(0.3, 0.25, offset=0.3)}, {"line": ff.Sine(2.0, 0.5, offset=5.0)})
    q0, v0 = ff.initial_state(arm_full_system, ref, branch={"joint2": "positive"})
    for backend in ("compiled", "numpy"):
        ctrl = ff.FlatController(arm_full_system, ref, ff.Gains.critical(5.0), backend=backend)
        with pytest.raises(ff.DimensionError, match=r"q must be 2 finite numbers, got shape \(3,\)"):
            ctrl(0.0, np.zeros(3), v0)
        with pytest.raises(ff.DimensionError, match=r"v must be 2 finite numbers, got shape \(1,\)"):
            ctrl(0.0, q0, np.zeros(1))
        assert np.array_equal(ctrl(0.1, list(q0), list(v0)).tau, ctrl(0.1, q0, v0).tau)


def test_the_plant_and_the_kinematics_called_with_a_wrong_state_name_it(arm_full_system):
    """ff.Plant.accel and ConstrainedSystem.kinematics, public and compiled: a short v or τ was
    read past its end (no error, garbage), a short q raised Pinocchio's ValueError; each names
    the sizes now, and lists give the arrays' numbers."""
    plant, q, v = ff.Plant(arm_full_system), np.array([-0.66, 1.81]), np.array([0.1, -0.2])
    for call, match in ((lambda: plant.accel(q, v, np.zeros(1)), r"tau must be 2 finite numbers .* got shape \(1,\)"),
                        (lambda: plant.accel(q, v[:1], np.zeros(2)), r"v must be 2 finite numbers, got shape \(1,\)"),
                        (lambda: plant.accel(q[:1], v, np.zeros(2)), r"q must be 2 finite numbers, got shape \(1,\)"),
                        (lambda: arm_full_system.kinematics(q, v[:1]), r"v must be 2 finite numbers, got shape \(1,\)"),
                        (lambda: arm_full_system.kinematics(np.zeros(3), v), r"q must be 2 finite numbers")):  # fmt: skip
        with pytest.raises(ff.DimensionError, match=match):
            call()
    tau = np.array([1.0, -2.0])
    assert np.array_equal(plant.accel(list(q), list(v), list(tau)).qdd, plant.accel(q, v, tau).qdd)


def test_a_file_that_is_no_result_is_refused_without_an_offer_to_unpickle(tmp_path, capsys):
    """flatforce view on a file that is no .npz (a config, a text file) said NumPy's "contains
    pickled (object) data ... load it unsafely using allow_pickle"; it says what the file is not
    now, and an .npz of other arrays names the missing entry."""
    text = tmp_path / "bad.npz"
    text.write_text("x\n")
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    for path, said in ((text, "not an .npz archive"), (ROOT / "configs" / "paper_full.yaml", "not an .npz archive"),
                       (other, "meta is not a file in the archive")):  # fmt: skip
        assert main(["view", str(path), "--html", str(tmp_path / "v.html")]) == 2
        err = capsys.readouterr().err
        assert f"{path} is not a flatforce result file: " in err and said in err and "pickle" not in err, err
