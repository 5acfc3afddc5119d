"""flatforce sweep: local and Dask backends, failures as rows, resuming."""

import json

import pytest

import flatforce as ff
from flatforce.app.cli import main
from conftest import ROOT

CONFIG = ROOT / "configs" / "paper_full.yaml"
SHORT = ["simulation.duration=1.5"]
GRID = ["plant.mass_scale=1.0,1.05,1.1"]


def _numbers(rows):
    keys = ("plant.mass_scale", "max_abs_e_after_transient", "max_abs_lambda_hat_error", "peak_abs_tau_bar", "stop_reason")
    return sorted(tuple(r[k] for k in keys) for r in rows)


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return ff.sweep(CONFIG, grid=GRID, overrides=SHORT, workers=2, out=out)


def test_local_grid_with_two_workers(local):
    assert len(local.rows) == 3 and all(r["stop_reason"] == "completed" for r in local.rows)
    errs = {r["plant.mass_scale"]: r["max_abs_lambda_hat_error"] for r in local.rows}
    assert errs[1.0] < 1e-8 < errs[1.05] < errs[1.1]  # the force error grows with the mass error
    header = (local.out / "sweep.csv").read_text().splitlines()[0].split(",")
    assert {"plant.mass_scale", "max_abs_e_after_transient", "stop_reason", "seed", "wall_time"} <= set(header)
    assert (local.out / "sweep.png").exists() and len(list((local.out / "runs").glob("*.json"))) == 3


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_numbers(local, tmp_path):
    pytest.importorskip("distributed")
    res = ff.sweep(CONFIG, grid=GRID, overrides=SHORT, workers=2, backend="dask", out=tmp_path)
    assert _numbers(res.rows) == _numbers(local.rows)


def test_a_singular_run_is_a_row_and_the_others_complete(tmp_path, capsys):
    code = main(["sweep", str(CONFIG), "--grid", "simulation.min_margin=1e-6,0.5", "--set", SHORT[0],
                 "-o", str(tmp_path), "--workers", "1"])  # fmt: skip
    assert code == 0
    rows = {r["simulation.min_margin"]: r for r in json_rows(tmp_path)}
    assert rows[1e-6]["stop_reason"] == "completed"
    assert rows[0.5]["stop_reason"] in ("singular_chart", "non_orthogonal") and "margin" in rows[0.5]["message"]
    assert "1 stopped early" in capsys.readouterr().out


def json_rows(out):
    return [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]


def test_an_interrupted_sweep_resumes(tmp_path):
    first = ff.sweep(CONFIG, grid=GRID, overrides=SHORT, workers=1, out=tmp_path)
    files = sorted((tmp_path / "runs").glob("*.json"))
    stamps = {p.name: p.stat().st_mtime_ns for p in files}
    files[0].unlink()  # as if the sweep had been stopped before this run
    again = ff.sweep(CONFIG, grid=GRID, overrides=SHORT, workers=1, out=tmp_path)
    assert again.skipped == 2 and len(again.rows) == 3
    for p in sorted((tmp_path / "runs").glob("*.json")):
        if p.name != files[0].name:
            assert p.stat().st_mtime_ns == stamps[p.name]  # not run again
    assert _numbers(again.rows) == _numbers(first.rows)


def test_random_draws_are_seeded_and_parsed_as_data(tmp_path):
    a = ff.sweep(CONFIG, random=["plant.mass_scale=uniform(0.95,1.05)"], samples=3, seed=7, overrides=SHORT,
                 workers=1, out=tmp_path / "a")  # fmt: skip
    b = ff.sweep(CONFIG, random={"plant.mass_scale": "uniform(0.95,1.05)"}, samples=3, seed=7, overrides=SHORT,
                 workers=1, out=tmp_path / "b")  # fmt: skip
    assert [r["plant.mass_scale"] for r in a.rows] == [r["plant.mass_scale"] for r in b.rows]
    assert all(0.95 <= r["plant.mass_scale"] <= 1.05 for r in a.rows)
    with pytest.raises(ff.ConfigError, match="normal\\(MU,SIGMA\\) or uniform\\(A,B\\)"):
        ff.sweep(CONFIG, random=["plant.mass_scale=__import__('os')"], out=tmp_path / "c")
