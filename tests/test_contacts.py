"""Contacts: the conditions against independent constructions, and check / plan / run."""

import json
import re

import numpy as np
import pytest

import flatforce as ff
from flatforce.app.cli import main
from flatforce.model.contacts import CONDITIONS, FRICTION, NORMAL, Contact, _cop_yaw
from conftest import ROOT

CONFIGS = ROOT / "configs"


def pulling_solo12(tmp_path, fz=-3.0, extra=""):
    """The shipped solo12 config with HR_FOOT's vertical force reference set to fz [N]."""
    text = (CONFIGS / "solo12_stand.yaml").read_text()
    text = text.replace("HR_FOOT.z: 6.13", f"HR_FOOT.z: {fz}") + extra
    p = tmp_path / "solo12_pull.yaml"
    p.write_text(text)
    return p


def test_point_contact_margins_are_the_exact_cone():
    """A point with three world-axis rows: f = λ; the friction margin is μ f_n − |f_t|, zero on
    the cone's surface, the same for any rotation of the rows' axes."""
    robot = ff.Robot.from_example_robot_data("solo12")
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    for axes in (np.eye(3), R):
        foot = ff.FramePosition("FL_FOOT", axes=axes, contact=Contact([0, 0, 2], 0.5)).bind(robot)
        sysm = type("S", (), {"constraints": [foot], "robot": robot, "r": 3})()
        cm = ff.model.contacts.ContactModel(sysm)
        f_world = np.array([[0.3, 0.4, 1.0], [0.0, 0.0, -1.0], [3.0, 4.0, 10.0]])  # on, under, inside
        lam = f_world @ np.linalg.inv(foot.axes)  # rows λ with Σ λ_i a_i = f
        m = cm.margins(np.arange(3.0), np.zeros((3, robot.nq)), lam)[0].margins
        np.testing.assert_allclose(m[NORMAL], [1.0, -1.0, 10.0], atol=1e-12)
        np.testing.assert_allclose(m[FRICTION], [0.0, -0.5, 0.0], atol=1e-12)


def test_sole_margins_against_corner_forces():
    """Wrenches made of four corner forces, each inside its friction pyramid, satisfy the
    centre-of-pressure and yaw conditions (margins ≥ 0); a wrench whose CoP is outside does
    not.  Independent of the closed-form bounds: the wrench is built, not solved."""
    rng = np.random.default_rng(1)
    sole, mu = (-0.1, 0.15, -0.05, 0.06), 0.6
    corners = np.array([[x, y, 0.0] for x in sole[:2] for y in sole[2:]])
    F, T = [], []
    for _ in range(500):
        fz = rng.uniform(0.1, 10.0, 4)
        ft = rng.uniform(-1, 1, (4, 2)) * mu * fz[:, None]
        f = np.column_stack([ft, fz])
        F.append(f.sum(0))
        T.append(np.cross(corners, f).sum(0))
    cop, yaw = _cop_yaw(np.array(F), np.array(T), sole, mu)
    assert cop.min() >= -1e-12 and yaw.min() >= -1e-9
    # the largest yaw torque the corners can give (equal normal forces, each tangential force
    # at its pyramid's edge, turning about the centre) sits exactly on the bound
    c = np.array([0.5 * (sole[0] + sole[1]), 0.5 * (sole[2] + sole[3]), 0.0])
    f = np.array([[-mu * np.sign(y - c[1]), mu * np.sign(x - c[0]), 1.0] for x, y, _ in corners])
    cop, yaw = _cop_yaw(f.sum(0)[None], np.cross(corners, f).sum(0)[None], sole, mu)
    np.testing.assert_allclose(yaw, [0.0], atol=1e-12)
    # one point force at (x, y) = (0.2, 0): the CoP is that point, 0.05 m outside
    f = np.array([[0.0, 0.0, 5.0]])
    cop, _ = _cop_yaw(f, np.cross([0.2, 0.0, 0.0], f), sole, mu)
    np.testing.assert_allclose(cop, [-0.05], atol=1e-12)


@pytest.mark.parametrize("entry, match", [
    ("{name: c, type: frame_position, frame: FL_FOOT, axes: [[1, 0, 0], [0, 1, 0]], contact: {normal: [0, 0, 1]}}",
     r"constraints\[0\] \(c\): c: a contact needs 3 axes \(a point\) or 1 along the normal"),
    ("{name: c, type: frame_position, frame: FL_FOOT, axes: [[0, 0, 1]], contact: {normal: [0, 0, 1], friction: -0.5}}",
     r"contact\.friction.*greater than or equal to 0"),
    ("{name: c, type: frame_position, frame: FL_FOOT, contact: {normal: [0, 0, 1], sole: {x: [0, 1], y: [0, 1]}}}",
     "a sole needs a frame_placement"),
    ("{name: c, type: frame_position, frame: FL_FOOT, contact: {friction: 0.5}}", "a point contact needs its normal"),
    ("{name: c, type: joint, joint: FL_KFE, contact: {normal: [0, 0, 1]}}", "unknown key"),
])  # fmt: skip
def test_bad_contacts_are_named(tmp_path, capsys, entry, match):
    text = (CONFIGS / "solo12_stand.yaml").read_text()
    start = text.index("constraints:")
    end = text.index("outputs:")
    p = tmp_path / "bad.yaml"
    p.write_text(text[:start] + f"constraints:\n  - {entry}\n" + text[end:])
    assert main(["check", str(p)]) == 2
    assert __import__("re").search(match, capsys.readouterr().err)


def test_check_plan_and_run_on_a_pulling_foot(tmp_path, capsys):
    """The issue's case: HR_FOOT's vertical force reference at -3 N pulls on the ground and
    makes FL_FOOT pull too.  check exits 1 naming both; plan writes the margins; run stops
    with partial results, or goes on with a warning when told to."""
    assert main(["check", str(CONFIGS / "solo12_stand.yaml")]) == 0
    assert "check passed" in capsys.readouterr().out
    cfg = pulling_solo12(tmp_path)
    assert main(["check", str(cfg)]) == 1
    out = capsys.readouterr().out
    assert "HR_FOOT: normal force -3 N < 0 from t = 0 s (unilateral)  FAILS" in out
    assert "FL_FOOT: normal force" in out and "check FAILED" in out
    assert main(["plan", str(cfg), "-o", str(tmp_path), "--no-plot"]) == 0
    header = (tmp_path / "solo12_stand_plan.csv").read_text().splitlines()[0].split(",")
    assert {"margin_HR_FOOT_normal", "margin_HR_FOOT_friction", "margin_effort_FL_HAA"} <= set(header)
    assert main(["run", str(cfg), "-o", str(tmp_path), "-q", "--no-plot"]) == 1
    s = json.loads((tmp_path / "solo12_stand.json").read_text())["summary"]
    assert s["stop_reason"] == "contact_violation" and "normal force" in s["message"]
    assert s["contacts"]["HR_FOOT"]["min_normal_force"] == pytest.approx(-3.0, abs=1e-6)
    assert s["contacts"]["HR_FOOT"]["first_violation_t"] == 0.0
    cfg2 = pulling_solo12(tmp_path, extra="")
    code = main(["run", str(cfg2), "-o", str(tmp_path), "-q", "--no-plot",
                 "--set", "simulation.stop_on_contact_violation=false", "--set", "simulation.duration=0.2"])  # fmt: skip
    assert code == 0
    s = json.loads((tmp_path / "solo12_stand.json").read_text())["summary"]
    assert s["stop_reason"] == "completed" and "normal force" in s["warnings"][0]
    assert s["contacts"]["FL_FOOT"]["first_violation"] == "normal"


def test_sole_wrench_is_the_rows_generalized_force():
    """A sole's rows carry a wrench: Jᵀλ of its six rows equals the generalized force of the
    force f (world, at the frame origin) and torque τ (frame axes) that contact_wrench gives,
    J_lin(LOCAL_WORLD_ALIGNED)ᵀ f + J_ang(LOCAL)ᵀ τ, away from the target orientation too."""
    import pinocchio as pin

    robot = ff.Robot.from_example_robot_data("talos")
    rng = np.random.default_rng(3)
    q = robot.integrate(robot.q_reference, rng.normal(scale=0.2, size=robot.nv))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_reference)
    fid = robot.frame_id("left_sole_link")
    sole = ff.FramePlacement("left_sole_link", target=data.oMf[fid], name="L",
                             contact=Contact(friction=0.5, sole=(-0.1, 0.1, -0.05, 0.05))).bind(robot)  # fmt: skip
    ff.model.functions.kinematics_pass(robot.model, data, q, np.zeros(robot.nv))
    _, J, _ = sole.evaluate(robot.model, data, q, np.zeros(robot.nv))
    lam = rng.normal(size=6)
    f, fl, tl = sole.contact_wrench(lam[None], q[None], robot.model, robot.model.createData())
    J_lin = pin.getFrameJacobian(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    J_ang = pin.getFrameJacobian(robot.model, data, fid, pin.LOCAL)[3:]
    np.testing.assert_allclose(J.T @ lam, J_lin.T @ f[0] + J_ang.T @ tl[0], atol=1e-12)
    np.testing.assert_allclose(fl[0], data.oMf[fid].rotation.T @ f[0], atol=1e-14)


def test_the_per_sample_sole_check_is_the_margins_own():
    """ContactModel.violation checks a sole or a pad at one state in scalars (local_wrench, the
    conditions in floats): against margins() over arrays, at random states and wrenches of
    talos' soles and panda_wipe's pad, each condition violated, some unloaded, with and without
    the 1e-6 N band, the same message (condition and value to 4 digits); local_wrench is the
    contact map's F_c λ, T_c λ to 1e-14 relative."""
    for config in ("talos_stand", "panda_wipe"):
        job = ff.Job.from_file(CONFIGS / f"{config}.yaml")
        cm = job.system.contacts
        rng = np.random.default_rng(11)
        seen = set()
        for k in range(400):
            q = job.system.robot.integrate(job.q0, 0.05 * rng.normal(size=job.system.n))
            for f, row, c in cm._soles:
                lam = np.zeros(job.system.r)
                lam[row : row + f.dim] = rng.normal(size=f.dim) * rng.choice([1e-7, 1.0, 30.0])
                if k % 4 == 0:  # a loaded sole, its moments and tangential force small: mostly feasible
                    lam[row : row + f.dim] *= 0.05
                    lam[row + list(f.rows).index(f"{f.name}.z")] = 300.0
                fl, tl = f.local_wrench(lam[row : row + f.dim], q, cm.model, cm.data)
                _, Fc, Tc, _ = f.contact_map(q, cm.model, cm.data)
                scale = np.abs(lam).max()
                assert np.abs(np.array(fl) - Fc @ lam[row : row + f.dim]).max() <= 1e-14 * scale
                assert np.abs(np.array(tl) - Tc @ lam[row : row + f.dim]).max() <= 1e-14 * scale
                for tol in (0.0, 1e-6):
                    want = cm.margins([0.0], q[None], lam[None], only=[(f, row, c)])[0].message(when=False, tol=tol)
                    assert cm._sole_violation(f, row, c, q, lam, tol) == want
                    seen.add(None if want is None else next(w for w, _, _ in CONDITIONS.values() if f": {w} " in want))
        every = {None, "normal force", "centre-of-pressure margin"} | ({"friction margin", "yaw-torque margin"} if config == "talos_stand" else set())
        assert seen == every, seen  # (a pad slides: no cone, no yaw bound)


def auto_solo12(tmp_path):
    """solo12 standing, friction 0.7, with forces: auto and no initial error (the run then
    follows the plan the distribution was made on)."""
    text = (CONFIGS / "solo12_stand.yaml").read_text()
    a, b = text.index("  forces:"), text.index("gains:")
    text = text[:a] + "  forces: auto\n" + text[b:]
    text = text.replace("initial: {offset: {base.z: 0.01}, v: reference}", "initial: {v: reference}")
    p = tmp_path / "solo12_auto.yaml"
    p.write_text(text)
    return p


def test_force_distribution_keeps_every_foot_in_its_cone(tmp_path):
    """forces: auto on solo12: along the whole run every foot's normal force and exact
    friction-cone margin stay at or above the margin the optimiser reported; λ̂ is tracked."""
    from flatforce.app.job import Job

    job = Job.from_file(auto_solo12(tmp_path))
    d = job.info["distribution"]
    assert d.margin.min() > 1.0 and set(d.binding) <= set(job.system.contacts.names)
    res = job.simulate()
    assert res.completed, res.message
    assert np.abs(res.lambda_hat - res.lambda_hat_ref).max() < 1e-8
    worst = np.inf
    for m in job.system.contacts.margins(res.t, res.q, res.lam):
        s_t = np.interp(res.t, d.t, d.margin)
        assert np.all(m.margins[NORMAL] >= s_t - 1e-3) and np.all(m.margins[FRICTION] >= s_t - 1e-3)
        worst = min(worst, m.margins[FRICTION].min())
    assert worst >= d.margin.min() - 1e-3


def test_force_distribution_is_optimal(tmp_path):
    """At a few samples the LP solution is optimal by its own optimality conditions (primal
    feasibility, dual feasibility, complementary slackness, zero duality gap, from HiGHS's
    marginals), and an interior-point solve of the same LP reaches the same margin."""
    from flatforce.planning.distribution import LinearProgram, distribute_forces
    from flatforce.app.job import Job

    job = Job.from_file(auto_solo12(tmp_path))
    sysm, split = job.system, job.controller.split
    times = np.linspace(0.0, 2.0, 5)
    d = distribute_forces(sysm, job.reference, times, q_guess=job.q0, split=split, smooth=0.0)
    p = ff.plan(sysm, d.reference(job.reference.outputs), times, q_guess=job.q0, split=split)
    for k in range(times.size):
        lp = LinearProgram.at(sysm, split, p.q[k], p.v[k], p.a[k], smooth=0.0)
        x, s, _ = lp.solve()
        res = lp.result
        assert s == pytest.approx(d.margin[k], abs=1e-9)
        z, y = res.x, res.ineqlin.marginals  # y ≤ 0: d(objective)/d(b_ub)
        slack = lp.b_ub - lp.A_ub @ z
        assert slack.min() >= -1e-9 and y.max() <= 1e-12
        assert np.abs(lp.cost - lp.A_ub.T @ y).max() < 1e-9  # stationarity (z free)
        assert np.abs(y * slack).max() < 1e-7  # complementary slackness
        assert lp.cost @ z == pytest.approx(lp.b_ub @ y, abs=1e-7)  # no duality gap
        assert lp.solve("highs-ipm")[1] == pytest.approx(s, abs=1e-6)


@pytest.mark.slow
def test_viewer_draws_cones_and_turns_infeasible_arrows_red(tmp_path):
    """Each declared friction contact gets a cone; arrows of an infeasible contact switch to
    their red twin in the frames where it is infeasible, and only there."""
    from flatforce.view import viz
    from flatforce.app.job import Job

    pulling = Job.from_file(pulling_solo12(tmp_path))
    cfg = pulling.config.spec.simulation
    cfg.duration, cfg.stop_on_contact_violation = 0.3, False
    bad = pulling.simulate()
    good_job = Job.from_file(CONFIGS / "solo12_stand.yaml")
    good_job.config.spec.simulation.duration = 0.3
    good = good_job.simulate()
    with viz.InProcessServer() as server:
        s_bad = viz.build_scene(server.viewer, pulling.system, bad)
        s_good = viz.build_scene(server.viewer, good_job.system, good)
    assert s_bad.cones == s_good.cones == 4
    assert s_bad.red_frames == s_bad.n_frames and s_good.red_frames == 0
    red = s_bad.infeasible(bad.t[:1], bad.q[:1], bad.lam[:1])[0]
    assert {a.contact for a, r in zip(s_bad.arrows, red) if r} == {"FL_FOOT", "HR_FOOT"}


def test_force_distribution_names_the_time_and_contact_when_infeasible(tmp_path, capsys):
    """With μ = 0.01 the feet cannot push the base sideways: forces: auto is an input error
    naming the first infeasible time and the binding contact."""
    p = auto_solo12(tmp_path)
    p.write_text(p.read_text().replace("friction: 0.7", "friction: 0.01"))
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"reference\.forces: .*no force distribution keeps every contact at t = [0-9.]+ s: "
                     r"contact (FL|FR|HL|HR)_FOOT binds \(best margin -", err)  # fmt: skip


def test_the_reused_lp_solver_carries_nothing_from_one_lp_to_the_next():
    """flatforce.linalg.linprog reuses one HiGHS per thread and process (cleared between LPs):
    random LPs, with an infeasible and an unbounded one among them, solved in one order and then
    in the reverse order give the same status and x bit for bit, and x equals scipy's linprog
    (its own HiGHS instance per call) to 1e-9 where it is optimal."""
    import scipy.optimize

    from flatforce.linalg import linprog

    rng = np.random.default_rng(11)
    lps = []
    for _ in range(12):
        n, m = rng.integers(2, 6), rng.integers(3, 9)
        A = rng.normal(size=(m, n))
        lps.append((rng.normal(size=n), A, A @ rng.normal(size=n) + rng.uniform(0.1, 1.0, m), [(-5.0, 5.0)] * n, "highs"))
    lps.append((np.ones(2), np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]), [(None, None)] * 2, "highs"))  # x ≤ −1, x ≥ 1
    lps.append((np.array([-1.0, 0.0]), np.array([[0.0, 1.0]]), np.array([1.0]), [(None, None)] * 2, "highs"))  # unbounded
    lps.append(lps[0][:4] + ("highs-ipm",))
    first = [linprog(*lp) for lp in lps]
    again = [linprog(*lp) for lp in reversed(lps)][::-1]
    for lp, a, b in zip(lps, first, again):
        assert a.status == b.status and (a.x is None) == (b.x is None)
        if a.x is not None:
            assert np.array_equal(a.x, b.x)
    assert [r.status for r in first[-3:-1]] == [2, 3]
    for lp, a in zip(lps[:12], first[:12]):
        ref = scipy.optimize.linprog(lp[0], A_ub=lp[1], b_ub=lp[2], bounds=lp[3], method="highs")
        assert ref.status == a.status == 0 and np.abs(a.x - ref.x).max() < 1e-9
