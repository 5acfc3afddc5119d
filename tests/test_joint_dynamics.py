"""Joint dynamics (damping D, Coulomb friction F, armature) in the law and the own plant, against
independent references:

* a one-joint robot whose plant equation I q̈ = τ − D q̇ − F ŝ is solved in closed form between
  events, under the law's held torques: stick, breakaway and slip, each event's time;
* the paper's arm with joint damping and friction: the error against the closed form of
  ë + Λ1 ė + Λ0 e = 0 and λ = λ_ref, on the fused path and on the plant's own Coulomb decisions;
* the config keys, and MuJoCo's implicit damping compensated at two timesteps.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

import flatforce as ff
from flatforce.app.cli import main
from flatforce.app.job import Job
from flatforce.errors import ConfigError, FlatforceError
from flatforce.model.joint_dynamics import JointDynamics, with_joint_dynamics

from conftest import ARM_URDF, ROOT, arm_systems
from test_paper import REF_LAMBDA, REF_X, closed_form_error

CONFIGS = ROOT / "configs"
I_ROTOR, D_J, F_J = 0.5, 0.2, 1.0  # the one-joint robot: inertia [kg m²], damping, Coulomb friction


def one_joint_robot(damping=D_J, friction=F_J) -> ff.Robot:
    """A disc turning about the vertical z axis (gravity along it exerts no torque):
    I q̈ = τ − D q̇ − F ŝ exactly."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j")
    model.appendBodyToJoint(j, pin.Inertia(1.0, np.zeros(3), np.diag([0.1, 0.1, I_ROTOR])), pin.SE3.Identity())
    model.damping[:], model.friction[:] = damping, friction
    model.effortLimit[:] = 100.0
    return ff.Robot(model, name="disc")


def exact_piece(tau, q0, v0, s, T):
    """State after T [s] of I q̈ = τ − D q̇ − F s from (q0, v0) (s = ±1 sliding, 0 stuck)."""
    if s == 0:
        return q0, 0.0
    a = D_J / I_ROTOR
    v_inf = (tau - F_J * s) / D_J
    v = v_inf + (v0 - v_inf) * np.exp(-a * T)
    return q0 + v_inf * T + (v0 - v_inf) * (1 - np.exp(-a * T)) / a, v


def exact_hold(tau, q0, v0, T, events, t0):
    """The Coulomb motion over a hold of constant τ from (q0, v0), its events appended as
    (t, kind): ``breakaway`` from rest, and where the motion comes to rest ``stick`` (|τ| ≤ F)
    or ``reversal`` (|τ| > F: it slips back at once)."""
    t, q, v = 0.0, q0, v0
    if v == 0.0:
        if abs(tau) <= F_J:
            return q, 0.0  # stuck over the whole hold (τ is constant)
        events.append((t0, "breakaway"))
    s = np.sign(v) if v != 0.0 else np.sign(tau)
    while True:
        q1, v1 = exact_piece(tau, q, v, s, T - t)
        if v1 * s > 0:
            return q1, v1
        tz = brentq(lambda h: exact_piece(tau, q, v, s, h)[1], 1e-300, T - t, xtol=1e-15, rtol=1e-15)
        q, v, t = exact_piece(tau, q, v, s, tz)[0], 0.0, t + tz
        if abs(tau) <= F_J:
            events.append((t0 + t, "stick"))
            return q, 0.0
        events.append((t0 + t, "reversal"))
        s = np.sign(tau)


def test_one_joint_sticks_breaks_away_and_slips_as_its_closed_form():
    """A law that knows no friction (compensation off) holds its torque over 10 ms (ZOH) on a
    plant with D = 0.2, F = 1: the joint sticks while |τ| ≤ F and slips otherwise.  Sample by
    sample from the plant's own state and the law's held τ, the closed form between events gives
    the state to 1e-9 and every breakaway and stop to 1e-9 s."""
    robot = one_joint_robot()
    law_robot = with_joint_dynamics(robot, "none")
    out = [ff.JointCoordinate("j", name="theta")]
    plant_sys, law_sys = ff.ConstrainedSystem(robot, [], out), ff.ConstrainedSystem(law_robot, [], out)
    ref = ff.Reference({"theta": ff.Sine(0.3, 0.5)})
    ctrl = ff.FlatController(law_sys, ref, ff.Gains.critical(4.0))
    hold = 0.01
    res = ff.simulate(plant_sys, ctrl, np.zeros(1), np.zeros(1), duration=3.0, dt=1e-3, control_period=hold)
    assert res.completed, res.message
    k = int(round(hold / 1e-3))
    events, worst_q, worst_v = [], 0.0, 0.0
    for i in range(0, res.t.size - k, k):
        q1, v1 = exact_hold(float(res.tau[i, 0]), res.q[i, 0], res.v[i, 0], hold, events, res.t[i])
        worst_q, worst_v = max(worst_q, abs(q1 - res.q[i + k, 0])), max(worst_v, abs(v1 - res.v[i + k, 0]))
    assert worst_q < 1e-9 and worst_v < 1e-9, (worst_q, worst_v)
    got = [(t, kind) for t, name, kind in res.friction_events]
    kinds = {kind for _, kind in got}
    assert {"breakaway", "stick"} <= kinds, got  # the plant both sticks and breaks away here
    assert len(events) == len(got), (events, got)
    for (te, ke), (tg, kg) in zip(events, got):
        assert abs(te - tg) < 1e-9 and ke == kg, (te, ke, tg, kg)
    stuck = np.flatnonzero(res.v[:, 0] == 0.0)
    assert stuck.size > 20  # exactly at rest while stuck, not creeping


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_arm_with_joint_friction_follows_the_closed_form(backend):
    """The paper's arm (n = 2, r = 1, l = 2) with damping 0.5/0.3 N m s/rad and Coulomb friction
    1.0/0.8 N m: the law compensates them, the error follows the closed form to 1e-9 and the
    force λ = λ_ref to 1e-8 N through the joints' reversals (the fused path, where the plant takes
    the law's ŝ, and the plant's own Coulomb decisions with events); a law without the
    compensation is off by more than 1 cm."""
    arm = with_joint_dynamics(ff.Robot.from_urdf(ARM_URDF), {"joint1": {"damping": 0.5, "friction": 1.0},
                                                               "joint2": {"damping": 0.3, "friction": 0.8}})  # fmt: skip
    full = arm_systems(arm)[0]
    ref = ff.Reference({"x": REF_X}, {"line": REF_LAMBDA})
    q0, v0 = ff.initial_state(full, ref, psi_offset=[0.08], velocity="zero", branch={"joint2": "positive"})
    duration = 10.0 if backend == "compiled" else 2.2
    ctrl = ff.FlatController(full, ref, ff.Gains.critical(5.0), backend=backend)
    res = ff.simulate(full, ctrl, q0, v0, duration=duration, dt=1e-3)
    assert res.completed, res.message
    e_cf = closed_form_error(res.t, 0.08, -REF_X.derivatives(0.0)[1], 5.0, 1.0)
    assert np.abs(res.e[:, 0] - e_cf).max() < 1e-9
    assert np.abs(res.lam[:, 0] - REF_LAMBDA(res.t)).max() < 1e-8
    assert np.abs(np.diff(np.sign(res.v), axis=0)).sum() >= 4  # the joints reverse: the friction's sign flips
    if backend == "numpy":  # the plant decided its modes itself: the reversals are its events
        assert any(kind == "reversal" for _, _, kind in res.friction_events)
    bare = ff.FlatController(arm_systems(ff.Robot.from_urdf(ARM_URDF))[0], ref, ff.Gains.critical(5.0))
    off = ff.simulate(full, bare, q0, v0, duration=min(3.2, duration), dt=1e-3)
    assert np.abs(off.e[:, 0] - e_cf[: off.t.size]).max() > 1e-2


def test_plant_at_rest_sticks_within_its_friction_and_slips_beyond():
    """The plant's at-rest decision against the one-joint closed form: |τ| ≤ F sticks (q̈ = 0, the
    stick torque equals τ), |τ| > F slips with q̈ = (τ − F sign τ)/I."""
    sysm = ff.ConstrainedSystem(one_joint_robot(), [], [ff.JointCoordinate("j")])
    plant = ff.Plant(sysm)
    for tau in (0.3, -0.99, 1.5, -2.5):
        ps = plant.accel(np.zeros(1), np.zeros(1), np.array([tau]))
        expected = 0.0 if abs(tau) <= F_J else (tau - F_J * np.sign(tau)) / I_ROTOR
        assert ps.qdd[0] == pytest.approx(expected, abs=1e-14)
        if abs(tau) <= F_J:
            assert plant.last_modes.joints[0] == 0 and plant.stick_force[0] == pytest.approx(-tau, abs=1e-14)


def test_a_one_joint_robots_kernels_take_the_layout_every_robots_do():
    """A 6 × 1 J_w is C- and F-contiguous at once and numba would type it C, compiling every
    kernel a second time for a one-joint robot: the evaluator hands the kernels a Fortran
    buffer, typed as the arm's J_w is, that holds Pinocchio's J_w after every pass."""
    import numba
    import pinocchio as pin

    ev = ff.ConstrainedSystem(one_joint_robot(), [], [ff.JointCoordinate("j")]).evaluator
    arm = arm_systems(ff.Robot.from_urdf(ARM_URDF))[0].evaluator
    assert numba.typeof(ev.Jw) == numba.typeof(arm.Jw) and numba.typeof(arm.Jw).layout == "F"
    assert not ev.in_place and arm.in_place
    for q in (0.3, -1.2):
        ev.pinocchio_pass(np.array([q]))
        data = ev.model.createData()
        pin.computeJointJacobians(ev.model, data, np.array([q]))
        assert np.array_equal(ev.Jw[:, 0], data.J.ravel()) and ev.Jw[:, 1].tolist() == [0.0] * 6


def test_joint_dynamics_keys_and_errors():
    """robot.joint_dynamics: urdf keeps the URDF's (the Panda's damping), none removes them,
    a mapping overrides a joint; unknown joints and negative values are refused by name."""
    panda = Job.from_file(CONFIGS / "panda_wipe.yaml")
    jd = JointDynamics.of(panda.system.model)
    assert jd.active and jd.damping.max() == pytest.approx(0.003)  # its URDF: 0.003 N m s/rad per arm joint
    assert panda.controller._jd is not None
    none = Job.from_file(CONFIGS / "panda_wipe.yaml", ["robot.joint_dynamics=none"])
    assert not JointDynamics.of(none.system.model).active and none.controller._jd is None
    one = Job.from_file(CONFIGS / "paper_full.yaml", ["robot.joint_dynamics.joint2.friction=0.7"])
    assert JointDynamics.of(one.system.model).friction.tolist() == [0.0, 0.7]
    with pytest.raises(ConfigError, match="unknown joint 'elbow'"):
        Job.from_file(CONFIGS / "paper_full.yaml", ["robot.joint_dynamics.elbow.damping=1"])
    with pytest.raises(ConfigError, match="damping"):
        Job.from_file(CONFIGS / "paper_full.yaml", ["robot.joint_dynamics.joint1.damping=-1"])
    with pytest.raises(FlatforceError, match="rest_speed"):
        ff.FlatController(one.system, one.reference, one.controller.gains, rest_speed=-1.0)


def test_mujoco_damping_compensated_at_two_timesteps():
    """The paper's arm in MuJoCo with 2 N m s/rad of damping on both joints: MuJoCo integrates it
    implicitly, so the law compensates D (q̇ + h q̈*).  At h = 1 ms and 0.5 ms the force error after
    the transient is within 10 % of the arm without damping (measured 5.5e-4 vs 5.5e-4 N at 1 ms);
    the naive D q̇ is worse, and no compensation is off by over 0.3 N."""
    pytest.importorskip("mujoco")
    D = ["robot.joint_dynamics.joint1.damping=2.0", "robot.joint_dynamics.joint2.damping=2.0"]

    def force_error(h, extra):
        job = Job.from_file(CONFIGS / "paper_full.yaml", ["simulation.engine=mujoco", "simulation.duration=3.0",
                                                          f"simulation.mujoco.timestep={h}", f"simulation.dt={h}", *extra])  # fmt: skip
        res = job.simulate()
        assert res.completed, res.message
        return np.abs(res.lambda_hat - res.lambda_hat_ref)[res.t >= 2.0].max()

    for h in (1e-3, 5e-4):
        base, implicit = force_error(h, []), force_error(h, D)
        naive = force_error(h, D + ["compensation.damping_timestep=0"])
        assert implicit < 1.1 * base + 1e-5 and naive > implicit, (h, base, implicit, naive)
    assert force_error(1e-3, D + ["compensation.joint_dynamics=false"]) > 0.3


def test_mujoco_joint_friction_sticks_in_one_step(tmp_path):
    """MuJoCo's ``frictionloss`` with flatforce's default solver parameters is Coulomb's friction on
    its velocity step: MuJoCo's own reference acceleration of each friction row is −q̇/h
    (``efc_aref``, read back after a step: b = 1/h, and (1 − 1e-6)/h under ``discrete``), in the
    plant and in the MJCF ``export-mujoco`` writes.  The
    paper's arm with 0.5 N m of friction and 2 N m s/rad of damping on both joints, whose joints
    reverse at 2.54 s and 3.0 s: with the law's ŝ = sign(q̇ + h q̈*) the force error after 2 s is
    within 10 % of the arm without joint dynamics (measured 5.52e-4 against 5.51e-4 N); MuJoCo's
    default soft friction rows are off by over 0.1 N (measured 1.3 N)."""
    mujoco = pytest.importorskip("mujoco")
    JD = ["robot.joint_dynamics.all.friction=0.5", "robot.joint_dynamics.all.damping=2.0"]
    plants = {}
    for integrator, b in (("implicitfast", 1e3), ("discrete", 1e9 / (1 + 1e6))):
        job = Job.from_file(CONFIGS / "paper_full.yaml", JD + [f"simulation.mujoco.integrator={integrator}"])
        plant = plants[integrator] = job.mujoco_plant()
        plant.reset(job.q0, job.v0)
        mujoco.mj_step(plant.m, plant.d)
        d = plant.d
        rows = np.flatnonzero(d.efc_type == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
        assert rows.size == 2
        np.testing.assert_allclose(d.efc_aref[rows], -b * d.efc_vel[rows], rtol=1e-12, atol=0.0)
    out = tmp_path / "arm.xml"  # the exported MJCF carries the same friction rows
    assert main(["export-mujoco", str(CONFIGS / "paper_full.yaml"), "-o", str(out), *(x for s in JD for x in ("--set", s))]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    for name in ("dof_frictionloss", "dof_damping", "dof_solref", "dof_solimp"):
        np.testing.assert_array_equal(getattr(m, name), getattr(plants["implicitfast"].m, name), err_msg=name)

    def force_error(extra):
        res = Job.from_file(CONFIGS / "paper_full.yaml", ["simulation.engine=mujoco", "simulation.duration=3.0", *extra]).simulate()
        assert res.completed, res.message
        return np.abs(res.lambda_hat - res.lambda_hat_ref)[res.t >= 2.0].max()

    base, comp = force_error([]), force_error(JD)
    assert comp < 1.1 * base + 1e-5, (base, comp)
    soft = force_error(JD + ["simulation.mujoco.frictionloss_solref=[0.02,1]",
                             "simulation.mujoco.frictionloss_solimp=[0.9,0.95,0.001,0.5,2]"])  # fmt: skip
    assert soft > 0.1, soft


def test_many_joints_at_rest_take_their_consistent_coulomb_modes():
    """Talos standing on a plant 5 % heavier than the law's model (so the plant decides its joints'
    Coulomb modes itself: 20 joints with friction, all at rest): the modes it returns satisfy
    Coulomb's conditions, which characterize the unique solution of the convex problem (a stuck
    joint's force within ±F_j, a slipping one accelerating along its slip), at every call; the
    slip-first active set alone left a joint slipping against its own acceleration here
    (0.18 rad/s² against), which chattered (16 events in 0.1 s)."""
    job = Job.from_file(CONFIGS / "talos_stand.yaml", ["simulation.duration=0.1", "plant.mass_scale=1.05"])
    plant = ff.Plant(job.plant.system, baumgarte=10.0)
    tau = job.controller(0.0, job.q0, job.v0).tau
    first = None
    for _ in range(2):  # the first call and one warm-started from its modes agree
        ps = plant.accel(job.q0, job.v0, tau)
        m, cd = plant.last_modes.joints, plant.coulomb
        stuck = m == 0
        assert stuck.any() and (~stuck).any()
        assert (np.abs(plant.stick_force[stuck]) <= plant._Fc[stuck] * (1 + 1e-12)).all()
        assert (ps.qdd[cd][~stuck] * m[~stuck] > 0).all()
        first = ps.qdd.copy() if first is None else first
        np.testing.assert_allclose(ps.qdd, first, atol=1e-12)
    res = job.simulate()
    assert res.completed and len(res.friction_events) <= 5, res.friction_events


def test_the_compiled_solve_with_stuck_joints_and_a_slipping_contact_is_the_numpy_one():
    """xarm7_table: Coulomb joints from its URDF and a tool sliding on its table (μ = 0.3).  With
    joints stuck and the contact slipping (its friction −μ f_n ŝ through J_eff in the force
    columns only) the compiled solve on the free coordinates is the NumPy KKT solve with the stuck
    joints' rows: q̈, λ, the stick forces (f_j = (M q̈ − J_effᵀλ − τ + H + F ŝ)_j) and their ratio to
    1e-12 relative, at random states, stuck sets and sliding directions; a stuck contact leaves it
    to the NumPy solve (its rows and the split LP)."""
    from flatforce.model.dynamics import FrictionModes

    job = Job.from_file(CONFIGS / "xarm7_table.yaml", ["simulation.duration=0.1"])
    fast, slow = ff.Plant(job.system), ff.Plant(job.system)
    slow._compiled_stuck = None
    assert fast._compiled_stuck is not None and fast.sliding and fast.coulomb.size
    rng = np.random.default_rng(11)
    nc, K = fast.coulomb.size, len(fast.sliding)
    solved, solve = [], fast._stuck_compiled
    fast._stuck_compiled = lambda *a: solved.append(solve(*a)) or solved[-1]
    tau0 = job.controller(0.0, job.q0, job.v0).tau
    for trial in range(10):
        q = job.q0 + rng.normal(scale=0.05, size=fast.n)
        v, tau = rng.normal(scale=0.1, size=fast.n), tau0 + rng.normal(scale=2.0, size=fast.n)
        joints = rng.choice([-1.0, 0.0, 1.0], size=nc)
        joints[trial % nc] = 0.0  # (one stuck at least)
        stuck_contact = trial >= 8
        dirs = rng.normal(size=(K, 3))
        dirs[:, 2] = 0.0  # (in the table's plane)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        modes = FrictionModes(joints, np.zeros(K) if stuck_contact else np.ones(K), dirs)
        out = []
        for p in (fast, slow):
            M = pin.crba(p.model, p.data, q).copy()
            h = pin.nonLinearEffects(p.model, p.data, q, v).copy()
            p.evaluator.evaluate(q, v)
            motion = p.contact_motion()
            vdir = np.array([p._tangent[k] @ (motion[k][0] @ v) for k in range(K)])
            vdir /= np.linalg.norm(vdir, axis=1, keepdims=True)
            base = tau - (p._D * v if p._D is not None else 0.0)
            ps = p._with_modes(q, v, base, M, h, modes, motion, vdir, np.ones(K, bool))
            out.append((ps.buf.copy(), p.stick_force.copy(), p.stick_ratio, p.contact_stick.copy()))
        (a, fa, ra, ca), (b, fb, rb, cb) = out
        assert np.abs(a - b).max() < 1e-12 * max(1.0, np.abs(b).max()), trial
        assert np.abs(fa - fb).max() < 1e-12 * max(1.0, np.abs(fb).max()) and ra == pytest.approx(rb, rel=1e-10), trial
        np.testing.assert_array_equal(ca, cb)
    assert len(solved) == 8 and all(ps is not None for ps in solved)  # (the kernel solved the slipping ones, not the stuck)


def test_the_compiled_solve_with_stuck_joints_is_the_numpy_one():
    """With joints alone, a stuck joint's row q̈_j = 0 removes its coordinate: the compiled solve
    (``plant_stuck_joints``) on the free coordinates gives the full NumPy KKT solve's q̈, λ and
    stick forces (f_j = (M q̈ − Jᵀλ − τ + H + F ŝ)_j) to 1e-12 relative, on Talos (20 Coulomb joints,
    the soles' 12 rows) at random states and stuck sets, some joints slipping and some released;
    where the stuck rows and the constraints are dependent it hands back to the NumPy solve."""
    job = Job.from_file(CONFIGS / "talos_stand.yaml", ["simulation.duration=0.1", "plant.mass_scale=1.05"])
    fast, slow = ff.Plant(job.plant.system), ff.Plant(job.plant.system)
    slow._compiled_stuck = None
    assert fast._compiled_stuck is not None
    rng = np.random.default_rng(8)
    nc = fast.coulomb.size
    from flatforce.model.dynamics import FrictionModes

    solved, solve = [], fast._stuck_compiled
    fast._stuck_compiled = lambda *a: solved.append(solve(*a)) or solved[-1]

    for _ in range(8):
        q = job.plant.system.robot.integrate(job.q0, rng.normal(scale=0.05, size=fast.n))
        v, tau = rng.normal(scale=0.1, size=fast.n), job.controller(0.0, job.q0, job.v0).tau + rng.normal(scale=2.0, size=fast.n)
        joints = rng.choice([-1.0, 0.0, 1.0], size=nc)
        released = (rng.random(nc) < 0.2) & (joints != 0)
        modes = FrictionModes(joints, np.zeros(0), np.zeros((0, 3)))
        out = []
        for p in (fast, slow):
            M = pin.crba(p.model, p.data, q).copy()
            h = pin.nonLinearEffects(p.model, p.data, q, v).copy()
            p.evaluator.evaluate(q, v)
            base = tau - p._D * v
            ps = p._with_modes(q, v, base, M, h, modes, [], np.zeros((0, 3)), np.zeros(0, bool), released=(released, np.zeros(0, bool)))
            out.append((ps.buf.copy(), p.stick_force.copy(), p.stick_ratio))
        (a, fa, ra), (b, fb, rb) = out
        assert np.abs(a - b).max() < 1e-12 * max(1.0, np.abs(b).max())
        assert np.abs(fa - fb).max() < 1e-12 * max(1.0, np.abs(fb).max()) and ra == pytest.approx(rb, rel=1e-10)
    assert len(solved) == 8 and all(ps is not None for ps in solved)  # (the kernel solved every one)
    # the paper's arm on its line with both joints stuck: no free coordinate is left for the line's
    # row (its force and the stick forces are not unique): the NumPy solve picks them
    arm = with_joint_dynamics(ff.Robot.from_urdf(ARM_URDF), {"joint1": {"friction": 1.0}, "joint2": {"friction": 0.8}})
    p = ff.Plant(arm_systems(arm)[0])
    q = ff.initial_state(arm_systems(arm)[0], ff.Reference({"x": REF_X}, {"line": REF_LAMBDA}), branch={"joint2": "positive"})[0]
    v = np.zeros(2)
    M, h = pin.crba(p.model, p.data, q).copy(), pin.nonLinearEffects(p.model, p.data, q, v).copy()
    p.evaluator.evaluate(q, v)
    both = FrictionModes(np.zeros(2), np.zeros(0), np.zeros((0, 3)))
    assert p._compiled_stuck is not None
    assert p._stuck_compiled(v, np.zeros(2), M, h, both, np.zeros(2, bool), np.ones(2, bool), p.evaluator.J) is None
    ps = p._with_modes(q, v, np.zeros(2), M, h, both, [], np.zeros((0, 3)), np.zeros(0, bool))
    assert np.abs(ps.qdd).max() < 1e-12 and p._kkt_null is not None
