"""The notebooks run top to bottom (their code cells, in order, in one namespace)."""

import json
import os
from pathlib import Path

import matplotlib
import pytest

from conftest import ROOT

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, monkeypatch):
    matplotlib.use("Agg")
    monkeypatch.chdir(path.parent)  # notebooks use paths relative to their folder
    nb = json.loads(Path(path).read_text())
    ns: dict = {"__name__": "__notebook__"}
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            code = "".join(cell["source"])
            exec(compile(code, f"{path.name}[cell {i}]", "exec"), ns)  # noqa: S102 - our own notebook
    CHECKS[path.name](ns)


def _paper(ns):
    assert ns["res"].completed and ns["res_u"].completed
    assert (ns["res_u"].tau[:, 1] == 0).all()


def _robustness(ns):
    f_open, e_open = ns["errors"](ns["open_loop"])
    f_fb, e_fb = ns["errors"](ns["with_fb"])
    assert f_fb * 10 < f_open and e_fb <= e_open * (1 + 1e-9)
    assert len(ns["mc"].rows) == 50 and all(r["stop_reason"] == "completed" for r in ns["mc"].rows)
    r = ns["runs"]["joint1 saturated at 5 N m"]
    assert abs(r.tau_applied[:, 0]).max() <= 5.0 + 1e-12


CHECKS = {"01_paper_two_link.ipynb": _paper, "02_manipulators.ipynb": lambda ns: _manipulators(ns), "03_closed_chains_and_legs.ipynb": lambda ns: _legs(ns),
          "04_robustness.ipynb": _robustness, "05_library_use.ipynb": lambda ns: _library(ns)}


def _library(ns):
    assert abs(ns["log"][-1000:, 1]).max() < 1e-3  # the hand-written loop tracks
    assert ns["res"].completed and ns["c_us"] > 0  # the cost is measured and shown, never asserted


def test_there_are_notebooks():
    assert NOTEBOOKS and all(os.path.getsize(p) > 1000 for p in NOTEBOOKS)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_outputs_are_stored(path):
    """Notebooks are kept without outputs (clear them before committing)."""
    for i, cell in enumerate(json.loads(Path(path).read_text())["cells"]):
        if cell["cell_type"] == "code":
            assert not cell.get("outputs") and cell.get("execution_count") is None, f"{path.name} cell {i} has outputs"


def _manipulators(ns):
    assert ns["res"].completed and ns["res_p"].completed and ns["res_w"].completed
    assert abs(ns["res_w"].lambda_hat - ns["res_w"].lambda_hat_ref).max() < 1e-6


def _legs(ns):
    assert ns["res_fb"].completed and abs(ns["res_fb"].phi).max() < 1e-9
    assert ns["runs"]["hand-picked"].completed and ns["runs"]["forces: auto"].completed
    assert ns["talos"].completed


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_in_a_fresh_kernel(path, tmp_path):
    """The notebook as Jupyter runs it: nbclient in a fresh kernel, top to bottom, from its own
    folder (outputs are not written back)."""
    nbclient = pytest.importorskip("nbclient")
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
