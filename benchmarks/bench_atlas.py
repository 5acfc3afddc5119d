"""The step inside a chart segment of an atlas (or a segment of a handover by margin) against the
plain step of that segment's system, in the same interleaved rounds, with the bare Pinocchio floor.

``python benchmarks/bench_atlas.py [--quick]``: for paper_ring_atlas, ur5_sphere and crank_3r, at a
time inside the second segment and at the plan's state there:

* ``atlas``: the task's law, ``PhasedController(t, q, v)`` (the segment looked up by t, its law);
* ``segment``: that segment's own :class:`~flatforce.FlatController` (the same law, no lookup);
* ``plain``: a FlatController on the segment's system with constant references (no carried-over
  Hermite signal): the step a config without an atlas pays;
* ``floor``: the bare Pinocchio + LAPACK cost of a step on that system (bench_step's floor).

Issue 23's target: the atlas step at most 1.05× the plain step (a switch builds nothing). Rows that
are Python (an expression, a frame_sphere) are part of every variant alike. Writes nothing; prints a
Markdown table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import flatforce as ff  # noqa: E402
from bench_step import floor_fn, run_suite  # noqa: E402
from flatforce.app.job import Job  # noqa: E402

CASES = ("paper_ring_atlas", "ur5_sphere", "crank_3r")


def main(rounds: int, target_s: float) -> None:
    print("| case | segment | floor µs | plain µs | segment µs | atlas µs | atlas / plain | atlas / segment | plain / floor |")
    print("|---|---|--:|--:|--:|--:|--:|--:|--:|")
    for name in CASES:
        job = Job.from_file(ROOT / "configs" / f"{name}.yaml")
        task, ctrl = job.task, job.controller
        tp = job.plan()
        j = 1
        p = tp.phases[j]
        i = p.t.size // 2
        t, q, v = float(p.t[i]), p.q[i], p.v[i]
        sysm, law = task.phases[j].system, ctrl.controllers[j]
        ref = ctrl.phase_refs[j]  # the segment's own signals (its chart's carried-over reference)
        const = ff.Reference({r: ff.Constant(float(ref.outputs[r](t))) for r in sysm.output_rows},
                             {r: ff.Constant(float(ref.forces[r](t))) for r in ctrl.splits[j].hat_names})  # fmt: skip
        plain = ff.FlatController(sysm, const, law.gains, split=ctrl.splits[j])
        floor, _ = floor_fn(sysm, q, v)
        res = run_suite([("floor", floor), ("plain", lambda: plain(t, q, v)), ("segment", lambda: law(t, q, v)),
                         ("atlas", lambda: ctrl(t, q, v))], rounds, target_s)  # fmt: skip
        m = {k: res[k]["median"] for k in res}
        print(f"| {name} | {task.phases[j].name} | {m['floor']:.1f} | {m['plain']:.1f} | {m['segment']:.1f} | {m['atlas']:.1f} "
              f"| {m['atlas'] / m['plain']:.3f} | {m['atlas'] / m['segment']:.3f} | {m['plain'] / m['floor']:.2f} |", flush=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer, shorter rounds")
    a = ap.parse_args()
    main(15 if a.quick else 41, 0.02 if a.quick else 0.05)
