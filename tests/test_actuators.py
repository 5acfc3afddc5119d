"""The actuator-placement adviser."""

import json

import numpy as np

from flatforce.planning.actuators import advise_actuators
from flatforce.app.cli import main
from flatforce.app.job import Job
from conftest import ROOT

CONFIGS = ROOT / "configs"


def test_paper_arm_joint1_is_regular_and_joint2_crosses_x_zero(capsys):
    """On the paper's under-actuated example: joint1 alone stays regular along the shipped
    reference; joint2 alone crosses the set x = 0 (where dphi/dtheta1 = -x vanishes) at
    every zero of x_ref: twice per period."""
    job = Job.from_file(CONFIGS / "paper_under.yaml")
    p = job.plan()
    best, worst = advise_actuators(job.system, p, count=1)
    assert best.actuators == ["joint1"] and not best.crossings and best.min_margin > 0.1
    assert worst.actuators == ["joint2"] and worst.min_margin == 0.0
    x = job.reference.outputs["x"](p.t)
    zeros = np.flatnonzero(np.sign(x[1:]) != np.sign(x[:-1]))
    assert len(worst.crossings) == zeros.size == 4  # two per 4 s period of the 0.25 Hz sine over 10 s
    for (t0, t1), i in zip(worst.crossings, zeros):
        assert t0 <= p.t[i + 1] and p.t[i] <= t1
    assert main(["actuators", str(CONFIGS / "paper_under.yaml"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [d["actuators"] for d in doc] == [["joint1"], ["joint2"]] and len(doc[1]["crossings"]) == 4


def test_greedy_search_beyond_the_subset_cap():
    """Above max_subsets the greedy elimination still returns sets of the asked size, ranked,
    and its best is as good as the exhaustive best on ur5 (one table constraint)."""
    job = Job.from_file(CONFIGS / "ur5_table.yaml")
    p = job.plan()
    exhaustive = advise_actuators(job.system, p, count=5)
    greedy = advise_actuators(job.system, p, count=5, max_subsets=1)
    assert len(exhaustive) == 6 and all(len(c.actuators) == 5 for c in greedy)
    assert greedy[0].min_margin >= exhaustive[0].min_margin - 1e-12
    margins = [c.min_margin for c in exhaustive]
    assert margins == sorted(margins, reverse=True)


def test_singular_map_of_the_paper_arm(tmp_path):
    """The map's determinants on the paper's arm against the closed forms: det [Jphi; Jpsi]
    = ±sin(theta2) (the chart fails at theta2 = 0) and, joint1 actuated, det [Jphi^T P] =
    ±sin(theta1 + theta2); the figure draws."""
    from flatforce.view.plotting import singular_grids, singular_map

    job = Job.from_file(CONFIGS / "paper_under.yaml")
    g = singular_grids(job.system, ("joint1", "joint2"), n=41, split=job.controller.split)
    A, B = np.meshgrid(g["a"], g["b"])
    for det, closed in ((g["det_chart"], np.sin(B)), (g["det_split"], np.sin(A + B))):
        ratio = det[np.abs(closed) > 1e-3] / closed[np.abs(closed) > 1e-3]
        assert np.allclose(ratio, ratio[0], atol=1e-12) and abs(abs(ratio[0]) - 1.0) < 1e-12
    fig = singular_map(job.system, ("joint1", "joint2"), plan=job.plan(), n=41, q=job.q0)
    path = tmp_path / "map.png"
    fig.savefig(path)
    assert path.stat().st_size > 10_000
