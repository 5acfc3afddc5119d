"""The notebooks run as Jupyter runs them: nbclient, a fresh kernel, top to bottom, from their own
folder; then a last cell, added here and never stored, checks each notebook's own results in
the kernel's namespace.  Notebooks are kept without outputs."""

import json
import os
import time
import uuid
from pathlib import Path

import pytest

from conftest import ROOT, tagged_processes

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))

CHECKS = {
    "01_paper_two_link.ipynb": """
assert res.completed and res_u.completed
assert (res_u.tau[:, 1] == 0).all()
""",
    "02_manipulators.ipynb": """
assert res.completed and res_p.completed and res_w.completed
assert abs(res_w.lambda_hat - res_w.lambda_hat_ref).max() < 1e-6
""",
    "03_closed_chains_and_legs.ipynb": """
assert res_fb.completed and abs(res_fb.phi).max() < 1e-9
assert runs["hand-picked"].completed and runs["forces: auto"].completed
assert talos.completed
""",
    "04_robustness.ipynb": """
f_open, e_open = errors(open_loop)
f_fb, e_fb = errors(with_fb)
assert f_fb * 10 < f_open and e_fb <= e_open * (1 + 1e-9)
assert len(mc.rows) == 20 and all(r["stop_reason"] == "completed" for r in mc.rows)
assert abs(runs["joint1 saturated at 5 N m"].tau_applied[:, 0]).max() <= 5.0 + 1e-12
""",
    "06_phases.ipynb": """
assert res.completed and res_u.completed and problems == [] and problems_u == []
assert max(s["max_abs_dtau_bar"] for s in res.switches + res_u.switches) < 1e-6
assert any("lambda_hat_ref = [-5.0] N" in p for p in problems_5n) and rel_5n < 1e-9
assert any("reference acceleration [-0.15]" in p for p in problems_sp) and rel_sp < 1e-9
assert res_sp.completed and res_sp.switches[0]["max_abs_dtau_bar"] > 1e-3 and code_check == 1
""",
    "07_walking.ipynb": """
assert res.completed and res_mj.completed and res_t.completed and problems == [] and problems_t == []
assert abs(res.q[-1, 0] - res.q[0, 0] - 0.10) < 1e-4 and max(m["slip"].values()) < 1e-3
assert late <= 0.02 and base_gap < 0.01
touch = m["touchdowns"]  # MuJoCo: when each real contact first carried load, against the plan
assert [td["contact"][:2] for td in touch] == ["HR", "FR", "HL", "FL"]
assert all(td["first_load"] is not None and 0 <= td["delay"] <= 0.02 for td in touch), touch
""",
    "08_charts.ipynb": """
assert res.completed and np.abs(res.e[:, 0] - e_cf).max() < 1e-9 and np.abs(res.lambda_hat - res.lambda_hat_ref).max() < 1e-8
assert res.psi_ref[:, 0].max() > 4.7 and bare.stop_reason == "output_jump" and "period: 6.283185307179586" in bare.message
assert margins.min() < 1e-2 and abs(plan.psi_ref[k, 0]) < 0.05  # chart x turns singular where the tangent is vertical
assert atlas.completed and problems == [] and len(atlas.switches) == 4
assert max(sw["max_abs_dtau_bar"] for sw in report["switches"]) < 1e-9  # exact on the plan
assert max(s["max_abs_e_minus_closed_form"] for s in segments) < 1e-9  # each chart on its own closed form
assert late(atlas.t, arc_atlas) > 10 * late(res.t, arc_wrapped)  # the kicks: the atlas lags the wrapped angle
assert sp_problems == [] and [s["chart"] for s in sp["segments"]] == ["tool.y,tool.z,tool_R", "tool.x,tool.y,tool_R", "tool.y,tool.z,tool_R"]
assert cr.completed and len(cr.switches) == 4 and np.abs(cr.e[:, 0] - e_cr).max() < 1e-9
""",
    "09_friction.ipynb": """
e, f = errors(arm[("own", True)])
assert arm[("own", True)].completed and f < 1e-8 and errors(arm[("own", False)])[0] > 1e-2
assert errors(wipe[("own", True)])[1] < 1e-8 and errors(wipe[("mujoco", True)])[1] * 100 < errors(wipe[("mujoco", False)])[1]
assert sl.painleve.min() > 0.5 and len(sl.reversals) == 5
assert all(r.completed for rs in (under, ur5, touch) for r in rs.values())
for rs in (under, ur5, touch):  # compensated: the own plant's force is the law's; ignored: off in both plants
    assert errors(rs[("own", True)])[1] < 1e-8 and min(errors(rs[(e, False)])[1] for e in ("own", "mujoco")) > 0.5
assert errors(ur5[("mujoco", True)])[1] < 1e-3
assert errors(pad[("own", True)])[1] < 1e-8 and errors(pad[("mujoco", True)])[1] < 1e-3
assert not pad[("own", False)].completed and errors(pad[("mujoco", False)])[1] > 100 * errors(pad[("mujoco", True)])[1]
assert len(sweep_rows) == 2 and all(r[3] < r[1] for r in sweep_rows)  # feedback lowers the RMS force error of a wrong mu
""",
    "05_library_use.ipynb": """
assert abs(log[-1000:, 1]).max() < 1e-3  # the hand-written loop tracks
assert res.completed and c_us > 0  # the cost is measured and shown, never asserted
""",
}


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_in_a_fresh_kernel(path):
    import nbclient  # the test extra installs them: a missing one fails, never skips
    import nbformat

    nb = nbformat.read(path, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(CHECKS[path.name]))
    # the kernel is stopped at once when the last cell is done (a graceful shutdown waits about 0.5 s
    # for it): the kernel and every process it started carry a tag, and none may be left
    tag = uuid.uuid4().hex
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", shutdown_kernel="immediate",
                                     resources={"metadata": {"path": str(path.parent)}})  # fmt: skip
    client.execute(env={**os.environ, "FLATFORCE_TEST_RUN": tag})  # raises CellExecutionError, naming the cell, on any error or failed check
    if Path("/proc/self/environ").exists():
        left = tagged_processes(f"FLATFORCE_TEST_RUN={tag}")
        for _ in range(50):  # (a killed kernel is reaped at once; a child that saw it go, e.g. multiprocessing's
            # resource tracker, exits on its own: a moment)
            if not left:
                break
            time.sleep(0.1)
            left = tagged_processes(f"FLATFORCE_TEST_RUN={tag}")
        assert left == [], f"{path.name} left processes behind: {left}"


def test_there_are_notebooks():
    assert NOTEBOOKS and all(os.path.getsize(p) > 1000 for p in NOTEBOOKS)
    assert set(CHECKS) == {p.name for p in NOTEBOOKS}  # every notebook has its checks


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_outputs_are_stored(path):
    """Notebooks are kept without outputs (clear them before committing)."""
    for i, cell in enumerate(json.loads(Path(path).read_text())["cells"]):
        if cell["cell_type"] == "code":
            assert not cell.get("outputs") and cell.get("execution_count") is None, f"{path.name} cell {i} has outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_cells_have_ids_and_the_notebook_validates(path):
    """Every cell has a unique ``id`` (nbformat 4.5; a missing one is a warning today and an
    error in later nbformat), and the file validates without nbformat normalizing it."""
    import warnings

    import nbformat

    raw = json.loads(Path(path).read_text())
    ids = [cell.get("id") for cell in raw["cells"]]
    assert all(ids) and len(set(ids)) == len(ids), f"{path.name}: cell ids {ids}"
    assert (raw["nbformat"], raw["nbformat_minor"]) >= (4, 5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nbformat.validate(raw)
