r"""The recorder of a run: preallocated rows, filled per sample, split into fields at the end."""

from __future__ import annotations

import sys

import numpy as np

from ..kernels.step import out_layout
from ..model.chart import wrap
from ..model.dynamics import Plant, PlantState
from .result import SimulationResult


def progress_bar(progress: bool, total: int, desc: str):
    """A tqdm bar over a run's steps on stderr, only when asked for and stderr is a terminal
    (never in a log); None otherwise."""
    if not (progress and sys.stderr.isatty()):
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", desc=desc, leave=False, mininterval=0.5, delay=1.0)


class Recorder:
    """Preallocated arrays of a run, one row per recorded sample: the control step's whole
    output vector and the plant's (q̈, λ, φ) are copied in one piece each, and split into
    named fields when the run ends."""

    def __init__(self, plant: Plant, controller, samples: int, held: bool = False):
        sysm, csys, T = plant.system, controller.system, samples
        m = sysm.n - sysm.r
        self.plant = plant
        # with the plant's own model and a fresh control at every sample, ψ and ė come with it
        self.same_model = controller.system is sysm and not held
        self.rhat = list(controller.split.rhat)
        self.layout, size = out_layout(csys.n, csys.r, csys.l)
        self.n, self.r = sysm.n, sysm.r
        self.periods = np.asarray(csys.output_periods, dtype=float)
        self.k = 0
        self.t, self.q, self.v = np.zeros(T), np.zeros((T, sysm.robot.nq)), np.zeros((T, sysm.n))
        self.ctrl = np.zeros((T, size))
        self.plant_buf = np.zeros((T, sysm.n + 2 * sysm.r + 1))
        if not self.same_model:
            self.psi, self.e_dot = np.zeros((T, m)), np.zeros((T, m))

    def record(self, t, q, v, out, ps: PlantState) -> None:
        i = self.k
        self.t[i], self.q[i], self.v[i] = t, q, v
        self.ctrl[i] = out._buf
        self.plant_buf[i] = ps.buf
        if not self.same_model:
            psi, psi_dot = self.plant.outputs(q, v)
            self.psi[i], self.e_dot[i] = psi, psi_dot - out.psi_ref_dot
        self.k += 1

    def result(self, names, stop, message, wall, dt) -> SimulationResult:
        k, n, r = self.k, self.n, self.r
        cols = {name: self.ctrl[:k, a:b] for name, (a, b) in self.layout.items()}
        res = {"t": self.t[:k], "q": self.q[:k], "v": self.v[:k]}
        for name in ("tau", "tau_bar", "lambda_expected", "lambda_hat_ref", "psi", "psi_ref", "e_dot"):
            res[name] = cols[name]
        if not self.same_model:
            res["psi"], res["e_dot"] = self.psi[:k], self.e_dot[:k]
        for key in ("rcond_chart", "rcond_split", "det_sign_chart", "det_sign_split"):
            res[key] = cols[key][:, 0]
        res["lam"], res["phi"] = self.plant_buf[:k, n : n + r], self.plant_buf[:k, n + r : n + 2 * r]
        res["lambda_hat"] = res["lam"][:, self.rhat]
        res["e"] = wrap(res["psi"] - res["psi_ref"], self.periods)  # a wrapping output's error modulo its period
        res = {key: np.ascontiguousarray(val) for key, val in res.items()}
        return SimulationResult(**res, names=names, stop_reason=stop, message=message, wall_time=wall, dt=dt)
