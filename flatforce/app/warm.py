r"""The first run's kernels, compiled on both cores.

numba compiles a kernel on its first call, on one core, and caches it (:mod:`flatforce.kernels`).
A first ``flatforce run`` needs about a dozen kernels: the rows, the signals and the LU solve while
the job is assembled (the initial state, the controller), then the law's two solves fused with
the plant's KKT solve and the RK4 stages when the simulation starts.  When the cache is cold,
:func:`start` launches ``python -m flatforce.app.warm CONFIG`` beside the run: a second process
that builds the same objects from the config (Python only) and calls the simulation's kernels
on them in the opposite order, so that each is compiled and cached while the run is still busy
with the others; the run then loads it from the cache.  Whichever process reaches a kernel
first compiles it; numba writes its cache files atomically, so the two never corrupt each
other, and the worst case is the single-core time.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np


def start(config_path, overrides=()) -> subprocess.Popen | None:
    """Launch the warm-up beside a run of ``config_path`` (``--set`` ``overrides``) when the
    kernels are not cached yet; None when they are, or when no second process can be started.
    The process ends by itself when its kernels are compiled."""
    from ..kernels import cache_is_cold

    if not cache_is_cold() or os.environ.get("FLATFORCE_NO_WARMUP"):
        return None
    cmd = [sys.executable, "-m", "flatforce.app.warm", str(config_path)]
    for s in overrides:
        cmd += ["--set", s]
    try:
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def warm(config_path, overrides=()) -> list[str]:
    """Compile kernels of a run of the config that the run itself would compile one after the
    other: the RK4 stages, the reference signals, then the fused second solve and KKT solve
    (whose LU solve the run compiles first, :func:`compile_first`, and this process loads from
    the cache).  The run compiles the rows and the chart solve meanwhile.  Returns the names of
    the kernels it called."""
    import pinocchio as pin

    from ..law.controller import FlatController
    from ..law.gains import Gains
    from ..law.reference import Constant, Reference
    from ..model.dynamics import Plant
    from ..sim.integrator import RK4
    from .config import load_config

    cfg = load_config(config_path, overrides=overrides)
    system = cfg.build_task().phases[0].system if cfg.phased else cfg.build_system()  # a task: its first phase
    robot, n = system.robot, system.n
    q = robot.q_reference.copy()
    v = np.zeros(n)
    split = system.fixed_split() or _any_split(system)
    zero = Reference({row: Constant(0.0) for row in system.output_rows},
                     {row: Constant(0.0) for row in split.hat_names})  # fmt: skip
    done = []
    RK4(robot).step(lambda t, qs, vs: np.zeros(n), 0.0, q, v, np.zeros(n), 1e-3)  # needs no LU solve
    done.append("rk4")
    zero.bind(system.output_rows, split.hat_names)(0.0)  # the signals, which the run needs early
    done.append("signals")
    ctrl = FlatController(system, zero, Gains.critical(1.0), split=split)
    plant = Plant(system, cfg.spec.simulation.baumgarte)
    ev, pev = ctrl.evaluator, plant.evaluator
    out, res = np.zeros(ctrl._nout), np.zeros(plant.size)
    if plant.evaluator.python or ev.python:  # rows in NumPy: the run takes the plain path
        return done
    from ..kernels.step import control_split_plant

    b = pin.rnea(system.model, ctrl.data, q, v, out[ctrl._qdd[0] : ctrl._qdd[1]])
    M = pin.crba(system.model, ctrl.data, q)
    control_split_plant(b, M, v, plant.baumgarte, ev.I, ev.F, ev.iw, out, pev.I, pev.F, pev.iw, res)
    done.append("control_split_plant")
    return done


def _any_split(system):
    """A split of the right sizes (the kernels' types do not depend on which rows it tracks)."""
    from ..model.structure import ForceSplit

    rows, nb = tuple(system.constraint_rows), system.n - system.l
    return ForceSplit(tuple(range(nb)), tuple(range(nb, len(rows))), rows)


def compile_first() -> None:
    """In the run, before anything else: the small LU solve that every later kernel calls
    (the warm-up's kernels load it from the cache instead of compiling it a second time)."""
    from ..kernels.lu import lu_solve

    lu_solve(np.eye(2), np.ones(2), np.zeros(16, dtype=np.int32), np.zeros(10))


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m flatforce.app.warm", description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args(argv)
    try:
        warm(args.config, args.set)
    except Exception:  # the run itself reports every problem of the config
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
