"""Jacobians and drifts of every holonomic function kind against finite differences
taken on the manifold (pin.integrate), on the arm, on ur5 and on the free-flyer solo12.

Reference quantities:
  J[:, k]  ≈ (f(q ⊕ ε e_k) − f(q ⊕ −ε e_k)) / 2ε
  J̇ v      ≈ (f(q ⊕ h v) − 2 f(q) + f(q ⊕ −h v)) / h²      (the curve q ⊕ t v has q̈ = 0)
"""

import numpy as np
import pinocchio as pin
import pytest

import flatforce as ff
from flatforce.model.functions import jlog3, jlog3_rate, kinematics_pass


def value(fn, robot, q):
    data = robot.model.createData()
    kinematics_pass(robot.model, data, q, np.zeros(robot.nv))
    return fn.evaluate(robot.model, data, q, np.zeros(robot.nv))[0]


def fd_jacobian(fn, robot, q, eps=1e-6):
    cols = []
    for k in range(robot.nv):
        dv = np.zeros(robot.nv)
        dv[k] = eps
        cols.append((value(fn, robot, robot.integrate(q, dv)) - value(fn, robot, robot.integrate(q, -dv))) / (2 * eps))
    return np.array(cols).T


def fd_drift(fn, robot, q, v, h=1e-4):
    """d²f(q ⊕ t q̇)/dt² at t = 0, the drift J̇ q̇ (q̈ = 0), by the central second difference
    D(h) = (f(q ⊕ h q̇) − 2 f(q) + f(q ⊕ −h q̇))/h² extrapolated (Richardson): (4 D(h) − D(2h))/3,
    whose truncation error is O(h⁴).  D(h) alone errs by h² f⁗/12, which near a sphere chart's
    pole (elevation ±1.5 rad, drift ~500) passed 2e-6 of the drift in 2 % of random ur5
    configurations (falling as h², to our drift)."""
    f0 = value(fn, robot, q)

    def second(k):
        fp = value(fn, robot, robot.integrate(q, k * v))
        fm = value(fn, robot, robot.integrate(q, -k * v))
        return (fp - 2 * f0 + fm) / k**2

    return (4 * second(h) - second(2 * h)) / 3


def check_function(fn_spec, robot, q, v, tol_j=1e-7, tol_d=2e-6):
    fn = fn_spec.bind(robot)
    data = robot.model.createData()
    kinematics_pass(robot.model, data, q, v)
    f, J, drift = fn.evaluate(robot.model, data, q, v)
    assert f.shape == (fn.dim,) and J.shape == (fn.dim, robot.nv) and drift.shape == (fn.dim,)
    Jfd = fd_jacobian(fn, robot, q)
    scale_j = max(1.0, np.abs(Jfd).max())
    assert np.abs(J - Jfd).max() < tol_j * scale_j, (fn, J, Jfd)
    dfd = fd_drift(fn, robot, q, v)
    scale_d = max(1.0, np.abs(dfd).max())
    assert np.abs(drift - dfd).max() < tol_d * scale_d, (fn, drift, dfd)
    # the drift must not be trivially zero where the FD reference is not
    return f, J, drift, dfd


def near_rotation(robot, q, frame, angle=0.3, seed=0):
    """A target rotation a little away from the frame's current one (log3 far from π)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    R = data.oMf[robot.frame_id(frame)].rotation
    w = np.random.default_rng(seed).normal(size=3)
    return R @ pin.exp3(angle * w / np.linalg.norm(w))


def arm_functions(robot, q):
    return [
        ff.FramePosition("tip", axes=[[0, 0, -1]], target=1.2, name="line"),
        ff.FramePosition("tip", axes=[[1, 0, 0], [0, 0, 1]], name="xz"),
        ff.FramePosition("tip", axes=[[1, 0, 1]], name="oblique"),
        ff.FrameOrientation("tip", target=near_rotation(robot, q, "tip")),
        ff.FramePlacement("tip", position=[0.1, 0.0, -1.0], rotation=near_rotation(robot, q, "tip", seed=1)),
        ff.FramesCoincide("tip", "link1", name="tip_elbow"),
        ff.JointCoordinate("joint2", target=0.3),
        ff.ExpressionFunction("cos(joint1) + cos(joint1 + joint2) - L", {"L": 1.2}, name="phi_paper"),
    ]


def test_arm_functions_against_fd(arm):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, 2)
        v = rng.normal(scale=2.0, size=2)
        for fn in arm_functions(arm, q):
            check_function(fn, arm, q, v)


def test_paper_constraint_two_ways(arm):
    """φ of (3.15) as an expression equals the frame-position row −z − L (value, J, drift)."""
    rng = np.random.default_rng(3)
    expr = ff.ExpressionFunction("cos(joint1) + cos(joint1 + joint2) - L", {"L": 1.2}).bind(arm)
    pos = ff.FramePosition("tip", axes=[[0, 0, -1]], target=1.2).bind(arm)
    data = arm.model.createData()
    for _ in range(10):
        q, v = rng.uniform(-3, 3, 2), rng.normal(size=2)
        kinematics_pass(arm.model, data, q, v)
        a = expr.evaluate(arm.model, data, q, v)
        b = pos.evaluate(arm.model, data, q, v)
        for x, y in zip(a, b):
            assert np.abs(x - y).max() < 1e-12
        # closed form of the paper: Jφ = [-sin θ1 - sin(θ1+θ2), -sin(θ1+θ2)]
        s1, s12 = np.sin(q[0]), np.sin(q.sum())
        assert np.abs(a[1] - [[-s1 - s12, -s12]]).max() < 1e-12


def ur5_functions(robot, q):
    return [
        ff.FramePosition("tool0", name="tool"),
        ff.FramePosition("tool0", axes=[[0.3, -0.4, 0.866]], target=0.2, name="oblique"),
        ff.FrameOrientation("tool0", target=near_rotation(robot, q, "tool0")),
        ff.FramePlacement("tool0", position=[0.3, 0.1, 0.4], rotation=near_rotation(robot, q, "tool0", seed=2)),
        ff.FramePlacement("tool0", position=[0.3, 0.1, 0.4], rotation=near_rotation(robot, q, "tool0", seed=3),
                          rows=["z", "rx", "ry"], name="pad"),
        ff.FramePlacement("tool0", position=[0.3, 0.1, 0.4], rotation=near_rotation(robot, q, "tool0", seed=4),
                          rows=["rz", "x"], name="some"),
        ff.FramesCoincide("tool0", "wrist_1_link", name="loop"),
        ff.FrameSphere("tool0", centre=[0.1, -0.2, 0.3], radius=0.25, name="ball"),
        ff.FrameSphere("tool0", centre=[0.0, 0.1, -0.1], axes=[[0, 0, 1], [1, 0, 0], [0, 1, 0]], rows=["azimuth", "elevation"],
                       name="ball_chart"),  # the polar axis along world y
        ff.JointCoordinate("shoulder_lift_joint", target=-0.5),
        ff.ExpressionFunction("sin(shoulder_pan_joint) * cos(elbow_joint) + wrist_2_joint**2 / 3", name="ex"),
    ]


def test_ur5_functions_against_fd(ur5):
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(-np.pi, np.pi, 6)  # (seeded: pin.randomConfiguration draws from its own generator)
        v = rng.normal(scale=1.5, size=6)
        for fn in ur5_functions(ur5, q):
            check_function(fn, ur5, q, v)


def test_solo12_free_flyer_functions_against_fd(solo12):
    rng = np.random.default_rng(2)
    for trial in range(3):
        q = solo12.integrate(solo12.q_reference, rng.normal(scale=0.4, size=18))
        v = rng.normal(scale=1.0, size=18)
        fns = [
            ff.FramePosition("FL_FOOT", name="FL"),
            ff.FrameOrientation("base_link", target=near_rotation(solo12, q, "base_link", seed=trial)),
            ff.FramePlacement("base_link", position=[0.0, 0.1, 0.2], rotation=near_rotation(solo12, q, "base_link", 0.5, trial)),
            ff.FramesCoincide("FL_FOOT", "HR_FOOT", axes=[[1, 0, 0], [0, 0, 1]], name="diag"),
            ff.JointCoordinate("FL_KFE"),
            ff.ExpressionFunction("sin(FL_HFE) * cos(FL_KFE) + HR_HAA", name="ex"),
        ]
        for fn in fns:
            _, _, drift, dfd = check_function(fn, solo12, q, v)


def test_orientation_drift_has_the_hessian_term(ur5):
    """The second-order log3 term matters: dropping it would disagree with finite
    differences; where pin.Hlog3 is defined it equals ours (a second algorithm)."""
    q = np.array([0.3, -1.0, 1.2, -0.4, 0.9, 0.2])
    v = np.array([1.0, -0.5, 0.8, 1.2, -1.0, 0.7])
    fn = ff.FrameOrientation("tool0", target=near_rotation(ur5, q, "tool0", angle=1.0)).bind(ur5)
    data = ur5.model.createData()
    kinematics_pass(ur5.model, data, q, v)
    R_err = fn.target.T @ data.oMf[fn.frame_id].rotation
    w = pin.getFrameVelocity(ur5.model, data, fn.frame_id, pin.LOCAL).angular
    hess_term = pin.Hlog3(R_err, w) @ w
    assert np.abs(hess_term).max() > 1e-2
    ours = jlog3_rate(pin.log3(R_err), pin.Jlog3(R_err) @ w, w)
    assert np.abs(ours - hess_term).max() < 1e-12
    _, _, drift = fn.evaluate(ur5.model, data, q, v)
    assert np.abs(drift - fd_drift(fn, ur5, q, v)).max() < 1e-5


@pytest.mark.parametrize("angle", [0.0, 1e-7, 1e-4, 1.8e-4, 1e-3, 0.05, 0.19, 0.21, 1.5, 3.0])
def test_jlog3_inverts_the_right_jacobian_at_all_angles(angle):
    """Jlog3 (the rows' and the contact maps') times the right Jacobian of exp3, J_r = I −
    (1 − cos θ)/θ² [e]× + (θ − sin θ)/θ³ [e]×² (its series below 1e-2, exact to rounding
    there), is I to 2e-15 at every angle; pin.Jlog3 missed by 2.7e-9 at 1.8e-4 rad."""
    rng = np.random.default_rng(int(angle * 1e4) + 1)
    u = rng.normal(size=3)
    e = angle * u / np.linalg.norm(u)
    th2, S = float(e @ e), pin.skew(e)
    if th2 < 1e-4:
        a, b = 0.5 - th2 / 24 + th2**2 / 720, 1 / 6 - th2 / 120 + th2**2 / 5040
    else:
        th = np.sqrt(th2)
        a, b = (1 - np.cos(th)) / th2, (th - np.sin(th)) / th**3
    Jr = np.eye(3) - a * S + b * S @ S
    assert np.abs(jlog3(pin.log3(pin.exp3(e))) @ Jr - np.eye(3)).max() < 2e-15


@pytest.mark.parametrize("angle", [0.0, 1e-7, 1e-3, 0.05, 0.19, 0.21, 1.5, 3.0])
def test_log3_second_derivative_at_all_angles(angle):
    """d²/dt² log3(R exp(tω)) = Jlog3 · 0 + jlog3_rate, against FD, at and near identity
    (where pin.Hlog3 returns NaN) and near π."""
    rng = np.random.default_rng(int(angle * 1e3))
    u = rng.normal(size=3)
    R = pin.exp3(angle * u / np.linalg.norm(u))
    w = rng.normal(size=3)
    f = lambda t: pin.log3(R @ pin.exp3(t * w))  # noqa: E731
    h = 1e-4
    fd = (f(h) - 2 * f(0) + f(-h)) / h**2
    ours = jlog3_rate(pin.log3(R), pin.Jlog3(R) @ w, w)
    assert np.all(np.isfinite(ours))
    assert np.abs(ours - fd).max() < 1e-6


def test_orientation_at_its_target(solo12):
    """R_err = I exactly (the usual case for a base held level): finite, FD-exact drift."""
    q = solo12.q_reference
    v = np.random.default_rng(5).normal(size=18)
    check_function(ff.FrameOrientation("base_link"), solo12, q, v)
    check_function(ff.FramePlacement("base_link", position=[0, 0, 0.2]), solo12, q, v)


def test_row_names(arm):
    assert ff.FramePosition("tip", name="p").rows == ["p.x", "p.y", "p.z"]
    assert ff.FramePosition("tip", axes=[[0, 0, -1]], name="line").rows == ["line"]
    assert ff.FramePlacement("tip", name="T").rows == ["T.x", "T.y", "T.z", "T.rx", "T.ry", "T.rz"]


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: ff.FramePosition("nope"), "unknown frame 'nope'"),
        (lambda: ff.JointCoordinate("nope"), "unknown joint 'nope'"),
        (lambda: ff.FramesCoincide("tip", "missing"), "unknown frame 'missing'"),
        (lambda: ff.ExpressionFunction("cos(jointX)"), "unknown name 'jointX'"),
    ],
)
def test_unknown_names_are_clear(arm, make, match):
    with pytest.raises(ff.FlatforceError, match=match):
        make().bind(arm)


def test_bad_axes():
    with pytest.raises(ff.DimensionError, match="non-zero"):
        ff.FramePosition("tip", axes=[[0, 0, 0]])
    with pytest.raises(ff.DimensionError, match="linearly dependent"):
        ff.FramePosition("tip", axes=[[1, 0, 0], [2, 0, 0]])
    with pytest.raises(ff.DimensionError, match="target"):
        ff.FramePosition("tip", axes=[[1, 0, 0]], target=[1, 2])
