"""Outputs that wrap (``period:``): the paper's arm with its tip on a ring, its output the polar
angle atan2, through a full revolution.  The reference runs past π; the law takes the error
modulo 2π, so e follows the closed form of ë + 2ω ė + ω² e = 0 through the ±π cut; without the
period ψ would jump by 2π there, and the run stops (``output_jump``) instead of going on with a
wrong error.  And a run whose error passes its bound stops ``diverged`` instead of ending
``completed``."""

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


def ring_config(period=None, phased=False, duration=4.0) -> dict:
    """The ring as a config (a one-phase task with ``phased``): the revolution −π/2 → 3π/2 in 4 s."""
    ring = {"name": "ring", "type": "expression", "expr": f"sqrt({X}**2 + {Z}**2) - 0.4"}
    angle = {"name": "angle", "type": "expression", "expr": f"atan2({Z}, {X})", **({"period": period} if period else {})}
    cfg = {"robot": {"urdf": str(ARM_URDF)},
           "reference": {"outputs": {"angle": {"type": "minimum_jerk", "start": -1.5707963267948966, "end": 4.71238898038469,
                                                "duration": 4.0}},
                         "forces": {"ring": 5.0}},
           "gains": {"natural_frequency": 5.0},
           "simulation": {"duration": duration, "dt": 0.002, "initial": {"q_guess": [0.3, 1.2]}},
           "plan": {"dt": 0.02}}  # fmt: skip
    if phased:
        cfg["functions"] = [ring, angle]
        cfg["phases"] = [{"name": "round", "constraints": ["ring"], "outputs": ["angle"], "controlled_forces": ["ring"]}]
    else:
        cfg["constraints"], cfg["outputs"] = [ring], [angle]
    return cfg


def test_wrap_takes_each_row_modulo_its_period():
    e = np.array([3.5, -3.5, 0.2, 7.0, 3.5])
    P = np.array([2 * np.pi, 2 * np.pi, 2 * np.pi, 0.0, 0.0])
    np.testing.assert_allclose(wrap(e, P), [3.5 - 2 * np.pi, -3.5 + 2 * np.pi, 0.2, 7.0, 3.5], atol=1e-15)
    assert wrap(np.array([np.pi]), np.array([2 * np.pi]))[0] == -np.pi  # [−P/2, P/2)


def test_an_angle_output_wraps_through_its_cut(arm):
    """The revolution −π/2 → 3π/2 (minimum jerk over 4 s) from its middle (t0 = −2 s: the tip at
    the top of the ring, at full speed) while tracking λ = 5 + 2 sin(πt): the cut at α = π comes at
    t ≈ 0.6 s.  With period 2π the error follows its closed form to 1e-9 and the force its
    reference to 1e-8 N (measured: 2.2e-11 and 3.5e-9 over 1.2 s; the whole revolution, 1.3e-11
    and 3.2e-9: ``paper_ring``, notebook 08); without it, ψ (and e) would jump by −2π at the cut:
    the run stops there (``output_jump``) and says why."""
    ref = ff.Reference({"angle": ff.MinimumJerk(-np.pi / 2, 1.5 * np.pi, 4.0, t0=-2.0)}, {"ring": ff.Sine(2.0, 0.5, offset=5.0)})
    runs = {}
    for period in (2 * np.pi, None):
        sysm = ring_system(arm, period)
        q0, v0 = ff.initial_state(sysm, ref, psi_offset=[0.05], velocity="zero", q_guess=[0.3, 1.2])
        runs[period] = ff.simulate(sysm, ff.FlatController(sysm, ref, ff.Gains.critical(5.0)), q0, v0, duration=1.2, dt=1e-3)
    res = runs[2 * np.pi]
    assert res.completed, res.message
    assert res.psi_ref[:, 0].max() > np.pi + 0.3 and np.abs(res.psi).max() <= np.pi  # the reference past π, ψ = atan2
    t = res.t - res.t[0]
    e0, ed0 = res.e[0, 0], res.e_dot[0, 0]
    assert abs(e0 - 0.05) < 1e-12
    assert np.abs(res.e[:, 0] - (e0 + (ed0 + 5.0 * e0) * t) * np.exp(-5.0 * t)).max() < 1e-9
    assert np.abs(res.lambda_hat - res.lambda_hat_ref).max() < 1e-8
    bare = runs[None]  # without the period the run stops at the cut, naming the row and the fix
    assert bare.stop_reason == "output_jump", bare.message
    assert "output angle jumped by -6.2" in bare.message and "give the output period: 6.283185307179586" in bare.message
    assert bare.psi[-2, 0] > 3.1 and bare.psi[-1, 0] < -3.1  # it stopped at the sample where ψ passed π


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
    cfg = ring_config(period=6.283185307179586, duration=0.01)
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


def test_a_run_past_its_error_bound_stops_diverged(arm_full_system):
    """``max_error``: a number, a mapping per row, or the default (10 × the larger of the
    reference's span, the initial |e| and 0.1): the run that passes it stops ``diverged``, naming
    the row and the bound; None leaves it unbounded."""
    ref = ff.Reference({"x": ff.Sine(0.2, 0.5, offset=0.3)}, {"line": ff.Constant(5.0)})
    sysm = arm_full_system
    q0, v0 = ff.initial_state(sysm, ref, psi_offset=[0.05], velocity="zero", branch={"joint2": "positive"})
    ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(5.0))
    res = ff.simulate(sysm, ctrl, q0, v0, duration=0.5)
    assert res.completed  # the default bound: 10 x max(span 0.4, 0.05, 0.1) = 4 m
    for bound in (0.04, {"x": 0.04}):
        res = ff.simulate(sysm, ff.FlatController(sysm, ref, ff.Gains.critical(5.0)), q0, v0, duration=0.5, max_error=bound)
        assert res.stop_reason == "diverged" and res.t.size == 1, res.message
        assert "|e[x]| = 0.05 > 0.04: the run left its reference" in res.message
    res = ff.simulate(sysm, ff.FlatController(sysm, ref, ff.Gains.critical(5.0)), q0, v0, duration=0.2, max_error={"y": 1e-9})
    assert res.completed  # (a bound on another row)
    res = ff.simulate(sysm, ff.FlatController(sysm, ref, ff.Gains.critical(5.0)), q0, v0, duration=0.2, max_error=None)
    assert res.completed


def test_the_config_sets_the_error_bound():
    from conftest import ROOT

    job = Job.from_file(ROOT / "configs" / "paper_full.yaml", ["simulation.max_error={x: 1.0e-6}", "simulation.duration=0.1"])
    res = job.simulate()
    assert res.stop_reason == "diverged" and "|e[x]| = 0.1 > 1e-06" in res.message
    assert Job.from_file(ROOT / "configs" / "paper_full.yaml", ["simulation.max_error=null", "simulation.duration=0.1"]).simulate().completed
    with pytest.raises(ff.ConfigError, match="max_error"):
        Job.from_file(ROOT / "configs" / "paper_full.yaml", ["simulation.max_error=-1"])


def test_check_refuses_an_angle_reference_past_its_cut_without_a_period(tmp_path, capsys):
    from flatforce.app.cli import main

    cfg = ring_config()
    path = tmp_path / "ring.yaml"
    path.write_text(yaml.safe_dump(cfg))
    assert main(["check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "output angle: its reference 3.1" in out and "leaves the row's range (-3.14159, 3.14159]" in out
    assert "give the output period: 6.283185307179586" in out and "check FAILED" in out
    cfg["outputs"][0]["period"] = 6.283185307179586
    path.write_text(yaml.safe_dump(cfg))
    assert main(["check", str(path)]) == 0
    assert "leaves the row's range" not in capsys.readouterr().out


def test_check_refuses_it_in_a_phase_too(tmp_path, capsys):
    from flatforce.app.cli import main

    cfg = ring_config(phased=True)
    path = tmp_path / "ring_task.yaml"
    path.write_text(yaml.safe_dump(cfg))
    assert main(["check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "FAILS phase 'round': output angle: its reference 3.1" in out and "period: 6.283185307179586" in out
    cfg["functions"][1]["period"] = 6.283185307179586
    path.write_text(yaml.safe_dump(cfg))
    main(["check", str(path)])
    assert "leaves the row's range" not in capsys.readouterr().out
