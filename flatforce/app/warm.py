r"""The first run's kernels, compiled on both cores.

numba compiles a kernel on its first call, on one core, and caches it (:mod:`flatforce.kernels`).
A first ``flatforce run`` needs about a dozen kernels.  When the cache is cold, :func:`start`
launches ``python -m flatforce.app.warm`` beside the run, and the two processes split
the work along the kernels' dependencies (each a few seconds to compile):

- the warm-up (:func:`warm`): the LU solves first, which the law's constructor and every later
  solve call, then the law's second solve fused with the plant's KKT solve, both at the types
  every config calls them with (it reads no config);
- the run: the reference signals and the rows while it assembles the job (the initial state
  needs them), then the RK4 stages and the chart solve (:func:`prime`, which links the LU solve the warm-up has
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


def start(mujoco: bool = False) -> subprocess.Popen | None:
    """Launch the warm-up beside a run when the kernels are not cached yet; None when they are,
    or when no second process can be started (``mujoco``: the run's plant is MuJoCo, whose
    compiled sample the warm-up compiles too).  The process ends by itself when its kernels are
    compiled."""
    from ..kernels import cache_is_cold

    if not cache_is_cold() or os.environ.get("FLATFORCE_NO_WARMUP"):
        return None
    try:
        return subprocess.Popen([sys.executable, "-m", "flatforce.app.warm", *(["--mujoco"] if mujoco else [])], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    except OSError:
        return None


def warm(mujoco: bool = False) -> list[str]:
    """Compile the kernels that a run reaches last and whose types no config changes: the LU
    solves, then the law's second solve fused with the plant's KKT solve (compiled for its
    signature, not called: nothing of a config is read or built) or, for a MuJoCo run
    (``mujoco``), MuJoCo's compiled sample (:func:`~flatforce.kernels.mujoco.sample_at`, at the
    one signature every run passes: a first ``flatforce run --engine mujoco`` of ur5_table
    took 22 s with it, 34 s without).  The run compiles the signals, the rows, the RK4 stages and the
    chart solve meanwhile.  Returns the names of the kernels it compiled."""
    _compile_lu()
    if mujoco:
        return ["lu", *_compile_mujoco()]
    from numba import types as nt

    from ..kernels.step import control_split_plant

    f1, f2 = nt.Array(nt.float64, 1, "C"), nt.Array(nt.float64, 2, "C")
    i1, i4 = nt.Array(nt.int64, 1, "C"), nt.Array(nt.int32, 1, "C")
    # (b, M, v, wb, I, F, iw, out, Ip, Fp, iwp, res) as the law's step_and_plant passes them
    control_split_plant.compile((f1, f2, f1, nt.float64, i1, f1, i4, f1, i1, f1, i4, f1))
    return ["lu", "control_split_plant"]


def _compile_mujoco() -> list[str]:
    """MuJoCo's compiled sample for its signature: (T, F, the plan's table, the law's buffer, φ,
    the record's index, t, the phase, the steps) as
    :meth:`~flatforce.sim.mujoco_run.MujocoRun.compiled_sample` passes them."""
    from numba import types as nt

    from ..kernels.mujoco import sample_at

    f1, i2 = nt.Array(nt.float64, 1, "C"), nt.Array(nt.int64, 2, "C")
    i, f = nt.int64, nt.float64
    sample_at.compile((i2, f1, i2, f1, f1, i, f, f, i))
    return ["sample_at"]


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
    the law's buffers), and matplotlib (its import and fonts) when the run will ``plot``, so
    that the run's own work fills the wait for the warm-up.  Returns what it did; the chart
    solve is left to the run when the job's law has none compiled (rows in NumPy, several
    phases' laws)."""
    from ..sim.integrator import RK4

    n = job.v0.size
    RK4(job.system.robot).step(lambda t, qs, vs: np.zeros(n), 0.0, job.q0.copy(), job.v0.copy(), np.zeros(n), 1e-3)
    done = ["rk4"]
    from ..law.controller import FlatController

    ctrl = job.controller
    ev = ctrl.evaluator if isinstance(ctrl, FlatController) else None
    if ev is not None and not ev.python:
        ref = np.zeros((3, len(ctrl.system.output_rows) + len(ctrl.split.hat_names)))
        ev.kernels.control_chart(0.0, job.q0.copy(), job.v0.copy(), ev.Jw, ev.X, ev.I, ev.F.copy(),
                                 ev.iw.copy(), np.zeros(ctrl._nout), 3, ref)  # fmt: skip
        done.append("control_chart")
    if plot:  # the figure's import and its first text (the fonts loaded), off the run's tail
        from ..view.plotting import pyplot

        plt = pyplot()
        fig = plt.figure(figsize=(1, 1))
        fig.text(0.5, 0.5, "psi [m]")
        fig.canvas.draw()
        plt.close(fig)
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
    argv = sys.argv[1:] if argv is None else argv
    warm(mujoco="--mujoco" in argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
