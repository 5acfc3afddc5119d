"""Robot loading: URDF files, example-robot-data names, roots, gravity, locked joints, errors."""

import numpy as np
import pinocchio as pin
import pytest

import flatforce as ff
from conftest import ARM_URDF


def test_arm_from_urdf(arm):
    assert (arm.nq, arm.nv) == (2, 2)
    assert arm.joint_names == ["joint1", "joint2"]
    assert "tip" in arm.frame_names
    assert arm.root == "fixed" and arm.root_joint is None
    assert np.allclose(arm.effort_limits(), [200, 200])
    assert "joint1" in arm.describe()


def test_free_flyer_root_and_gravity():
    r = ff.Robot.from_urdf(ARM_URDF, root="free_flyer", gravity=[0, 0, -1.62])
    assert (r.nq, r.nv) == (9, 8)
    assert r.root_joint.name == "root_joint" and r.root_joint.is_free_flyer
    assert r.q_names[:7] == [f"root_joint.{s}" for s in ("x", "y", "z", "qx", "qy", "qz", "qw")]
    assert np.allclose(r.gravity, [0, 0, -1.62])
    # default actuation skips the free-flyer
    sysm = ff.ConstrainedSystem(
        r, [ff.FramePlacement("base", name="weld")], [ff.JointCoordinate("joint1"), ff.JointCoordinate("joint2")]
    )
    assert sysm.actuation.names == ["joint1", "joint2"]
    # gravity really changes the dynamics: RNEA at rest = m g (two 1 kg masses) on the base z
    data = r.model.createData()
    tau = pin.rnea(r.model, data, r.neutral(), np.zeros(8), np.zeros(8))
    assert tau[2] == pytest.approx(2 * 1.62)


def test_example_robot_data(ur5, solo12):
    assert (ur5.nq, ur5.nv, ur5.root) == (6, 6, "fixed")
    assert (solo12.nq, solo12.nv, solo12.root) == (19, 18, "free_flyer")
    assert solo12.q_reference[2] > 0.1  # the SRDF standing posture, not the neutral one
    assert "ur5" in ff.example_robot_data_names()


def test_locked_joints_make_a_reduced_model():
    panda = ff.Robot.from_example_robot_data(
        "panda", locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    )
    assert (panda.nq, panda.nv) == (7, 7)
    assert "panda_finger_joint1" not in panda.joint_names
    assert "panda_hand_tcp" in panda.frame_names
    assert set(panda.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}


def test_locked_joint_keeps_kinematics():
    """Locking joint2 of the arm at 0.7 rad: the tip sits where the full model puts it."""
    full = ff.Robot.from_urdf(ARM_URDF)
    red = ff.Robot.from_urdf(ARM_URDF, locked_joints={"joint2": 0.7})
    assert red.joint_names == ["joint1"]
    d_full, d_red = full.model.createData(), red.model.createData()
    pin.framesForwardKinematics(full.model, d_full, np.array([0.3, 0.7]))
    pin.framesForwardKinematics(red.model, d_red, np.array([0.3]))
    p_full = d_full.oMf[full.frame_id("tip")].translation
    p_red = d_red.oMf[red.frame_id("tip")].translation
    assert np.abs(p_full - p_red).max() < 1e-12


def test_missing_file(tmp_path):
    with pytest.raises(ff.RobotLoadError, match="URDF file not found"):
        ff.Robot.from_urdf(tmp_path / "nope.urdf")


def test_malformed_xml_names_the_line(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text('<?xml version="1.0"?>\n<robot name="x">\n  <link name="a">\n</robot>\n')
    with pytest.raises(ff.RobotLoadError, match="malformed XML at line"):
        ff.Robot.from_urdf(bad)


def test_joint_with_unknown_link(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        '<robot name="x"><link name="a"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="ghost"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(ff.RobotLoadError, match="ghost"):
        ff.Robot.from_urdf(bad)


def test_unknown_locked_joint_lists_the_joints():
    with pytest.raises(ff.UnknownNameError, match="unknown joint 'elbow'.*joint1, joint2"):
        ff.Robot.from_urdf(ARM_URDF, locked_joints={"elbow": 0.1})


def test_unknown_example_robot():
    with pytest.raises(ff.UnknownNameError, match="unknown example-robot-data robot 'robby'"):
        ff.Robot.from_example_robot_data("robby")


def test_bad_root_and_gravity():
    with pytest.raises(ff.RobotLoadError, match="root must be"):
        ff.Robot.from_urdf(ARM_URDF, root="floating")
    with pytest.raises(ff.RobotLoadError, match="gravity must be 3 finite numbers"):
        ff.Robot.from_urdf(ARM_URDF, gravity=[0, float("nan"), 1])


def test_visual_model_loads_for_the_arm(arm):
    visual = arm.load_visual_model()
    assert visual.ngeoms >= 5  # base box, two cylinders, two spheres


def test_core_imports_without_the_heavy_parts():
    """import flatforce loads neither meshcat, matplotlib nor pydantic; ff.viz loads on use."""
    import subprocess
    import sys

    code = ("import sys, flatforce as ff; heavy = [m for m in ('meshcat', 'matplotlib', 'pydantic') if m in sys.modules];"
            "print(heavy); ff.viz; print('meshcat' in sys.modules or 'flatforce.view.viz' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]" and out[1] == "True"


@pytest.mark.parametrize("body, message", [
    ('<model name="x"><link name="a"/></model>', "root element is <model>, not <robot>"),
    ('<robot><link name="a"/></robot>', "<robot> at line 1 has no name"),
    ('<robot name="x"></robot>', "URDF has no links"),
    ('<robot name="x"><link name="a"/>\n<link name="a"/></robot>', "link name 'a' appears twice \\(again at line 2\\)"),
    ('<robot name="x"><link name="a"/><link name="b"/>\n<joint name="j" type="hinge"><parent link="a"/>'
     '<child link="b"/></joint></robot>', "joint 'j' \\(line 2\\) has type 'hinge'"),
    ('<robot name="x"><link name="a"/><joint name="j" type="fixed"><parent link="a"/></joint></robot>',
     "joint 'j' \\(line 1\\) has no <child link=...>"),
])  # fmt: skip
def test_urdf_tree_errors_name_the_element(tmp_path, body, message):
    """The URDF check names the element, its line and what is wrong, before Pinocchio reads it."""
    bad = tmp_path / "bad.urdf"
    bad.write_text(body)
    with pytest.raises(ff.RobotLoadError, match=message):
        ff.Robot.from_urdf(bad)


def test_urdf_entities_are_not_expanded(tmp_path):
    """An external entity is not read: configs and robot files are data."""
    secret = tmp_path / "secret.txt"
    secret.write_text("leaked")
    bad = tmp_path / "bad.urdf"
    bad.write_text(f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{secret}">]>\n'
                   '<robot name="&x;"><link name="a"/></robot>')  # fmt: skip
    with pytest.raises(ff.RobotLoadError) as info:
        ff.Robot.from_urdf(bad)
    assert "leaked" not in str(info.value)


@pytest.mark.parametrize("name, kw", [("ur5", {}), ("solo12", {}), ("talos", {}),
                                      ("panda", {"locked_joints": {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}})])  # fmt: skip
def test_visual_model_is_pinocchios_visual_geometry(name, kw):
    """The visual meshes alone (no collision meshes loaded) are the visual model Pinocchio's
    buildModelsFromUrdf gives, reduced the same way: every object's name, mesh, parent joint and
    frame, placement and scale."""
    robot = ff.Robot.from_example_robot_data(name, **kw)
    args = [str(robot.urdf_path), robot.package_dirs]
    if robot.model.joints[1].shortname() == "JointModelFreeFlyer":
        full, _, ref = pin.buildModelsFromUrdf(*args, pin.JointModelFreeFlyer(), root_joint_name=robot.model.names[1])
    else:
        full, _, ref = pin.buildModelsFromUrdf(*args)
    if robot.locked_joints:
        _, ref = pin.buildReducedModel(full, ref, [full.getJointId(n) for n in robot.locked_joints], robot._lock_q)
    got = robot.load_visual_model()
    assert got.ngeoms == ref.ngeoms > 0
    for a, b in zip(got.geometryObjects, ref.geometryObjects):
        assert (a.name, a.meshPath, a.parentJoint, a.parentFrame) == (b.name, b.meshPath, b.parentJoint, b.parentFrame)
        assert np.array_equal(a.placement.homogeneous, b.placement.homogeneous) and np.array_equal(a.meshScale, b.meshScale)
