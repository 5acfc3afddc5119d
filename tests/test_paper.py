"""The paper's example (section 3) closed-loop, against closed-form solutions.

Fully actuated (l = n = 2): flat output (ψ, λ), the error obeys ë + Λ1 ė + Λ0 e = 0
and λ = λ_ref.  Under-actuated (l = 1, τ2 ≡ 0): flat output ψ only, λ follows.
"""

import numpy as np
import pytest

import flatforce as ff

OMEGA = 5.0
REF_X = ff.Sine(0.4, 0.25, offset=0.3)  # x_ref in [-0.1, 0.7] m: clear of both singular sets
REF_LAMBDA = ff.Sine(2.0, 0.5, offset=5.0)


def closed_form_error(t, e0, ed0, omega, zeta):
    """Solution of ë + 2ζω ė + ω² e = 0."""
    if zeta == 1.0:
        return (e0 + (ed0 + omega * e0) * t) * np.exp(-omega * t)
    wd = omega * np.sqrt(1 - zeta**2)
    return np.exp(-zeta * omega * t) * (e0 * np.cos(wd * t) + (ed0 + zeta * omega * e0) / wd * np.sin(wd * t))


def test_fully_actuated_tracks_position_and_force(arm_full_system):
    sysm = arm_full_system
    ref = ff.Reference({"x": REF_X}, {"line": REF_LAMBDA})
    q0, v0 = ff.initial_state(sysm, ref, psi_offset=[0.08], velocity="zero", branch={"joint2": "positive"})
    assert q0[1] > 0
    ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(OMEGA))
    res = ff.simulate(sysm, ctrl, q0, v0, duration=10.0, dt=1e-3)
    assert res.completed, res.message
    assert res.t[-1] == pytest.approx(10.0)
    e0, ed0 = 0.08, -REF_X.derivatives(0.0)[1]
    assert res.e[0, 0] == pytest.approx(e0, abs=1e-12) and res.e_dot[0, 0] == pytest.approx(ed0, abs=1e-12)
    e_cf = closed_form_error(res.t, e0, ed0, OMEGA, 1.0)
    assert np.abs(res.e[:, 0] - e_cf).max() < 1e-6
    assert np.abs(res.lam[:, 0] - REF_LAMBDA(res.t)).max() < 1e-6
    assert np.abs(res.phi).max() < 1e-9
    # the initial error is large enough that the check is not trivial
    assert np.abs(e_cf).max() > 0.05


def test_under_actuated_tracks_position_with_passive_elbow(arm_under_system):
    sysm = arm_under_system
    ref = ff.Reference({"x": REF_X})
    q0, v0 = ff.initial_state(sysm, ref, psi_offset=[-0.06], velocity="zero", branch={"joint2": "positive"})
    gains = ff.Gains.from_frequency(OMEGA, 0.5)  # under-damped: a different closed form
    ctrl = ff.FlatController(sysm, ref, gains)
    assert ctrl.split.hat_names == [] and ctrl.split.bar_names == ["line"]
    res = ff.simulate(sysm, ctrl, q0, v0, duration=10.0, dt=1e-3)
    assert res.completed, res.message
    e_cf = closed_form_error(res.t, -0.06, -REF_X.derivatives(0.0)[1], OMEGA, 0.5)
    assert np.abs(res.e[:, 0] - e_cf).max() < 1e-6
    assert np.all(res.tau[:, 1] == 0.0)  # τ2 exactly zero: joint2 is passive
    assert np.abs(res.tau[:, 0]).max() > 1.0
    # the plant's contact force equals the controller's prediction (no force sensor)
    assert np.abs(res.lam - res.lambda_expected).max() < 1e-6
    assert np.abs(res.phi).max() < 1e-9


@pytest.mark.parametrize("actuated", [None, ["joint1"]], ids=["full", "under"])
def test_closed_loop_from_the_plan_reproduces_the_plan(arm, actuated):
    from conftest import arm_systems

    full, under = arm_systems(arm)
    sysm = full if actuated is None else under
    forces = {"line": REF_LAMBDA} if actuated is None else {}
    ref = ff.Reference({"x": REF_X}, forces)
    times = np.arange(0.0, 5.0 + 1e-9, 1e-3)
    p = ff.plan(sysm, ref, times, branch={"joint2": "positive"})
    assert p.complete, p.message
    ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(OMEGA))
    res = ff.simulate(sysm, ctrl, p.q[0], p.v[0], duration=5.0, dt=1e-3)
    assert res.completed
    assert np.abs(res.q - p.q).max() < 1e-6
    assert np.abs(res.v - p.v).max() < 1e-6
    assert np.abs(res.tau_bar - p.tau_bar).max() < 1e-6
    assert np.abs(res.lam - p.lam).max() < 1e-6
    # the plan is consistent on its own: q̇ is the derivative of q, q̈ that of q̇
    dq = np.gradient(p.q, times, axis=0)
    assert np.abs(dq[5:-5] - p.v[5:-5]).max() < 1e-4
    assert np.abs(np.gradient(p.v, times, axis=0)[5:-5] - p.a[5:-5]).max() < 1e-4


def test_plan_satisfies_the_paper_model(arm_full_system):
    """τ from the plan satisfies M q̈ + C + K = Jφᵀ λ + τ with the paper's own M, C, K, Jφ."""
    from test_arm_model import paper_C, paper_K, paper_M

    ref = ff.Reference({"x": REF_X}, {"line": REF_LAMBDA})
    p = ff.plan(arm_full_system, ref, np.linspace(0, 4, 41), branch={"joint2": "positive"})
    for q, v, a, tau, lam in zip(p.q, p.v, p.a, p.tau, p.lam):
        s1, s12 = np.sin(q[0]), np.sin(q.sum())
        Jphi = np.array([-s1 - s12, -s12])
        lhs = paper_M(q) @ a + paper_C(q, v) + paper_K(q)
        assert np.abs(lhs - (Jphi * lam[0] + tau)).max() < 1e-9
        assert abs(np.cos(q[0]) + np.cos(q.sum()) - 1.2) < 1e-11
    assert np.abs(p.lam[:, 0] - REF_LAMBDA(p.t)).max() < 1e-12


def test_chart_singularity_theta2_zero(arm_full_system):
    q = np.array([0.4, 0.0])
    st = arm_full_system.structure(q)
    assert not st.chart_ok and st.margin_chart < 1e-12
    with pytest.raises(ff.ChartSingularError, match="chart"):
        st.raise_if_singular()
    ctrl = ff.FlatController(arm_full_system, ff.Reference({"x": 0.3}, {"line": 5.0}), ff.Gains.critical(5))
    with pytest.raises(ff.ChartSingularError):
        ctrl(0.0, q, np.zeros(2))


def test_non_orthogonality_singularity_passive_link_vertical(arm_under_system):
    q = np.array([0.5, -0.5])  # sin(θ1 + θ2) = 0
    st = arm_under_system.structure(q)
    assert st.chart_ok and not st.nonorth_ok
    with pytest.raises(ff.NonOrthogonalityError) as info:
        st.raise_if_singular()
    assert "joint2" in info.value.direction  # the unreachable direction moves joint2 only
    assert info.value.singular_values[-1] < 1e-12
    ctrl = ff.FlatController(arm_under_system, ff.Reference({"x": 0.3}), ff.Gains.critical(5), q_split=[0.3, 0.8])
    with pytest.raises(ff.NonOrthogonalityError):
        ctrl(0.0, q, np.zeros(2))
    # fully actuated, the same point is regular
    assert arm_under_system.with_robot(arm_under_system.robot).structure(q).chart_ok


def test_simulation_stops_cleanly_at_the_non_orthogonal_set(arm_under_system):
    """Driving x through 0.98 m (passive link vertical for L = 1.2, on the elbow branch
    joint2 < 0) stops with the reason once the margin falls below the threshold."""
    ref = ff.Reference({"x": ff.MinimumJerk(0.3, 1.1, duration=3.0)})
    q0, v0 = ff.initial_state(arm_under_system, ref, branch={"joint2": "negative"})
    ctrl = ff.FlatController(arm_under_system, ref, ff.Gains.critical(OMEGA))
    res = ff.simulate(arm_under_system, ctrl, q0, v0, duration=4.0, dt=1e-3, min_margin=1e-2)
    assert res.stop_reason == "non_orthogonal", res.message
    assert 0.5 < res.t[-1] < 4.0 and res.t.size > 100  # kept what it recorded
    assert np.all(np.isfinite(res.tau))
    assert abs(np.sin(res.q[-1].sum())) < 0.05
    assert res.rcond_split[-1] < 1e-2 <= res.rcond_split[:-1].min()  # stopped at the first crossing


def test_simulation_stops_cleanly_at_the_chart_singularity(arm_full_system):
    ref = ff.Reference({"x": ff.MinimumJerk(0.3, 1.7, duration=3.0)}, {"line": 5.0})
    q0, v0 = ff.initial_state(arm_full_system, ref, branch={"joint2": "positive"})
    ctrl = ff.FlatController(arm_full_system, ref, ff.Gains.critical(OMEGA))
    res = ff.simulate(arm_full_system, ctrl, q0, v0, duration=4.0, dt=1e-3, min_margin=1e-2)
    assert res.stop_reason == "singular_chart", res.message
    assert abs(res.q[-1, 1]) < 0.1 and res.t.size > 100  # near θ2 = 0
    assert res.rcond_chart[-1] < 1e-2 <= res.rcond_chart[:-1].min()
