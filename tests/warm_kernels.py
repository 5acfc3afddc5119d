"""Compile the suite's numba kernels before its tests, on both cores (tests/conftest.py starts it
on a cold cache): ``python tests/warm_kernels.py A`` and ``... B`` run short jobs whose kernels
barely overlap: A the configs without orientation rows (the ``*_basic`` kernels, friction,
expressions, an atlas, a perturbed plant, a plan) and a legged plan, B legs, soles, MuJoCo's
compiled sample and a sliding tool.  Each kernel is compiled once and cached; the tests then load
it instead of both workers compiling it at once.  Measured: 64 of the suite's 66 kernels in 34 s;
with MuJoCo's compiled sample (about 10 s more), A 30 s and B 35 s beside each other (the legged
plan moved from B to A: B took 38 s).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PARTS = {
    "A": [("paper_full_friction", [], "simulate"), ("paper_ring_atlas", [], "simulate"),
          ("paper_full", ["plant.mass_scale=1.1"], "simulate"), ("paper_full", [], "plan"), ("solo12_stand", [], "plan")],
    "B": [("solo12_stand", [], "simulate"), ("ur5_table", ["simulation.engine=mujoco"], "simulate"),
          ("talos_stand", ["simulation.engine=mujoco"], "simulate")],
}  # fmt: skip


def main(part: str) -> int:
    warnings.simplefilter("ignore")
    from flatforce.app.job import Job

    for name, sets, what in PARTS[part]:
        try:
            job = Job.from_file(CONFIGS / f"{name}.yaml", sets + ["simulation.duration=0.02"])
            job.simulate() if what == "simulate" else job.plan()
        except Exception:  # (MuJoCo missing, say): the tests compile what is left themselves
            continue
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
