r"""Parameter sweeps: many runs of one config, one table, on one core, a pool or a cluster.

Every combination of the grids (``KEY=V1,V2,...``, values parsed as YAML) is run ``samples``
times with fresh random draws (``KEY=normal(MU,SIGMA)`` or ``uniform(A,B)``; parsed as data,
never evaluated).  Each run is one ``flatforce run`` with those keys ``--set``, isolated: an
error or an early stop is a row with its reason, never a crashed sweep.  Each run writes
``DIR/runs/<id>.json``; a run whose JSON exists is not run again (resumable).  Runs are
deterministic given the sweep's seed: draw k uses ``SeedSequence(seed).spawn`` child k.

Executors (the same run function for both): ``local``, a process pool; ``dask``, a
``distributed`` cluster: an existing scheduler (``address``) or a LocalCluster on 127.0.0.1,
closed at the end.  The table is a list of dicts (:class:`SweepResult`), and a pandas
DataFrame through :meth:`SweepResult.frame` when pandas is installed (optional: the rows are
plain data, and the CSV is written without it).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
import sys
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError, FlatforceError

METRICS = ("max_abs_e_after_transient", "max_abs_lambda_hat_error", "max_abs_lambda_hat_error_after_transient",
           "max_abs_phi", "min_rcond_chart", "min_rcond_split", "min_contact_normal_force", "min_contact_friction_margin", "peak_abs_tau_bar")  # fmt: skip
_DIST = re.compile(r"^\s*(normal|uniform)\(\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*\)\s*$")


@dataclass
class SweepResult:
    """The sweep's rows (one dict per run: parameters, metrics, stop reason, seed, wall time)."""

    rows: list
    keys: list
    out: Path | None = None
    skipped: int = 0
    files: dict = field(default_factory=dict)

    def frame(self):
        """The rows as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - optional
            raise FlatforceError("SweepResult.frame() needs pandas (pip install pandas); .rows is the same table") from exc
        return pd.DataFrame(self.rows)


def parse_grid(items: Sequence[str] | Mapping) -> dict:
    """``KEY=V1,V2`` (or a mapping key → list) → {key: [values]} (values parsed as YAML)."""
    if isinstance(items, Mapping):
        return {k: list(v) for k, v in items.items()}
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--grid takes KEY=V1,V2,..., got {item!r}")
        key, vals = item.split("=", 1)
        out[key.strip()] = [_value(v) for v in vals.split(",")]
    return out


def _value(text: str):
    """A grid value: YAML data, with numbers such as 1e-6 (a string to YAML 1.1) as floats."""
    from .config import safe_load

    x = safe_load(text)
    if isinstance(x, str):
        try:
            return float(x)
        except ValueError:
            return x
    return x


def parse_random(items: Sequence[str] | Mapping) -> dict:
    """``KEY=normal(MU,SIGMA)`` / ``uniform(A,B)`` → {key: (kind, a, b)}."""
    pairs = items.items() if isinstance(items, Mapping) else [i.split("=", 1) if "=" in i else (i, "") for i in items]
    out = {}
    for key, spec in pairs:
        m = _DIST.match(str(spec))
        if not m:
            raise ConfigError(f"--random {key}: give normal(MU,SIGMA) or uniform(A,B), got {spec!r}")
        kind, a, b = m.group(1), float(m.group(2)), float(m.group(3))
        if kind == "normal" and b < 0 or kind == "uniform" and b < a:
            raise ConfigError(f"--random {key}: {spec} (sigma >= 0, A <= B)")
        out[key.strip()] = (kind, a, b)
    return out


def _runs(grid: dict, random: dict, samples: int, seed: int):
    """(parameters, seed) of every run."""
    combos = list(itertools.product(*grid.values())) if grid else [()]
    children = np.random.SeedSequence(seed).spawn(max(1, samples) * len(combos))
    runs = []
    for c, combo in enumerate(combos):
        for s in range(max(1, samples)):
            child = children[c * max(1, samples) + s]
            rng = np.random.default_rng(child)
            params = dict(zip(grid.keys(), combo))
            for key, (kind, a, b) in random.items():
                params[key] = float(rng.normal(a, b) if kind == "normal" else rng.uniform(a, b))
            runs.append((params, int(child.generate_state(1)[0])))
    return runs


def _run_id(params: dict, seed: int, base: Sequence[str]) -> str:
    text = json.dumps({"p": params, "seed": seed, "set": list(base)}, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def run_one(config_path: str, params: dict, seed: int, base_overrides: Sequence[str], out_dir: str, run_id: str) -> dict:
    """One run of the sweep (module level, so a process pool or a Dask worker can call it):
    the row of the table; never raises."""
    from .job import Job
    from .results import save_json

    t0 = time.perf_counter()
    row = {"run": run_id, **params, "seed": seed}
    try:
        overrides = list(base_overrides) + [f"{k}={json.dumps(v)}" for k, v in params.items()]
        job = Job.from_file(config_path, overrides)
        res = job.simulate()
        s = res.summary(transient=job.config.spec.output.transient)
        row.update({k: s.get(k) for k in METRICS[:5]})
        contacts = s.get("contacts", {})
        row["min_contact_normal_force"] = min((c["min_normal_force"] for c in contacts.values()), default=None)
        fr = [c["min_friction_margin"] for c in contacts.values() if "min_friction_margin" in c]
        row["min_contact_friction_margin"] = min(fr, default=None)
        row["peak_abs_tau_bar"] = float(np.abs(res.tau_bar).max()) if res.t.size else None
        row["stop_reason"] = s["stop_reason"]
        row["message"] = s["message"]
    except FlatforceError as exc:
        row.update({k: None for k in METRICS})
        row["stop_reason"], row["message"] = "error", str(exc)
    except Exception as exc:  # an internal error is a row too, never a crashed sweep
        row.update({k: None for k in METRICS})
        row["stop_reason"], row["message"] = "error", f"{type(exc).__name__}: {exc}"
    row["wall_time"] = time.perf_counter() - t0
    save_json(Path(out_dir) / "runs" / f"{run_id}.json", row)
    return row


def sweep(config, grid=(), random=(), samples: int = 1, seed: int = 0, workers: int | None = None,
          backend: str = "local", address: str | None = None, out=None, overrides=(),
          progress: bool = True) -> SweepResult:  # fmt: skip
    r"""Run the sweep (see the module) and write ``DIR/sweep.csv``, ``DIR/sweep.png`` and each
    run's JSON under ``DIR/runs``.

    Args:
        config: the config file.
        grid: ``["KEY=V1,V2", ...]`` or {key: [values]}.
        random: ``["KEY=normal(MU,SIGMA)", ...]`` or {key: "uniform(A,B)"}.
        samples: random draws per grid combination.
        workers: processes (local) or Dask workers (a LocalCluster); default the CPU count.
        backend: ``"local"`` or ``"dask"``.
        address: a running Dask scheduler (``tcp://host:port``).
        out: the results folder (default ``output.dir`` of the config, then ``sweep/``).
    """
    from .config import load_config

    config = Path(config)
    cfg = load_config(config, overrides=overrides)  # fail early on a bad config
    grid, random = parse_grid(grid), parse_random(random)
    if not grid and not random:
        raise ConfigError("sweep: give at least one --grid or --random key")
    if backend not in ("local", "dask"):
        raise ConfigError(f"--backend must be local or dask, got {backend!r}")
    for key in list(grid) + list(random):
        load_config(config, overrides=list(overrides) + [f"{key}={json.dumps(_sample_value(grid, random, key))}"])
    out = Path(out) if out else Path(cfg.spec.output.dir) / f"{cfg.name}_sweep"
    (out / "runs").mkdir(parents=True, exist_ok=True)
    runs = _runs(grid, random, samples, seed)
    todo, rows = [], {}
    for params, s in runs:
        rid = _run_id(params, s, overrides)
        done = out / "runs" / f"{rid}.json"
        if done.exists():
            rows[rid] = json.loads(done.read_text())
        else:
            todo.append((params, s, rid))
    skipped = len(rows)
    workers = workers or os.cpu_count() or 1
    args = [(str(config.resolve()), p, s, list(overrides), str(out), rid) for p, s, rid in todo]
    bar = _bar(len(runs), skipped, progress)
    try:
        if backend == "local":
            _run_local(args, workers, rows, bar)
        else:
            _run_dask(args, workers, address, rows, bar)
    finally:
        if bar is not None:
            bar.close()
    ordered = [rows[_run_id(p, s, overrides)] for p, s in runs if _run_id(p, s, overrides) in rows]
    keys = list(grid) + list(random)
    result = SweepResult(ordered, keys, out, skipped)
    result.files = _write_outputs(result, random)
    return result


def _sample_value(grid, random, key):
    return grid[key][0] if key in grid else random[key][1]


def _bar(total, done, progress):
    if not progress or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="run", desc="sweep", leave=False)


def _run_local(args, workers, rows, bar):
    if not args:
        return
    if workers == 1:
        for a in args:
            rows[a[-1]] = run_one(*a)
            if bar is not None:
                bar.update(1)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_one, *a): a[-1] for a in args}
        for f in as_completed(futures):
            rows[futures[f]] = f.result()
            if bar is not None:
                bar.update(1)


def _run_dask(args, workers, address, rows, bar):
    try:
        from distributed import Client, LocalCluster, as_completed as dask_completed
    except ImportError as exc:
        raise FlatforceError("--backend dask needs dask[distributed] (pip install 'flatforce[dask]')") from exc
    cluster = None
    if address is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)  # fmt: skip
    client = Client(address or cluster)
    try:
        if not args:
            return
        futures = [client.submit(run_one, *a, key=f"flatforce-run-{a[-1]}", pure=False) for a in args]
        for f in dask_completed(futures):
            row = f.result()
            rows[row["run"]] = row
            if bar is not None:
                bar.update(1)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _write_outputs(result: SweepResult, random: dict) -> dict:
    from ..files import atomic_write_text

    out = result.out
    cols = ["run", *result.keys, *METRICS, "stop_reason", "seed", "wall_time", "message"]
    lines = [",".join(cols)]
    for row in result.rows:
        vals = []
        for c in cols:
            v = row.get(c)
            text = "" if v is None else (f"{v:.10g}" if isinstance(v, float) else str(v))
            vals.append('"' + text.replace('"', "'") + '"' if ("," in text or '"' in text) else text)
        lines.append(",".join(vals))
    files = {"csv": str(atomic_write_text(out / "sweep.csv", "\n".join(lines) + "\n"))}
    try:
        files["png"] = str(_plot(result, random))
    except Exception:  # a plot must never lose the table
        pass
    return files


def _plot(result: SweepResult, random: dict) -> Path:
    from ..view.plotting import pyplot
    from .results import save_figure

    plt = pyplot()
    metric = "max_abs_e_after_transient"
    keys = result.keys
    fig, axes = plt.subplots(1, max(1, len(keys)), figsize=(4.5 * max(1, len(keys)), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys):
        xs = [r.get(key) for r in result.rows]
        ys = [r.get(metric) for r in result.rows]
        ok = [(x, y) for x, y in zip(xs, ys) if isinstance(x, (int, float)) and y is not None]
        bad = [x for x, r in zip(xs, result.rows) if r.get("stop_reason") != "completed" and isinstance(x, (int, float))]
        if key in random:
            ax.hist([y for _, y in ok], bins=max(5, int(math.sqrt(len(ok) or 1))), color="C0")
            ax.set_xlabel(f"{metric} ({key} random)")
            ax.set_ylabel("runs")
        else:
            if ok:
                ax.plot(*zip(*sorted(ok)), "o-", color="C0")
            for x in bad:
                ax.axvline(x, color="C3", ls=":", lw=1)
            ax.set_xlabel(key)
            ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
    fig.suptitle(f"sweep: {len(result.rows)} runs (red: stopped early)")
    fig.tight_layout()
    path = save_figure(result.out / "sweep.png", fig)
    plt.close(fig)
    return path
