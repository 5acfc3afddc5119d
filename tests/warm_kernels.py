"""Compile the suite's numba kernels before its tests, on both cores (tests/conftest.py starts it
on a cold cache): ``python tests/warm_kernels.py A`` and ``... B`` run short jobs whose kernels
barely overlap: A MuJoCo's compiled sample (compiled for its signature, first, so that B's MuJoCo
runs load it), the configs without orientation rows (the ``*_basic`` kernels, friction, a
perturbed plant, a law that leaves the plant its Coulomb events) and last the plant's own solves: its KKT solve on rows that need the full kernels
(a sphere: B has compiled their rows by then) and its compiled friction cases (a sliding table,
Talos' stuck joints, ``plant_slipping`` and ``plant_stuck_joints``, 2.2 s each), B legs (a run and a plan), soles, a sliding tool in MuJoCo and
the paper's plan.  Each kernel is compiled once and cached; the tests then load it instead of both
workers compiling it at once.  Measured beside each other from a cold cache: A 35.6 s and B 39.2 s
(the full kernels' rows carry the expression tape and the sphere since they compile; before
that, A 34.6 s and B 34.8 s); with the paper's plan moved to A too, 40.2 s against 37.7 s; with
the friction cases in A, 44.2 s against 42.2 s (in a slower hour: B alone had taken 39.2 s).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PARTS = {
    "A": [("mujoco", [], "compile"), ("paper_full_friction", [], "simulate"), ("paper_full", ["plant.mass_scale=1.1"], "simulate"),
          ("paper_full_friction", ["compensation.sliding_friction=false"], "simulate"),
          ("ur5_sphere", [], "plant"), ("ur5_table", [], "plant"), ("talos_stand", [], "plant")],
    "B": [("solo12_stand", [], "simulate"), ("solo12_stand", [], "plan"), ("ur5_table", ["simulation.engine=mujoco"], "simulate"),
          ("talos_stand", ["simulation.engine=mujoco"], "simulate"), ("paper_full", [], "plan")],
}  # fmt: skip


def main(part: str) -> int:
    warnings.simplefilter("ignore")
    from flatforce.app.job import Job

    for name, sets, what in PARTS[part]:
        try:
            if what == "compile":  # (MuJoCo's compiled sample at the one signature every run calls)
                from flatforce.app.warm import _compile_mujoco

                _compile_mujoco()
                continue
            if what == "plant":  # the plant's compiled KKT solve alone (no start, no Newton: B compiles those)
                import numpy as np

                from flatforce.app.config import load_config
                from flatforce.model.dynamics import Plant

                cfg = load_config(CONFIGS / f"{name}.yaml", overrides=sets)
                system = cfg.build_task(reference=cfg.build_reference()).phases[0].system if cfg.phased else cfg.build_system()
                Plant(system).accel(system.robot.q_reference, np.zeros(system.n), np.zeros(system.n))
                continue
            job = Job.from_file(CONFIGS / f"{name}.yaml", sets + ["simulation.duration=0.02"])
            job.simulate() if what == "simulate" else job.plan()
        except Exception:  # (MuJoCo missing, say): the tests compile what is left themselves
            continue
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
