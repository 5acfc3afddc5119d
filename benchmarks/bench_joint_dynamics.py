"""The law's step with and without joint-dynamics compensation, in the same rounds.

``python benchmarks/bench_joint_dynamics.py``: ur5_table and panda_wipe, the step
(:meth:`FlatController.step`) on the model as loaded and on the same model with damping 0.5 and
Coulomb friction 1.0 N m on every joint; rounds alternate, the median of each is reported with
their ratio (the issue's target: at most 1.05).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flatforce.app.job import Job  # noqa: E402
from flatforce.law.controller import FlatController  # noqa: E402
from flatforce.model.joint_dynamics import with_joint_dynamics  # noqa: E402


def per_step(ctrl, q, v, n=4000) -> float:
    ctrl.step(0.1, q, v)
    t = time.perf_counter()
    for k in range(n):
        ctrl.step(0.1 + 1e-4 * k, q, v)
    return (time.perf_counter() - t) / n


def main(rounds: int = 7) -> None:
    print("| config | step, none [µs] | step, damping + friction [µs] | ratio |")
    print("|---|--:|--:|--:|")
    for name in ("ur5_table", "panda_wipe"):
        job = Job.from_file(ROOT / "configs" / f"{name}.yaml", ["robot.joint_dynamics=none"])
        sysm = job.system
        dyn = sysm.with_robot(with_joint_dynamics(sysm.robot, {"all": {"damping": 0.5, "friction": 1.0}}))
        a = FlatController(sysm, job.reference, job.controller.gains, split=job.controller.split)
        b = FlatController(dyn, job.reference, job.controller.gains, split=job.controller.split)
        q, v = job.q0, job.v0 + 0.01
        ta, tb = [], []
        for _ in range(rounds):
            ta.append(per_step(a, q, v))
            tb.append(per_step(b, q, v))
        ma, mb = np.median(ta) * 1e6, np.median(tb) * 1e6
        print(f"| {name} | {ma:.2f} | {mb:.2f} | {mb / ma:.3f} |")


if __name__ == "__main__":
    main()
