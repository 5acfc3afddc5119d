"""The controller on real robots: its τ, fed into a forward dynamics written here
independently (KKT by block elimination with a Cholesky factor of M), yields the
commanded chart acceleration and λ̂ = λ̂_ref.

* ur5, tool tip on a plane (r = 1, n = 6), fully actuated and with wrist_1 passive;
* solo12 on four point feet (free-flyer, n = 18, r = 12, l = 12: 6 force rows tracked).
"""

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg

import flatforce as ff
from conftest import solo_standing_system


def independent_forward_dynamics(robot, q, v, tau, J, gamma):
    """q̈, λ of M q̈ + h = Jᵀλ + τ, J q̈ = γ by Schur complement (not the library's KKT)."""
    model = robot.model
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(model, data, q, v, np.zeros(robot.nv))  # Coriolis + gravity by RNEA
    c = scipy.linalg.cho_factor(M)
    Minv_Jt = scipy.linalg.cho_solve(c, J.T)
    a_free = scipy.linalg.cho_solve(c, tau - h)
    lam = np.linalg.solve(J @ Minv_Jt, gamma - J @ a_free)
    return a_free + Minv_Jt @ lam, lam


def random_reference(rows, forces, rng):
    """Polynomial references with non-zero value, velocity and acceleration."""
    outputs = {r: ff.Polynomial(rng.normal(scale=[0.1, 0.2, 0.3])) for r in rows}
    return ff.Reference(outputs, {f: ff.Polynomial(rng.normal(scale=[5.0, 2.0])) for f in forces})


def check_against_plant(system, ctrl, q, v, t):
    out = ctrl(t, q, v)
    st = system.kinematics(q, v)
    a, lam = independent_forward_dynamics(system.robot, q, v, out.tau, st.J_phi, -st.drift_phi)
    # chart acceleration reached: φ̈ = 0 and ψ̈ = ψ̈_ref − Λ1 ė − Λ0 e
    ref = ctrl.reference(t)
    want_psi_dd = ref.ddpsi - ctrl.Lambda1 @ out.e_dot - ctrl.Lambda0 @ out.e
    phi_dd = st.J_phi @ a + st.drift_phi
    psi_dd = st.J_psi @ a + st.drift_psi
    scale = max(1.0, np.abs(want_psi_dd).max(initial=0.0))
    assert np.abs(phi_dd).max() < 1e-8 * scale
    assert np.abs(psi_dd - want_psi_dd).max(initial=0.0) < 1e-8 * scale
    assert np.abs(a - out.qdd).max() < 1e-8 * max(1.0, np.abs(a).max())
    # tracked forces equal their reference; the rest equal the prediction
    assert np.abs(lam[list(ctrl.split.rhat)] - ref.lam).max(initial=0) < 1e-7 * max(1, np.abs(lam).max())
    assert np.abs(lam - out.lambda_expected).max() < 1e-7 * max(1, np.abs(lam).max())
    # the passive coordinates get no effort
    P = system.actuation.P
    passive = np.where(~P.any(axis=1))[0]
    assert np.all(out.tau[passive] == 0.0)
    return out, lam


def ur5_plane_system(robot, q, actuated=None):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    z = data.oMf[robot.frame_id("tool0")].translation[2]
    table = ff.FramePosition("tool0", axes=[[0, 0, 1]], target=z, name="table")
    outputs = [
        ff.FramePosition("tool0", axes=[[1, 0, 0], [0, 1, 0]], name="tool"),
        ff.FrameOrientation("tool0", target=data.oMf[robot.frame_id("tool0")].rotation, name="tool_R"),
    ]
    return ff.ConstrainedSystem(robot, [table], outputs, actuated=actuated)


@pytest.mark.parametrize("passive", [None, "wrist_1_joint"], ids=["full", "wrist_1_passive"])
def test_ur5_tool_on_plane(ur5, passive):
    rng = np.random.default_rng(7)
    actuated = None if passive is None else [j for j in ur5.joint_names if j != passive]
    checked = 0
    for trial in range(6):
        q = rng.uniform(-2.5, 2.5, 6)
        sysm = ur5_plane_system(ur5, q, actuated)
        st = sysm.structure(q)
        if not st.ok or st.margin_chart < 1e-3 or st.margin_split < 1e-3:
            continue  # a random state close to a UR singularity: not a fair test point
        assert (sysm.n, sysm.r, sysm.l) == (6, 1, 6 if passive is None else 5)
        J_phi = sysm.kinematics(q).J_phi
        v = scipy.linalg.null_space(J_phi) @ rng.normal(size=5)  # consistent: Jφ v = 0
        forces = ["table"] if passive is None else []
        ref = random_reference(sysm.output_rows, forces, rng)
        ctrl = ff.FlatController(sysm, ref, ff.Gains.from_frequency([3, 4, 5, 6, 7], 0.8))
        assert ctrl.split.hat_names == forces
        out, lam = check_against_plant(sysm, ctrl, q, v, t=rng.uniform(0, 2))
        assert np.abs(out.e).max() > 1e-3  # a real tracking error is being corrected
        checked += 1
    assert checked >= 3


def test_solo12_standing_on_four_feet(solo12):
    rng = np.random.default_rng(11)
    q_stand = solo12.q_reference
    for trial in range(3):
        q = solo12.integrate(q_stand, rng.normal(scale=0.05, size=18))
        sysm = solo_standing_system(solo12, q)
        assert (sysm.n, sysm.r, sysm.l) == (18, 12, 12)
        st = sysm.structure(q)
        assert st.ok, str(st)
        assert len(st.tracked) == 6 and len(st.following) == 6
        J_phi = sysm.kinematics(q).J_phi
        v = scipy.linalg.null_space(J_phi) @ rng.normal(scale=0.3, size=6)
        ref = random_reference(sysm.output_rows, st.tracked, rng)
        ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(4.0), split=st.split)
        out, lam = check_against_plant(sysm, ctrl, q, v, t=0.5)
        assert np.all(out.tau[:6] == 0.0)  # the floating base is not actuated


def test_solo12_user_choice_of_tracked_forces(solo12):
    """The six following rows (λ̄) must be able to balance any wrench on the unactuated
    base.  Following three vertical and three well-placed horizontal foot forces works;
    following all four vertical forces (plus two horizontal) cannot: the vertical ones
    only span (Fz, Mx, My), leaving (Fx, Fy, Mz) to two forces."""
    q = solo12.q_reference
    sysm = solo_standing_system(solo12, q)
    good = ["FR_FOOT.x", "FR_FOOT.y", "HL_FOOT.x", "HL_FOOT.y", "HR_FOOT.y", "HR_FOOT.z"]
    ok = ff.ConstrainedSystem(sysm.robot, sysm._spec[0], sysm._spec[1], controlled_forces=good)
    split = ok.force_split(q)
    assert split.hat_names == good
    assert split.bar_names == ["FL_FOOT.x", "FL_FOOT.y", "FL_FOOT.z", "FR_FOOT.z", "HL_FOOT.z", "HR_FOOT.x"]
    ref = random_reference(ok.output_rows, good, np.random.default_rng(0))
    ctrl = ff.FlatController(ok, ref, ff.Gains.critical(3.0), split=split)
    check_against_plant(ok, ctrl, q, np.zeros(18), t=0.2)
    bad = ["FL_FOOT.x", "FL_FOOT.y", "FR_FOOT.x", "FR_FOOT.y", "HL_FOOT.x", "HR_FOOT.y"]
    bad_sys = ff.ConstrainedSystem(sysm.robot, sysm._spec[0], sysm._spec[1], controlled_forces=bad)
    with pytest.raises(ff.ForceSelectionError, match="automatic choice tracks") as info:
        bad_sys.force_split(q)
    assert info.value.singular_values[-1] < 1e-10 < info.value.singular_values[0]
    assert not bad_sys.structure(q).nonorth_ok


def solo_standing(solo12):
    """(q0, system on four feet, its structure, base height z0 [m]) at the SRDF posture."""
    q0 = solo12.q_reference
    sysm = solo_standing_system(solo12, q0)
    data = solo12.model.createData()
    pin.framesForwardKinematics(solo12.model, data, q0)
    return q0, sysm, sysm.structure(q0), data.oMf[solo12.frame_id("base_link")].translation[2]


def test_solo12_short_closed_loop(solo12):
    """Two seconds of robot time: base sways on a sine, vertical forces follow a profile."""
    q0, sysm, st, z0 = solo_standing(solo12)
    outputs = {r: 0.0 for r in sysm.output_rows}
    outputs["base.z"] = ff.Sine(0.02, 0.5, offset=z0)
    outputs["base.y"] = ff.Sine(0.02, 0.5, phase=np.pi / 2) + (-0.02)
    weight = sum(solo12.model.inertias[i].mass for i in range(solo12.model.njoints)) * 9.81
    forces = {r: weight / 4 if r.endswith(".z") else 0.0 for r in st.tracked}
    ref = ff.Reference(outputs, forces)
    ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(6.0), split=st.split)
    q_init = solo12.integrate(q0, np.r_[0.0, 0.0, 0.01, np.zeros(15)])  # base 1 cm high: off the feet!
    # a consistent start: project back onto the feet constraint (only the legs move)
    q_init, _ = ff.project_state(sysm, q_init)
    assert np.abs(sysm.constraint_value(q_init)).max() < 1e-12
    res = ff.simulate(sysm, ctrl, q_init, np.zeros(18), duration=2.0, dt=2e-3)
    assert res.completed, res.message
    e_end = np.abs(res.e[-50:]).max()
    assert e_end < 1e-3  # the initial base error has decayed (e^{-6·1.9} ≈ 1e-5 of ~1 cm)
    assert np.abs(res.lambda_hat - res.lambda_hat_ref).max() < 1e-6
    assert np.abs(res.phi).max() < 1e-8


def test_solo12_plan_is_a_solution_of_the_dynamics(solo12):
    """The flat parametrization on a free-flyer: Newton on the manifold gives feet on the
    ground and the base on its reference; the planned τ̄, fed into the independent forward
    dynamics, gives the planned q̈ and the tracked forces; v is the derivative of q."""
    q0, sysm, st, z0 = solo_standing(solo12)
    outputs = {r: 0.0 for r in sysm.output_rows}
    outputs["base.z"] = ff.Sine(0.03, 0.5, offset=z0)
    outputs["base.rz"] = ff.Sine(0.1, 0.5)
    outputs["base.x"] = ff.MinimumJerk(0.0, 0.04, duration=1.0)
    ref = ff.Reference(outputs, {r: 2.0 for r in st.tracked})
    times = np.linspace(0.0, 1.0, 201)
    p = ff.plan(sysm, ref, times, q_guess=q0, split=st.split)
    assert p.complete, p.message
    for k in range(0, len(times), 20):
        stk = sysm.kinematics(p.q[k], p.v[k])
        assert np.abs(stk.phi).max() < 1e-10
        assert np.abs(stk.psi - p.psi_ref[k]).max() < 1e-10
        a, lam = independent_forward_dynamics(solo12, p.q[k], p.v[k], p.tau[k], stk.J_phi, -stk.drift_phi)
        assert np.abs(a - p.a[k]).max() < 1e-7
        assert np.abs(lam[list(st.split.rhat)] - 2.0).max() < 1e-7
        assert np.abs(lam - p.lam[k]).max() < 1e-7
    dt = times[1] - times[0]
    for k in range(1, len(times) - 1, 25):  # central difference on the manifold
        dq = pin.difference(solo12.model, p.q[k - 1], p.q[k + 1]) / (2 * dt)
        assert np.abs(dq - p.v[k]).max() < 2e-3 * max(1.0, np.abs(p.v[k]).max())


def test_arm_with_its_tip_pinned_is_pure_force_control(arm):
    """A closed chain: tip pinned at a world point (FramesCoincide with the universe frame,
    r = 2 = n, no output rows, l = 2): both contact forces are flat outputs, tracked
    exactly while the arm stays put."""
    pin_rows = ff.FramesCoincide("tip", "universe", axes=[[1, 0, 0], [0, 0, 1]], target=[0.5, -1.2], name="pin")
    sysm = ff.ConstrainedSystem(arm, [pin_rows], [])
    assert (sysm.n, sysm.r, sysm.l) == (2, 2, 2)
    ref = ff.Reference({}, {"pin.x": ff.Sine(3.0, 0.5), "pin.z": ff.Sine(2.0, 1.0, offset=-4.0)})
    q0, v0 = ff.initial_state(sysm, ref, branch={"joint2": "positive"})
    ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(1.0))  # no output rows: gains unused
    assert ctrl.split.hat_names == ["pin.x", "pin.z"]
    out, lam = check_against_plant(sysm, ctrl, q0, v0, t=0.3)
    res = ff.simulate(sysm, ctrl, q0, v0, duration=2.0, dt=2e-3)
    assert res.completed
    assert np.abs(res.lambda_hat - res.lambda_hat_ref).max() < 1e-8
    assert np.abs(res.q - q0).max() < 1e-9  # pinned: it does not move
