"""A sliding pad: an operational frame added to the robot (``robot.frames``), a frame_placement
on rows z, rx, ry (its height and two tilts) as a contact that slides with Coulomb friction,
and panda_wipe, which uses both, in MuJoCo (a box on the table's plane).

References: the added frame against the parent frame's placement composed by hand; the
explicit friction MuJoCo gets against the force applied at a frame placed at the centre of
pressure (Pinocchio's own Jacobian of that point); the measured forces against the law's."""

import sys

import numpy as np
import pinocchio as pin
import pytest

import flatforce as ff
from flatforce.app.job import Job
from flatforce.errors import DimensionError, RobotLoadError, UnknownNameError
from flatforce.model.sliding import is_sliding, sliding_contacts
from conftest import ROOT

CONFIGS = ROOT / "configs"
PAD_RPY = [0.1, -0.2, 0.3]


def test_added_frame_rides_on_its_parent(ur5):
    robot = ur5.with_frames({"pad": ("tool0", [0.01, -0.02, 0.03], PAD_RPY)})
    assert robot.nv == ur5.nv and "pad" in robot.frame_names and "pad" not in ur5.frame_names
    local = pin.SE3(pin.rpy.rpyToMatrix(np.array(PAD_RPY)), np.array([0.01, -0.02, 0.03]))
    data = robot.model.createData()
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = rng.uniform(-np.pi, np.pi, 6)
        pin.framesForwardKinematics(robot.model, data, q)
        want = data.oMf[robot.frame_id("tool0")] * local
        got = data.oMf[robot.frame_id("pad")]
        assert np.abs(got.homogeneous - want.homogeneous).max() < 1e-14
    with pytest.raises(RobotLoadError, match="frames.tool0: the robot has a frame of that name already"):
        ur5.with_frames({"tool0": ("wrist_3_link", [0, 0, 0], None)})
    with pytest.raises(UnknownNameError, match="frames.pad.parent"):
        ur5.with_frames({"pad": ("tool9", [0, 0, 0], None)})
    with pytest.raises(RobotLoadError, match=r"frames.pad.position: 3 finite numbers"):
        ur5.with_frames({"pad": ("tool0", [0, 0], None)})


def test_a_config_adds_frames_and_names_a_bad_one(tmp_path):
    job = Job.from_file(CONFIGS / "panda_wipe.yaml", ["simulation.duration=0.01"])
    robot = job.system.robot
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_reference)
    tcp, pad = data.oMf[robot.frame_id("panda_hand_tcp")], data.oMf[robot.frame_id("pad")]
    assert np.abs(pad.translation - tcp.translation).max() < 1e-15
    assert np.abs(pad.rotation[:, 2] + tcp.rotation[:, 2]).max() < 1e-12  # z out of the pad's face: the tool's turned
    with pytest.raises(ff.ConfigError, match="frames.pad.parent"):
        Job.from_file(CONFIGS / "panda_wipe.yaml", ["robot.frames.pad.parent=panda_hand_tc"])


def test_placement_rows_and_the_pad_contact_rules(ur5):
    pad = ff.FramePlacement("tool0", name="pad", position=[0.4, 0.1, 0.3], rows=["ry", "z", "rx"],
                            contact=ff.Contact(friction=0.3, sole=(-0.02, 0.02, -0.03, 0.03))).bind(ur5)
    assert pad.rows == ["pad.z", "pad.rx", "pad.ry"] and pad.is_pad and is_sliding(pad)
    (c,) = sliding_contacts([ff.FramePosition("tool0", axes=[[1, 0, 0]], name="x").bind(ur5), pad])
    assert (c.row, c.sigma, c.mu) == (1, 1.0, 0.3) and np.allclose(c.normal, [0, 0, 1])
    down = ff.FramePlacement("tool0", name="down", rotation=[np.pi, 0, 0], rows=["z", "rx", "ry"],
                             contact=ff.Contact(friction=0.3, sole=(-0.02, 0.02, -0.03, 0.03))).bind(ur5)
    (c,) = sliding_contacts([down])
    assert c.sigma == -1.0 and np.allclose(c.normal, [0, 0, -1])  # a sole's normal is its frame's z axis
    sole = ff.Contact(friction=0.3, sole=(-0.02, 0.02, -0.03, 0.03))
    with pytest.raises(DimensionError, match=r"keeps all six rows \(a sole\) or \[z, rx, ry\].*got rows \['z', 'rx'\]"):
        ff.FramePlacement("tool0", name="p", rows=["z", "rx"], contact=sole).bind(ur5)
    with pytest.raises(DimensionError, match=r"needs its target's z axis along world z.*\[0.0, -1.0, 0.0\]"):
        ff.FramePlacement("tool0", name="p", rotation=[np.pi / 2, 0, 0], rows=["z", "rx", "ry"], contact=sole).bind(ur5)
    with pytest.raises(DimensionError, match="needs its 'sole' rectangle"):
        ff.FramePlacement("tool0", name="p", rows=["z", "rx", "ry"], contact=ff.Contact(friction=0.3)).bind(ur5)
    with pytest.raises(DimensionError, match="rows must be distinct names among"):
        ff.FramePlacement("tool0", name="p", rows=["z", "z"])
    # the six-row sole stays a sole: it sticks, no sliding contact
    assert not is_sliding(ff.FramePlacement("tool0", name="s", contact=sole).bind(ur5))


if sys.version_info >= (3, 11):

    def test_mujoco_pad_friction_acts_at_the_centre_of_pressure():
        """The explicit Coulomb force on the pad, applied at a centre of pressure r off its
        frame: Jᵀ of that point (a frame placed there, Pinocchio's Jacobian, in MuJoCo's
        coordinates by the state map), not the frame's; its slip velocity MuJoCo's at the state."""
        from flatforce.sim.mujoco_run import _SlidingFriction

        job = Job.from_file(CONFIGS / "panda_wipe.yaml")
        plant = job.mujoco_plant()
        (k, it) = next((k, it) for k, it in enumerate(plant.contacts) if it.sliding is not None)
        assert it.kind == "sole" and it.sliding[0] == 0.3
        robot, model = job.system.robot, job.system.robot.model
        rng = np.random.default_rng(3)
        q, v = job.q0, rng.normal(size=robot.nv)
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        R = data.oMf[robot.frame_id("pad")].rotation
        r = R @ np.array([0.012, -0.007, 0.0])  # in the pad's plane
        plant.cop[k] = r
        fn = 7.0
        f_slide = np.zeros(1)
        plant.reset(q, v)  # MuJoCo's kinematics at (q, v)
        qfrc = np.zeros(plant.m.nv)
        _SlidingFriction(plant, [(k, it.sliding)]).apply(np.array([[fn], [fn]]), f_slide, qfrc)
        off = robot.with_frames({"cop": ("pad", R.T @ r, None)})
        d2 = off.model.createData()
        pin.computeJointJacobians(off.model, d2, q)
        pin.updateFramePlacements(off.model, d2)
        J_o = pin.getFrameJacobian(off.model, d2, off.frame_id("pad"), pin.LOCAL_WORLD_ALIGNED)[:3]
        J_c = pin.getFrameJacobian(off.model, d2, off.frame_id("cop"), pin.LOCAL_WORLD_ALIGNED)[:3]
        n = np.array([0.0, 0.0, 1.0])
        vt = J_o @ v - (J_o @ v @ n) * n  # the pad's slip velocity (at its frame)
        ft = -0.3 * fn * vt / np.sqrt(vt @ vt + plant.params.sliding_eps**2)
        want = plant.smap.force_to_mj(q, J_c.T @ ft)
        assert np.abs(qfrc - want).max() < 1e-12 * max(1.0, np.abs(want).max())
        assert np.abs(J_c.T @ ft - J_o.T @ ft).max() > 1e-3  # the lever matters here
        assert abs(f_slide[0] - np.linalg.norm(ft)) < 1e-12

    def test_panda_wipe_slides_in_mujoco_as_planned():
        """The pad on MuJoCo's table (a box on a plane, frictionless, Coulomb from the loop):
        it never lifts off after the start, and its tracked force and moments follow the law's
        (measured: 8.4e-5 N after the 1.5 s transient, |f_t| = μ f_n while it slides)."""
        job = Job.from_file(CONFIGS / "panda_wipe.yaml", ["simulation.duration=2.5", "simulation.engine=mujoco"])
        res = job.simulate()
        assert res.completed, res.message
        late = res.t > 1.5
        assert np.abs(res.lambda_hat[late] - res.lambda_hat_ref[late]).max() < 1e-3
        assert np.abs(res.e[late]).max() < 1e-4
        fn = res.measured["normal_force"][:, 0]
        assert fn[res.t > 0.05].min() > 1.5  # pressed on from 2 N: no lift-off
        ft = res.measured["explicit_friction"]["pad"]
        sl = late & (fn > 0)
        assert np.abs(ft[sl] - 0.3 * fn[sl]).max() < 0.3 * 0.05 * fn[sl].max()  # μ f_n (of the last samples' f_n)


OFF_CENTRE = ['reference.forces["pad.rx"]=0.03', 'reference.forces["pad.ry"]=-0.025']  # N m: the centre of pressure off the pad's centre


def test_the_pads_friction_acts_at_its_centre_of_pressure():
    """J_effᵀλ − Jφᵀλ of the pad sliding along ŝ is Coulomb's −μ f_n ŝ applied at the centre of
    pressure r = n × τ / f_n (τ the tilt rows' torque by their exact contact map, Jlog3
    included), through Pinocchio's Jacobian of a frame placed at r: not at the pad's frame."""
    from flatforce.model.functions import kinematics_pass
    from flatforce.model.sliding import effective_jacobian, frame_motion

    job = Job.from_file(CONFIGS / "panda_wipe.yaml")
    sysm, robot = job.system, job.system.robot
    model, data = robot.model, robot.model.createData()
    q = job.q0
    (c,) = sliding_contacts(sysm.constraints)
    assert c.tilt_rows == (1, 2)
    st = sysm.kinematics(q, np.zeros(robot.nv), data, backend="numpy")
    kinematics_pass(model, data, q, np.zeros(robot.nv))
    s = np.array([0.6, -0.8, 0.0])
    lam = np.array([8.0, 0.05, -0.03])  # N, N m, N m
    Jeff = effective_jacobian([c], st.J_phi, [frame_motion(model, data, c.frame_id)], [s])
    pad = sysm.constraints[0]
    Fw, Fc, Tc, _ = pad.contact_map(q, model, data)
    R = data.oMf[robot.frame_id("pad")].rotation
    tau_w, fn = R @ (Tc @ lam), float((R @ (Fc @ lam))[2])
    r = np.cross(R[:, 2], tau_w) / fn
    assert 1e-3 < np.linalg.norm(r) < 0.03  # inside the pad, off its centre
    off = robot.with_frames({"cop": ("pad", R.T @ r, None)})
    d2 = off.model.createData()
    pin.computeJointJacobians(off.model, d2, q)
    pin.updateFramePlacements(off.model, d2)
    J_cop = pin.getFrameJacobian(off.model, d2, off.frame_id("cop"), pin.LOCAL_WORLD_ALIGNED)[:3]
    want = J_cop.T @ (-0.3 * fn * s)
    got = (Jeff - st.J_phi).T @ lam
    assert np.abs(got - want).max() < 1e-9 * np.abs(want).max()
    J_o = pin.getFrameJacobian(off.model, d2, off.frame_id("pad"), pin.LOCAL_WORLD_ALIGNED)[:3]
    assert np.abs(J_o.T @ (-0.3 * fn * s) - want).max() > 1e-3  # (at the frame it would differ)


def test_compiled_pad_law_equals_its_numpy_oracle():
    job = Job.from_file(CONFIGS / "panda_wipe.yaml", OFF_CENTRE)
    sysm, ref, g = job.system, job.reference, job.controller.gains
    a = ff.FlatController(sysm, ref, g, split=job.controller.split)
    b = ff.FlatController(sysm, ref, g, split=job.controller.split, backend="numpy")
    rng = np.random.default_rng(4)
    for k in range(4):
        q = sysm.robot.integrate(job.q0, rng.normal(scale=0.05, size=7))
        v = rng.normal(scale=0.3, size=7) if k else np.zeros(7)
        x, y = a(0.7, q, v), b(0.7, q, v)
        assert np.abs(x.tau - y.tau).max() <= 1e-10 * max(1.0, np.abs(y.tau).max())
        assert np.abs(x.lambda_expected - y.lambda_expected).max() <= 1e-10 * max(1.0, np.abs(y.lambda_expected).max())


def test_an_off_centre_pad_follows_the_closed_form_in_a_plant_that_decides_its_modes():
    """panda_wipe with its centre of pressure off the pad's centre (tilt moments 0.03 and
    −0.025 N m): the NumPy law and the own plant, which forms J_eff itself (its tilt rows too),
    follow ë + 2ω ė + ω² e = 0 and track the moments (the compiled, fused path is test_cases')."""
    job = Job.from_file(CONFIGS / "panda_wipe.yaml", OFF_CENTRE)
    ctrl = ff.FlatController(job.system, job.reference, job.controller.gains, split=job.controller.split, backend="numpy")
    res = ff.simulate(job.system, ctrl, job.q0, job.v0, duration=0.4, dt=1e-3)
    assert res.completed, res.message
    w = 8.0
    for i in range(res.e.shape[1]):
        e0, ed0, t = res.e[0, i], res.e_dot[0, i], res.t - res.t[0]
        assert np.abs(res.e[:, i] - (e0 + (ed0 + w * e0) * t) * np.exp(-w * t)).max() < 1e-9
    assert np.abs(res.lambda_hat - res.lambda_hat_ref).max() < 1e-8
    assert abs(res.lambda_hat[-1, 1] - 0.03) < 1e-8


if sys.version_info >= (3, 11):

    def test_the_export_says_its_sliding_pad_is_frictionless(tmp_path, capsys):
        """export-mujoco writes the pad as a box and a plane; under ``explicit`` sliding friction
        their pair is frictionless (flatforce's loop applies Coulomb's force), which the command and
        the file say (a valid XML comment); under ``native`` the pair carries μ."""
        import xml.etree.ElementTree as ET

        import mujoco

        from flatforce.app.cli import main

        out = tmp_path / "pad.xml"
        assert main(["export-mujoco", str(CONFIGS / "panda_wipe.yaml"), "-o", str(out)]) == 0
        assert "sliding contacts ['pad'] are frictionless pairs here" in capsys.readouterr().out
        text = out.read_text()
        ET.fromstring(text)  # well-formed: no "--" inside the comment
        assert "<!-- flatforce: sliding contacts ['pad'] are frictionless" in text
        m = mujoco.MjModel.from_xml_path(str(out))
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ff_pad_robot")
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and np.allclose(m.geom_size[g], [0.03, 0.03, 0.005])
        assert m.npair == 1 and m.pair_dim[0] == 1
        native = tmp_path / "native.xml"
        assert main(["export-mujoco", str(CONFIGS / "panda_wipe.yaml"), "-o", str(native),
                     "--set", "simulation.mujoco.sliding_friction=native"]) == 0
        assert "frictionless pairs" not in capsys.readouterr().out
        m = mujoco.MjModel.from_xml_path(str(native))
        assert m.pair_dim[0] == 3 and m.pair_friction[0, 0] == 0.3
