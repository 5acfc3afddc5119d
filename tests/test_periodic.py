"""Outputs that wrap (``period:``): the paper's arm with its tip on a ring, its output the polar
angle atan2, through a full revolution.  The reference runs past π; the law takes the error
modulo 2π, so e follows the closed form of ë + 2ω ė + ω² e = 0 through the ±π cut, where
without the period it jumps by 2π (and the torque with it)."""

import numpy as np
import pytest
import yaml

import flatforce as ff
from flatforce.app.job import Job
from flatforce.model.chart import wrap
from conftest import ARM_URDF

X = "(sin(joint1) + sin(joint1 + joint2))"  # the tip, from the base [m]
Z = "(-(cos(joint1) + cos(joint1 + joint2)) + 1.2)"  # the tip above the ring's centre (0, -1.2) [m]


def ring_system(arm, period):
    ring = ff.ExpressionFunction(f"sqrt({X}**2 + {Z}**2) - 0.4", name="ring")  # |p - c| = 0.4 m
    angle = ff.ExpressionFunction(f"atan2({Z}, {X})", name="angle")
    return ff.ConstrainedSystem(arm, [ring], [angle if period is None else angle.periodic(period)])


def test_wrap_takes_each_row_modulo_its_period():
    e = np.array([3.5, -3.5, 0.2, 7.0, 3.5])
    P = np.array([2 * np.pi, 2 * np.pi, 2 * np.pi, 0.0, 0.0])
    np.testing.assert_allclose(wrap(e, P), [3.5 - 2 * np.pi, -3.5 + 2 * np.pi, 0.2, 7.0, 3.5], atol=1e-15)
    assert wrap(np.array([np.pi]), np.array([2 * np.pi]))[0] == -np.pi  # [−P/2, P/2)


def test_an_angle_output_wraps_through_a_full_revolution(arm):
    """A revolution −π/2 → 3π/2 (minimum jerk, 4 s from t = 0.25 s) while tracking λ = 5 + 2 sin(πt):
    the cut at α = π comes at t ≈ 2.9 s.  With period 2π the error follows its closed form to 1e-9
    and the force its reference to 1e-8 N (measured: 1.3e-11 and 3.2e-9 over 4.5 s); without it,
    e jumps by about 2π at the cut."""
    ref = ff.Reference({"angle": ff.MinimumJerk(-np.pi / 2, 1.5 * np.pi, 4.0, t0=0.25)}, {"ring": ff.Sine(2.0, 0.5, offset=5.0)})
    runs = {}
    for period in (2 * np.pi, None):
        sysm = ring_system(arm, period)
        q0, v0 = ff.initial_state(sysm, ref, psi_offset=[0.05], velocity="zero", q_guess=[0.3, 1.2])
        runs[period] = ff.simulate(sysm, ff.FlatController(sysm, ref, ff.Gains.critical(5.0)), q0, v0, duration=3.2, dt=1e-3)
    res = runs[2 * np.pi]
    assert res.completed, res.message
    assert res.psi_ref[:, 0].max() > np.pi + 0.3 and np.abs(res.psi).max() <= np.pi  # the reference past π, ψ = atan2
    t = res.t - res.t[0]
    e0, ed0 = res.e[0, 0], res.e_dot[0, 0]
    assert abs(e0 - 0.05) < 1e-12
    assert np.abs(res.e[:, 0] - (e0 + (ed0 + 5.0 * e0) * t) * np.exp(-5.0 * t)).max() < 1e-9
    assert np.abs(res.lambda_hat - res.lambda_hat_ref).max() < 1e-8
    bare = runs[None]
    cut = np.flatnonzero(np.abs(np.diff(bare.e[:, 0])) > np.pi)
    assert cut.size and abs(bare.e[cut[0] + 1, 0] - bare.e[cut[0], 0] + 2 * np.pi) < 0.1  # the jump of −2π


def test_the_compiled_law_wraps_as_its_numpy_oracle(arm):
    """The same error and torque from the compiled step and the NumPy law at states whose ψ and
    ψ_ref lie on either side of the cut (e taken modulo 2π in both, and in the Newton residual)."""
    sysm = ring_system(arm, 2 * np.pi)
    ref = ff.Reference({"angle": ff.Constant(np.pi - 0.05)}, {"ring": ff.Constant(5.0)})
    a = ff.FlatController(sysm, ref, ff.Gains.critical(5.0))
    b = ff.FlatController(sysm, ref, ff.Gains.critical(5.0), backend="numpy")
    q = ff.solve_configuration(sysm, [-np.pi + 0.05], [0.3, 1.2])  # ψ = −π + 0.05: 0.1 rad past the reference, across the cut
    for v in (np.zeros(2), np.array([0.3, -0.2])):
        x, y = a(0.0, q, v), b(0.0, q, v)
        assert abs(x.e[0] - 0.1) < 1e-12 and abs(y.e[0] - 0.1) < 1e-12
        assert np.abs(x.tau - y.tau).max() < 1e-10 * max(1.0, np.abs(y.tau).max())
    q2 = ff.solve_configuration(sysm, [np.pi + 0.05 + 2 * np.pi], [0.3, 1.2])  # a target two turns on: the same point
    np.testing.assert_allclose(q2, q, atol=1e-9)


def test_a_config_gives_an_output_its_period_and_refuses_one_on_a_constraint(tmp_path):
    cfg = {"robot": {"urdf": str(ARM_URDF)},
           "constraints": [{"name": "ring", "type": "expression", "expr": f"sqrt({X}**2 + {Z}**2) - 0.4"}],
           "outputs": [{"name": "angle", "type": "expression", "expr": f"atan2({Z}, {X})", "period": 6.283185307179586}],
           "reference": {"outputs": {"angle": {"type": "minimum_jerk", "start": -1.5707963267948966, "end": 4.71238898038469,
                                                "duration": 4.0}},
                         "forces": {"ring": 5.0}},
           "gains": {"natural_frequency": 5.0},
           "simulation": {"duration": 0.01, "dt": 0.001, "initial": {"q_guess": [0.3, 1.2]}}}  # fmt: skip
    path = tmp_path / "ring.yaml"
    path.write_text(yaml.safe_dump(cfg))
    job = Job.from_file(path)
    np.testing.assert_array_equal(job.system.output_periods, [2 * np.pi])
    cfg["constraints"][0]["period"] = 1.0
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ff.ConfigError, match=r"constraints\[0\] \(ring\)\.period: a period goes on an output"):
        Job.from_file(path)
    del cfg["constraints"][0]["period"]
    cfg["outputs"][0]["period"] = -1.0
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ff.ConfigError, match=r"period"):
        Job.from_file(path)
    with pytest.raises(ff.DimensionError, match=r"period must be one number > 0 or one per row"):
        ff.FramePosition("tip", name="p").periodic([1.0, 2.0])
