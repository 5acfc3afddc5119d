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
    assert ns["res"].completed and ns["res_u"].completed
    assert (ns["res_u"].tau[:, 1] == 0).all()


def test_there_are_notebooks():
    assert NOTEBOOKS and all(os.path.getsize(p) > 1000 for p in NOTEBOOKS)
