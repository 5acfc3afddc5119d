"""The python-control flatsys view (ff.to_flatsys)."""

import numpy as np
import pytest

import flatforce as ff
from conftest import ARM_URDF, arm_systems

# python-control takes seconds to import: only the worker that runs this module imports it
pytestmark = pytest.mark.xdist_group("python-control")


@pytest.fixture(scope="module")
def fs():
    return pytest.importorskip("control.flatsys")


@pytest.fixture(scope="module")
def arm_flat(fs):
    arm = ff.Robot.from_urdf(ARM_URDF)
    full, _ = arm_systems(arm)
    q0, _ = ff.initial_state(full, ff.Reference({"x": 0.1}, {"line": 5.0}), branch={"joint2": "positive"}, velocity="zero")
    return full, q0, ff.to_flatsys(full, q_guess=q0)


def test_forward_and_reverse_are_inverse(arm_flat):
    """reverse(forward(x, u)) = (x, u) at random consistent states, and forward(reverse(z)) = z
    for the flag entries the parametrization uses."""
    full, q0, sysf = arm_flat
    assert sysf.ninputs == sysf.noutputs == 2 and sysf.nstates == 4
    rng = np.random.default_rng(4)
    for _ in range(5):
        z = [np.array([rng.uniform(-0.3, 0.6), rng.normal(), rng.normal()]), np.array([rng.uniform(1, 10), 0.0, 0.0])]
        x, u = sysf.reverse(z)
        back = sysf.forward(x, u)
        np.testing.assert_allclose(back[0], z[0], atol=1e-9)
        assert back[1][0] == pytest.approx(z[1][0], abs=1e-9)
        x2, u2 = sysf.reverse(back)
        np.testing.assert_allclose(np.concatenate([x2, u2]), np.concatenate([x, u]), atol=1e-9)


def test_point_to_point_plan_is_tracked(arm_flat, fs):
    """python-control plans a rest-to-rest move of the paper's arm (x from 0.1 to 0.5 m in 2 s,
    5 N on the line); flatforce tracks it: states and torques equal the plan's to 1e-9 (against
    python-control's own evaluation of its trajectory, every 10 ms)."""
    full, q0, sysf = arm_flat
    x0, u0 = sysf.reverse([np.array([0.1, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])])
    xf, uf = sysf.reverse([np.array([0.5, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])])
    traj = fs.point_to_point(sysf, [0.0, 2.0], x0, u0, xf, uf, basis=fs.PolyFamily(8))
    ref = ff.trajectory_reference(full, traj, 0.0, 2.0)
    res = ff.simulate(full, ff.FlatController(full, ref, ff.Gains.critical(5.0)), x0[:2], x0[2:], duration=2.5, dt=1e-3)
    assert res.completed and res.psi[-1, 0] == pytest.approx(0.5, abs=1e-9)
    m = np.flatnonzero(res.t <= 2.0)[::10]  # every 10 ms: python-control's own evaluation is slow
    xs, us = traj.eval(res.t[m])
    assert np.abs(res.q[m] - xs[:2].T).max() < 1e-9 and np.abs(res.tau_bar[m] - us.T).max() < 1e-8


def test_a_polyfamily_plan_compiles_to_its_own_derivatives(arm_flat, fs):
    """A ``PolyFamily`` plan compiles (the law evaluates it with its other rows, not in Python per
    stage): the compiled rows equal the signal's own ``derivatives`` (its Taylor polynomial) and
    python-control's evaluation of the trajectory, inside [t0, t1] and held outside; another
    basis stays in Python."""
    full, q0, sysf = arm_flat
    x0, u0 = sysf.reverse([np.array([0.1, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])])
    xf, uf = sysf.reverse([np.array([0.5, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])])
    traj = fs.point_to_point(sysf, [0.5, 2.5], x0, u0, xf, uf, basis=fs.PolyFamily(8, T=2.0))
    ref = ff.trajectory_reference(full, traj, 0.5, 2.5)
    bound = ref.bind(["x"], ["line"])
    assert bound.external == []  # both rows compiled
    t = np.concatenate([np.linspace(0.0, 3.0, 61), [0.5, 2.5]])
    compiled = bound.sample(t)  # (T, 3, rows)
    for i, sig in enumerate(bound.signals):
        np.testing.assert_allclose(compiled[:, :, i], sig.derivatives(t).T, rtol=1e-12, atol=1e-10)
    for tk in t[(t >= 0.5) & (t <= 2.5)][::10]:  # python-control's own flat flag of its plan
        z = sysf.forward(*[a[:, 0] for a in traj.eval([tk])])
        s = bound.sample(tk)
        np.testing.assert_allclose(s[:, 0], z[0][:3], atol=1e-8)
        assert s[0, 1] == pytest.approx(z[1][0], abs=1e-8)
    assert (compiled[t < 0.5, 1:, :] == 0).all() and (compiled[t > 2.5, 1:, :] == 0).all()  # held: at rest
    bezier = fs.point_to_point(sysf, [0.0, 2.0], x0, u0, xf, uf, basis=fs.BezierFamily(8))
    assert ff.trajectory_reference(full, bezier, 0.0, 2.0).bind(["x"], ["line"]).external == [0, 1]
