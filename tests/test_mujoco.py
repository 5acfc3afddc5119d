"""MuJoCo as the plant (flatforce.sim.mujoco_model, mujoco_plant): the built model against
Pinocchio and against MuJoCo's own URDF import; the shipped configs in MuJoCo against their
references and the rigid prediction; what only a real contact shows (a pulling foot lifts off)."""

import json
import re
import sys

import numpy as np
import pinocchio as pin
import pytest
import yaml

import flatforce as ff
from flatforce.app.cli import main
from flatforce.app.config import load_config
from flatforce.app.job import Job, mujoco_plant_of
from conftest import ROOT

if sys.version_info < (3, 11):  # mujoco 4 needs Python >= 3.11; there, a missing mujoco fails
    pytest.skip("mujoco 4 needs Python >= 3.11", allow_module_level=True)
import mujoco  # noqa: E402

from flatforce.sim.mujoco_export import exact_xml  # noqa: E402
from flatforce.sim.mujoco_model import StateMap, build_spec, compile_model, pin_dynamics_of_mujoco  # noqa: E402
from flatforce.sim.mujoco_plant import MujocoPlant  # noqa: E402

CONFIGS = ROOT / "configs"
UR5_TOUCH = CONFIGS / "ur5_touch_slide_lift.yaml"
ROBOTS = {"arm": lambda: ff.Robot.from_urdf(ROOT / "robots" / "two_link_arm.urdf"),
          "five_bar": lambda: ff.Robot.from_urdf(ROOT / "robots" / "five_bar.urdf"),
          "ur5": lambda: ff.Robot.from_example_robot_data("ur5"),
          "panda": lambda: ff.Robot.from_example_robot_data("panda"),
          "solo12": lambda: ff.Robot.from_example_robot_data("solo12"),
          "talos": lambda: ff.Robot.from_example_robot_data("talos")}  # fmt: skip


def states(robot, k=4, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(k):
        yield pin.integrate(robot.model, pin.neutral(robot.model), rng.normal(size=robot.nv)), rng.normal(size=robot.nv)


def pin_dynamics(robot, q, v):
    model, data = robot.model, robot.model.createData()
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T, pin.nonLinearEffects(model, data, q, v), pin.computeGeneralizedGravity(model, data, q)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_built_model_equals_pinocchio(name):
    """M, nonlinear effects and gravity to 1e-12 relative, every frame's site pose to 1e-12,
    the state map's round trip and its power (qvel · qfrc = v · τ) at random states."""
    robot = ROBOTS[name]()
    m = compile_model(build_spec(robot))
    d = mujoco.MjData(m)
    smap = StateMap(robot, m)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(3)
    for q, v in states(robot):
        M, nle, g = pin_dynamics_of_mujoco(m, d, smap, q, v)
        Mp, nlep, gp = pin_dynamics(robot, q, v)
        assert np.abs(M - Mp).max() <= 1e-12 * np.abs(Mp).max()
        assert np.abs(nle - nlep).max() <= 1e-12 * max(1.0, np.abs(nlep).max())
        assert np.abs(g - gp).max() <= 1e-12 * max(1.0, np.abs(gp).max())
        qpos, qvel = smap.to_mj(q, v)
        q2, v2 = smap.to_pin(qpos, qvel)
        assert np.abs(pin.difference(model, q, q2)).max() < 1e-14 and np.abs(v2 - v).max() < 1e-13
        tau = rng.normal(size=robot.nv)
        qfrc = smap.force_to_mj(q, tau)
        assert abs(qvel @ qfrc - v @ tau) < 1e-12 * max(1.0, abs(v @ tau))
        assert np.abs(smap.force_to_pin(q, qfrc) - tau).max() < 1e-12
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(m, d)
        pin.framesForwardKinematics(model, data, q)
        for f in model.frames:
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f.name)
            if f.name == "universe" or sid < 0:
                continue
            X = data.oMf[model.getFrameId(f.name)]
            assert np.abs(d.site_xpos[sid] - X.translation).max() < 1e-12, f.name
            R_mj = d.site_xmat[sid].reshape(3, 3)
            R_local = f.placement.rotation
            snapped = 0.0 < np.abs(R_local - np.eye(3)).max() < 1e-10  # see below
            if snapped:  # MuJoCo's compiler takes a site frame this close to its body's as the same
                assert np.abs(R_mj - X.rotation @ R_local.T).max() < 1e-12, f.name
            else:
                assert np.abs(R_mj - X.rotation).max() < 1e-12, f.name


@pytest.mark.parametrize("name", ["ur5", "panda", "solo12"])
def test_mujocos_own_urdf_import_agrees_with_the_built_model(name):
    """A second parser: MuJoCo's URDF import (geometry stripped, inertias never from geoms; a free
    joint added for a floating base) gives the same M, nonlinear effects and gravity."""
    robot = ROBOTS[name]()
    txt = re.sub(r"<(visual|collision)\b.*?</\1>", "", robot.urdf_path.read_text(), flags=re.S)
    txt = txt.replace("</robot>", '<mujoco><compiler inertiafromgeom="false" angle="radian"/></mujoco></robot>')
    spec = mujoco.MjSpec.from_string(txt)
    if robot.root == "free_flyer":
        spec.worldbody.first_body().add_freejoint(name="root_joint")
    m_u = spec.compile()
    m_b = compile_model(build_spec(robot))
    s_u, s_b = StateMap(robot, m_u), StateMap(robot, m_b)
    d_u, d_b = mujoco.MjData(m_u), mujoco.MjData(m_b)
    for q, v in states(robot, 3, seed=5):
        a, b = pin_dynamics_of_mujoco(m_u, d_u, s_u, q, v), pin_dynamics_of_mujoco(m_b, d_b, s_b, q, v)
        for x, y in zip(a, b):
            assert np.abs(x - y).max() <= 1e-12 * max(1.0, np.abs(y).max())


def test_ur5_table_in_mujoco_tracks_the_force_within_the_contact_bound():
    """The normal force tracks its reference after the transient within 1e-3 N: measured 1.3e-4 N
    at the default time constant tc = 2 ms (solref), 1.5e-4 at 4 ms, 2.4e-4 at 8 ms, 6.4e-4 at
    16 ms, 1.7e-3 at 32 ms — the bound holds for a contact up to 8 times softer (stiffness ∝ 1/tc²)
    than the default.  The table row stays within the measured penetration, which follows the
    stiffness: r ∝ tc² (1.2e-6 m at 2 ms, 5.0e-6, 2.0e-5, 7.9e-5, 2.9e-4 m)."""
    job = Job.from_file(CONFIGS / "ur5_table.yaml", ["simulation.duration=3.0", "simulation.engine=mujoco"])
    res = job.simulate()  # the rigid prediction is the law's own λ_expected, recorded beside the measured λ
    assert res.completed and res.measured["contacts"] == ["table"]
    s = res.summary(transient=1.5)["mujoco"]
    after = res.t >= 1.5
    assert np.abs(res.lambda_hat - res.lambda_hat_ref)[after].max() < 1e-3
    assert s["force_error"]["after_transient"] < 1e-3 and s["liftoff"]["table"] == []
    pen = res.measured["penetration"][after, 0]
    assert 0 < pen.max() < 5e-6 and np.abs(res.phi[after, 0]).max() <= pen.max() * (1 + 1e-6) + 1e-12
    assert np.abs(res.e[after]).max() < 1e-4  # the motion is unchanged to within the 1 ms hold's error


def test_solo12_stands_in_mujoco_without_lifting_or_slipping():
    """The four feet's forces (tracked and following rows) against the rigid prediction after
    0.5 s within 5e-3 N: measured 9.8e-4 N at the default time constant (2 ms), 5.8e-4 at 4 ms,
    9.0e-4 at 8 ms, 3.2e-3 at 16 ms (stiffness ∝ 1/tc²): the bound holds up to a contact 8 times
    softer.  No foot lifts off; the slip is the feet settling into their soft contacts."""
    job = Job.from_file(CONFIGS / "solo12_stand.yaml", ["simulation.duration=1.0", "simulation.engine=mujoco"])
    res = job.simulate()
    assert res.completed
    s = res.summary(transient=0.5)["mujoco"]
    assert all(v == [] for v in s["liftoff"].values()), s["liftoff"]
    assert max(s["slip"].values()) < 5e-4  # measured 7.4e-5 m over the 1 s
    assert s["force_error"]["after_transient"] < 5e-3
    assert np.abs(res.lambda_hat - res.lambda_hat_ref)[res.t >= 0.5].max() < 5e-3


def test_a_pulling_foot_lifts_off_in_mujoco(tmp_path):
    """HR_FOOT.z at -3 N: the own plant (contact checks off) tracks the pull; MuJoCo's ground
    cannot pull, the foot lifts off, and the summary says when."""
    sets = ['reference.forces["HR_FOOT.z"]=-3.0', "simulation.duration=0.6", "simulation.stop_on_contact_violation=false"]
    own = Job.from_file(CONFIGS / "solo12_stand.yaml", sets).simulate()
    assert np.abs(own.lambda_hat[:, -1] + 3.0).max() < 1e-6
    code = main(["run", str(CONFIGS / "solo12_stand.yaml"), "--engine", "mujoco", "-o", str(tmp_path), "-q", "--no-plot",
                 *[x for s in sets for x in ("--set", s)]])  # fmt: skip
    summary = json.loads((tmp_path / "solo12_stand.json").read_text())["summary"]
    s = summary["mujoco"]
    off = s["liftoff"]["HR_FOOT"]
    assert off and off[0][0] <= 0.01  # HR lifts at once (and its diagonal FL never loads)
    assert s["max_penetration"]["HR_FOOT"] == 0.0 and s["liftoff"]["FL_FOOT"][0][0] <= 0.01
    # the law, blind to it, keeps pulling: the robot tips over, its base leaves the reference (the run
    # stops diverged, 30 m off at 68 ms, the sample before MuJoCo's state blows up); it says so (exit 1)
    # and keeps what it recorded
    assert code == 1 and summary["stop_reason"] == "diverged" and "|e[base." in summary["message"], summary["message"]
    code = main(["run", str(CONFIGS / "solo12_stand.yaml"), "--engine", "mujoco", "-o", str(tmp_path), "-q", "--no-plot",
                 *[x for s in sets + ["simulation.max_error=null"] for x in ("--set", s)]])  # fmt: skip
    summary = json.loads((tmp_path / "solo12_stand.json").read_text())["summary"]
    assert code == 1 and summary["stop_reason"] == "nan" and "MuJoCo: the simulation is unstable" in summary["message"]


def test_ur5_touch_slide_lift_in_mujoco(tmp_path, capsys):
    """The tool lands, presses, slides and lifts as planned: no normal force before the touchdown
    and after the lift-off, the force tracked in between (and the command line reports it)."""
    assert main(["run", str(UR5_TOUCH), "--engine", "mujoco", "-o", str(tmp_path), "-q", "--no-plot"]) == 0
    out = capsys.readouterr().out
    assert "in MuJoCo" in out and "contact table" in out and "slides with Coulomb friction mu 0.3 (explicit)" in out
    job = Job.from_file(UR5_TOUCH, ["simulation.engine=mujoco"])
    res = job.simulate()
    assert res.completed and (np.unique(res.phase) == [0, 1, 2]).all()
    fn = res.measured["normal_force"][:, 0]
    assert (fn[res.t < 1.5] == 0).all() and (fn[res.t > 6.1] == 0).all()
    press = (res.t > 2.5) & (res.t < 5.0)  # 11.9 N and more
    assert np.abs(res.lam[press, 0] - res.lambda_hat_ref[press, 0]).max() < 1e-3
    assert fn[press].min() > 11.0 and abs(fn[np.searchsorted(res.t, 3.0)] - 15.0) < 1e-2


@pytest.mark.parametrize("key, value, said", [
    ("solimp", "[1.5, 0.95, 0.001, 0.5, 2]", "d0 1.5 outside [0, 1)"),
    ("frictionloss_solimp", "[0.9, 0.95, 0.001, 1.5, 0.5]", "midpoint 1.5 outside [0, 1], power 0.5 outside [1, inf)"),
    ("solref", "[-0.01, 1]", "both > 0, or MuJoCo's direct (-stiffness, -damping), both <= 0"),
    ("solreffriction", "[0, 1]", "both > 0, or MuJoCo's direct")])  # fmt: skip
def test_solver_parameters_mujoco_would_change_silently_are_refused(key, value, said):
    """MuJoCo clamps an impedance to [0.0001, 0.9999] and reads solref's format from its signs,
    without a word: such a value is refused, naming the key and the number; the direct format
    (both negative) and a stiffer impedance are taken as given."""
    with pytest.raises(ff.ConfigError, match=re.escape(f"simulation.mujoco.{key}") + r".*" + re.escape(said)):
        load_config(CONFIGS / "ur5_table.yaml", overrides=[f"simulation.mujoco.{key}={value}"])
    ok = load_config(CONFIGS / "ur5_table.yaml", overrides=["simulation.mujoco.solref=[-250000, -1000]",
                                                           "simulation.mujoco.solimp=[0.99, 0.999, 0.001, 0.5, 2]"])  # fmt: skip
    assert ok.spec.simulation.mujoco.params()["solref"] == (-250000.0, -1000.0)


def test_the_mujoco_plant_reset_names_a_wrong_state():
    """MujocoPlant.reset(q, v) with a short q raised the state map's IndexError; it names the
    size now (a DimensionError), as the own plant does."""
    for config, nq, nv in (("ur5_table", 6, 6), ("arm_touch_press_lift", 2, 2)):  # (a task's plant too)
        plant = Job.from_file(CONFIGS / f"{config}.yaml").mujoco_plant()
        with pytest.raises(ff.DimensionError, match=rf"q must be {nq} finite numbers, got shape \(1,\)"):
            plant.reset(np.zeros(1), np.zeros(nv))
        with pytest.raises(ff.DimensionError, match=rf"v must be {nv} finite numbers, got shape \(1,\)"):
            plant.reset(np.zeros(nq), np.zeros(1))


def test_export_mujoco_and_bad_requests(tmp_path, capsys):
    out = tmp_path / "solo.xml"
    assert main(["export-mujoco", str(CONFIGS / "solo12_stand.yaml"), "-o", str(out)]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.npair == 4 and m.nq == 19
    built = Job.from_file(CONFIGS / "solo12_stand.yaml", ["simulation.mujoco.collisions=true"]).mujoco_plant().m
    assert np.array_equal(m.body_mass, built.body_mass) and np.array_equal(m.jnt_range, built.jnt_range)  # full precision
    assert main(["export-mujoco", str(CONFIGS / "ur5_table.yaml"), "-o", str(tmp_path / "ur5.xml")]) == 0
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "ur5.xml"))  # its 8 collision meshes, the tool's sphere, the table
    assert (m.ngeom, m.nmesh, m.npair) == (10, 7, 1) and (m.geom_contype == 0).all()
    cfg = yaml.safe_load((CONFIGS / "panda_wipe.yaml").read_text())  # the pad without its contact: two equalities
    cfg["constraints"] = [{"name": "table", "type": "frame_position", "frame": "pad", "axes": [[0, 0, 1]], "target": 0.45},
                          {"name": "flat", "type": "frame_orientation", "frame": "pad", "axes": [[1, 0, 0], [0, 1, 0]]}]
    cfg["controlled_forces"] = ["table", "flat.rx", "flat.ry"]
    cfg["reference"]["forces"] = {"table": 5.0, "flat.rx": 0.0, "flat.ry": 0.0}
    (tmp_path / "flat.yaml").write_text(yaml.safe_dump(cfg))
    assert main(["run", str(tmp_path / "flat.yaml"), "--engine", "mujoco", "-o", str(tmp_path), "-q"]) == 2
    assert "simulation.engine: mujoco: flat: a FrameOrientation constraint without contact has no MuJoCo equality" in capsys.readouterr().err
    with pytest.raises(ff.FlatforceError, match="no MuJoCo equality here"):
        robot = ROBOTS["arm"]()
        sysm = ff.ConstrainedSystem(robot, [ff.JointCoordinate("joint1", name="j1")], [ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")])
        MujocoPlant(sysm)


def test_force_feedback_closes_on_mujocos_measured_force():
    """The paper's arm 10 % heavier in MuJoCo: the open-loop force error, and the outer loop
    closing it on the measured force (the same figures as on the own plant: 1.33 N and 0.011 N)."""
    errs = []
    for extra in ([], ["force_feedback.ki=50"]):
        res = Job.from_file(CONFIGS / "paper_full.yaml", ["plant.mass_scale=1.1", "simulation.engine=mujoco",
                                                          "simulation.duration=6.0", *extra]).simulate()  # fmt: skip
        assert res.completed
        errs.append(np.abs(res.lambda_hat - res.lambda_hat_ref)[res.t >= 2.0].max())
    assert errs[0] > 1.0 and errs[1] < 0.05 and errs[1] * 50 < errs[0], errs


def test_a_task_switches_its_equalities(tmp_path):
    """The arm's task with the line bilateral (no contact): a connect to a slider, active only
    while pressing: no force on the line before and after, the tracked force in between."""
    text = (CONFIGS / "arm_touch_press_lift.yaml").read_text().replace(", contact: {normal: [0, 0, 1]}", "")
    cfg = tmp_path / "bilateral.yaml"
    cfg.write_text(text.replace("../robots", str(ROOT / "robots")))
    job = Job.from_file(cfg, ["simulation.engine=mujoco"])
    plant = job.mujoco_plant()
    assert [it.kind for it in plant.items] == ["equality"] and plant.m.neq == 1
    res = job.simulate()
    assert res.completed
    free = (res.phase != 1)
    assert (res.lam[free, 0] == 0).all()
    press = (res.t > 2.5) & (res.t < 5.5)
    assert np.abs(res.lam[press, 0] - res.lambda_hat_ref[press, 0]).max() < 1e-2
    assert np.abs(res.phi[press, 0]).max() < 1e-5


def test_without_mujoco_the_engine_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    assert main(["run", str(CONFIGS / "ur5_table.yaml"), "--engine", "mujoco", "-o", str(tmp_path), "-q"]) == 2
    assert 'needs mujoco-core 4.0 (Python >= 3.11): pip install -e ".[mujoco]"' in capsys.readouterr().err


def test_a_sweep_in_mujoco(tmp_path):
    res = ff.sweep(CONFIGS / "ur5_table.yaml", grid={"simulation.mujoco.solref": [[0.002, 1.0], [0.016, 1.0]]}, workers=1,
                   out=tmp_path / "sw", overrides=["simulation.engine=mujoco", "simulation.duration=2.0"])  # fmt: skip
    assert len(res.rows) == 2 and all(r["stop_reason"] == "completed" for r in res.rows)


def test_the_plants_running_effects_wrap_mujoco():
    """Saturation, joint friction, noise and delay stay flatforce's (the clamp explicit), around
    MuJoCo: the applied effort is clipped at the limit, and the same effects on both plants give
    the same clipped samples at the start."""
    sets = ["simulation.duration=1.0", "plant.saturation={joint1: 5.0}", "plant.friction={all: {viscous: 0.05}}",
            "plant.delay=1"]  # fmt: skip
    mj = Job.from_file(CONFIGS / "paper_full.yaml", sets + ["simulation.engine=mujoco"]).simulate()
    own = Job.from_file(CONFIGS / "paper_full.yaml", sets + ["simulation.control_period=0.001"]).simulate()
    assert mj.completed and own.completed and mj.tau_applied is not None
    assert np.abs(mj.tau_applied[:, 0]).max() <= 5.0 + 1e-12 and (np.abs(mj.tau_bar[:, 0]) > 5.0).any()
    assert np.array_equal(mj.tau_applied[1], np.clip(mj.tau_bar[0], [-5, -np.inf], [5, np.inf]))  # P = I; one sample late
    assert np.abs(mj.tau_applied[:2] - own.tau_applied[:2]).max() < 1e-9


def test_a_touchdown_event_in_mujoco():
    """The arm's approach as a touchdown event, the real line 1 mm lower: MuJoCo's contact comes
    20 ms after the plan, and the law's phase follows it (to the 1 ms step), as the record says."""
    sets = ["phases[0].until={contact: line, after: 1.5, timeout: 2.5}", "phases[1].impact=plastic",
            "reference.outputs.line={type: polynomial, coefficients: [-0.1, 0.05]}", "simulation.duration=2.5",
            "simulation.engine=mujoco", "plant.constraint_offsets={line: 0.001}"]  # fmt: skip
    res = Job.from_file(CONFIGS / "arm_touch_press_lift.yaml", sets).simulate()
    assert res.completed
    sw = res.switches[0]
    assert sw["t_planned"] == pytest.approx(2.0, abs=1e-12) and abs(sw["t"] - 2.02) <= 1e-3 + 1e-12
    assert (res.measured["normal_force"][res.t < sw["t"], 0] == 0).all() and res.measured["normal_force"][:, 0].max() > 0


ALL_CONFIGS = sorted(CONFIGS.glob("*.yaml"))
NO_MUJOCO = {"paper_ring"}  # an expression constraint has no MuJoCo equality (paper_ring_atlas: a frame_sphere does)


@pytest.mark.parametrize("name, sets", [("paper_full", []), ("paper_full", ["plant.mass_scale=1.1", "plant.com_offset={joint2: [0.01, 0, 0]}"]),
                                        ("talos_weight_shift", []), ("ur5_touch_slide_lift", []), ("paper_ring_atlas", [])])  # fmt: skip
def test_the_model_alone_builds_the_jobs_mujoco_plant(name, sets):
    """mujoco_plant_of (export-mujoco: no start, no plan) writes the MJCF of the plant the whole
    Job builds, character for character: an unphased config, one with model errors, phased ones
    (soles; a sliding tool), an atlas (planned first).  (Measured too on solo12_crawl: the same file,
    0.34 s against 3.85 s.)"""
    sets = sets + ["simulation.mujoco.collisions=true"]
    a = mujoco_plant_of(load_config(CONFIGS / f"{name}.yaml", overrides=sets))
    b = Job.from_file(CONFIGS / f"{name}.yaml", sets).mujoco_plant()
    assert exact_xml(a.spec, a.m) == exact_xml(b.spec, b.m)


@pytest.mark.parametrize("path", ALL_CONFIGS, ids=[p.stem for p in ALL_CONFIGS])
def test_export_reloads_to_the_model_it_built(path, tmp_path):
    """export-mujoco writes every number at full precision: the reloaded file is the in-memory
    model. Masses, principal inertias and their frames, body and site poses, joint ranges, the
    mass matrix M and the bias forces at random states to 1e-12 relative (MuJoCo's own writer,
    6 digits: 1.8e-6 on solo12's M, 5.7e-7 on Talos's masses)."""
    if path.stem in NO_MUJOCO:
        with pytest.raises(ff.ConfigError, match="has no MuJoCo equality"):
            mujoco_plant_of(load_config(path, overrides=["simulation.mujoco.collisions=true"]))
        return
    plant = mujoco_plant_of(load_config(path, overrides=["simulation.mujoco.collisions=true"]))  # what export-mujoco writes
    m, r = plant.m, mujoco.MjModel.from_xml_string(exact_xml(plant.spec, plant.m))
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "site_pos", "site_quat",
                  "jnt_range", "dof_armature", "dof_damping", "dof_frictionloss", "geom_size", "geom_pos", "eq_data"):  # fmt: skip
        a, b = getattr(m, field), getattr(r, field)
        assert a.shape == b.shape and np.abs(a - b).max(initial=0.0) <= 1e-12 * max(1.0, np.abs(a).max(initial=0.0)), field
    rng = np.random.default_rng(0)
    da, db = mujoco.MjData(m), mujoco.MjData(r)
    for _ in range(3):
        q = m.qpos0 + rng.normal(scale=0.2, size=m.nq)
        for j in np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_FREE):  # a free joint's quaternion stays a unit one
            a = m.jnt_qposadr[j] + 3
            q[a : a + 4] /= np.linalg.norm(q[a : a + 4])
        v = rng.normal(size=m.nv)
        Ma, Mb = np.zeros((m.nv, m.nv)), np.zeros((m.nv, m.nv))
        for mm, d, M in ((m, da, Ma), (r, db, Mb)):
            d.qpos[:], d.qvel[:] = q, v
            mujoco.mj_forward(mm, d)
            mujoco.mj_fullM(mm, d, M)
        assert np.abs(Ma - Mb).max() <= 1e-12 * np.abs(Ma).max()
        assert np.abs(da.qfrc_bias - db.qfrc_bias).max() <= 1e-12 * max(1.0, np.abs(da.qfrc_bias).max())


@pytest.mark.parametrize("name, first, whole", [("paper_full", 1e-3, 1e-3), ("five_bar", 1e-6, 1e-5), ("crank_3r", 1e-9, 1e-6),
                                                ("solo12_stand", 1e-4, 2e-3), ("talos_stand", 1e-3, 3e-2),
                                                ("ur5_table", 5e-4, 5e-5), ("panda_wipe", 5e-4, 5e-4),
                                                ("paper_full_friction", 1e-4, 1e-3), ("xarm7_table", 1e-2, 1.5e-2)])  # fmt: skip
def test_a_settled_start_loads_the_constraints_from_the_first_sample(name, first, whole):
    """simulation.mujoco.settled_start: each constraint preloaded so that MuJoCo's soft rows carry
    the rigid law's λ at its acceleration at t = 0 (a_ref = R λ + J q̈*): an equality's anchor (or a
    ball's tendon length), a point's pair margin, a sole's margin and its box's tilt (each corner
    its share of the sole's moments), the friction rows' creep velocity and a point's or an
    equality's velocity for the rigid λ̇ less the semi-implicit step's half-step lead (J v = −R λ̇ /
    (K I) − ½ h J q̈*: MuJoCo's discrete tracking solution) in the start state (the outputs'
    velocities held): paper_full's run peaks at 6.8e-4 N against 1.3e-3 N without the rate; over
    0.3 s five_bar peaks at 4.8e-6 N against 2.0e-4 N without the half step (whose start velocity
    a least-squares shooting fit of the first 30 ms puts within 10 % of −½ h J q̈*), solo12 at
    9.6e-4 N. The first sample's |λ − λ_expected| (measured: 5.5e-4, 1.2e-7,
    2.1e-11, 2.3e-5, 5.0e-4 N) against 0.50, 8.3e-3, 0.28, 6.1 and 240 N unsettled (talos on its
    config's stiff soles; under MuJoCo's default impedance 1.2e-3 against 256 N; solo12 1.1e-2
    N and talos 14.7 N before the tilt, the creep and J q̈*).  A sliding contact (ur5_table's tool,
    panda_wipe's pad) is settled under the law's effort plus its explicit friction, whose first
    normal force is the settled one, with a history already changing at the rigid rate (the
    friction's extrapolated f_n follows from the first step: ur5_table's 0.3 s peak 4.2e-4 N at
    1 ms without it) (measured 8.1e-6 and 4.9e-6 N at the first sample, 1.8e-5 and 4.6e-5 N over
    the 0.3 s, against 0.066 and 2.0 N unsettled). A sliding contact at rest (paper_full_friction's
    tip, v: zero) slides at its first sample along the law's ŝ, its tangential acceleration's, not
    along ŝ_ε of the creep velocity (about 0: no friction where the law has μ f_n): its first
    sample 3.7e-5 N (0.26 N before, 0.071 N unsettled), 4.8e-4 N over the 0.3 s.  A sole's
    corners start on the rate of its split (talos_stand's 0.3 s peak 0.13 N, 0.22 N without,
    under the default impedance; 1.5e-2 N on its stiff soles);
    a damped robot's offsets carry the explicit acceleration MuJoCo's solve sees, a = ā + h M⁻¹ D ā
    (xarm7_table's first sample 8.4e-3 N, 2.1e-2 N with ā; 1.7e-6 N without the Coulomb friction
    of its two joints at rest, whose frictionloss rows have no velocity free to settle them).  The
    velocity the passes leave free (the contacts' tangential motion, outputs and normal rows
    held) is fitted to MuJoCo's forces by Newton: talos' first sample 1.2e-3 N (9.8e-3 N
    without; default impedance), solo12's 2.3e-5 N (6.2e-5 N)."""
    sets = ["simulation.engine=mujoco", "simulation.duration=0.3"]
    err = {}
    job = Job.from_file(CONFIGS / f"{name}.yaml")
    for settled in (False, True):
        res = Job.from_file(CONFIGS / f"{name}.yaml", sets + [f"simulation.mujoco.settled_start={str(settled).lower()}"]).simulate()
        assert res.completed
        d = np.abs(res.lam - res.lambda_expected)
        err[settled] = (np.nanmax(d[0]), np.nanmax(d))
    assert err[True][0] < first and err[True][1] < whole and err[True][0] * 20 < err[False][0], err
    dv = res.v[0] - job.v0  # the creep and the rate: small, and none of it in the outputs' velocities
    st = (job.task.phases[0].system if job.task is not None else job.system).kinematics(job.q0)
    # (solo12's half-step lead, 1.3e-4 m/s at its HR foot's normal, takes 1.04e-3 rad/s of its joints)
    assert np.abs(dv).max() < 2e-3 and np.abs(st.J_psi @ dv).max() < 1e-12, dv


def test_a_wrench_a_contact_cannot_carry_is_said_in_mujoco():
    """talos_stand 1 cm off its base reference: the law's first wrench puts the left sole's centre
    of pressure 1.65 cm outside the sole. The own plant, whose sole holds any wrench, stops there
    (contact_violation); in MuJoCo the sole tips and the run goes on, and its warnings say what
    the law asked from the same time, with the worst margin of the run (−0.01673 m on the config's
    stiff soles, whose tipping the law's next wrenches push further; under MuJoCo's default
    impedance it was the first, −0.01648 m); the shipped 5 mm start says nothing. A pulled
    foot (solo12's HR at -3 N) is said as a pull its contact lifts off under, and a task's press
    turned into a pull in its phase from the time the own plant stops."""
    sets = ["simulation.duration=0.05", "simulation.initial.offset={base.y: 0.01}"]
    own = Job.from_file(CONFIGS / "talos_stand.yaml", sets).simulate()
    assert own.stop_reason == "contact_violation" and "left_sole: centre-of-pressure margin -0.01648 m < 0 (sole)" in own.message
    mj = Job.from_file(CONFIGS / "talos_stand.yaml", sets + ["simulation.engine=mujoco"]).simulate()
    said = [w for w in mj.warnings if w.startswith("the law's forces")]
    assert mj.completed and said == ["the law's forces: left_sole: centre-of-pressure margin -0.01673 m < 0 from t = 0 s (sole): "
                                     "MuJoCo's contact cannot carry them (it tips where the rigid law holds it)"], mj.warnings
    near = Job.from_file(CONFIGS / "talos_stand.yaml", ["simulation.duration=0.05", "simulation.engine=mujoco"]).simulate()
    assert not [w for w in near.warnings if w.startswith("the law's forces")], near.warnings
    pull = Job.from_file(CONFIGS / "solo12_stand.yaml", ['reference.forces["HR_FOOT.z"]=-3.0', "simulation.engine=mujoco",
                                                        "simulation.duration=0.05"]).simulate()  # fmt: skip
    assert any(w.startswith("the law's forces: HR_FOOT: normal force -3 N < 0 from t = 0 s (unilateral)") and "lifts off" in w
               for w in pull.warnings), pull.warnings
    # a task's phase by phase: the arm's press turned into a pull (+5 N from 2 s), said from the time the own plant stops
    sets = ["reference.forces.line.terms[0].end=5.0", "reference.forces.line.terms[1].end=-5.0", "switching.continuity=warn",
            "simulation.duration=2.5"]  # fmt: skip
    own = Job.from_file(CONFIGS / "arm_touch_press_lift.yaml", sets).simulate()
    assert own.stop_reason == "contact_violation" and own.message.startswith("t = 2.003 s: line: normal force -")
    mj = Job.from_file(CONFIGS / "arm_touch_press_lift.yaml", sets + ["simulation.engine=mujoco"]).simulate()
    said = [w for w in mj.warnings if w.startswith("the law's forces")]
    assert len(said) == 1 and said[0].startswith("the law's forces (phase 'press'): line: normal force -") and \
        "< 0 from t = 2.003 s (unilateral)" in said[0], mj.warnings


@pytest.mark.parametrize("name, first, whole", [("paper_full", 1e-3, 1e-3), ("solo12_stand", 1e-4, 1e-3), ("talos_stand", 5e-3, 6e-2),
                                                ("five_bar", 1e-6, 1e-5)])  # fmt: skip
def test_a_settled_start_under_pyramidal_cones(name, first, whole):
    """cone: pyramidal: a contact's normal row is its edges' mean (J_n; R̄ / n_e, their mean
    offset) and its tangents' creep J_t v = ((R_m f_m − R_p f_p) / (2μ) − J_t q̈*) / B from each
    edge pair J_n ± μ J_t: the first sample's force error (measured 5.5e-4, 3.8e-5, 1.2e-3,
    1.2e-7 N) against 0.50, 6.1, 239 and 8.3e-3 N unsettled; without the creep solo12's was
    4.8e-3 N, talos' 7.0e-2 N; over 0.3 s 6.8e-4, 4.7e-4, 3.9e-2, 4.8e-6 N (talos on its config's
    stiff soles; under MuJoCo's default impedance 2.1e-3 N against 241 N, 2.2e-2 N over 0.3 s)."""
    sets = ["simulation.engine=mujoco", "simulation.mujoco.cone=pyramidal", "simulation.duration=0.3"]
    err = {}
    for settled in (False, True):
        res = Job.from_file(CONFIGS / f"{name}.yaml", sets + [f"simulation.mujoco.settled_start={str(settled).lower()}"]).simulate()
        assert res.completed and not [w for w in res.warnings if "settled start" in w], res.warnings
        d = np.abs(res.lam - res.lambda_expected)
        err[settled] = (np.nanmax(d[0]), np.nanmax(d))
    assert err[True][0] < first and err[True][1] < whole and err[True][0] * 20 < err[False][0], err


def test_talos_on_stiff_soles_has_no_start_transient():
    """talos_stand's soles in MuJoCo are stiff (its config's ``solimp: [0.99, 0.999, 0.001, 0.5,
    2]``): settled, its whole run's force error is at most twice the error after its transient
    (measured 1.48e-2 / 1.26e-2 N, 1.18x). Under MuJoCo's default impedance (0.9, 0.95) a jump of
    the effort reaches the soles' friction over two steps, and the law's 5 mm start offset asks
    150 N/s of it: 0.133 / 0.029 N, 4.6x (the same run here, the claim's other side)."""
    tr = Job.from_file(CONFIGS / "talos_stand.yaml").config.spec.output.transient
    ratio = {}
    for solimp in ("[0.99, 0.999, 0.001, 0.5, 2]", "[0.9, 0.95, 0.001, 0.5, 2]"):
        res = Job.from_file(CONFIGS / "talos_stand.yaml", ["simulation.engine=mujoco", "simulation.mujoco.settled_start=true",
                                                            f"simulation.mujoco.solimp={solimp}"]).simulate()  # fmt: skip
        assert res.completed and res.t[-1] > tr + 0.9
        d = np.nanmax(np.abs(res.lam - res.lambda_expected), axis=1)
        ratio[solimp] = d.max() / d[res.t >= tr].max()
    assert ratio["[0.99, 0.999, 0.001, 0.5, 2]"] <= 2.0 < ratio["[0.9, 0.95, 0.001, 0.5, 2]"], ratio


def test_a_settled_start_that_does_not_settle_says_so():
    """Talos started 1 cm off its base reference: the settled start's fixed point leaves MuJoCo's
    force 48 N (11 %) off the rigid λ on a sole's row (measured; 45 N under MuJoCo's default
    impedance), and the run's warnings say so, naming the row, both forces and the tolerance; the
    shipped 5 mm start settles to 5.0e-4 N and says nothing."""
    from flatforce.sim.mujoco_run import SETTLE_TOL

    sets = ["simulation.engine=mujoco", "simulation.mujoco.settled_start=true", "simulation.duration=0.004"]
    far = Job.from_file(CONFIGS / "talos_stand.yaml", sets + ["simulation.initial.offset={base.y: 0.01}"]).simulate()
    said = [w for w in far.warnings if "settled start" in w]
    assert len(said) == 1 and "left_sole." in said[0] and f"more than {SETTLE_TOL:.1%} of the largest force" in said[0], far.warnings
    near = Job.from_file(CONFIGS / "talos_stand.yaml", sets).simulate()
    assert not [w for w in near.warnings if "settled start" in w], near.warnings


def test_a_lost_contact_stops_the_mujoco_run_or_is_recorded():
    """solo12 asked to pull its HR foot (HR_FOOT.z = -3 N): in MuJoCo HR and FL lift off at once.
    Before, the law went on commanding four rigid feet (|tau_bar| to 1.2e6 N·m, NaN at 68 ms); now
    the run stops ``contact_lost`` at 6 ms naming both, or with ``on_contact_loss: continue``
    records each loss and goes on with the same law, bounded by the effort limits. The standing
    robot loses none."""
    sets = ['reference.forces["HR_FOOT.z"]=-3.0', "simulation.engine=mujoco", "simulation.duration=0.2"]
    res = Job.from_file(CONFIGS / "solo12_stand.yaml", sets).simulate()
    assert res.stop_reason == "contact_lost" and res.t[-1] <= 0.01
    assert "contact FL_FOOT lost" in res.message and "contact HR_FOOT lost" in res.message
    assert np.abs(res.tau_bar).max() < 10.0  # stopped before the law's torques grew
    on = Job.from_file(CONFIGS / "solo12_stand.yaml", sets + ["simulation.on_contact_loss=continue"]).simulate()
    lost = {name for _, name, what, _ in on.contact_events if what == "lost"}
    assert {"FL_FOOT", "HR_FOOT"} <= lost and on.t[-1] > res.t[-1] and any("contact HR_FOOT lost" in w for w in on.warnings)
    limit = 1000.0  # solo12's URDF effort limit [N·m]: the same law, its torques bounded once a contact is lost
    assert np.abs(on.tau_bar).max() > limit and np.abs(on.tau_applied).max() <= limit + 1e-9
    stand = Job.from_file(CONFIGS / "solo12_stand.yaml", ["simulation.engine=mujoco", "simulation.duration=0.5"]).simulate()
    assert stand.completed and stand.contact_events == []


def test_state_map_acceleration_is_the_rate_of_mujocos_velocity():
    """StateMap.acc_to_mj (the settled start's rigid acceleration in MuJoCo's coordinates) against
    central differences of qvel = to_mj(q, v) along the motion (q ⊕ t v, v + t a) on solo12's
    free-flyer, whose world linear velocity R v_l turns with the base: to 1e-8 relative."""
    job = Job.from_file(CONFIGS / "solo12_stand.yaml")
    smap = MujocoPlant(job.system).smap
    rng = np.random.default_rng(3)
    q, v, a = job.q0, rng.normal(size=job.system.n), rng.normal(size=job.system.n)
    robot, h = job.system.robot, 1e-6
    at = lambda t: smap.to_mj(robot.integrate(q, t * v + 0.5 * t * t * a), v + t * a)[1]  # noqa: E731
    fd = (at(h) - at(-h)) / (2 * h)
    exact = smap.acc_to_mj(q, v, a)
    assert np.abs(exact - fd).max() < 1e-8 * np.abs(exact).max(), np.abs(exact - fd).max()
    assert np.abs(exact - smap.T(q) @ a).max() > 1e-3  # the free-flyer's term is there (it is not T a)


@pytest.mark.parametrize("integrator", ["implicitfast", "euler", "discrete"])
def test_the_settled_starts_explicit_acceleration_is_mujocos_own(integrator):
    """MujocoPlant._explicit_acc against MuJoCo's own step on the damped xArm7 (2–10 N·m·s/rad),
    away from its table: the step moves the state by ā = (v₊ − v)/h while mj_forward's qacc is the
    explicit acceleration a its constraint solve sees; _explicit_acc(ā) = a to 1e-9 relative
    (measured 2e-16 and 4e-16) under an implicit-damping integrator, where a − ā = h M⁻¹ D ā is
    0.94 of a's largest entry here (the light wrist joints, 2 N·m·s/rad), and ā itself under
    ``discrete``, which solves in the damped metric.  (``implicit`` adds the Coriolis terms'
    derivative to D, which _explicit_acc leaves out: 6e-5 relative there, not tested.)"""
    job = Job.from_file(CONFIGS / "xarm7_table.yaml")
    plant = MujocoPlant(job.system, integrator=integrator)
    m, d, h = plant.m, plant.d, plant.params.timestep
    rng = np.random.default_rng(5)
    q = job.q0.copy()
    q[1] -= 0.4  # the tool lifted off the table: no constraint row but the joints' frictionloss
    plant.reset(q, rng.normal(size=m.nv))
    m.dof_frictionloss[:] = 0.0
    d.qfrc_applied[:] = rng.normal(size=m.nv)
    mujoco.mj_forward(m, d)
    assert d.nefc == 0
    a, v = d.qacc.copy(), d.qvel.copy()
    mujoco.mj_step(m, d)
    a_bar = (d.qvel - v) / h
    explicit = plant._explicit_acc(a_bar)
    if integrator == "discrete":
        assert np.array_equal(explicit, a_bar)
    else:
        assert np.abs(explicit - a).max() <= 1e-9 * np.abs(a).max(), np.abs(explicit - a).max()
        assert np.abs(a - a_bar).max() > 1e-3 * np.abs(a).max()  # (the damping's term is there)


@pytest.mark.parametrize("config,cone", [("solo12_stand", "elliptic"), ("solo12_stand", "pyramidal"), ("talos_stand", "elliptic"),
                                         ("talos_stand", "pyramidal")])  # fmt: skip
def test_the_compiled_readout_is_mujocos_own(config, cone):
    """The compiled readout (flatforce.kernels.mujoco) against MuJoCo's own functions at states
    in contact: each contact's force on the robot from mj_contactForce (an elliptic cone's
    forces copied, a pyramid's decoded), turned by the contact frame and signed onto the robot;
    its moment about a sole's frame, and the sole's rows (closed form) against its contact map
    solved for that wrench; the slip's site velocity from mj_objectVelocity; the state
    map against its inverse.  To 1e-12 relative."""
    from flatforce.kernels import mujoco as mk

    job = Job.from_file(CONFIGS / f"{config}.yaml")
    plant = MujocoPlant(job.system, cone=cone)
    m, d = plant.m, plant.d
    plant.reset(job.q0, job.v0)
    K = len(plant.contacts)
    lam, normal, pen, tang = np.zeros(len(plant.rows)), np.zeros(K), np.zeros(K), np.zeros(K)
    f6, vel6 = np.zeros(6), np.zeros(6)
    checked = 0
    for step in range(40):
        d.qfrc_applied[:] = plant.smap.force_to_mj(job.q0, job.controller(0.0, job.q0, job.v0).tau)
        mujoco.mj_step(m, d)
        q, v = plant.smap.to_pin(d.qpos, d.qvel)
        qpos, qvel = plant.smap.to_mj(q, v)
        assert np.abs(qpos - d.qpos).max() < 1e-14 and np.abs(qvel - d.qvel).max() < 1e-13
        mujoco.mj_forward(m, d)
        plant.measure(q, lam, normal, pen, tang)
        force, torque = np.zeros((K, 3)), np.zeros((K, 3))
        pin.framesForwardKinematics(plant.model, plant.data, q)
        for i in range(d.ncon):
            c = d.contact[i]
            k = int(plant._pair_k[c.geom[0], c.geom[1]])
            if k < 0 or c.efc_address < 0:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            fw = plant._pair_sign[c.geom[0], c.geom[1]] * (c.frame.reshape(3, 3).T @ f6[:3])
            force[k] += fw
            if plant.contacts[k].kind == "sole":
                torque[k] += np.cross(c.pos - plant.data.oMf[plant.contacts[k].f.frame_id].translation, fw)
            checked += 1
        scale = max(1.0, np.abs(force).max())
        assert np.abs(plant._force - force).max() <= 1e-12 * scale
        assert np.abs(plant._torque - torque).max() <= 1e-12 * scale
        for it, row, dim, kc in plant._rows_of_items():  # a sole's rows: its contact map solved for its wrench
            if it.kind == "sole":
                _, Fc, Tc, _ = it.f.contact_map(q, plant.model, plant.data)
                R = plant.data.oMf[it.f.frame_id].rotation
                want = np.linalg.solve(np.vstack([Fc, Tc]), np.concatenate([R.T @ force[kc], R.T @ torque[kc]]))
                assert np.abs(lam[row : row + dim] - want).max() <= 1e-12 * scale, it.f.name
        out = np.zeros(K)  # one sample's slip at dt = 1 s: each contact's |v_t|
        mk.slip(np.ones(K, bool), np.ones(K), plant._sites, m.site_bodyid, m.body_rootid, d.cvel, d.site_xpos,
                d.subtree_com, d.site_xmat, plant._normals, plant._is_sole, 1.0, out)  # fmt: skip
        for k in range(K):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, int(plant._sites[k]), vel6, 0)
            n = plant._normals[k] if plant.contacts[k].kind == "point" else d.site_xmat[plant._sites[k]].reshape(3, 3)[:, 2]
            vt = vel6[3:] - (vel6[3:] @ n) * n
            assert abs(out[k] - np.linalg.norm(vt)) <= 1e-12 * max(1.0, np.linalg.norm(vel6))
    assert checked > 40  # contacts were there to compare


@pytest.mark.parametrize("config", ["ur5_sphere", "talos_weight_shift", "paper_full", "five_bar"])
def test_the_recorded_phi_is_the_plants_at_the_recorded_state(config):
    """The φ recorded in MuJoCo is the plant's at each recorded q on the phase's rows (NaN off
    them), to 1e-14 of the plant's evaluator at that q: taken from the law's output where the
    law's constraints are plant functions (the unphased configs), the plant's evaluated where
    a phase's are its own selections (a task: a phase may retarget a foot)."""
    from flatforce.model.evaluator import Evaluator
    from flatforce.sim.mujoco_run import MujocoRun

    job = Job.from_file(CONFIGS / f"{config}.yaml")
    plant, T = job.mujoco_plant(), 2.6 if config == "talos_weight_shift" else 0.6
    run = MujocoRun(plant, job.controller, job.q0, job.v0, T, 2 * plant.params.timestep)
    assert run.phi_from_law == [job.task is None] * len(run.systems)
    res = run.run()
    assert res.completed, res.message
    ev = Evaluator(plant.robot, plant.functions)
    phases = res.phase if res.phase is not None else np.zeros(res.t.size, int)
    assert len(set(phases.tolist())) == (2 if config == "talos_weight_shift" else 1)  # (talos: a switch on the way)
    for i in range(0, res.t.size, 7):
        ev.evaluate(res.q[i], res.v[i])
        on = np.isin(np.arange(len(plant.rows)), run.maps[phases[i]][0])
        assert np.abs(res.phi[i, on] - ev.value[on]).max() <= 1e-14 and np.all(np.isnan(res.phi[i, ~on]))


@pytest.mark.parametrize("config", ["paper_full", "five_bar", "ur5_sphere", "crank_3r"])
def test_the_compiled_equality_readout_is_mujocos_constraint_force(config):
    """An equality's rows in the readout (flatforce.kernels.mujoco.equality_rows) against its
    rows found by MuJoCo's constraint type and id (efc_type, efc_id) over the whole efc list:
    a tendon's row its force, a connect's its axes times the world force on the robot's site;
    along a run under the law (a surface, a closed chain, a sphere's tendon, a crank)."""
    job = Job.from_file(CONFIGS / f"{config}.yaml")
    plant = job.mujoco_plant()
    m, d = plant.m, plant.d
    plant.reset(job.q0, job.v0)
    lam, K = np.zeros(len(plant.rows)), len(plant.contacts)
    eqs = [(it, row, dim) for it, row, dim, _ in plant._rows_of_items() if it.kind in ("equality", "tendon")]
    assert eqs and len(plant._eqs[2]) == len(eqs)
    for step in range(30):
        q, v = plant.smap.to_pin(d.qpos, d.qvel)
        d.qfrc_applied[:] = plant.smap.force_to_mj(q, job.controller(step * 1e-3, q, v).tau)
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        plant.measure(plant.smap.to_pin(d.qpos, d.qvel)[0], lam, np.zeros(K), np.zeros(K))
        for it, row, dim in eqs:
            sel = np.flatnonzero((d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id == it.eq))
            want = d.efc_force[sel[:1]] if it.kind == "tendon" else np.asarray(it.f.axes).reshape(dim, 3) @ d.efc_force[sel[:3]]
            assert np.abs(lam[row : row + dim] - want).max() <= 1e-12 * max(1.0, np.abs(want).max()), (config, it.f.name)
            assert np.abs(want).max() > 1e-6  # a force there to compare
    d.eq_active[:] = 0  # an inactive equality: no force
    mujoco.mj_forward(m, d)
    plant.measure(plant.smap.to_pin(d.qpos, d.qvel)[0], lam, np.zeros(K), np.zeros(K))
    assert all(np.all(lam[row : row + dim] == 0.0) for _, row, dim in eqs)


@pytest.mark.parametrize("config", ["talos_stand", "panda_wipe"])
def test_a_soles_readout_on_its_site_equals_it_off_its_site(config):
    """A sole's pose in the readout: its site's in MuJoCo's kinematics, read in the contacts'
    compiled pass (full soles: talos; a pad: panda_wipe), against Pinocchio's frame at q and
    the rows after the pass, the path of a sole whose frame has no site of its own: the same
    rows, normal forces and moments to 1e-12 relative, at states in contact."""
    job = Job.from_file(CONFIGS / f"{config}.yaml")
    on = job.mujoco_plant()
    off = job.mujoco_plant()
    off._sole_sites = False
    off._readout_maps()
    assert len(on._full[2]) == (2 if config == "talos_stand" else 0) and len(off._full[0]) == 0
    m, d = on.m, on.d
    on.reset(job.q0, job.v0)
    R, K = len(on.rows), len(on.contacts)
    got = {p: (np.zeros(R), np.zeros(K), np.zeros(K)) for p in ("on", "off")}
    for step in range(20):
        d.qfrc_applied[:] = on.smap.force_to_mj(job.q0, job.controller(0.0, job.q0, job.v0).tau)
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        q, _ = on.smap.to_pin(d.qpos, d.qvel)
        mujoco.mj_copyData(off.d, m, d)  # the same MuJoCo state (its contacts and forces), read both ways
        for p, plant in (("on", on), ("off", off)):
            plant.measure(q, *got[p])
        scale = max(1.0, np.abs(got["on"][0]).max())
        assert np.abs(got["on"][0] - got["off"][0]).max() <= 1e-12 * scale
        assert np.abs(on._torque - off._torque).max() <= 1e-12 * scale
        assert np.abs(got["on"][1] - got["off"][1]).max() <= 1e-12 * scale
    assert got["on"][1].min() > 0.0  # in contact


@pytest.mark.parametrize("config", ["ur5_table", "solo12_stand", "five_bar"])
def test_the_compiled_apply_ft_is_mujocos_own(config):
    """The compiled generalized force of a wrench on a body (the explicit sliding friction's,
    flatforce.kernels.mujoco.apply_ft) against MuJoCo's mj_applyFT, bit for bit: on every body
    (the world's adds nothing), a fixed arm, a floating base, a closed chain, at a random state,
    onto a random qfrc."""
    from flatforce.kernels import mujoco as mk

    plant = Job.from_file(CONFIGS / f"{config}.yaml").mujoco_plant()
    m, d = plant.m, plant.d
    rng = np.random.default_rng(3)
    d.qpos[:] += 0.1 * rng.normal(size=m.nq)
    d.qvel[:] = rng.normal(size=m.nv)
    mujoco.mj_forward(m, d)
    moved = 0
    for b in range(m.nbody):
        f, tau, point, qfrc = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), rng.normal(size=m.nv)
        before, want = qfrc.copy(), qfrc.copy()
        mujoco.mj_applyFT(m, d, f, tau, point, b, want)  # (the kernel takes the id as int32, as from site_body)
        mk.apply_ft(f, tau, point, np.int32(b), m.body_dofnum, m.body_dofadr, m.body_parentid, m.dof_parentid, m.body_rootid, d.cdof,
                    d.subtree_com, qfrc)  # fmt: skip
        assert np.array_equal(qfrc, want), (config, b, np.abs(qfrc - want).max())
        moved += int(np.abs(want - before).max() > 0.0)
    assert moved >= m.nbody - 1 - int((m.body_dofnum == 0).sum() - 1)  # every body on a dof was pushed


def test_a_law_whose_output_is_not_a_control_output_is_recorded_the_same():
    """The records gather the law's output buffer; an output of another type (the protocol's
    fields as attributes) is gathered from its fields, to the same records bit for bit."""
    from types import SimpleNamespace

    from flatforce.law.protocol import ControlOutput

    job = Job.from_file(CONFIGS / "ur5_table.yaml", ["simulation.duration=0.05"])
    law = job.controller

    class Plain:  # the same law, its output as a plain object
        system, split, reference = law.system, law.split, law.reference

        def __call__(self, t, q, v):
            out = law(t, q, v)
            fields = {k: getattr(out, k).copy() for k in ControlOutput._FIELDS}
            return SimpleNamespace(**fields, rcond_chart=out.rcond_chart, rcond_split=out.rcond_split,
                                   det_sign_chart=out.det_sign_chart, det_sign_split=out.det_sign_split)  # fmt: skip

    a = ff.simulate(job.mujoco_plant(), law, job.q0, job.v0, 0.05, 1e-3)
    b = ff.simulate(job.mujoco_plant(), Plain(), job.q0, job.v0, 0.05, 1e-3)
    for k in ("t", "q", "tau", "tau_bar", "lam", "lambda_expected", "psi", "e", "e_dot", "phi", "lambda_hat_ref", "rcond_chart"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def test_an_equality_past_max_violation_stops_the_mujoco_run_naming_its_row():
    """five_bar's loop closure in MuJoCo (a soft equality) under a bound below its first step's
    drift: the run stops constraint_violation at the first sample past it, naming the worst
    row and its |φ|, the records kept up to it; under the default bound it completes."""
    job = Job.from_file(CONFIGS / "five_bar.yaml")
    plant = job.mujoco_plant()
    res = ff.simulate(plant, job.controller, job.q0, job.v0, 0.2, plant.params.timestep, max_violation=1e-7)
    assert res.stop_reason == "constraint_violation"
    worst = np.abs(res.phi[-1])
    row = plant.rows[int(np.argmax(worst))]
    assert f"|phi[{row}]| = {worst.max():.3g} > 1e-07" in res.message
    assert np.abs(res.phi[:-1]).max() <= 1e-7 < worst.max()
    assert ff.simulate(plant, job.controller, job.q0, job.v0, 0.2, plant.params.timestep).completed


@pytest.mark.parametrize("config", ["solo12_stand", "talos_stand", "five_bar", "panda_wipe"])
def test_the_readout_in_mujocos_memory_equals_the_bindings_readout(config):
    """The readout that reads the sample's contacts and constraint forces in mjData's own memory
    (sim.mujoco_layout, checked against the installed bindings) against the one through the
    bindings' views, bit for bit along a run: a floating base on four points, full soles, a
    closed chain's equality, a pad; and with a scratch too small for the contacts (one), the
    sample read through the bindings and the scratch grown."""
    job = Job.from_file(CONFIGS / f"{config}.yaml")
    raw, views = job.mujoco_plant(), job.mujoco_plant()
    assert raw._layout is not None  # the installed MuJoCo's layout is the one checked
    views._layout = None
    raw._scratch(1)
    m, d = raw.m, raw.d
    raw.reset(job.q0, job.v0)
    R, K = len(raw.rows), len(raw.contacts)
    bufs = {p: (np.zeros(R), np.zeros(K), np.zeros(K), np.zeros(K)) for p in ("raw", "views")}
    contacts = 0
    for step in range(25):
        q, v = raw.smap.to_pin(d.qpos, d.qvel)
        d.qfrc_applied[:] = raw.smap.force_to_mj(q, job.controller(step * 1e-3, q, v).tau)
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        mujoco.mj_copyData(views.d, m, d)
        q, _ = raw.smap.to_pin(d.qpos, d.qvel)
        n = [p.measure(q, *bufs[name]) for name, p in (("raw", raw), ("views", views))]
        assert n[0] == n[1] and all(np.array_equal(a, b) for a, b in zip(bufs["raw"], bufs["views"]))
        assert np.array_equal(raw._torque, views._torque)
        contacts = max(contacts, d.ncon)
    assert len(raw._con[1]) >= contacts  # grown past the contacts it met
    assert contacts > 1 or config == "five_bar"


def test_a_layout_that_is_not_mujocos_is_refused():
    """The raw readout's layouts are used only when the bindings agree with them: an mjData
    layout shifted by one pointer, or an mjContact one with two fields swapped, is refused."""
    import ctypes

    from flatforce.sim import mujoco_layout as ml

    Data, Contact = ml._layouts(mujoco)
    _, d = ml._probe(mujoco)
    assert ml._checked(mujoco, Data, Contact, d)
    shifted = type("mjData", (ctypes.Structure,), {"_fields_": [("pad", ctypes.c_void_p)] + Data._fields_})
    assert not ml._checked(mujoco, shifted, Contact, d)
    f = list(Contact._fields_)
    f[0], f[1] = f[1], f[0]  # pos before dist
    assert not ml._checked(mujoco, Data, type("mjContact", (ctypes.Structure,), {"_fields_": f}), d)


_PULLED = ['reference.forces["HR_FOOT.z"]=-3.0']


@pytest.mark.parametrize("config,sets", [("ur5_table", []), ("solo12_stand", []), ("talos_stand", []), ("panda_wipe", []),
                                         ("five_bar", []), ("arm_touch_press_lift", []), ("solo12_stand", ["scratch"]),
                                         ("solo12_stand", _PULLED), ("solo12_stand", ["max_error"]), ("ur5_table", ["jump"]),
                                         ("five_bar", ["violation"])])  # fmt: skip
def test_the_compiled_sample_equals_the_python_one(config, sets):
    """The compiled rest of a MuJoCo sample (the effort and sliding friction into qfrc_applied,
    mj_step2 and mj_step through their addresses, the readout in MuJoCo's memory, the slip, the
    next state; its arguments by address) against the same sample through the bindings and the
    Python parts, bit for bit over every record: a sliding point, four sticking feet, full
    soles, a pad, a closed chain, a phased touch (its switches); a readout scratch too small
    for the feet (grown on the way); a pulled foot lost (continue: the effort limited, in
    Python from the loss on) until MuJoCo turns unstable (the same stop, at the same sample); an
    error past its bound at the second sample, an output row watched for a jump of 1e-9 of its
    range (the same stops and messages: checked in the kernel after the first sample); the loop
    closure past its ``max_violation`` mid-run, in the compiled run's steady stretch
    (MujocoRun.steady)."""
    from flatforce.sim.mujoco_run import MujocoRun

    job = Job.from_file(CONFIGS / f"{config}.yaml", [x for x in sets if x not in ("scratch", "max_error", "jump", "violation")])
    T = 0.6 if config == "arm_touch_press_lift" else (0.3 if sets == _PULLED else 0.15)
    runs = []
    for compiled in (True, False):
        plant = job.mujoco_plant()
        if "scratch" in sets:
            plant._scratch(1)
        max_error = None if sets == _PULLED else (0.0100005 if "max_error" in sets else "auto")  # (|e| 0.0100007 at 1 ms)
        run = MujocoRun(plant, job.controller, job.q0, job.v0, T, job.config.spec.simulation.dt, max_error=max_error,
                        max_violation=9e-7 if "violation" in sets else 1e-3,  # (five_bar's |φ| past it at sample 10-20)
                        on_contact_loss="continue" if sets == _PULLED else "stop")  # fmt: skip
        if "jump" in sets:
            idx, half, names = run.watch[0]._watch
            run.watch[0]._watch = (idx, half * 1e-9, names)
        assert run.compiled is not None
        if not compiled:
            run.compiled, run.steps_at = None, None
        runs.append(run.run())
    a, b = runs
    want = {"max_error": "diverged", "jump": "output_jump", "violation": "constraint_violation"}.get(
        sets[0] if sets else "", "nan" if sets == _PULLED else "completed")
    assert a.stop_reason == b.stop_reason == want, a.message
    assert a.message == b.message and a.t.size == b.t.size and (a.t.size > 10 or want != "completed")
    assert a.t.size > 5 or "violation" not in sets  # (past the first samples: in the steady stretch)
    for name in ("q", "v", "tau", "lam", "phi", "e"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    for name, x in a.measured.items():
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, b.measured[name], equal_nan=True), name
    assert a.contact_events == b.contact_events and a.switches == b.switches


def test_the_warm_up_compiles_the_mujoco_sample_runs_call():
    """A first MuJoCo run's warm-up (flatforce.app.warm --mujoco) compiles the compiled sample at
    the one signature every run calls it with (no run adds another: a sliding point, four feet,
    a phased task, an equality), and the run command asks for it where the config's or the
    overrides' engine is MuJoCo."""
    from flatforce.app.cli import _engine
    from flatforce.app.warm import _compile_mujoco
    from flatforce.kernels.mujoco import sample_at

    _compile_mujoco()
    n = len(sample_at.signatures)
    for config in ("ur5_table", "solo12_stand", "arm_touch_press_lift", "five_bar"):
        Job.from_file(CONFIGS / f"{config}.yaml", ["simulation.engine=mujoco", "simulation.duration=0.01"]).simulate()
    assert len(sample_at.signatures) == n == 1
    assert _engine(CONFIGS / "ur5_table.yaml", ["simulation.engine=mujoco"]) == "mujoco"
    assert _engine(CONFIGS / "ur5_table.yaml", ["simulation.engine=mujoco", "simulation.engine=own"]) == "own"
    assert _engine(CONFIGS / "ur5_table.yaml", []) == "own" and _engine("/no/such.yaml", []) == "own"


@pytest.mark.parametrize("config", ["talos_weight_shift", "arm_touch_press_lift"])
def test_a_steady_phase_clock_never_switches(config):
    """The phase clock's look-ahead (the compiled sample runs the next mj_step1 itself where it
    says the phase stays) against the clock's own switch, sample by sample along a MuJoCo run's
    states: where it says steady the phase never switched; in a time-based phase it says so
    exactly where the phase holds (an event phase: never steady, its height decides)."""
    from flatforce.sim.mujoco_run import _PhaseClock

    job = Job.from_file(CONFIGS / f"{config}.yaml", ["simulation.engine=mujoco"])
    res = job.simulate()
    assert res.completed and len(res.switches) >= 2
    clock = _PhaseClock(job.task, job.controller, float(res.t[0]))
    steady_samples = 0
    for t, q in zip(res.t, res.q):
        j, steady = clock.j, clock.steady(float(t))
        switched = clock.phase(float(t), q) != j
        assert not (steady and switched), (t, j)
        if j not in clock.heights and j < len(job.task.phases) - 1:
            assert steady == (not switched), (t, j)
        steady_samples += steady
    assert [s["t"] for s in clock.switches] == [s["t"] for s in res.switches] and steady_samples > res.t.size // 2


def test_a_reused_output_is_the_laws_call():
    """The compiled MuJoCo sample reuses one output per phase, filled by the law's step_into:
    the same buffer as the law's call gives at the same (t, q, v), bit for bit; none for a
    law whose call does more (a force-feedback loop) or another call (a subclass)."""
    from flatforce.law.controller import FlatController

    job = Job.from_file(CONFIGS / "ur5_table.yaml")
    law = job.controller
    out = law.reusable_output()
    rng = np.random.default_rng(2)
    for t in (0.0, 0.37, 1.2):
        q, v = job.q0 + 0.01 * rng.normal(size=job.q0.size), rng.normal(size=job.v0.size)
        law.step_into(t, q, v, None, out._buf)
        assert np.array_equal(out._buf, law(t, q, v)._buf)
    fb = Job.from_file(CONFIGS / "ur5_table.yaml", ["force_feedback={kp: 0.5, ki: 20.0}"]).controller
    assert fb.reusable_output() is None

    class Other(FlatController):
        def __call__(self, t, q, v):
            return super().__call__(t, q, v)

    law.__class__ = Other
    try:
        assert law.reusable_output() is None
    finally:
        law.__class__ = FlatController
