"""The plan's compiled Newton against the Python least-squares Newton, and its damped path."""

import numpy as np
import pytest

import flatforce as ff
import flatforce.planning.parametrization as planning
from conftest import arm_systems

REF = ff.Reference({"x": ff.Sine(0.3, 0.25, offset=0.3)}, {"line": 5.0})


def _python_plan(monkeypatch, *args, **kw):
    """The same plan with the compiled Newton switched off (the path NumPy rows take)."""
    with monkeypatch.context() as m:
        m.setattr(planning, "_Newton", lambda *a, **k: None)
        return ff.plan(*args, **kw)


@pytest.mark.parametrize("dt", [1e-3, 0.25, 1.5])
def test_compiled_newton_equals_the_python_newton(arm, monkeypatch, dt):
    """Fine grids (one Newton step from the predictor) and coarse ones (several steps, the
    predictor far off): the same configurations, velocities and torques, on the constraint
    and on the reference to the Newton tolerance."""
    full, _ = arm_systems(arm)
    times = np.arange(0.0, 3.0 + 1e-9, dt)
    p = ff.plan(full, REF, times, branch={"joint2": "positive"})
    p_py = _python_plan(monkeypatch, full, REF, times, branch={"joint2": "positive"})
    assert p.complete and p_py.complete
    np.testing.assert_allclose(p.q, p_py.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(p.v, p_py.v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(p.tau, p_py.tau, rtol=0, atol=1e-8)
    for t, q in zip(p.t, p.q):
        st = full.kinematics(q)
        assert abs(st.phi[0]) < 1e-12 and abs(st.psi[0] - REF.outputs["x"](t)) < 1e-12


def test_damped_newton_from_a_bad_start(arm, monkeypatch):
    """Samples far apart on a fast move start Newton far from the solution, where full steps
    overshoot: the damped search still lands on φ = 0, ψ = ψ_ref (and is used)."""
    full, _ = arm_systems(arm)
    move = ff.Reference({"x": ff.MinimumJerk(-0.9, 0.9, duration=0.02)}, {"line": 5.0})
    calls = []
    damped = planning._Newton._damped
    monkeypatch.setattr(planning._Newton, "_damped", lambda self, q, S: calls.append(1) or damped(self, q, S))
    times = np.array([0.0, 0.01, 0.02])
    p = ff.plan(full, move, times, branch={"joint2": "positive"})
    assert p.complete, p.message
    assert calls  # the full-step Newton gave up at least once
    for t, q in zip(p.t, p.q):
        st = full.kinematics(q)
        assert abs(st.phi[0]) < 1e-12 and abs(st.psi[0] - move.outputs["x"](t)) < 1e-12
