r"""The first run's kernels, compiled on both cores.

numba compiles a kernel on its first call, on one core, and caches it (:mod:`flatforce.kernels`).
A first ``flatforce run`` needs about a dozen kernels.  When the cache is cold, :func:`start`
launches ``python -m flatforce.app.warm CONFIG`` beside the run, and the two processes split
the work along the kernels' dependencies (each a few seconds to compile):

- the warm-up (:func:`warm`): the LU solve first, which the law's constructor and every later
  solve call (before it reads the config), then the law's second solve fused with the plant's
  KKT solve, then the RK4 stages;
- the run: the reference signals and the rows while it assembles the job (the initial state
  needs them), then the chart solve (:func:`prime`, which links the LU solve the warm-up has
  cached by then); it then waits for the warm-up (:func:`finish`) and loads the rest from the
  cache instead of compiling it a second time.

Each process compiles what the other has not cached when it gets there; numba writes its cache
files atomically, so the two never corrupt each other, and the worst case is the single-core
time.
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
    """Compile the kernels of a run of the config that the run itself would reach last: the LU
    solve (before the config is read), then the fused second solve and KKT solve.  The run
    compiles the signals, the rows, the chart solve and the RK4 stages meanwhile.  Returns the names of
    the kernels it called."""
    _compile_lu()
    done = ["lu"]
    import pinocchio as pin

    from ..law.controller import FlatController
    from ..law.gains import Gains
    from ..law.reference import Constant, Reference
    from ..model.dynamics import Plant
    from .config import load_config

    cfg = load_config(config_path, overrides=overrides)
    system = cfg.build_task().phases[0].system if cfg.phased else cfg.build_system()  # a task: its first phase
    robot, n = system.robot, system.n
    q = robot.q_reference.copy()
    v = np.zeros(n)
    split = system.fixed_split() or _any_split(system)
    zero = Reference({row: Constant(0.0) for row in system.output_rows},
                     {row: Constant(0.0) for row in split.hat_names})  # fmt: skip
    ctrl = FlatController(system, zero, Gains.critical(1.0), split=split)
    plant = Plant(system, cfg.spec.simulation.baumgarte)
    ev, pev = ctrl.evaluator, plant.evaluator
    out, res = np.zeros(ctrl._nout), np.zeros(plant.size)
    if not (plant.evaluator.python or ev.python):  # rows in NumPy: the run takes the plain path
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


def _compile_lu() -> None:
    """The LU solve, its resolve and det sign at the types every kernel calls them with."""
    from ..kernels.lu import det_sign, lu_resolve, lu_solve

    A, iw = np.eye(2), np.zeros(16, dtype=np.int32)
    lu_solve(A, np.ones(2), iw, np.zeros(10))
    lu_resolve(A, iw[4:6], np.ones(2), iw)
    det_sign(A, iw[4:6])


def prime(job, plot: bool = False) -> list[str]:
    """In the run, once the job is assembled and while the warm-up compiles: the RK4 stages and
    the chart solve of the first law (the first kernels of the first step, on scratch copies of
    the law's buffers), and matplotlib when the run will ``plot``, so that the run's own work
    fills the wait for the warm-up.  Returns what it did; the chart solve is left to the run
    when the job's law has none compiled (rows in NumPy, several phases' laws)."""
    from ..sim.integrator import RK4

    n = job.v0.size
    RK4(job.system.robot).step(lambda t, qs, vs: np.zeros(n), 0.0, job.q0.copy(), job.v0.copy(), np.zeros(n), 1e-3)
    done = ["rk4"]
    ctrl = job.controller
    ev = getattr(ctrl, "evaluator", None)
    if ev is not None and not ev.python and hasattr(ctrl, "_nout"):
        ref = np.zeros((3, len(ctrl.system.output_rows) + len(ctrl.split.hat_names)))
        ev.kernels.control_chart(0.0, job.q0.copy(), job.v0.copy(), ev.Jw, ev.X, ev.I, ev.F.copy(),
                                 ev.iw.copy(), np.zeros(ctrl._nout), 3, ref)  # fmt: skip
        done.append("control_chart")
    if plot:  # the figure's import (0.3-0.6 s) off the run's tail
        from ..view.plotting import pyplot

        pyplot()
        done.append("matplotlib")
    return done


def finish(proc, timeout: float = 300.0) -> None:
    """Wait for the warm-up process ``proc`` (None: none was started) to end, at most
    ``timeout`` seconds; the run then loads the kernels it compiled."""
    if proc is None:
        return
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:  # the run compiles what is missing itself
        proc.kill()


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
