"""Coulomb sliding friction at contacts (a one-row contact with ``friction``), against
independent references:

* a point mass on a table: the closed form of m ẍ = τ_x − μ f_n ŝ between events under the law's
  held efforts, through stick, breakaway, slip and reversal, each event's time;
* J_eff's friction rows against finite differences of the contact point (virtual work), and the
  drift J̇_p q̇ against a central difference of J_p along q̇; the compiled law against its NumPy
  oracle;
* the paper's arm sliding on its line at μ = 0.3, fully and under-actuated: the error against the
  closed form, the force against its reference (or the law's prediction), through reversals.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import flatforce as ff
from flatforce.model.sliding import effective_jacobian, frame_motion, sliding_contacts

from test_paper import REF_LAMBDA, REF_X, closed_form_error

MASS, MU, G = 2.0, 0.3, 9.81


def point_mass() -> ff.Robot:
    """A 2 kg point on prismatic x and z joints, its frame ``p``; gravity −z."""
    model = pin.Model()
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "x")
    jz = model.addJoint(jx, pin.JointModelPZ(), pin.SE3.Identity(), "z")
    model.appendBodyToJoint(jz, pin.Inertia(MASS, np.zeros(3), 1e-3 * np.eye(3)), pin.SE3.Identity())
    model.addFrame(pin.Frame("p", jz, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    model.effortLimit[:] = 1e3
    return ff.Robot(model, name="point")


def table(mu):
    return ff.FramePosition("p", axes=[[0, 0, 1]], target=0.0, name="table", contact=ff.Contact(normal=(0, 0, 1), friction=mu))


def exact_hold(tau_x, fn, x0, v0, T, events, t0):
    """m ẍ = τ_x − μ f_n ŝ over a hold of constant efforts: (x, v) after T, events (t, kind)."""
    bound = MU * fn
    t, x, v = 0.0, x0, v0
    if v == 0.0:
        if abs(tau_x) <= bound:
            return x, 0.0
        events.append((t0, "breakaway"))
    s = np.sign(v) if v != 0.0 else np.sign(tau_x)
    while True:
        a = (tau_x - bound * s) / MASS
        x1, v1 = x + v * (T - t) + 0.5 * a * (T - t) ** 2, v + a * (T - t)
        if v1 * s > 0:
            return x1, v1
        tz = -v / a
        x, v, t = x + v * tz + 0.5 * a * tz**2, 0.0, t + tz
        if abs(tau_x) <= bound:
            events.append((t0 + t, "stick"))
            return x, 0.0
        events.append((t0 + t, "reversal"))
        s = np.sign(tau_x)


def test_point_mass_sticks_breaks_away_and_slips_as_its_closed_form():
    """A law that knows no friction holds its efforts over 10 ms on a table with μ = 0.3 (f_n
    ≈ 24 N tracked): the point sticks while |τ_x| ≤ μ f_n, slips otherwise and reverses.  From the
    plant's own state and the law's held efforts, the closed form gives x, ẋ to 1e-9 and every
    stick, breakaway and reversal to 1e-9 s."""
    robot = point_mass()
    x = ff.JointCoordinate("x", name="x")
    plant_sys = ff.ConstrainedSystem(robot, [table(MU)], [x])
    law_sys = ff.ConstrainedSystem(robot, [table(None)], [x])
    ref = ff.Reference({"x": ff.Sine(0.05, 1.0)}, {"table": ff.Constant(MASS * G + 5.0)})
    ctrl = ff.FlatController(law_sys, ref, ff.Gains.critical(6.0))
    hold = 0.01
    res = ff.simulate(plant_sys, ctrl, np.zeros(2), np.zeros(2), duration=2.0, dt=1e-3, control_period=hold)
    assert res.completed, res.message
    k = int(round(hold / 1e-3))
    events, wq, wv = [], 0.0, 0.0
    for i in range(0, res.t.size - k, k):
        fn = MASS * G - res.tau[i, 1]  # z at rest on the table: m z̈ = τ_z − m g + f_n = 0
        assert res.lam[i, 0] == pytest.approx(fn, abs=1e-9)
        x1, v1 = exact_hold(res.tau[i, 0], fn, res.q[i, 0], res.v[i, 0], hold, events, res.t[i])
        wq, wv = max(wq, abs(x1 - res.q[i + k, 0])), max(wv, abs(v1 - res.v[i + k, 0]))
    assert wq < 1e-9 and wv < 1e-9, (wq, wv)
    got = [(t, kind) for t, _, kind in res.friction_events]
    assert {"breakaway", "stick"} <= {kind for _, kind in got}, got
    assert len(events) == len(got), (events, got)
    for (te, ke), (tg, kg) in zip(events, got):
        assert abs(te - tg) < 1e-9 and ke == kg, (te, ke, tg, kg)
    assert np.count_nonzero(res.v[:, 0] == 0.0) > 10  # exactly at rest while stuck


def test_point_mass_at_rest_decides_stick_or_slip():
    """The plant's decision at rest: |τ_x| ≤ μ f_n sticks with the stick force −τ_x, beyond it
    slips with ẍ = (τ_x − μ f_n sign τ_x)/m."""
    plant = ff.Plant(ff.ConstrainedSystem(point_mass(), [table(MU)], [ff.JointCoordinate("x")]), baumgarte=0.0)
    fn = MASS * G
    for tau_x in (1.0, -5.8, 6.0, -9.0):
        ps = plant.accel(np.zeros(2), np.zeros(2), np.array([tau_x, 0.0]))
        assert ps.lam[0] == pytest.approx(fn, abs=1e-12)
        stuck = abs(tau_x) <= MU * fn
        expected = 0.0 if stuck else (tau_x - MU * fn * np.sign(tau_x)) / MASS
        assert ps.qdd[0] == pytest.approx(expected, abs=1e-12)
        assert (plant.last_modes.contacts[0] == 0) == stuck
        if stuck:
            assert plant.contact_stick_force[0, 0] == pytest.approx(-tau_x, abs=1e-12)


def test_effective_jacobian_and_drift_against_finite_differences(ur5):
    """On ur5's tool frame: J_eff's friction row is the virtual work of −μ σ ŝ along the point's
    finite-difference displacement, J̇_p q̇ the central difference of J_p along q̇ (1e-6 rel.)."""
    f = ff.FramePosition("tool0", axes=[[0, 0, 1]], target=0.4, name="table", contact=ff.Contact(normal=(0, 0, 1), friction=0.4))
    sysm = ff.ConstrainedSystem(ur5, [f], [ff.FramePosition("tool0", axes=[[1, 0, 0], [0, 1, 0]], name="xy"),
                                           ff.FrameOrientation("tool0", name="R")])  # fmt: skip
    c = sliding_contacts(sysm.constraints)[0]
    model, data = ur5.model, ur5.model.createData()
    rng = np.random.default_rng(4)
    for _ in range(3):
        q, v = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit), rng.normal(size=6)  # (seeded)
        st = sysm.kinematics(q, v, data, backend="numpy")
        Jp, acc, Jw = frame_motion(model, data, c.frame_id)
        s = np.array([0.6, -0.8, 0.0])
        Je = effective_jacobian([c], st.J_phi, [(Jp, acc, Jw)], [s])
        eps = 1e-7

        def p(qq):
            pin.framesForwardKinematics(model, data, qq)
            return data.oMf[c.frame_id].translation.copy()

        for dq in rng.normal(size=(3, 6)):
            dp = (p(pin.integrate(model, q, eps * dq)) - p(pin.integrate(model, q, -eps * dq))) / (2 * eps)
            dphi = dp[2]
            assert Je[0] @ dq == pytest.approx(dphi - c.mu * c.sigma * (s @ dp), rel=1e-6, abs=1e-9)

        def Jpf(qq):
            pin.computeJointJacobians(model, data, qq)
            pin.updateFramePlacements(model, data)
            return pin.getFrameJacobian(model, data, c.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3].copy()

        dJ = (Jpf(pin.integrate(model, q, eps * v)) - Jpf(pin.integrate(model, q, -eps * v))) / (2 * eps)
        np.testing.assert_allclose(acc, dJ @ v, rtol=1e-6, atol=1e-7)


def test_compiled_law_equals_its_numpy_oracle_with_friction(ur5):
    """ur5 sliding its tool on a table at μ = 0.4 with joint damping and friction: the compiled
    step (J_eff and the joint dynamics in one kernel) equals the NumPy law to 1e-10 relative, at
    moving states and at rest (ŝ from the commanded acceleration)."""
    robot = ff.with_joint_dynamics(ur5, {"all": {"damping": 0.5, "friction": 1.0}})
    f = ff.FramePosition("tool0", axes=[[0, 0, 1]], target=0.3, name="table", contact=ff.Contact(normal=(0, 0, 1), friction=0.4))
    sysm = ff.ConstrainedSystem(robot, [f], [ff.FramePosition("tool0", axes=[[1, 0, 0], [0, 1, 0]], name="xy"),
                                             ff.FrameOrientation("tool0", name="R")])  # fmt: skip
    rows = sysm.output_rows
    ref = ff.Reference({r: ff.Sine(0.1, 0.5, offset=0.3) if i == 0 else ff.Constant(0.1 * i) for i, r in enumerate(rows)},
                       {"table": ff.Constant(10.0)})  # fmt: skip
    rng = np.random.default_rng(1)
    a = ff.FlatController(sysm, ref, ff.Gains.critical(5.0), q_split=robot.q_reference)
    b = ff.FlatController(sysm, ref, ff.Gains.critical(5.0), q_split=robot.q_reference, backend="numpy")
    for k in range(4):
        q = pin.integrate(robot.model, robot.q_reference, rng.normal(scale=0.3, size=6))
        v = rng.normal(size=6) if k else np.zeros(6)
        x, y = a(0.2, q, v), b(0.2, q, v)
        assert np.abs(x.tau - y.tau).max() <= 1e-10 * max(1.0, np.abs(y.tau).max())
        assert np.abs(x.lambda_expected - y.lambda_expected).max() <= 1e-10 * max(1.0, np.abs(y.lambda_expected).max())


def arm_line(mu, normal_z):
    line = ff.FramePosition("tip", axes=[[0, 0, -1]], target=1.2, name="line", contact=ff.Contact(normal=(0, 0, normal_z), friction=mu))
    return line, ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")


@pytest.mark.parametrize("actuated", [None, ["joint1"]], ids=["full", "under"])
def test_arm_sliding_with_friction_follows_the_closed_form(arm, actuated):
    """The paper's arm with its tip sliding on the line at μ = 0.3 and reversing every 2 s: the law
    with J_eff follows the closed form to 1e-9, and the plant's force equals the law's (the
    tracked reference, fully actuated) to 1e-8 N, on the fused path (the plant takes the law's ŝ)
    and (fully actuated) with the NumPy law, where the plant decides the reversal itself (an event).
    The frictionless law is off by over 1 cm and 0.3 N."""
    nz = -1 if actuated is None else 1  # the side of the line that pushes: λ > 0 (full), < 0 (passive elbow)
    plant_sys = ff.ConstrainedSystem(arm, list(arm_line(0.3, nz)[:1]), [arm_line(0.3, nz)[1]], actuated=actuated)
    law0 = ff.ConstrainedSystem(arm, list(arm_line(None, nz)[:1]), [arm_line(None, nz)[1]], actuated=actuated)
    ref = ff.Reference({"x": REF_X}, {"line": REF_LAMBDA} if actuated is None else {})
    q0, v0 = ff.initial_state(plant_sys, ref, psi_offset=[0.08], velocity="zero", branch={"joint2": "positive"})
    e_cf = closed_form_error(np.arange(0, 3101) * 1e-3, 0.08, -REF_X.derivatives(0.0)[1], 5.0, 1.0)
    res = ff.simulate(plant_sys, ff.FlatController(plant_sys, ref, ff.Gains.critical(5.0)), q0, v0, duration=3.1)
    assert res.completed, res.message
    assert np.abs(res.e[:, 0] - e_cf).max() < 1e-9
    assert np.abs(res.lam - res.lambda_expected).max() < 1e-8
    if actuated is None:
        assert np.abs(res.lam[:, 0] - REF_LAMBDA(res.t)).max() < 1e-8
    assert [round(t) for t in res.sliding["line"]["reversals"]] == [1, 3] and res.sliding["line"]["stuck_time"] == 0.0
    if actuated is None:  # the NumPy law: the plant decides its modes itself, a reversal is its event
        own = ff.simulate(plant_sys, ff.FlatController(plant_sys, ref, ff.Gains.critical(5.0), backend="numpy"), q0, v0,
                          duration=1.5)  # fmt: skip
        assert np.abs(own.e[:, 0] - e_cf[: own.t.size]).max() < 1e-9 and np.abs(own.lam - own.lambda_expected).max() < 1e-8
        reversals = [t for t, _, kind in own.friction_events if kind == "reversal"]
        assert len(reversals) == 1 and abs(reversals[0] - 1.0) < 1e-2, own.friction_events
    off = ff.simulate(plant_sys, ff.FlatController(law0, ref, ff.Gains.critical(5.0)), q0, v0, duration=2.0)
    assert np.abs(off.e[:, 0] - e_cf[: off.t.size]).max() > 1e-2
    assert np.abs(off.lam - off.lambda_expected).max() > 0.3


class ArmPlant:
    """The paper's arm written out for this test (unit point masses at the elbow and the tip, 1 m
    links, both joints about −y; tip (x, z) = (s1 + s12, −(c1 + c12))), its tip on the line
    z = −1.2 with Coulomb sliding friction μ and joint damping D and Coulomb friction F:

        M q̈ + h + D q̇ + F sign q̇ = τ + Jφᵀ λ − μ σ λ sign(ẋ) J_x,   Jφ q̈ + J̇φ q̇ = 0,

    φ = c1 + c12 − 1.2 (the row's axis −z, the line pushing along n = −z: σ = 1, f_n = λ)."""

    def __init__(self, mu, D, F, g=9.81):
        self.mu, self.D, self.F, self.g = mu, np.asarray(D, float), np.asarray(F, float), g

    def accel(self, q, v, tau):
        q1, q2 = q
        c2, s2 = np.cos(q2), np.sin(q2)
        s1, s12, c1, c12 = np.sin(q1), np.sin(q1 + q2), np.cos(q1), np.cos(q1 + q2)
        M = np.array([[3 + 2 * c2, 1 + c2], [1 + c2, 1.0]])
        h = np.array([-s2 * (2 * v[0] * v[1] + v[1] ** 2), s2 * v[0] ** 2])
        h += self.g * np.array([2 * s1 + s12, s12]) + self.D * v + self.F * np.sign(v)
        Jphi = np.array([-s1 - s12, -s12])
        dphi = -c1 * v[0] ** 2 - c12 * (v[0] + v[1]) ** 2
        Jx = np.array([c1 + c12, c12])
        xdot = Jx @ v
        Jeff = Jphi - self.mu * np.sign(xdot) * Jx
        K = np.block([[M, -Jeff[:, None]], [Jphi[None, :], np.zeros((1, 1))]])
        sol = np.linalg.solve(K, np.concatenate([tau - h, [-dphi]]))
        return sol[:2], sol[2], xdot


def test_arm_with_joint_and_sliding_friction_in_an_independent_plant(arm):
    """flatforce's law (compiled) drives the arm plant written above, integrated by DOP853 at 1e-12
    with every sign change of q̇1, q̇2 and ẋ an event: with joint damping 0.5/0.3, joint friction
    1.0/0.8 N m and μ = 0.3 on the line, the error follows the closed form to 1e-10 and λ = λ_ref
    to 1e-10 N through the reversals (measured 6.6e-12 and 7e-15; the law's model is flatforce's,
    the plant is not)."""
    from scipy.integrate import solve_ivp

    robot = ff.with_joint_dynamics(arm, {"joint1": {"damping": 0.5, "friction": 1.0}, "joint2": {"damping": 0.3, "friction": 0.8}})
    sysm = ff.ConstrainedSystem(robot, [arm_line(0.3, -1)[0]], [arm_line(0.3, -1)[1]])
    ref = ff.Reference({"x": REF_X}, {"line": REF_LAMBDA})
    q0, v0 = ff.initial_state(sysm, ref, psi_offset=[0.08], velocity="zero", branch={"joint2": "positive"})
    ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(5.0))
    plant = ArmPlant(0.3, [0.5, 0.3], [1.0, 0.8])

    def rhs(t, y):
        q, v = y[:2], y[2:]
        a, _, _ = plant.accel(q, v, ctrl(t, q, v).tau)
        return np.concatenate([v, a])

    def crossing(i):
        def ev(t, y):
            return y[2 + i] if i < 2 else plant.accel(y[:2], y[2:], np.zeros(2))[2]
        ev.terminal = True
        return ev

    events = [crossing(i) for i in range(3)]
    t, y, T = 0.0, np.concatenate([q0, v0]), 4.0
    ts, ys = [], []
    y = y + np.array([0, 0, 1e-15, -1e-15])  # off the exact rest of the start: the signs defined
    grid = np.linspace(0.0, T, 401)
    while t < T - 1e-12:
        sol = solve_ivp(rhs, (t, T), y, method="DOP853", rtol=1e-12, atol=1e-12, events=events, dense_output=True)
        t_end = sol.t[-1]
        inside = grid[(grid >= t) & (grid <= t_end)]
        ts += list(inside)
        ys += [sol.sol(s) for s in inside]
        grid = grid[grid > t_end]
        t, y = t_end, sol.y[:, -1].copy()
        if sol.status == 1:  # an event: step just past it, where the sign is the new one
            y = sol.sol(min(t + 1e-10, T))
            t = min(t + 1e-10, T)
    ts, ys = np.array(ts), np.array(ys)
    e = np.array([ctrl(s, x[:2], x[2:]).e[0] for s, x in zip(ts, ys)])
    lam = np.array([plant.accel(x[:2], x[2:], ctrl(s, x[:2], x[2:]).tau)[1] for s, x in zip(ts, ys)])
    e_cf = closed_form_error(ts, 0.08, -REF_X.derivatives(0.0)[1], 5.0, 1.0)
    assert np.abs(e - e_cf).max() < 1e-10
    assert np.abs(lam - REF_LAMBDA(ts)).max() < 1e-10


def test_painleve_ratio_and_check(tmp_path, capsys):
    """The Painlevé ratio along paper_full_friction's plan against the hand-written arm's
    (Jφ M⁻¹ J_effᵀ)/(Jφ M⁻¹ Jφᵀ) (1e-12); ``check`` passes at μ = 0.3 (ratio ≥ 0.899) and fails at
    μ = 3, naming the contact, the time and the sliding direction; ``plan`` lists each reversal
    with τ̄'s jump and writes the sliding direction, the friction force and the ratio."""
    from flatforce.app.cli import main
    from flatforce.app.job import Job
    from flatforce.planning.friction import sliding_along

    from conftest import ROOT

    cfg = ROOT / "configs" / "paper_full_friction.yaml"
    job = Job.from_file(cfg)
    p = job.plan()
    sl = sliding_along(job.system, p)[0]
    for k in range(0, p.t.size, 97):
        q1, q2 = p.q[k]
        M = np.array([[3 + 2 * np.cos(q2), 1 + np.cos(q2)], [1 + np.cos(q2), 1.0]])
        Jphi = np.array([-np.sin(q1) - np.sin(q1 + q2), -np.sin(q1 + q2)])
        Jx = np.array([np.cos(q1) + np.cos(q1 + q2), np.cos(q1 + q2)])
        s = sl.direction[k, 0]
        MiJ = np.linalg.solve(M, Jphi)
        expected = ((Jphi - 0.3 * s * Jx) @ MiJ) / (Jphi @ MiJ)
        assert sl.painleve[k] == pytest.approx(expected, abs=1e-12)
    assert len(sl.reversals) == 5 and all(2.0 < d < 5.0 for _, d in sl.reversals)  # ≈ 2 μ λ |J_x|
    assert main(["check", str(cfg)]) == 0
    assert "min Painleve ratio 0.899" in capsys.readouterr().out
    assert main(["check", str(cfg), "--set", "constraints[0].contact.friction=3.0"]) == 1
    out = capsys.readouterr().out
    assert "line: Painleve ratio -0.00684 <= 0.05 at t = 2.995 s sliding along [-1.0, 0.0, 0.0]" in out
    assert main(["plan", str(cfg), "-o", str(tmp_path), "--no-plot"]) == 0
    out = capsys.readouterr().out
    assert "reversal line: t = 1 s, tau_bar jumps by" in out
    head = (tmp_path / "paper_full_friction_plan.csv").read_text().splitlines()[0].split(",")
    assert {"slip_dir_line.x", "friction_line", "painleve_line"} <= set(head)


def test_a_reversal_is_no_crossing_of_the_singular_set(arm):
    """[J_effᵀ R̄ P] jumps where a sliding contact reverses: the law counts its reversals
    (``slip_reversals``), and the stop policy takes a sign change of the determinant across one for
    no crossing, while it still stops on a sign change anywhere else."""
    from flatforce.sim.stops import Stop, StopPolicy
    from flatforce.model.dynamics import PlantState

    plant_sys = ff.ConstrainedSystem(arm, [arm_line(0.3, -1)[0]], [arm_line(0.3, -1)[1]])
    ref = ff.Reference({"x": REF_X}, {"line": REF_LAMBDA})
    q0, v0 = ff.initial_state(plant_sys, ref, psi_offset=[0.08], velocity="zero", branch={"joint2": "positive"})
    ctrl = ff.FlatController(plant_sys, ref, ff.Gains.critical(5.0))
    assert ctrl.slip_reversals == 0
    res = ff.simulate(plant_sys, ctrl, q0, v0, duration=1.2)
    assert res.completed and ctrl.slip_reversals >= 1  # x turns back at t ≈ 1 s
    out = ctrl(0.0, q0, v0)
    flipped = ff.ControlOutput(out._buf.copy(), out._lay)
    flipped._buf[out._lay["det_sign_split"][0]] *= -1.0
    ps = PlantState(np.zeros(2 + 2 + 1), 2, 1, 1.0)
    policy = StopPolicy()
    policy.sample(0.0, out, ps)
    policy.sample(0.001, flipped, ps, jumped=True)  # across a reversal: no stop
    with pytest.raises(Stop, match="changed sign"):
        policy.sample(0.002, out, ps)  # the same change without a reversal: a crossing


def sled() -> ff.Robot:
    """A 1 m bar (1 kg, I = 1/12 kg m² about y) on prismatic x, z and a revolute joint about y, its
    ends ``left`` and ``right`` at x = ∓0.5 m of its frame; gravity −z."""
    model = pin.Model()
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "x")
    jz = model.addJoint(jx, pin.JointModelPZ(), pin.SE3.Identity(), "z")
    jt = model.addJoint(jz, pin.JointModelRY(), pin.SE3.Identity(), "theta")
    model.appendBodyToJoint(jt, pin.Inertia(1.0, np.zeros(3), np.diag([1e-3, 1.0 / 12.0, 1e-3])), pin.SE3.Identity())
    for name, x in (("left", -0.5), ("right", 0.5)):
        model.addFrame(pin.Frame(name, jt, 0, pin.SE3(np.eye(3), np.array([x, 0.0, 0.0])), pin.FrameType.OP_FRAME))
    model.effortLimit[:] = 1e3
    return ff.Robot(model, name="sled")


def test_two_sliding_contacts_at_once():
    """A bar sliding on both ends (two sliding contacts, μ = 0.3 and 0.2) while it strokes back and
    forth and tracks both normal forces (n = 3, r = 2, l = 3): the closed form to 1e-9 and both
    forces to 1e-8 N through the reversals, on the fused path and with the plant deciding its own
    modes (the NumPy law: one event per contact per reversal); the law's x-force carries both ends'
    Coulomb forces, (μ_l λ_l + μ_r λ_r) sign ẋ, beyond the frictionless law's."""
    robot = sled()

    def system(mu_l, mu_r):
        ends = [ff.FramePosition(e, axes=[[0, 0, 1]], target=0.0, name=e, contact=ff.Contact(normal=(0, 0, 1), friction=mu))
                for e, mu in (("left", mu_l), ("right", mu_r))]  # fmt: skip
        return ff.ConstrainedSystem(robot, ends, [ff.JointCoordinate("x", name="x")])

    sysm, bare = system(0.3, 0.2), system(None, None)
    x_ref = ff.Sine(0.2, 0.5)
    ref = ff.Reference({"x": x_ref}, {"left": ff.Sine(2.0, 0.5, offset=8.0), "right": ff.Constant(6.0)})
    q0, v0 = np.array([0.05, 0.0, 0.0]), np.zeros(3)
    t = np.arange(0, 2201) * 1e-3
    e_cf = closed_form_error(t, 0.05, -x_ref.derivatives(0.0)[1], 5.0, 1.0)
    for backend in ("compiled", "numpy"):
        ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(5.0), backend=backend)
        res = ff.simulate(sysm, ctrl, q0, v0, duration=2.2)
        assert res.completed, res.message
        assert np.abs(res.e[:, 0] - e_cf).max() < 1e-9
        assert np.abs(res.lambda_hat - res.lambda_hat_ref).max() < 1e-8
        assert sorted(res.sliding) == ["left", "right"]
        assert all(len(r["reversals"]) >= 1 for r in res.sliding.values())  # x turns back at t = 0.5 and 1.5 s
    ev = {(name, kind) for _, name, kind in res.friction_events}
    assert {("left", "reversal"), ("right", "reversal")} <= ev, res.friction_events
    # the bar level (θ = 0): the ends' friction acts along x, which no normal row moves, so
    # Jφ M⁻¹ J_effᵀ = Jφ M⁻¹ Jφᵀ (M = diag(1, 1, 1/12)): both contacts' ratio, and of all of them, 1
    from flatforce.planning.friction import sliding_along

    p = ff.plan(sysm, ref, np.linspace(0.0, 2.0, 41), q_guess=q0)
    along = sliding_along(sysm, p)
    assert len(along) == 2 and all(sl.problems() == [] for sl in along)
    for sl in along:
        np.testing.assert_allclose(sl.painleve, 1.0, atol=1e-12)
        np.testing.assert_allclose(sl.det_ratio, 1.0, atol=1e-12)
    # the friction each end takes, in closed form: τ_x = τ_x(frictionless) + (μ_l λ_l + μ_r λ_r) sign ẋ
    aware, frictionless = ff.FlatController(sysm, ref, ff.Gains.critical(5.0)), ff.FlatController(bare, ref, ff.Gains.critical(5.0))
    for xd in (0.3, -0.2):
        q, v = np.array([0.1, 0.0, 0.0]), np.array([xd, 0.0, 0.0])
        a, b = aware(0.7, q, v), frictionless(0.7, q, v)
        lam = a.lambda_expected
        assert a.tau[0] - b.tau[0] == pytest.approx((0.3 * lam[0] + 0.2 * lam[1]) * np.sign(xd), abs=1e-12)


def test_two_contacts_stuck_together_share_the_load():
    """The bar at rest on both ends (μ 0.3 and 0.2; τ_θ = −1 N m loads the left end: λ = 5.905 and
    3.905 N, bounds 1.77 and 0.78 N), pushed along x.  Its two stuck contacts share one rigid
    motion, so their stick forces are indeterminate: while |τ_x| ≤ 1.77 + 0.78 N some split keeps
    both within their bounds, and the bar stays stuck, although the even split (1 N each at τ_x =
    2 N) would overload the right end.  Beyond it both slip: ẍ = (τ_x − Σ μ λ sign τ_x)/m.  A held
    push of 2 N over 0.2 s: the bar does not move and no friction event happens."""
    robot = sled()
    ends = [ff.FramePosition(e, axes=[[0, 0, 1]], target=0.0, name=e, contact=ff.Contact(normal=(0, 0, 1), friction=mu))
            for e, mu in (("left", 0.3), ("right", 0.2))]  # fmt: skip
    sysm = ff.ConstrainedSystem(robot, ends, [ff.JointCoordinate("x", name="x")])
    plant = ff.Plant(sysm, baumgarte=0.0)
    lam_l, lam_r = (9.81 + 2.0) / 2, (9.81 - 2.0) / 2
    bound = 0.3 * lam_l + 0.2 * lam_r
    q0, v0 = np.zeros(3), np.zeros(3)
    for tau_x in (0.5, 2.0, -2.5, 2.6, -4.0):
        ps = plant.accel(q0, v0, np.array([tau_x, 0.0, -1.0]))
        np.testing.assert_allclose(ps.lam, [lam_l, lam_r], atol=1e-12)
        if abs(tau_x) <= bound:
            assert np.abs(ps.qdd).max() < 1e-12 and not plant.last_modes.contacts.any()
            ft = plant.contact_stick_force[:, 0]
            assert ft.sum() == pytest.approx(-tau_x, abs=1e-12)
            assert abs(ft[0]) <= 0.3 * lam_l * (1 + 1e-12) and abs(ft[1]) <= 0.2 * lam_r * (1 + 1e-12), ft
        else:
            assert ps.qdd[0] == pytest.approx(tau_x - bound * np.sign(tau_x), abs=1e-12)
            assert plant.last_modes.contacts.all()

    # a law that knows no friction strokes the bar (0.8 s): both ends stick and break away together,
    # at the same instants (one rigid motion), and the bar rests exactly while stuck (the split
    # kept feasible: the least-squares one chattered, 2269 events in 2.2 s)
    bare = ff.ConstrainedSystem(robot, [ff.FramePosition(e, axes=[[0, 0, 1]], target=0.0, name=e, contact=ff.Contact(normal=(0, 0, 1)))
                                        for e in ("left", "right")], [ff.JointCoordinate("x", name="x")])  # fmt: skip
    ref = ff.Reference({"x": ff.Sine(0.2, 0.5)}, {"left": ff.Sine(2.0, 0.5, offset=8.0), "right": ff.Constant(6.0)})
    res = ff.simulate(sysm, ff.FlatController(bare, ref, ff.Gains.critical(5.0)), np.array([0.05, 0.0, 0.0]), v0, duration=0.8)
    assert res.completed, res.message
    ev = res.friction_events  # measured: breakaway at 0, stick at 0.3844 s, breakaway at 0.7332 s
    assert [k for _, name, k in ev if name == "left"] == ["breakaway", "stick", "breakaway"], ev
    assert [(t, k) for t, name, k in ev if name == "left"] == [(t, k) for t, name, k in ev if name == "right"], ev
    t_stick, t_go = ev[2][0], ev[4][0]
    held = (res.t > t_stick) & (res.t < t_go)
    assert held.sum() > 300 and np.ptp(res.q[held], axis=0).max() < 1e-12 and np.abs(res.v[held]).max() < 1e-12


def test_the_automatic_split_keeps_the_sliding_directions_regular():
    """R̄ chosen against J_eff: a 3-dof robot (x, z, θ; θ passive: n − l = 1) with a sliding row A
    (∂φ/∂θ = 2) and a row B (∂φ/∂θ = 1).  On Jφ alone R̄ = A (the larger); but sliding along +x
    turns A's θ-entry to 2 − μσ ŝ·∂p/∂θ = 0 (μ = 0.5, ∂p_x/∂θ = 4), where [J_effᵀ R̄ P] would be
    singular, so with that direction R̄ = B; and a user's R̄ = A is refused, naming the direction."""
    from flatforce.errors import ForceSelectionError
    from flatforce.model.structure import choose_split

    robot = sled()
    act = ff.Actuation.from_joints(robot, ["x", "z"])
    J = np.array([[0.0, 1.0, 2.0], [0.0, 0.0, 1.0]])
    J_eff = J.copy()
    J_eff[0] -= 0.5 * 1.0 * np.array([1.0, 0.0, 0.0]) @ np.array([[1.0, 0.0, 4.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert J_eff[0, 2] == 0.0
    rows = ["A", "B"]
    assert choose_split(J, act, rows).bar_names == ["A"]
    assert choose_split(J, act, rows, alternatives=[("with A sliding along [1, 0, 0]", J_eff)]).bar_names == ["B"]
    with pytest.raises(ForceSelectionError, match=r"singular with A sliding along \[1, 0, 0\]"):
        choose_split(J, act, rows, controlled=["B"], alternatives=[("with A sliding along [1, 0, 0]", J_eff)])
    # the system's alternatives at q: J_eff of each sliding contact along each given direction
    ends = [ff.FramePosition("left", axes=[[0, 0, 1]], target=0.0, name="left", contact=ff.Contact(normal=(0, 0, 1), friction=0.5)),
            ff.FramePosition("right", axes=[[0, 0, 1]], target=0.0, name="right")]  # fmt: skip
    sysm = ff.ConstrainedSystem(robot, ends, [ff.JointCoordinate("x", name="x")], actuated=["x", "z"])
    q = np.array([0.1, 0.0, 0.0])
    alts = sysm.slip_alternatives(q, sysm.kinematics(q).J_phi, {"left": [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]})
    Jphi = sysm.kinematics(q).J_phi
    # the left end at x − 0.5 on the bar: ∂p_x/∂(x, z, θ) = (1, 0, 0) at θ = 0, so J_eff moves the x column only
    assert [a for a, _ in alts] == ["with left sliding along [1.0, 0.0, 0.0]", "with left sliding along [-1.0, 0.0, 0.0]"]
    for (_, Ja), s in zip(alts, (1.0, -1.0)):
        np.testing.assert_allclose(Ja - Jphi, [[-0.5 * s, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-15)
    # (friction leaves the passive θ column alone here: the choice is the frictionless one)
    assert sysm.force_split(q, slip_directions={"left": [[1.0, 0.0, 0.0]]}).bar_names == sysm.force_split(q).bar_names


def test_a_tasks_automatic_split_keeps_every_sliding_direction_regular():
    """A phase's R̄ against J_eff (Task.choose_splits): the sled (θ passive: n − l = 1) standing on
    a leg ``a`` at (−0.5, 0, −1) m that slides at μ = 0.5 and a frictionless point ``b`` at (0.3,
    0, 0).  On Jφ alone R̄ = a (|∂φ_a/∂θ| = 0.5 > 0.3); sliding along −x turns a's θ-entry to
    −x_a − μ ŝ_x z_a = 0.5 − 0.5 = 0, where [J_effᵀ R̄ P] is singular.  The phase does not know
    its slip directions before its plan, so it keeps R̄ regular for all of them: R̄ = b."""
    from flatforce.model.structure import choose_split

    model = sled().model.copy()
    jt = model.getJointId("theta")
    for name, p in (("a", [-0.5, 0.0, -1.0]), ("b", [0.3, 0.0, 0.0])):
        model.addFrame(pin.Frame(name, jt, 0, pin.SE3(np.eye(3), np.array(p)), pin.FrameType.OP_FRAME))
    robot = ff.Robot(model, name="legged sled")
    fa = ff.FramePosition("a", axes=[[0, 0, 1]], target=-1.0, name="a", contact=ff.Contact(normal=(0, 0, 1), friction=0.5))
    fb = ff.FramePosition("b", axes=[[0, 0, 1]], target=0.0, name="b", contact=ff.Contact(normal=(0, 0, 1)))
    task = ff.Task(robot, [fa, fb, ff.JointCoordinate("x", name="x")], [ff.Phase("slide", None, ["a", "b"], ["x"])],
                   actuated=["x", "z"])  # fmt: skip
    q = np.zeros(3)
    sysm = task.phases[0].system
    J = sysm.kinematics(q).J_phi
    np.testing.assert_allclose(J, [[0.0, 1.0, 0.5], [0.0, 1.0, -0.3]], atol=1e-15)
    assert choose_split(J, sysm.actuation, sysm.constraint_rows).bar_names == ["a"]  # (on Jφ alone)
    (split,) = task.choose_splits([q])
    assert split.bar_names == ["b"] and split.hat_names == ["a"]
    ((_, J_minus), (_, J_plus)) = sysm.slip_alternatives(q, J, {"a": [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]})
    assert abs(J_minus[0, 2]) < 1e-15 and abs(J_plus[0, 2] - 1.0) < 1e-15  # a sliding along −x: its θ-entry vanishes


def test_two_contacts_stuck_together_in_a_plane_share_the_load():
    """The bar on x, y, z and θ (about y): its ends' tangent planes are two-dimensional, so the
    stuck ends' split has two indeterminate directions (the LP on the cones' inscribed 16-gons).
    Pushed by (1.6, 0.8) N, 1.79 N in all, under the 2.55 N the two cones hold together while the
    even split (0.89 N an end) would overload the right end (0.78 N): the bar stays stuck, each
    end inside its cone, the stick forces summing to the push."""
    model = pin.Model()
    j = 0
    for name, jm in (("x", pin.JointModelPX()), ("y", pin.JointModelPY()), ("z", pin.JointModelPZ()), ("theta", pin.JointModelRY())):
        j = model.addJoint(j, jm, pin.SE3.Identity(), name)
    model.appendBodyToJoint(j, pin.Inertia(1.0, np.zeros(3), np.diag([1e-3, 1.0 / 12.0, 1e-3])), pin.SE3.Identity())
    for name, x in (("left", -0.5), ("right", 0.5)):
        model.addFrame(pin.Frame(name, j, 0, pin.SE3(np.eye(3), np.array([x, 0.0, 0.0])), pin.FrameType.OP_FRAME))
    model.effortLimit[:] = 1e3
    robot = ff.Robot(model, name="sled3")
    ends = [ff.FramePosition(e, axes=[[0, 0, 1]], target=0.0, name=e, contact=ff.Contact(normal=(0, 0, 1), friction=mu))
            for e, mu in (("left", 0.3), ("right", 0.2))]  # fmt: skip
    sysm = ff.ConstrainedSystem(robot, ends, [ff.JointCoordinate("x", name="x"), ff.JointCoordinate("y", name="y")])
    plant = ff.Plant(sysm, baumgarte=0.0)
    lam_l, lam_r = (9.81 + 2.0) / 2, (9.81 - 2.0) / 2
    ps = plant.accel(np.zeros(4), np.zeros(4), np.array([1.6, 0.8, 0.0, -1.0]))
    np.testing.assert_allclose(ps.lam, [lam_l, lam_r], atol=1e-12)
    assert np.abs(ps.qdd).max() < 1e-12 and not plant.last_modes.contacts.any()
    ft = plant.contact_stick_force  # world forces on the ends [N]
    np.testing.assert_allclose(ft.sum(axis=0), [-1.6, -0.8, 0.0], atol=1e-12)
    assert np.linalg.norm(ft[0]) <= 0.3 * lam_l and np.linalg.norm(ft[1]) <= 0.2 * lam_r, ft


def test_the_report_counts_a_reversal_through_a_held_laws_stick():
    """A law held over each 1 ms sample, on a 5 % heavier plant that decides its own modes: at each
    turn the contact stops and sticks until the next sample flips the law's ŝ, then slides back
    (stick and breakaway events, no reversal event).  The report still lists the reversal (at
    the stick), its < 2 ms stuck, and τ̄'s jump across each (as the continuous law's, 3.6 N m)."""
    from conftest import ROOT
    from flatforce.app.job import Job

    base = ["simulation.duration=1.5", "plant.mass_scale=1.05"]  # x turns back at t ≈ 1 s
    held = Job.from_file(ROOT / "configs" / "paper_full_friction.yaml", base + ["simulation.control_period=0.001"]).simulate()
    cont = Job.from_file(ROOT / "configs" / "paper_full_friction.yaml", base).simulate()
    assert held.completed and cont.completed
    kinds = [k for _, _, k in held.friction_events]
    assert "reversal" not in kinds and kinds.count("stick") == 1, held.friction_events
    h, c = held.sliding["line"], cont.sliding["line"]
    assert len(h["reversals"]) == len(c["reversals"]) == 1
    np.testing.assert_allclose(h["reversals"], c["reversals"], atol=1e-3)
    assert 0 < h["stuck_time"] < 2e-3 and c["stuck_time"] == 0.0
    assert h["max_abs_dtau_reversal"] == pytest.approx(c["max_abs_dtau_reversal"], rel=0.02)


@pytest.mark.parametrize("name", ["ur5_table", "panda_wipe", "ur5_wipe", "xarm7_table"])
def test_the_compiled_slipping_solve_is_the_numpy_one(name):
    """Where nothing sticks the plant solves in one kernel (``plant_slipping``); it is the NumPy
    solve (J_eff by ``slide_rows``, the pad's tilt rows too; the frozen modes' rule for a contact
    that turned against its mode) to rounding, and hands a joint or contact at rest back to the
    active set: random states about the run's, unfrozen and frozen (a contact whose velocity turned
    against its mode slides along the mode)."""
    from conftest import ROOT
    from flatforce.app.job import Job
    from flatforce.model.dynamics import FrictionModes, Plant

    job = Job.from_file(ROOT / "configs" / f"{name}.yaml", ["simulation.duration=0.2"])
    res = job.simulate()
    fast, slow = Plant(job.system), Plant(job.system)
    slow._compiled_slip = None
    assert fast._compiled_slip is not None and fast.sliding
    rng = np.random.default_rng(3)
    K, calls, compiled = len(fast.sliding), 0, []
    solve = fast._slipping_compiled
    fast._slipping_compiled = lambda *a: compiled.append(solve(*a)) or compiled[-1]
    for i in rng.integers(0, len(res.t), 12):
        q, v, tau = res.q[i], res.v[i] + rng.normal(scale=0.05, size=fast.n), res.tau[i] + rng.normal(scale=1.0, size=fast.n)
        for frozen in (None, "along", "against"):
            modes = None
            if frozen is not None:
                vt = fast.tangential_velocity(q, v)
                dirs = vt / np.linalg.norm(vt, axis=1, keepdims=True) * (1.0 if frozen == "along" else -1.0)
                modes = FrictionModes(np.sign(v[fast.coulomb]), np.ones(K), dirs)
            for p in (fast, slow):
                p.modes = modes
            a, b = fast.accel(q, v, tau), slow.accel(q, v, tau)
            scale = max(1.0, np.abs(b.buf).max())
            assert np.abs(a.buf - b.buf).max() < 1e-12 * scale, (i, frozen)
            assert a.rcond == pytest.approx(b.rcond, rel=1e-12)
            np.testing.assert_array_equal(fast.last_modes.contacts, slow.last_modes.contacts)
            assert np.abs(fast.last_modes.dirs - slow.last_modes.dirs).max() < 1e-14
            calls += 1
    # at rest the active set decides: the kernel hands it back (the same result as the NumPy path)
    q, v, tau = res.q[-1], np.zeros(fast.n), res.tau[-1]
    fast.modes = slow.modes = None
    assert solve(v, tau, *_mh(fast, q, v)) is None
    fast.modes = FrictionModes(np.zeros(fast.coulomb.size), np.zeros(K), np.zeros((K, 3)))  # frozen stuck
    assert solve(res.v[-1], tau, *_mh(fast, q, res.v[-1])) is None
    fast.modes = None
    assert np.abs(fast.accel(q, v, tau).buf - slow.accel(q, v, tau).buf).max() < 1e-9
    assert calls == 36 and sum(ps is not None for ps in compiled) >= 24, [ps is not None for ps in compiled]  # (the kernel solved them)


@pytest.mark.parametrize("name", ["ur5_wipe", "sled"])
def test_the_compiled_event_checks_are_the_numpy_ones(name):
    """The checks a Coulomb-event step makes twice (``Plant.freeze``: a slipping contact's direction
    set to its velocity's; ``Plant.friction_event``: a slipping, held contact whose v_t turned
    against its piece's direction) are compiled; against v_t = (I − nnᵀ) J_p q̇ in NumPy
    (``tangential_velocity``) at random states, random modes (slipping or stuck, released or held,
    directions along, against or across v_t) and at rest (a resting contact keeps its direction)."""
    from conftest import ROOT
    from flatforce.app.job import Job
    from flatforce.model.dynamics import REST_SPEED, FrictionModes, Plant

    if name == "sled":
        ends = [ff.FramePosition(e, axes=[[0, 0, 1]], target=0.0, name=e, contact=ff.Contact(normal=(0, 0, 1), friction=mu))
                for e, mu in (("left", 0.3), ("right", 0.2))]  # fmt: skip
        system = ff.ConstrainedSystem(sled(), ends, [ff.JointCoordinate("x", name="x")])
    else:
        system = Job.from_file(ROOT / "configs" / f"{name}.yaml", ["simulation.duration=0.1"]).system
    plant = Plant(system)
    K, rng = len(plant.sliding), np.random.default_rng(7)
    events = {False: 0, True: 0}
    for trial in range(80):
        q = rng.uniform(-1.0, 1.0, plant.model.nq)  # (revolute and prismatic joints: any q)
        v = np.zeros(plant.n) if trial % 10 == 0 else rng.normal(size=plant.n)
        vt = plant.tangential_velocity(q, v)  # the NumPy reference
        speed = np.linalg.norm(vt, axis=1)
        dirs = rng.normal(size=(K, 3))
        dirs -= np.einsum("kd,kd->k", dirs, plant._slip_normals)[:, None] * plant._slip_normals
        contacts = rng.integers(0, 2, K).astype(float)
        plant.last_modes = FrictionModes(np.sign(v[plant.coulomb]), contacts, dirs)
        plant.released_sliding[:] = rng.integers(0, 2, K).astype(bool)
        plant.stick_ratio = 0.0
        got = plant.freeze(q, v)
        moving = (contacts != 0) & (speed > REST_SPEED)
        want = np.where(moving[:, None], vt / np.maximum(speed, 1e-300)[:, None], dirs)
        assert np.abs(got.dirs - want).max() < 1e-14, (trial, got.dirs, want)
        np.testing.assert_array_equal(got.contacts, contacts)
        assert np.abs(plant.last_modes.dirs - dirs).max() == 0.0  # (freeze works on a copy)
        turned = (contacts != 0) & ~plant.released_sliding & (np.einsum("kd,kd->k", vt, dirs) <= 0.0)
        modes = FrictionModes(np.sign(v[plant.coulomb]), contacts, dirs)
        assert plant.friction_event(modes, q, v) == bool(turned.any()), (trial, turned)
        events[bool(turned.any())] += 1
    assert events[False] >= 10 and events[True] >= 10, events  # (both answers were checked)


def _mh(plant, q, v):
    """(M, H) of ``plant`` at (q, v), its rows evaluated there (as its accel leaves them)."""
    M = pin.crba(plant.model, plant.data, q).copy()
    h = pin.nonLinearEffects(plant.model, plant.data, q, v).copy()
    plant.evaluator.pinocchio_pass(q, v)
    plant.evaluator.kernels.eval_packed(q, v, plant.evaluator.Jw, plant.evaluator.X, plant.evaluator.I, plant.evaluator.F)
    return M, h
