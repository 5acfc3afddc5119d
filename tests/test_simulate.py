"""Simulator behaviour: zero-order hold, model mismatch, clean stops, integration order."""

import numpy as np
import pytest

import flatforce as ff
from conftest import arm_systems

REF = ff.Reference({"x": ff.Sine(0.3, 0.25, offset=0.3)}, {"line": 5.0})


def start(sysm, ref=REF, **kw):
    return ff.initial_state(sysm, ref, branch={"joint2": "positive"}, **kw)


def test_zero_order_hold(arm_full_system):
    q0, v0 = start(arm_full_system)
    ctrl = ff.FlatController(arm_full_system, REF, ff.Gains.critical(5.0))
    res = ff.simulate(arm_full_system, ctrl, q0, v0, duration=1.0, dt=1e-3, control_period=1e-2)
    assert res.completed
    blocks = res.tau_bar[:1000].reshape(100, 10, 2)
    assert np.all(blocks == blocks[:, :1, :])  # held constant over each 10 ms period
    assert not np.allclose(blocks[0, 0], blocks[1, 0])
    # a 100 Hz controller still tracks, but not exactly: errors of order (ẍ · T²)
    assert 1e-7 < np.abs(res.e).max() < 1e-2
    with pytest.raises(ff.DimensionError, match="multiple of dt"):
        ff.simulate(arm_full_system, ctrl, q0, v0, duration=1.0, dt=1e-3, control_period=1.5e-3)


def test_rk4_is_fourth_order(arm_under_system):
    """Halving dt shrinks the deviation from a fine reference run by about 2⁴."""
    ref = ff.Reference({"x": ff.Sine(0.3, 0.5, offset=0.3)})
    q0, v0 = start(arm_under_system, ref, psi_offset=[0.05], velocity="zero")
    ctrl = ff.FlatController(arm_under_system, ref, ff.Gains.critical(8.0))

    def final(dt):
        r = ff.simulate(arm_under_system, ctrl, q0, v0, duration=1.0, dt=dt, baumgarte=0.0)
        return r.q[-1]

    fine = final(1e-3)
    e1 = np.abs(final(0.04) - fine).max()
    e2 = np.abs(final(0.02) - fine).max()
    assert 10 < e1 / e2 < 24, (e1, e2)


def test_plant_with_mass_error(arm):
    full, _ = arm_systems(arm)
    heavy_plant = full.with_robot(arm.with_mass_scale(1.1))
    q0, v0 = start(full)
    ctrl = ff.FlatController(full, REF, ff.Gains.critical(5.0))
    nominal = ff.simulate(full, ctrl, q0, v0, duration=3.0, dt=2e-3)
    same = ff.simulate(full.with_robot(arm.with_mass_scale(1.0)), ctrl, q0, v0, duration=3.0, dt=2e-3)
    heavy = ff.simulate(heavy_plant, ctrl, q0, v0, duration=3.0, dt=2e-3)
    # the nominal run's plant reuses the controller's rows and RNEA (H = b − M q̈*); the
    # separate scale-1 plant evaluates its own rows and nonLinearEffects: two algorithms,
    # equal to rounding over the whole run
    assert np.abs(same.q - nominal.q).max() < 1e-12 and np.abs(same.lam - nominal.lam).max() < 1e-9
    assert nominal.summary()["max_abs_lambda_hat_error"] < 1e-8
    # 10 % heavier: the same torques no longer give the reference force or position
    assert heavy.summary()["max_abs_lambda_hat_error"] > 0.1
    assert 1e-4 < np.abs(heavy.e).max() < 0.05
    assert np.abs(heavy.lam - heavy.lambda_expected).max() > 0.1  # the prediction is off too
    assert np.abs(heavy.phi).max() < 1e-9  # the plant stays on its own constraint


def test_plant_with_constraint_offset(arm):
    """The real line is 1 cm lower than the model's.  The plant stays on the real line;
    a pure offset of a straight line changes neither Jφ nor the drift, so position and
    force tracking are unaffected (the remark of section 2 concerns errors in Jφ)."""
    full, _ = arm_systems(arm)
    plant, _ = arm_systems(arm, L=1.21)
    q0, v0 = start(plant)
    ctrl = ff.FlatController(full, REF, ff.Gains.critical(5.0))
    res = ff.simulate(plant, ctrl, q0, v0, duration=1.0, dt=2e-3)
    assert res.completed and np.abs(res.phi).max() < 1e-9
    assert ctrl(res.t[-1], res.q[-1], res.v[-1]).phi[0] == pytest.approx(0.01, abs=1e-9)
    assert res.summary()["max_abs_lambda_hat_error"] < 1e-8
    # a tilted real line does change Jφ: then the force is no longer the reference
    tilted = ff.ConstrainedSystem(
        arm, [ff.FramePosition("tip", axes=[[0.05, 0, -1]], target=1.2, name="line")],
        [ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")],
    )  # fmt: skip
    q0, v0 = start(tilted)
    res = ff.simulate(tilted, ctrl, q0, v0, duration=1.0, dt=2e-3)
    assert res.completed and res.summary()["max_abs_lambda_hat_error"] > 0.05


def test_stop_on_constraint_violation_keeps_the_sample(arm_full_system):
    q0, v0 = start(arm_full_system)
    q_off = q0 + np.array([0.0, 0.05])  # off the line by centimetres
    ctrl = ff.FlatController(arm_full_system, REF, ff.Gains.critical(5.0))
    res = ff.simulate(arm_full_system, ctrl, q_off, v0, duration=1.0, dt=1e-3, max_violation=1e-3)
    assert res.stop_reason == "constraint_violation"
    assert res.t.size == 1 and np.abs(res.phi[0]).max() > 1e-3
    assert "max |phi|" in res.message


def test_stop_on_nan(arm_full_system):
    q0, v0 = start(arm_full_system)
    ctrl = ff.FlatController(arm_full_system, REF, ff.Gains.critical(5.0))

    def bad_controller(t, q, v):
        out = ctrl(t, q, v)
        if t > 0.1:
            out.tau[:] = np.nan
        return out

    bad_controller.system, bad_controller.split = ctrl.system, ctrl.split  # the Controller protocol
    res = ff.simulate(arm_full_system, bad_controller, q0, v0, duration=1.0, dt=1e-3)
    assert res.stop_reason == "nan"
    assert 0.09 < res.t[-1] < 0.11 and np.all(np.isfinite(res.q))


def test_projection_keeps_the_constraint(arm_full_system):
    q0, v0 = start(arm_full_system)
    ctrl = ff.FlatController(arm_full_system, REF, ff.Gains.critical(5.0))
    res = ff.simulate(arm_full_system, ctrl, q0, v0, duration=1.0, dt=5e-3, baumgarte=0.0, projection=True)
    assert res.completed and np.abs(res.phi).max() < 1e-12


def test_bad_durations(arm_full_system):
    q0, v0 = start(arm_full_system)
    ctrl = ff.FlatController(arm_full_system, REF, ff.Gains.critical(5.0))
    for kw, match in (
        ({"duration": 1.0, "dt": 0.0}, "dt must be a positive"),
        ({"duration": -1.0, "dt": 1e-3}, "duration must be a positive"),
        ({"duration": 1e6, "dt": 1e-6}, "exceeds the limit"),
        ({"duration": float("inf"), "dt": 1e-3}, "duration must be a positive finite"),
    ):
        with pytest.raises(ff.DimensionError, match=match):
            ff.simulate(arm_full_system, ctrl, q0, v0, **kw)


def test_summary_and_names(arm_full_system):
    q0, v0 = start(arm_full_system, psi_offset=[0.05])
    ctrl = ff.FlatController(arm_full_system, REF, ff.Gains.critical(5.0))
    res = ff.simulate(arm_full_system, ctrl, q0, v0, duration=2.0, dt=2e-3)
    s = res.summary(transient=1.5)
    assert s["stop_reason"] == "completed" and s["samples"] == 1001
    # after 1.5 s the error is ≈ (e0 + ω e0 t) e^{-ωt} = 0.05·8.5·e^{-7.5} ≈ 2.4e-4
    assert s["max_abs_e_after_transient"] == pytest.approx(0.05 * 8.5 * np.exp(-7.5), rel=1e-3)
    assert res.names["tracked"] == ["line"] and res.names["q"] == ["joint1", "joint2"]


def test_rk4_rate_solves_only_the_lie_group_blocks(solo12):
    """On a free-flyer the stage rate δ̇ = dIntegrate(q, δ)⁻¹ v solves only the base's 6 × 6
    block; it equals the dense solve of the whole matrix."""
    import pinocchio as pin

    from flatforce.sim.integrator import RK4

    rk = RK4(solo12)
    assert rk.lie.tolist() == list(range(6))
    rng = np.random.default_rng(5)
    for scale in (1e-4, 0.05, 0.8):
        q = solo12.integrate(solo12.q_reference, rng.normal(scale=0.3, size=18))
        delta, vs = rng.normal(scale=scale, size=18), rng.normal(size=18)
        D = pin.dIntegrate(solo12.model, q, delta, pin.ArgumentPosition.ARG1)
        np.testing.assert_allclose(rk.rate(q, delta, vs), np.linalg.solve(D, vs), rtol=0, atol=1e-12)
    arm_rk = RK4(ff.Robot.from_urdf(__import__("conftest").ARM_URDF))
    assert arm_rk.euclidean and arm_rk.lie.size == 0


class _PlainController:
    """A controller that implements only the Controller protocol (no fused step): the run
    takes the plain path, the plant's own KKT solve after the law."""

    def __init__(self, ctrl):
        self.inner, self.system, self.split = ctrl, ctrl.system, ctrl.split
        self.force_feedback = ctrl.force_feedback

    def __call__(self, t, q, v):
        return self.inner(t, q, v)

    def reference(self, t):
        return self.inner.reference(t)


@pytest.mark.parametrize("feedback", [None, ff.ForceFeedback(kp=0.3, ki=20.0)], ids=["no_feedback", "feedback"])
def test_the_fused_step_equals_the_plain_protocol_path(arm_full_system, feedback):
    """A FlatController is a FusedController: the run does the law's second solve and the
    plant's KKT solve in one kernel.  A wrapper that offers only the Controller protocol goes
    through the law and then the plant's own KKT kernel (a second implementation of the same
    forward dynamics); both runs agree, with and without a force-feedback loop (the fused step
    applies its command as the plain call does; on the controller's own model the loop's error
    stays at rounding, so the two commands agree too)."""
    q0, v0 = start(arm_full_system)
    ctrl = ff.FlatController(arm_full_system, REF, ff.Gains.critical(5.0), force_feedback=feedback)
    plain = _PlainController(ctrl)
    assert isinstance(ctrl, ff.Controller) and isinstance(plain, ff.Controller)
    from flatforce.law.protocol import FusedController
    from flatforce.model.dynamics import Plant

    assert isinstance(ctrl, FusedController) and not isinstance(plain, FusedController)
    assert ctrl.shares_rows_with(Plant(arm_full_system))
    fused = ff.simulate(arm_full_system, ctrl, q0, v0, duration=2.0, dt=1e-3)
    other = ff.simulate(arm_full_system, plain, q0, v0, duration=2.0, dt=1e-3)
    assert fused.completed and other.completed
    np.testing.assert_allclose(fused.q, other.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fused.lam, other.lam, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fused.tau_bar, other.tau_bar, rtol=0, atol=1e-9)
    if feedback is not None:
        np.testing.assert_allclose(fused.lambda_hat_cmd, other.lambda_hat_cmd, rtol=0, atol=1e-9)
