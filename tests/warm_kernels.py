"""Compile the suite's numba kernels before its tests, on both cores (tests/conftest.py starts it
on a cold cache): ``python tests/warm_kernels.py A`` and ``... B`` run short jobs whose kernels
barely overlap: A MuJoCo's compiled sample (compiled for its signature, first, so that B's MuJoCo
runs load it) and the configs without orientation rows (the ``*_basic`` kernels, friction,
expressions, an atlas, a perturbed plant), B legs (a run and a plan), soles, a sliding tool in
MuJoCo and the paper's plan.  Each kernel is compiled once and cached; the tests then load it
instead of both workers compiling it at once.  Measured beside each other from a cold cache:
A 33.7 s and B 32.9 s (36.2 s against 39.4 s for the last split, run after run: its legged plan
in A compiled the orientation rows at the same time as B's legged run).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PARTS = {
    "A": [("mujoco", [], "compile"), ("paper_full_friction", [], "simulate"), ("paper_ring_atlas", [], "simulate"),
          ("paper_full", ["plant.mass_scale=1.1"], "simulate")],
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
            job = Job.from_file(CONFIGS / f"{name}.yaml", sets + ["simulation.duration=0.02"])
            job.simulate() if what == "simulate" else job.plan()
        except Exception:  # (MuJoCo missing, say): the tests compile what is left themselves
            continue
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
