"""The compiled path against the NumPy path (its oracle) and against independent references.

* The fused evaluator equals every function's own NumPy ``evaluate`` (Pinocchio's
  getFrameJacobian / getFrameClassicalAcceleration / log3 / Jlog3) to 1e-12 at random
  states, orientations up to near π included, and a user's Python subclass falls back.
* The compiled control step equals ``backend="numpy"`` to 1e-12 on every shipped config.
* The compiled reference equals the signals' NumPy ``derivatives`` to 1e-12.
* A ``Plant`` on its own gives the accelerations and forces of an independent
  Schur-complement solve (Cholesky of M), with Baumgarte terms.
"""

import functools
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg

import flatforce as ff
from flatforce.model.sliding import effective_jacobian, frame_motion, slip_direction, sliding_contacts
from flatforce.model.evaluator import Evaluator
from flatforce.model.functions import evaluate_all, kinematics_pass
from flatforce.app.job import Job
from flatforce.model.dynamics import Plant
from test_functions import arm_functions, near_rotation

pytestmark = pytest.mark.xdist_group("compiled")  # its job cache shared by both config tests, on one worker

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.yaml"))


def numpy_rows(robot, functions, q, v):
    data = robot.model.createData()
    kinematics_pass(robot.model, data, q, v)
    return evaluate_all(functions, robot.model, data, q, v, robot.nv)


def assert_evaluator_matches(robot, functions, q, v, tol=1e-12):
    bound = [f.bind(robot) for f in functions]
    ev = Evaluator(robot, bound)
    ev.evaluate(q, v)
    val, J, drift = numpy_rows(robot, bound, q, v)
    scale = max(1.0, np.abs(J).max(), np.abs(drift).max())
    assert np.abs(ev.value - val).max() < tol * max(1.0, np.abs(val).max())
    assert np.abs(ev.J - J).max() < tol * scale
    assert np.abs(ev.drift - drift).max() < tol * scale
    return ev


def test_evaluator_on_the_arm(arm):
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, v = rng.uniform(-2.5, 2.5, 2), rng.normal(scale=2.0, size=2)
        fns = arm_functions(arm, q) + [ff.FramesCoincide("tip", "universe", name="tip_world")]
        ev = assert_evaluator_matches(arm, fns, q, v)
        assert ev.python == [] and [f.name for f, _ in ev.expressions] == ["phi_paper"]  # the expression compiled


def test_evaluator_on_every_kind_on_the_ur5(ur5):
    """Every compiled kind on the UR5 (positions, orientations, placements, a loop, both spheres:
    the tool on a ball and its chart about another polar axis, a joint) against each function's
    own NumPy rows (Pinocchio's frame Jacobian and classical acceleration, the expression's tape):
    every kind compiled."""
    from test_functions import ur5_functions

    rng = np.random.default_rng(7)
    for _ in range(6):
        q, v = rng.uniform(-np.pi, np.pi, 6), rng.normal(scale=1.5, size=6)
        ev = assert_evaluator_matches(ur5, ur5_functions(ur5, q), q, v)
        assert ev.python == [] and ev.kernels.orientation


@pytest.mark.parametrize("angle", [0.0, 1e-7, 0.3, 2.0, 3.0, np.pi - 1e-4])
def test_evaluator_orientations_on_solo12(solo12, angle):
    """Free-flyer base and feet, log3 from identity to near π, against pin.log3/Jlog3."""
    rng = np.random.default_rng(int(angle * 1000))
    q = solo12.integrate(solo12.q_reference, rng.normal(scale=0.5, size=18))
    v = rng.normal(size=18)
    fns = [ff.FramePosition(f, name=f) for f in ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT")]
    fns += [ff.FramePlacement("base_link", name="base", rotation=near_rotation(solo12, q, "base_link", angle=angle)),
            ff.FrameOrientation("FL_FOOT", target=near_rotation(solo12, q, "FL_FOOT", angle=angle, seed=4), name="o"),
            ff.FramePlacement("FR_FOOT", name="pad", rows=["z", "rx", "ry"], position=[0.1, 0.0, 0.2],
                              rotation=near_rotation(solo12, q, "FR_FOOT", angle=angle, seed=5)),
            ff.FramePlacement("HL_FOOT", name="part", rows=["x", "y", "rz"], rotation=near_rotation(solo12, q, "HL_FOOT", angle=angle, seed=6)),
            ff.FramesCoincide("FL_FOOT", "HR_FOOT", axes=[[1, 0, 0], [0, 1, 1]], target=[0.1, 0.2], name="c"),
            ff.JointCoordinate("FL_KFE", target=0.2)]  # fmt: skip
    assert assert_evaluator_matches(solo12, fns, q, v).compiled


def test_placements_view_is_data_oMi_and_the_copy_fallback_agrees(solo12, monkeypatch):
    """Evaluator.X reads data.oMi in place (every joint, after every pass); where that memory
    cannot be viewed the evaluator copies the parent joints' placements instead, with the
    same rows to the last bit."""
    import flatforce.model.evaluator as fe

    rng = np.random.default_rng(11)
    fns = [ff.FramePosition(f, name=f).bind(solo12) for f in ("FL_FOOT", "HR_FOOT")]
    fns.append(ff.FramePlacement("base_link", name="base").bind(solo12))
    view = Evaluator(solo12, fns)
    assert view.fetch == [] and not view.X.flags.writeable
    monkeypatch.setattr(fe, "placements_view", lambda data, nj: None)
    copy = Evaluator(solo12, fns)
    assert sorted(j for j, _ in copy.fetch) == sorted({solo12.model.frames[solo12.frame_id(f)].parentJoint for f in ("FL_FOOT", "HR_FOOT", "base_link")})
    for _ in range(3):
        q = solo12.integrate(solo12.q_reference, rng.normal(scale=0.5, size=18))
        v = rng.normal(size=18)
        view.evaluate(q, v)
        copy.evaluate(q, v)
        for j in range(solo12.model.njoints):
            M = view.data.oMi[j]
            np.testing.assert_array_equal(view.X[j], np.concatenate([M.rotation.ravel(order="F"), M.translation]))
        for a, b in ((view.value, copy.value), (view.J, copy.J), (view.drift, copy.drift)):
            np.testing.assert_array_equal(a, b)


def test_continuous_joint_coordinate():
    """A continuous joint (q = (cos θ, sin θ)) compiles to atan2 like the NumPy path, in a
    joint coordinate and in an expression of it."""
    robot = ff.Robot.from_example_robot_data("double_pendulum_continuous")
    rng = np.random.default_rng(5)
    names = [n for n, j in robot.joints.items() if j.nq == 2]
    assert names
    for _ in range(4):
        q = robot.integrate(pin.neutral(robot.model), rng.uniform(-np.pi, np.pi, robot.nv))  # (seeded: cos θ, sin θ)
        v = rng.normal(size=robot.nv)
        expr = ff.ExpressionFunction(f"sin({names[0]}) * {names[-1]}**2 - atan2({names[-1]}, 2.0)", name="ex")
        ev = assert_evaluator_matches(robot, [ff.JointCoordinate(n, target=0.4) for n in names] + [expr], q, v)
        assert ev.compiled and len(ev.expressions) == 1


class ScaledHeight(ff.FramePosition):
    """A user's own kind without a compiled form: 2 × the tip height (Python rows)."""

    def compile(self, frames):
        return None

    def _evaluate(self, model, data, q, v):
        f, J, d = super()._evaluate(model, data, q, v)
        return 2 * f, 2 * J, 2 * d


def test_python_subclass_falls_back_and_controller_agrees(arm):
    line = ScaledHeight("tip", axes=[[0, 0, -1]], target=1.2, name="line")
    sysm = ff.ConstrainedSystem(arm, [line], [ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")])
    ref = ff.Reference({"x": ff.Sine(0.4, 0.25, offset=0.3)}, {"line": ff.Sine(2.0, 0.5, offset=5.0)})
    q, v = ff.initial_state(sysm, ref, psi_offset=[0.05], branch={"joint2": "positive"})
    v = v + 0.3 * np.array([1.0, -0.5])
    assert not Evaluator(arm, sysm.constraints).compiled
    compiled = ff.FlatController(sysm, ref, ff.Gains.critical(5.0))
    numpy = ff.FlatController(sysm, ref, ff.Gains.critical(5.0), backend="numpy")
    for t in (0.0, 0.7, 2.3):
        a, b = compiled(t, q, v), numpy(t, q, v)
        assert np.abs(a._buf - b._buf).max() < 1e-12 * max(1.0, np.abs(b._buf).max())


class Ramp(ff.Signal):
    """A user's own signal (not compiled): r = t²."""

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        return np.stack([t * t, 2 * t, 2 + 0 * t])


def test_compiled_reference_equals_numpy_signals():
    sigs = [ff.Constant(1.5), ff.Sine(0.4, 0.25, offset=0.3, phase=0.2), ff.Polynomial([1.0, -2.0, 0.5, 0.25]),
            ff.MinimumJerk(0.1, 0.9, duration=2.0, t0=0.5), ff.Spline([0, 1, 2.5, 4], [0, 1, -1, 0.5]),
            ff.MinimumJerk(2.0, 15.0, 2.0) + ff.Sine(3.0, 0.5), Ramp(), Ramp() + ff.Constant(1.0),
            ff.Hermite([0, 1, 2.5, 4], [0, 1, -1, 0.5], [0.5, 0, 2, -1], [0, 3, -2, 1])]  # fmt: skip
    ref = ff.Reference({f"s{i}": s for i, s in enumerate(sigs)}).bind([f"s{i}" for i in range(len(sigs))], [])
    assert ref.external == [6, 7]
    times = np.concatenate([np.linspace(-1, 5, 301), [0.0, 0.5, 1.0, 2.5, 4.0]])  # knots and ends exactly
    batch = ref.sample(times)
    for k, t in enumerate(times):
        scalar = ref.sample(float(t))
        want = np.stack([s.derivatives(t) for s in sigs], axis=-1)
        assert np.abs(scalar - want).max() < 1e-12 * max(1.0, np.abs(want).max())
        assert np.abs(batch[k] - scalar).max() < 1e-13 * max(1.0, np.abs(want).max())


@functools.cache
def _job(path):
    """One Job per shipped config for both tests below (the plant test uses its model and start,
    not its controller's state)."""
    return Job.from_file(path)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_compiled_step_equals_numpy_on_shipped_configs(path):
    """Every shipped config; of a phased one, every phase's law (times inside the phase)."""
    job = _job(path)
    if job.task is None:
        laws = [(job.system, job.controller, job.reference, 0.0)]
    else:
        laws = [(p.system, c, c.reference, p.t_start) for p, c in zip(job.task.phases, job.controller.controllers)]
    for sysm, ctrl, ref, t0 in laws:
        _compiled_equals_numpy(path, job, sysm, ctrl, ref, t0)


def _compiled_equals_numpy(path, job, sysm, ctrl, ref, t0):
    numpy = ff.FlatController(sysm, ref, ctrl.gains, split=ctrl.split, backend="numpy")
    rng = np.random.default_rng(1)
    states = [(job.q0, job.v0)]
    for _ in range(4):  # random states near the start, on and off the constraint
        q = sysm.robot.integrate(job.q0, rng.normal(scale=0.05, size=sysm.n))
        states.append((q, job.v0 + rng.normal(scale=0.3, size=sysm.n)))
    for k, (q, v) in enumerate(states):
        t = t0 + 0.37 * k
        a, b = ctrl(t, q, v), numpy(t, q, v)
        for name in a._FIELDS:
            x, y = getattr(a, name), getattr(b, name)
            assert np.abs(x - y).max(initial=0.0) < 1e-12 * max(1.0, np.abs(y).max(initial=0.0)), (path.stem, name)
        # the margins are LAPACK's estimates of rcond_1, which may pick other pivots on ties
        # (solo12's symmetric feet): both must bracket the exact value, rcond <= est <= n rcond
        data = sysm.robot.model.createData()
        st = sysm.kinematics(q, v, data, backend="numpy")
        contacts = sliding_contacts(sysm.constraints)  # J_eff in the force columns, ŝ as the law takes it
        motions = [frame_motion(sysm.robot.model, data, c.frame_id) for c in contacts]
        s_list = [slip_direction(m[0], m[1], c.normal, v, b.qdd, 1e-12)[0] for c, m in zip(contacts, motions)]
        J_force = effective_jacobian(contacts, st.J_phi, motions, s_list)
        split = np.hstack([J_force.T @ ctrl._Rbar, sysm.actuation.P])
        for est_a, est_b, A in ((a.rcond_chart, b.rcond_chart, st.J_chart), (a.rcond_split, b.rcond_split, split)):
            exact = 1.0 / (np.abs(A).sum(0).max() * np.abs(np.linalg.inv(A)).sum(0).max())
            for est in (est_a, est_b):
                assert exact * (1 - 1e-9) <= est <= sysm.n * exact, (path.stem, est, exact)
        # the determinants' signs from the kernels' LU factors, against slogdet
        assert a.det_sign_chart == b.det_sign_chart == np.linalg.slogdet(st.J_chart)[0]
        assert a.det_sign_split == b.det_sign_split == np.linalg.slogdet(split)[0]


def schur_forward_dynamics(robot, q, v, tau, J, gamma, J_force=None):
    """q̈, λ of M q̈ + h = τ + J_forceᵀλ, J q̈ = γ by Cholesky of M and the Schur complement
    (J_force = J unless given: J_eff of sliding contacts); h with the joints' damping and Coulomb
    friction of a moving joint (D q̇ + F sign q̇), the armature in M."""
    model = robot.model
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(model, data, q, v, np.zeros(robot.nv)) + model.damping * v + model.friction * np.sign(v)
    c = scipy.linalg.cho_factor(M)
    MJ = scipy.linalg.cho_solve(c, (J if J_force is None else J_force).T)
    a0 = scipy.linalg.cho_solve(c, tau - h)
    lam = np.linalg.solve(J @ MJ, gamma - J @ a0)
    return a0 + MJ @ lam, lam


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_plant_equals_independent_schur_solve(path):
    """Every shipped config's plant; of a phased one, every phase's constraint set."""
    job = _job(path)
    for sysm in [job.system] if job.task is None else [p.system for p in job.task.phases]:
        _plant_equals_schur(job, sysm)


def _plant_equals_schur(job, sysm):
    rng = np.random.default_rng(2)
    for wb in (0.0, 10.0):
        plant = Plant(sysm, baumgarte=wb)
        for _ in range(3):
            q = sysm.robot.integrate(job.q0, rng.normal(scale=0.05, size=sysm.n))  # off φ = 0: Baumgarte acts
            v = rng.normal(scale=0.5, size=sysm.n)
            tau = rng.normal(scale=5.0, size=sysm.n)
            data = sysm.robot.model.createData()
            st = sysm.kinematics(q, v, data, backend="numpy")
            gamma = -st.drift_phi - 2 * wb * (st.J_phi @ v) - wb**2 * st.phi
            J_force = st.J_phi.copy()  # a sliding contact's friction -mu f_n s, s = v_t / |v_t| (it moves)
            pads = {f.name: f for f in sysm.constraints if getattr(f, "is_pad", False)}
            for c in sliding_contacts(sysm.constraints):
                J6 = pin.getFrameJacobian(sysm.robot.model, data, c.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                Jp = J6[:3]
                vt = Jp @ v - (c.normal @ (Jp @ v)) * c.normal
                s = vt / np.linalg.norm(vt)
                J_force[c.row] -= c.mu * c.sigma * s @ Jp
                if c.name in pads:  # a pad: at its centre of pressure r, r x (-mu f_n s) = mu (tau . s) n, tau = sum_j lam_j R_t e_j
                    R_t = pads[c.name].rotation_target
                    for j, axis in ((c.row + 1, R_t[:, 0]), (c.row + 2, R_t[:, 1])):
                        J_force[j] += c.mu * (axis @ s) * (R_t[:, 2] @ J6[3:])
            a, lam = schur_forward_dynamics(sysm.robot, q, v, tau, st.J_phi, gamma, J_force)
            ps = plant.accel(q, v, tau)
            assert np.abs(ps.qdd - a).max() < 1e-9 * max(1.0, np.abs(a).max())
            assert np.abs(ps.lam - lam).max(initial=0.0) < 1e-9 * max(1.0, np.abs(lam).max(initial=0.0))
            assert np.abs(ps.phi - st.phi).max(initial=0.0) < 1e-13  # (a free phase has no rows)
            assert 1e-14 < ps.rcond <= 1.0


def test_native_lu_equals_lapack():
    """kernels.lu (written out for n <= 24) against LAPACK's dgesv/dgecon through scipy: the
    same solution to rounding, and the same rcond estimate (which may take another path on a
    tie, so it must at least bracket the exact rcond_1 like LAPACK's: rcond <= est <= n rcond)."""
    from scipy.linalg import lapack

    from flatforce.kernels.lu import NATIVE_MAX, lu_resolve, lu_solve

    rng = np.random.default_rng(7)
    same = 0
    for trial in range(400):
        n = int(rng.integers(1, NATIVE_MAX + 1))
        A = rng.normal(size=(n, n))
        if trial % 4 == 0 and n > 1:
            A[:, 0] = A[:, 1] + 1e-7 * rng.normal(size=n)  # ill-conditioned
        b = rng.normal(size=n)
        At, x = np.ascontiguousarray(A.T), b.copy()
        iw, fw = np.zeros(2 * n + 4, np.int32), np.zeros(4 * n + 2)
        rc = lu_solve(At, x, iw, fw)
        lu, piv, x_ref, _ = lapack.dgesv(A, b)
        rc_ref, _ = lapack.dgecon(lu, np.abs(A).sum(axis=0).max(), norm="1")
        exact = 1.0 / (np.abs(A).sum(axis=0).max() * np.abs(np.linalg.inv(A)).sum(axis=0).max())
        assert np.abs(x - x_ref).max() <= 1e-13 * np.abs(x_ref).max() / rc_ref
        assert exact * (1 - 1e-9) <= rc <= n * exact * (1 + 1e-9)
        same += abs(rc - rc_ref) <= 1e-10 * rc_ref
        y = b.copy()
        lu_resolve(At, iw[4 : 4 + n], y, iw)
        np.testing.assert_array_equal(y, x)
    assert same >= 390  # the estimates agree but for rare ties
    # an exactly singular matrix: rcond 0, the right-hand side left alone
    A = np.array([[1.0, 2.0], [2.0, 4.0]])
    x = np.array([1.0, 1.0])
    assert lu_solve(np.ascontiguousarray(A.T), x, np.zeros(8, np.int32), np.zeros(10)) == 0.0


def test_joint_jacobian_rate_equals_pinocchio(solo12, ur5):
    """J̇_w formed from J_w and q̇ (kernels.rows.joint_jacobian_rate) against Pinocchio's
    computeJointJacobiansTimeVariation, on a free-flyer and a fixed arm at random states."""
    from flatforce.kernels import layout as L
    from flatforce.kernels.rows import joint_jacobian_rate

    rng = np.random.default_rng(2)
    for robot in (solo12, ur5):
        model, data = robot.model, robot.model.createData()
        ev = Evaluator(robot, [])
        jtree = ev.views[("i", L.I_JTREE)]
        for _ in range(5):
            q = robot.integrate(robot.q_reference, rng.normal(scale=0.7, size=robot.nv))
            v = rng.normal(scale=2.0, size=robot.nv)
            pin.computeJointJacobiansTimeVariation(model, data, q, v)
            dJ = np.zeros((6, robot.nv))
            joint_jacobian_rate(data.J, v, jtree, np.zeros((model.njoints, 6)), dJ)
            assert np.abs(dJ - data.dJ).max() < 1e-13 * max(1.0, np.abs(data.dJ).max())


@pytest.mark.parametrize("local", [False, True])
def test_orientation_axis_selection(ur5, local):
    """FrameOrientation(axes=..., local=...): the compiled rows equal the NumPy ones, the
    Jacobian is the derivative of the value (finite differences on the manifold), and with
    world axes x, y the two rows are the tilts a_i · log3(R R_tᵀ)."""
    rng = np.random.default_rng(8)
    q = ur5.integrate(ur5.q_reference, rng.normal(scale=0.4, size=ur5.nv))
    v = rng.normal(size=ur5.nv)
    data = ur5.model.createData()
    pin.framesForwardKinematics(ur5.model, data, q)
    fid = ur5.frame_id("tool0")
    target = pin.exp3(np.array([0.2, -0.1, 0.3])) @ data.oMf[fid].rotation
    f = ff.FrameOrientation("tool0", target=target, axes=[[1, 0, 0], [0, 1, 0]], local=local, name="tilt")
    assert f.rows == ["tilt.rx", "tilt.ry"]
    assert_evaluator_matches(ur5, [f], q, v)
    b = f.bind(ur5)
    kinematics_pass(ur5.model, data, q, v)
    val, J, _ = b.evaluate(ur5.model, data, q, v)
    R = data.oMf[fid].rotation
    e_world = pin.log3(R @ target.T) if not local else pin.log3(target.T @ R)
    np.testing.assert_allclose(val, e_world[:2], atol=1e-12)
    h, dq = 1e-6, rng.normal(size=ur5.nv)
    fd = (b.evaluate(ur5.model, *_pass(ur5, ur5.integrate(q, h * dq)))[0]
          - b.evaluate(ur5.model, *_pass(ur5, ur5.integrate(q, -h * dq)))[0]) / (2 * h)  # fmt: skip
    np.testing.assert_allclose(fd, J @ dq, atol=1e-7)


def _pass(robot, q):
    data = robot.model.createData()
    kinematics_pass(robot.model, data, q, np.zeros(robot.nv))
    return data, q, np.zeros(robot.nv)
