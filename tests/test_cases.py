"""The robot cases in configs/, each checked the way the paper's example is: the error
follows the closed-form solution of ë + Λ1 ė + Λ0 e = 0, the tracked forces follow their
references, |φ| stays small, and flatforce check passes."""

import numpy as np
import pytest

from flatforce.planning.actuators import advise_actuators
from flatforce.app.cli import main
from flatforce.app.job import Job
from conftest import ROOT

CONFIGS = ROOT / "configs"
CASES = {"ur5_table": 2.0, "ur5_table_passive": 2.0, "five_bar": 3.0, "panda_wipe": 2.0, "solo12_stand": 2.0,
         "talos_stand": 1.0, "paper_full_friction": 3.2, "paper_under_friction": 3.2, "ur5_wipe": 2.0,
         "xarm7_table": 2.0}  # config → simulated seconds


def closed_form(t, e0, ed0, w, z):
    """e(t) of ë + 2ζω ė + ω² e = 0 (ζ = 1 or ζ < 1)."""
    if z == 1.0:
        return (e0 + (ed0 + w * e0) * t) * np.exp(-w * t)
    wd = w * np.sqrt(1 - z * z)
    return np.exp(-z * w * t) * (e0 * np.cos(wd * t) + (ed0 + z * w * e0) / wd * np.sin(wd * t))


@pytest.mark.parametrize("name", sorted(CASES))
def test_case_follows_the_closed_form(name, capsys):
    job = Job.from_file(CONFIGS / f"{name}.yaml", [f"simulation.duration={CASES[name]}"])
    res = job.simulate()
    assert res.completed, res.message
    g = job.config.spec.gains
    w = np.broadcast_to(np.asarray(g.natural_frequency, float), (job.system.n - job.system.r,))
    z = np.broadcast_to(np.asarray(g.damping_ratio, float), w.shape)
    for i in range(w.size):
        e_cf = closed_form(res.t - res.t[0], res.e[0, i], res.e_dot[0, i], w[i], z[i])
        assert np.abs(res.e[:, i] - e_cf).max() < 1e-10, (name, i)  # measured: 8e-13 on ur5
    assert np.abs(res.lambda_hat - res.lambda_hat_ref).max(initial=0.0) < 1e-6
    assert np.abs(res.phi).max() < 1e-9
    assert main(["check", str(CONFIGS / f"{name}.yaml")]) == 0
    assert "check passed" in capsys.readouterr().out


def test_ur5_passive_wrist_choices():
    """Which wrist may be passive, by the adviser along the ur5_table_passive path: wrist_1 is
    regular; wrist_3 is refused (tool0 lies on its axis), as is wrist_2 at this posture."""
    job = Job.from_file(CONFIGS / "ur5_table_passive.yaml")
    table = {tuple(sorted(set(job.system.robot.joint_names) - set(c.actuators) - {"universe"})): c
             for c in advise_actuators(job.system, job.plan(), count=5)}  # fmt: skip
    assert table[("wrist_1_joint",)].min_margin > 1e-2
    assert table[("wrist_3_joint",)].min_margin == 0.0
