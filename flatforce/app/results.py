"""Results files: CSV, NPZ and JSON, written atomically (temporary file, then rename),
so an interrupted run never leaves a truncated file behind.

CSV columns of a simulation: ``t``, ``q_<coord>``, ``v_<coord>``, ``tau_bar_<actuator>``
(τ̄, the actuated torques), ``lambda_<row>`` (all constraint rows, plant),
``lambda_expected_<row>`` (the controller's λ_expected), ``lambda_ref_<row>`` (tracked
rows), ``psi_<row>``, ``psi_ref_<row>``, ``e_<row>``, ``phi_<row>``.  Units: SI (s, rad, m, N·m, N).
A task's run adds ``phase`` (the phase index of the sample, after ``t``); its row columns
span every row of the task and hold NaN (``nan``) where the row is not active.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..errors import FlatforceError
from ..files import atomic_write_bytes, atomic_write_text



def table_csv(header: list[str], columns: list[np.ndarray]) -> str:
    data = np.column_stack(columns) if columns else np.zeros((0, 0))
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(header), comments="", fmt="%.10g")
    return buf.getvalue()


def result_columns(result) -> tuple[list[str], list[np.ndarray]]:
    """The CSV header and columns of a :class:`~flatforce.SimulationResult`."""
    nm = result.names
    header, cols = ["t"], [result.t]
    if result.phase is not None:  # a task: the phase index of each sample (names["phases"])
        header.append("phase")
        cols.append(result.phase)
    charts = nm.get("charts")
    if charts and any(c is not None for c in charts):  # an atlas: each sample's chart, its index in names["chart_names"]
        labels = nm["chart_names"]
        header.append("chart")
        cols.append(np.array([-1 if charts[k] is None else labels.index(charts[k]) for k in result.phase.astype(int)], float))

    def add(prefix, names, arr):
        for i, n in enumerate(names):
            header.append(f"{prefix}_{n}")
            cols.append(arr[:, i])

    add("q", nm["q"], result.q)
    add("v", nm["v"], result.v)
    add("tau_bar", nm["actuators"], result.tau_bar)
    add("lambda", nm["constraints"], result.lam)
    add("lambda_expected", nm["constraints"], result.lambda_expected)
    add("lambda_ref", nm.get("tracked", []), result.lambda_hat_ref)
    add("psi", nm["outputs"], result.psi)
    add("psi_ref", nm["outputs"], result.psi_ref)
    add("e", nm["outputs"], result.e)
    add("phi", nm["constraints"], result.phi)
    return header, cols


def plan_columns(p) -> tuple[list[str], list[np.ndarray]]:
    """The CSV header and columns of a :class:`~flatforce.Plan`."""
    nm = p.names
    header, cols = ["t"], [p.t]
    if p.phase is not None:
        header.append("phase")
        cols.append(p.phase)
    for prefix, names, arr in (
        ("q", nm["q"], p.q), ("v", nm["v"], p.v), ("a", nm["v"], p.a),
        ("tau", nm["actuators"], p.tau_bar), ("lambda", nm["constraints"], p.lam),
        ("psi_ref", nm["outputs"], p.psi_ref),
    ):  # fmt: skip
        for i, n in enumerate(names):
            header.append(f"{prefix}_{n}")
            cols.append(arr[:, i])
    return header, cols


_ARRAYS = ("t", "q", "v", "tau", "tau_bar", "lam", "lambda_expected", "lambda_hat", "lambda_hat_ref",
           "psi", "psi_ref", "e", "e_dot", "phi", "rcond_chart", "rcond_split")  # fmt: skip


def save_npz(path, result, extra: dict | None = None) -> Path:
    """The result's arrays, names and stop reason in one compressed .npz (see :func:`load_npz`)."""
    meta = {"names": result.names, "stop_reason": result.stop_reason, "message": result.message,
            "dt": result.dt, "wall_time": result.wall_time, **(extra or {})}  # fmt: skip
    arrays = {k: getattr(result, k) for k in _ARRAYS}
    if result.phase is not None:  # a task's run: the phase of each sample and the switch records
        arrays["phase"] = result.phase
        meta["switches"] = to_jsonable(result.switches)
    for k in ("contact_events", "adaptations"):  # a lost contact and the law's re-formations
        if getattr(result, k, None):
            meta[k] = to_jsonable(getattr(result, k))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays, meta=np.array(json.dumps(meta)))
    return atomic_write_bytes(path, buf.getvalue())


def load_npz(path):
    """A :class:`~flatforce.SimulationResult` and its extra metadata from :func:`save_npz`."""
    from ..sim.result import SimulationResult

    path = Path(path)
    if not path.is_file():
        raise FlatforceError(f"result file not found: {path}")
    import zipfile

    if not zipfile.is_zipfile(path):  # (np.load would read it as a pickle and offer to unpickle it)
        raise FlatforceError(f"{path} is not a flatforce result file: not an .npz archive (flatforce run writes NAME.npz "
                             f"beside its CSV)")  # fmt: skip
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in _ARRAYS}
            phase = z["phase"] if "phase" in z.files else None
    except (KeyError, ValueError, OSError) as exc:
        raise FlatforceError(f"{path} is not a flatforce result file: {exc}") from None
    own = ("names", "stop_reason", "message", "dt", "wall_time", "switches", "contact_events", "adaptations")
    extra = {k: v for k, v in meta.items() if k not in own}
    res = SimulationResult(**arrays, names=meta["names"], stop_reason=meta["stop_reason"],
                           message=meta["message"], wall_time=meta["wall_time"], dt=meta["dt"], phase=phase,
                           switches=meta.get("switches", []), adaptations=meta.get("adaptations", []),
                           contact_events=[tuple(e) for e in meta.get("contact_events", [])])  # fmt: skip
    return res, extra


def to_jsonable(x):
    """numpy → plain Python for json.dumps (NaN/inf become strings)."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if np.isfinite(x) else str(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def save_json(path, data: dict) -> Path:
    return atomic_write_text(path, json.dumps(to_jsonable(data), indent=2) + "\n")


def save_figure(path, fig) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return atomic_write_bytes(path, buf.getvalue())
