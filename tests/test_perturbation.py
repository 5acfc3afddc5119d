"""Perturbed plants (model errors, friction, saturation, noise, delay) and force feedback."""

import numpy as np
import pinocchio as pin
import pytest

import flatforce as ff
from flatforce.app.cli import main
from flatforce.sim.perturbation import EffectsRuntime
from conftest import ARM_URDF, ROOT, arm_systems

REF = ff.Reference({"x": ff.Sine(0.3, 0.25, offset=0.3)}, {"line": ff.Sine(2.0, 0.5, offset=5.0)})


@pytest.fixture(scope="module")
def paper():
    arm = ff.Robot.from_urdf(ARM_URDF)
    full, _ = arm_systems(arm)
    q0, v0 = ff.initial_state(full, REF, branch={"joint2": "positive"})
    return arm, full, q0, v0


def test_force_feedback_on_a_heavier_plant(paper):
    """The paper's arm, fully actuated, on a 10 % heavier plant: with the force loop
    (kp = 0.5, ki = 50 1/s) the tracked force error after the transient is at least 10 times
    smaller than without, and the position error is no worse.  6 s: the errors are periodic after
    the transient, their maxima after 2 s the same over 4, 6 and 10 s (measured)."""
    _, full, q0, v0 = paper
    heavy = ff.perturbed_plant(full, mass_scale=1.1)
    runs = {}
    for name, fb in (("open", None), ("loop", ff.ForceFeedback(0.5, 50.0))):
        ctrl = ff.FlatController(full, REF, ff.Gains.critical(5.0), force_feedback=fb)
        r = ff.simulate(heavy, ctrl, q0, v0, duration=6.0, dt=1e-3)
        assert r.completed
        after = r.t > 2.0
        runs[name] = (np.abs(r.lambda_hat - r.lambda_hat_ref)[after].max(), np.abs(r.e)[after].max(), r)
    assert runs["open"][0] > 1.0  # the model error shows in the force
    assert runs["loop"][0] * 10 < runs["open"][0]
    assert runs["loop"][1] <= runs["open"][1] * (1 + 1e-9)
    r = runs["loop"][2]
    np.testing.assert_allclose(r.lambda_hat_ref[:, 0], REF.forces["line"](r.t), atol=1e-12)  # the true reference
    assert np.abs(r.lambda_hat_cmd - r.lambda_hat_ref).max() > 0.5  # the command differs from it


@pytest.mark.parametrize("G, kp, ki, stable", [(1.0, 0.5, 50.0, True), (0.7, 0.0, 300.0, True),
                                               (1.3, 0.9, 10.0, False), (1.0, 0.0, 2500.0, False)])  # fmt: skip
def test_force_loop_on_a_static_map_follows_the_stated_condition(G, kp, ki, stable):
    """λ̂_meas = G λ̂_cmd + d measured one sample late (T = 1 ms): the loop converges to
    e = 0 exactly when the roots of z² − (1 − G kp − T G ki) z − G kp are inside the unit circle."""
    T, d, ref = 1e-3, -1.2, 5.0
    roots = np.roots([1.0, -(1 - G * kp - T * G * ki), -G * kp])
    assert (np.abs(roots).max() < 1) == stable
    fb = ff.ForceFeedback(kp, ki, i_max=1e9)
    cmd = ref
    for k in range(20000):
        meas = G * cmd + d
        fb.update(k * T, np.array([ref]), np.array([meas]))
        cmd = fb.command(np.array([ref]))[0]
        if abs(cmd) > 1e6:
            break
    e = abs(ref - (G * cmd + d))
    assert (e < 1e-9) if stable else (e > 1e-3)


def test_model_errors_reach_the_plant(paper):
    """Per-link mass scale and centre-of-mass offset change the plant's inertias, a tilt turns
    the constraint's axis, an offset moves its target; the controller's model is untouched."""
    arm, full, q0, v0 = paper
    pp = ff.perturbed_plant(full, mass_scale={"joint2": 1.5}, com_offset={"joint1": [0.0, 0.0, 0.05]},
                            constraint_offsets={"line": 0.01}, constraint_tilt={"line": [0.0, 0.1, 0.0]})  # fmt: skip
    m0, m1 = arm.model, pp.system.robot.model
    j1, j2 = m0.getJointId("joint1"), m0.getJointId("joint2")
    assert m1.inertias[j2].mass == pytest.approx(1.5 * m0.inertias[j2].mass)
    assert m1.inertias[j1].mass == m0.inertias[j1].mass
    np.testing.assert_allclose(m1.inertias[j1].lever - m0.inertias[j1].lever, [0, 0, 0.05], atol=1e-15)
    line0, line1 = full.constraints[0], pp.system.constraints[0]
    np.testing.assert_allclose(line1.axes[0], pin.exp3(np.array([0.0, 0.1, 0.0])) @ line0.axes[0], atol=1e-15)
    assert line1.target[0] == pytest.approx(line0.target[0] + 0.01)
    ctrl = ff.FlatController(full, REF, ff.Gains.critical(5.0))
    q, v = ff.project_state(pp.system, q0, v0)
    r = ff.simulate(pp, ctrl, q, v, duration=1.0, dt=1e-3)
    assert r.completed and np.abs(r.phi).max() < 1e-9  # the plant stays on its own, tilted line


def test_friction_saturation_and_delay(paper, tmp_path):
    """What the plant applied: τ̄ clipped at the limit, the command k samples late; friction
    enters the plant as −b q̇ − c tanh(q̇ / v_s)."""
    arm, full, q0, v0 = paper
    rt = EffectsRuntime(full, ff.PlantEffects(friction={"all": (0.3, 0.2)}, friction_smoothing=0.01), [0])
    v = np.array([0.5, -1e-3])
    np.testing.assert_allclose(rt.friction(v), -0.3 * v - 0.2 * np.tanh(v / 0.01), atol=1e-15)
    ctrl = ff.FlatController(full, REF, ff.Gains.critical(5.0))
    sat = ff.perturbed_plant(full, saturation={"joint1": 3.0})
    r = ff.simulate(sat, ctrl, q0, v0, duration=0.5, dt=1e-3, stop_on_contact_violation=False)
    assert np.abs(r.tau_applied[:, 0]).max() <= 3.0 + 1e-12 and np.abs(r.tau[:, 0]).max() > 3.0
    late = ff.perturbed_plant(full, delay=2)
    with pytest.raises(ff.DimensionError, match="needs a control_period"):
        ff.simulate(late, ctrl, q0, v0, duration=0.1, dt=1e-3)
    r = ff.simulate(late, ctrl, q0, v0, duration=0.3, dt=1e-3, control_period=1e-3)
    np.testing.assert_array_equal(r.tau_applied[2:], r.tau[:-2])
    fr = ff.simulate(ff.perturbed_plant(full, friction={"joint2": (0.5, 0.0)}), ctrl, q0, v0, duration=0.5, dt=1e-3)
    nominal = ff.simulate(full, ctrl, q0, v0, duration=0.5, dt=1e-3)
    assert fr.completed and np.abs(fr.e - nominal.e).max() > 1e-4  # friction the model does not know


def test_noise_is_seeded(paper):
    _, full, q0, v0 = paper
    ctrl = ff.FlatController(full, REF, ff.Gains.critical(5.0))
    runs = [ff.simulate(ff.perturbed_plant(full, noise={"q": 1e-4, "v": 1e-3}, seed=s), ctrl, q0, v0, duration=0.5,
                        dt=1e-3, control_period=2e-3) for s in (1, 1, 2)]  # fmt: skip
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    assert np.abs(runs[0].q - runs[2].q).max() > 1e-7
    assert np.abs(runs[0].e).max() > 1e-5


def test_plant_and_force_feedback_from_yaml(tmp_path, capsys):
    text = (ROOT / "configs" / "paper_full.yaml").read_text().replace("../robots/", str(ROOT / "robots") + "/")
    text += ("plant: {mass_scale: 1.1, friction: {all: {viscous: 0.01}}, noise: {force: 0.01}, seed: 3}\n"
             "force_feedback: {kp: 0.5, ki: 50}\n")  # fmt: skip
    p = tmp_path / "fb.yaml"
    p.write_text(text)
    assert main(["run", str(p), "-o", str(tmp_path), "-q", "--no-plot", "--set", "simulation.duration=3"]) == 0
    bad = text.replace("all: {viscous: 0.01}", "elbow: {viscous: 0.01}")
    p.write_text(bad)
    assert main(["check", str(p)]) == 2
    assert "plant: friction: unknown joint 'elbow'" in capsys.readouterr().err


def test_urdf_saturation_limits(paper):
    """saturation: urdf clips each actuator at its joint's URDF effort limit (200 N m on the arm)."""
    _, full, _, _ = paper
    rt = EffectsRuntime(full, ff.PlantEffects(saturation="urdf"), [0])
    np.testing.assert_array_equal(rt.limit, full.robot.effort_limits()[:2])
    np.testing.assert_allclose(rt.saturate(np.array([250.0, -300.0])), [200.0, -200.0])


def test_summary_reports_the_force_error_over_the_whole_run_and_after_the_transient(tmp_path, capsys):
    """Issue 14's case: the paper's arm with a 10 % heavier plant.  The force-feedback loop
    (ki = 50) takes a while to integrate the error away, so its whole-run maximum looks like no
    improvement; after the 2 s transient it is two orders of magnitude below the open loop's.  Over
    6 s of the config's 10: the errors are periodic, their maxima at 3.0 s (open) and 3.93 s (loop)."""
    import json

    text = (ROOT / "configs" / "paper_full.yaml").read_text().replace("../robots/", str(ROOT / "robots") + "/")
    summaries = {}
    for name, extra in (("open", ""), ("fb", "force_feedback: {ki: 50}\n")):
        p = tmp_path / f"{name}.yaml"
        p.write_text(text + "plant: {mass_scale: 1.1}\n" + extra)
        assert main(["run", str(p), "-o", str(tmp_path / name), "-q", "--no-plot", "--set", "simulation.duration=6"]) == 0
        summaries[name] = json.loads((tmp_path / name / "paper_full.json").read_text())["summary"]
        res = np.load(tmp_path / name / "paper_full.npz")
        t, err = res["t"], np.abs(res["lambda_hat"] - res["lambda_hat_ref"]).max(axis=1)
        s = summaries[name]
        assert s["transient"] == 2.0
        assert s["max_abs_lambda_hat_error"] == err.max()  # recomputed from the result file
        assert s["max_abs_lambda_hat_error_after_transient"] == err[t >= 2.0].max()
    assert "whole run" in capsys.readouterr().out
    open_, fb = summaries["open"], summaries["fb"]
    assert fb["max_abs_lambda_hat_error"] > 0.5 * open_["max_abs_lambda_hat_error"]  # the whole run hides it
    assert fb["max_abs_lambda_hat_error_after_transient"] < 0.02 * open_["max_abs_lambda_hat_error_after_transient"]
