"""ConstrainedSystem, actuation, structure and gains: sizes, R̄/R̂ choice, bad input."""

import numpy as np
import pytest

import flatforce as ff
from conftest import ARM_URDF


def line(L=1.2):
    return ff.FramePosition("tip", axes=[[0, 0, -1]], target=L, name="line")


def xout():
    return ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")


def test_structure_reports_dimensions(arm_full_system, arm_under_system):
    q = np.array([-0.66, 1.81])
    s = arm_full_system.structure(q)
    assert (s.n, s.r, s.l) == (2, 1, 2) and s.tracked == ["line"] and s.following == []
    s = arm_under_system.structure(q)
    assert (s.n, s.r, s.l) == (2, 1, 1) and s.tracked == [] and s.following == ["line"]
    text = str(s)
    assert "tracked   lambda_hat: -" in text and "following lambda_bar: line" in text
    d = s.as_dict()
    assert d["nonorthogonality_ok"] and d["chart_ok"]


def test_margins_match_the_papers_determinants(arm_under_system):
    """[Jφᵀ P] for P = e1 has |det| = |sin(θ1 + θ2)| and the chart |det| = |sin θ2| (unit links)."""
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = rng.uniform(-3, 3, 2)
        s = arm_under_system.structure(q)
        assert np.prod(s.sigma_split) == pytest.approx(abs(np.sin(q.sum())), abs=1e-12)
        assert np.prod(s.sigma_chart) == pytest.approx(abs(np.sin(q[1])), abs=1e-12)


def test_automatic_split_is_the_best_conditioned():
    """Two-row constraint on a 2-dof arm with one actuator: QR pivoting picks the force row
    whose ∇φ has the larger component along the passive joint."""
    arm = ff.Robot.from_urdf(ARM_URDF)
    # r = 2 (tip fixed in x and z), n = 2, l = 1 -> n - l = 1 following row, 1 tracked
    sysm = ff.ConstrainedSystem(arm, [ff.FramePosition("tip", axes=[[1, 0, 0], [0, 0, 1]], name="p")], [], actuated=["joint1"])
    q = np.array([0.3, 1.2])
    J = sysm.kinematics(q).J_phi
    split = sysm.force_split(q)
    best = int(np.argmax(np.abs(J[:, 1])))  # the passive joint2 column of Jφ (N = e2)
    assert split.rbar == (best,) and split.rhat == (1 - best,)
    assert split.bar_names == [sysm.constraint_rows[best]]


def test_wrong_output_count(arm):
    with pytest.raises(ff.DimensionError, match=r"outputs have 0 rows.*n - r = 2 - 1 = 1"):
        ff.ConstrainedSystem(arm, [line()], [])
    with pytest.raises(ff.DimensionError, match=r"outputs have 2 rows"):
        ff.ConstrainedSystem(arm, [line()], [ff.FramePosition("tip", axes=[[1, 0, 0], [0, 1, 0]], name="xy")])


def test_too_few_actuators(arm):
    with pytest.raises(ff.DimensionError, match=r"l = 0 actuators.*< n - r = 2 - 1 = 1"):
        ff.ConstrainedSystem(arm, [line()], [xout()], actuated=[])


def test_too_many_constraints(arm):
    with pytest.raises(ff.DimensionError, match="3 constraint rows"):
        ff.ConstrainedSystem(arm, [ff.FramePosition("tip", name="p")], [])


def test_unknown_actuated_joint(arm):
    with pytest.raises(ff.UnknownNameError, match="actuated: unknown joint 'joint3'"):
        ff.ConstrainedSystem(arm, [line()], [xout()], actuated=["joint3"])


def test_duplicate_rows_and_joints(arm):
    with pytest.raises(ff.DimensionError, match="repeated"):
        ff.ConstrainedSystem(arm, [line()], [ff.FramePosition("tip", axes=[[1, 0, 0]], name="line")])
    with pytest.raises(ff.DimensionError, match="listed twice"):
        ff.ConstrainedSystem(arm, [line()], [xout()], actuated=["joint1", "joint1"])


def test_controlled_forces_validation(arm):
    with pytest.raises(ff.UnknownNameError, match="controlled_forces: unknown constraint row 'wall'"):
        ff.ConstrainedSystem(arm, [line()], [xout()], controlled_forces=["wall"])
    with pytest.raises(ff.DimensionError, match=r"r - n \+ l = 1 - 2 \+ 1 = 0"):
        ff.ConstrainedSystem(arm, [line()], [xout()], actuated=["joint1"], controlled_forces=["line"])


def test_general_actuation_matrix(arm):
    """A differential drive τ = P τ̄ with P = [1, 1]ᵀ (one motor drives both joints)."""
    act = ff.Actuation.from_matrix(arm, [[1.0], [1.0]], names=["motor"])
    sysm = ff.ConstrainedSystem(arm, [line()], [xout()], actuated=act)
    assert sysm.l == 1 and act.null.shape == (2, 1)
    assert np.abs(act.P.T @ act.null).max() < 1e-15
    q = np.array([-0.66, 1.81])
    s = sysm.structure(q)
    assert s.ok and s.following == ["line"]
    ctrl = ff.FlatController(sysm, ff.Reference({"x": ff.Sine(0.1, 0.5, offset=0.35)}), ff.Gains.critical(4))
    out = ctrl(0.2, q, np.zeros(2))
    assert out.tau[0] == out.tau[1] == out.tau_bar[0]
    with pytest.raises(ff.DimensionError, match="not of full column rank"):
        ff.Actuation.from_matrix(arm, [[1.0, 2.0], [1.0, 2.0]])
    with pytest.raises(ff.DimensionError, match="P has 3 rows"):
        ff.Actuation.from_matrix(arm, np.ones((3, 1)))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: ff.Gains(np.array([[1.0, 2.0], [2.0, 1.0]]), np.eye(2)), "Lambda0 is not positive definite: smallest eigenvalue -1"),
        (lambda: ff.Gains(np.eye(2), np.array([[1.0, 0.5], [0.0, 1.0]])), "Lambda1 is not symmetric"),
        (lambda: ff.Gains(-1.0, 1.0), "Lambda0 must be positive"),
        (lambda: ff.Gains.from_frequency(0.0), "natural_frequency must be > 0"),
        (lambda: ff.Gains.from_frequency(5.0, -1.0), "damping_ratio must be > 0"),
    ],
)
def test_non_spd_gains(make, match):
    with pytest.raises(ff.GainsError, match=match):
        make()


def test_gain_size_mismatch(arm_full_system):
    with pytest.raises(ff.GainsError, match="the outputs need 1 x 1"):
        ff.FlatController(arm_full_system, ff.Reference({"x": 0.3}, {"line": 1.0}), ff.Gains(np.eye(2), np.eye(2)))


def test_reference_must_match_tracked_rows(arm_under_system):
    with pytest.raises(ff.ReferenceSpecError, match="not tracked force rows"):
        ff.FlatController(arm_under_system, ff.Reference({"x": 0.3}, {"line": 5.0}), ff.Gains.critical(1))


def test_bad_state_shapes(arm_full_system):
    with pytest.raises(ff.DimensionError, match="q must be 2 finite numbers"):
        arm_full_system.structure(np.array([0.1, np.nan]))
    ctrl = ff.FlatController(arm_full_system, ff.Reference({"x": 0.3}, {"line": 1.0}), ff.Gains.critical(1))
    with pytest.raises(ff.DimensionError, match="v must be 2 finite numbers"):
        ff.simulate(arm_full_system, ctrl, np.array([-0.66, 1.81]), np.zeros(3), duration=0.1)


def test_infeasible_initial_state(arm_full_system):
    ref = ff.Reference({"x": 2.5}, {"line": 1.0})  # |tip| would be > 2 m: out of reach
    with pytest.raises(ff.InfeasibleError, match=r"no configuration with phi = 0 and psi = \[2.5\]"):
        ff.initial_state(arm_full_system, ref, branch={"joint2": "positive"})
    with pytest.raises(ff.DimensionError, match="branch.joint2 must be"):
        ff.initial_state(arm_full_system, ff.Reference({"x": 0.3}, {"line": 1.0}), branch={"joint2": "up"})


def test_branches_are_mirror_images(arm_full_system):
    ref = ff.Reference({"x": 0.3}, {"line": 1.0})
    qp, _ = ff.initial_state(arm_full_system, ref, branch={"joint2": "positive"})
    qn, _ = ff.initial_state(arm_full_system, ref, branch={"joint2": "negative"})
    assert qp[1] > 0 > qn[1] and qp[1] == pytest.approx(-qn[1], abs=1e-9)
    for q in (qp, qn):
        assert np.sin(q[0]) + np.sin(q.sum()) == pytest.approx(0.3, abs=1e-12)
        assert np.cos(q[0]) + np.cos(q.sum()) == pytest.approx(1.2, abs=1e-12)
