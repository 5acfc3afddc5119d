"""The law's step with and without friction, in the same rounds.

``python benchmarks/bench_joint_dynamics.py``: ur5_table and panda_wipe, the step
(:meth:`FlatController.step`) on the frictionless model, with damping 0.5 N m s/rad and Coulomb
friction 1.0 N m on every joint, and with the config's sliding contact (ur5_table's tool point,
panda_wipe's pad) at μ = 0.3 on top (J_eff in the force columns); rounds alternate, their order
turning each round; the median time of each is reported with the median over the rounds of its
ratio to the frictionless step in the same round (paired: the machine's load drifts between
rounds; the issue's target: at most 1.05).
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
from flatforce.model.contacts import Contact  # noqa: E402
from flatforce.model.joint_dynamics import with_joint_dynamics  # noqa: E402
from flatforce.model.sliding import frictionless  # noqa: E402


def per_step(ctrl, q, v, n=4000) -> float:
    ctrl.step(0.1, q, v)
    t = time.perf_counter()
    for k in range(n):
        ctrl.step(0.1 + 1e-4 * k, q, v)
    return (time.perf_counter() - t) / n


def with_mu(f, mu):
    """A copy of a sliding contact with friction μ (others unchanged)."""
    import copy

    c = f.contact
    if c is None or not (getattr(f, "is_pad", False) or (c.normal is not None and f.dim == 1)):
        return f
    g = copy.copy(f)
    g.contact = Contact(c.normal, mu, c.sole)
    return g


def main(rounds: int = 61, n: int = 1000) -> None:
    print("| config | step, no friction [µs] | with joint dynamics [µs] | ratio | and sliding μ = 0.3 [µs] | ratio |")
    print("|---|--:|--:|--:|--:|--:|")
    for name in ("ur5_table", "panda_wipe"):
        job = Job.from_file(ROOT / "configs" / f"{name}.yaml", ["robot.joint_dynamics=none"])
        sysm = job.system.with_robot(job.system.robot, constraints=[frictionless(f) for f in job.system.constraints])
        dyn = sysm.with_robot(with_joint_dynamics(sysm.robot, {"all": {"damping": 0.5, "friction": 1.0}}))
        ctrls = [FlatController(s, job.reference, job.controller.gains, split=job.controller.split) for s in (sysm, dyn)]
        # the config's sliding contact (ur5_table's tool, panda_wipe's pad) at μ = 0.3 on top of the joint dynamics
        slid = dyn.with_robot(dyn.robot, constraints=[with_mu(f, 0.3) for f in job.system.constraints])
        ctrls.append(FlatController(slid, job.reference, job.controller.gains, split=job.controller.split))
        q, v = job.q0, job.v0 + 0.01
        times = [[] for _ in ctrls]
        for k in range(rounds):  # the order turns each round: no variant always runs first
            order = np.roll(np.arange(len(ctrls)), k)
            for i in order:
                times[i].append(per_step(ctrls[i], q, v, n))
        T = np.array(times)
        med = np.median(T, axis=1) * 1e6
        ratio = np.median(T[1:] / T[0], axis=1)  # paired within a round: the machine's load drifts between rounds
        cells = "".join(f" {m:.2f} | {x:.3f} |" for m, x in zip(med[1:], ratio))
        print(f"| {name} | {med[0]:.2f} |{cells}")


if __name__ == "__main__":
    main()
