r"""Constrained-dynamics simulation of a plant driven by a controller.

The plant (:class:`~flatforce.plant.Plant`, a :class:`~flatforce.ConstrainedSystem`
possibly different from the controller's: mass errors, constraint offsets) gives q̈ and λ
by a KKT solve with Baumgarte drift control, and the state advances by classical RK4 on the manifold (Runge–Kutta–Munthe-Kaas: the
configuration moves by ``pin.integrate`` and, on Lie groups, stage velocities are mapped
through the inverse of ``pin.dIntegrate``).  The control is evaluated at every RK4
stage, or held (zero-order hold) over ``control_period``.  An optional projection after
each step puts q back on φ = 0 and q̇ on Jφ q̇ = 0.

A run stops cleanly — keeping everything recorded so far and saying why — on a
controller singularity, a singular KKT matrix, a NaN, a constraint violation above
``max_violation`` or Ctrl-C.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .errors import (
    DimensionError,
    FlatforceError,
    NonOrthogonalityError,
    SingularityError,
)
from .margins import MIN_MARGIN
from .plant import Plant, PlantState
from .planning import project_state

STOP_COMPLETED = "completed"
STOP_CHART = "singular_chart"
STOP_NONORTH = "non_orthogonal"
STOP_KKT = "singular_kkt"
STOP_NAN = "nan"
STOP_VIOLATION = "constraint_violation"
STOP_INTERRUPTED = "interrupted"

#: Largest number of integration steps a single run may take.
MAX_STEPS = 20_000_000


@dataclass
class SimulationResult:
    r"""Everything a run recorded, sample k at time t[k] (T samples).

    Attributes:
        t (T,) [s]; q (T, nq); v (T, nv); tau (T, nv) and tau_bar (T, l) the applied
        efforts; lam (T, r) the plant's constraint forces; lambda_expected (T, r) the
        controller's prediction; lambda_hat, lambda_hat_ref (T, r − n + l) tracked
        force rows; psi, psi_ref, e, e_dot (T, n − r) true outputs and errors; phi (T, r);
        rcond_chart, rcond_split (T,) the controller's health;
        names: coordinate and row names; stop_reason, message; wall_time [s].
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    tau_bar: np.ndarray
    lam: np.ndarray
    lambda_expected: np.ndarray
    lambda_hat: np.ndarray
    lambda_hat_ref: np.ndarray
    psi: np.ndarray
    psi_ref: np.ndarray
    e: np.ndarray
    e_dot: np.ndarray
    phi: np.ndarray
    rcond_chart: np.ndarray
    rcond_split: np.ndarray
    names: dict = field(default_factory=dict)
    stop_reason: str = STOP_COMPLETED
    message: str = ""
    wall_time: float = 0.0
    dt: float = 0.0

    @property
    def completed(self) -> bool:
        return self.stop_reason == STOP_COMPLETED

    def summary(self, transient: float = 0.0) -> dict:
        """Residuals of the run: max |e| after ``transient`` [s], RMS errors, max |λ̂ − λ̂_ref|,
        max |φ|, smallest margins, stop reason."""
        after = self.t >= self.t[0] + transient if self.t.size else np.zeros(0, bool)

        def mx(x, mask=None):
            x = x if mask is None else x[mask]
            return float(np.abs(x).max()) if x.size else 0.0

        rows_e = self.names.get("outputs", [])
        return {
            "samples": int(self.t.size),
            "t_end": float(self.t[-1]) if self.t.size else 0.0,
            "stop_reason": self.stop_reason,
            "message": self.message,
            "max_abs_e_after_transient": mx(self.e, after),
            "transient": transient,
            "rms_e": {r: float(np.sqrt(np.mean(self.e[:, i] ** 2))) for i, r in enumerate(rows_e)}
            if self.t.size else {},
            "max_abs_lambda_hat_error": mx(self.lambda_hat - self.lambda_hat_ref),
            "max_abs_phi": mx(self.phi),
            "min_rcond_chart": float(self.rcond_chart.min()) if self.t.size else float("nan"),
            "min_rcond_split": float(self.rcond_split.min()) if self.t.size else float("nan"),
            "wall_time": self.wall_time,
        }  # fmt: skip



class _Stop(Exception):
    def __init__(self, reason: str, message: str):
        self.reason, self.message = reason, message
        super().__init__(message)


class StopPolicy:
    """When a run stops early, and why: a margin of the law below ``min_margin``, a singular
    KKT matrix, max |φ| above ``max_violation`` [m or rad], a non-finite state."""

    def __init__(self, min_margin: float = MIN_MARGIN, max_violation: float = 1e-3, min_kkt: float = 1e-14):
        self.min_margin, self.max_violation, self.min_kkt = float(min_margin), float(max_violation), min_kkt

    def kkt(self, t: float, rc: float) -> None:
        if rc < self.min_kkt:
            raise _Stop(STOP_KKT, f"t = {t:.6g} s: KKT matrix singular (rcond {rc:.3g}): constraint rows dependent")

    def sample(self, t: float, out, phi: np.ndarray) -> None:
        rc_c, rc_s = out.rcond_chart, out.rcond_split
        if rc_c < self.min_margin:
            raise _Stop(STOP_CHART, f"t = {t:.6g} s: chart [Jphi; Jpsi] margin {rc_c:.3g} < {self.min_margin:g}")
        if rc_s < self.min_margin:
            raise _Stop(STOP_NONORTH, f"t = {t:.6g} s: [Jphi^T Rbar P] margin {rc_s:.3g} < {self.min_margin:g} (non-orthogonality)")
        worst = np.abs(phi).max(initial=0.0)
        if worst > self.max_violation:
            raise _Stop(STOP_VIOLATION, f"t = {t:.6g} s: max |phi| = {worst:.3g} > {self.max_violation:g}")

    def state(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise _Stop(STOP_NAN, f"t = {t:.6g} s: state became non-finite")


class Recorder:
    """Preallocated arrays of a run, one row per recorded sample."""

    def __init__(self, plant: Plant, controller, samples: int, held: bool = False):
        sysm, T = plant.system, samples
        m = sysm.n - sysm.r
        self.plant = plant
        # with the plant's own model and a fresh control at every sample, ψ and ė come with it
        self.same_model = controller.system is sysm and not held
        self.rhat = list(controller.split.rhat)
        self.k = 0
        self.arrays = {
            "t": np.zeros(T), "q": np.zeros((T, sysm.robot.nq)), "v": np.zeros((T, sysm.n)),
            "tau": np.zeros((T, sysm.n)), "tau_bar": np.zeros((T, sysm.l)),
            "lam": np.zeros((T, sysm.r)), "lambda_expected": np.zeros((T, controller.system.r)),
            "lambda_hat_ref": np.zeros((T, len(self.rhat))),
            "psi": np.zeros((T, m)), "psi_ref": np.zeros((T, m)), "e_dot": np.zeros((T, m)),
            "phi": np.zeros((T, sysm.r)), "rcond_chart": np.zeros(T), "rcond_split": np.zeros(T),
        }  # fmt: skip

    def record(self, t, q, v, out, ps: PlantState) -> None:
        a, i = self.arrays, self.k
        a["t"][i], a["q"][i], a["v"][i] = t, q, v
        a["tau"][i], a["tau_bar"][i] = out.tau, out.tau_bar
        a["lam"][i], a["lambda_expected"][i] = ps.lam, out.lambda_expected
        a["lambda_hat_ref"][i] = out.lambda_hat_ref
        if self.same_model:
            a["psi"][i], a["e_dot"][i] = out.psi, out.e_dot
        else:
            psi, psi_dot = self.plant.outputs(q, v)
            a["psi"][i], a["e_dot"][i] = psi, psi_dot - out.psi_ref_dot
        a["psi_ref"][i] = out.psi_ref
        a["phi"][i] = ps.phi
        a["rcond_chart"][i], a["rcond_split"][i] = out.rcond_chart, out.rcond_split
        self.k += 1

    def result(self, names, stop, message, wall, dt) -> SimulationResult:
        n = self.k
        res = {key: val[:n] for key, val in self.arrays.items()}
        res["lambda_hat"] = res["lam"][:, self.rhat]
        res["e"] = res["psi"] - res["psi_ref"]
        return SimulationResult(**res, names=names, stop_reason=stop, message=message, wall_time=wall, dt=dt)


class RK4:
    r"""Classical RK4 on the manifold (Runge–Kutta–Munthe-Kaas): stage configurations
    q ⊕ δ by ``pin.integrate``; on Lie groups the stage velocity is mapped to δ̇ through
    the inverse of ``pin.dIntegrate`` (identity for Euclidean robots, where q ⊕ δ = q + δ)."""

    def __init__(self, robot):
        self.robot = robot
        self.model = robot.model
        self.euclidean = robot.is_euclidean

    def integrate(self, q, delta):
        return q + delta if self.euclidean else pin.integrate(self.model, q, delta)

    def rate(self, q, delta, vs):
        """δ̇ for the stage velocity vs at q ⊕ δ."""
        if self.euclidean:
            return vs
        D = pin.dIntegrate(self.model, q, delta, pin.ArgumentPosition.ARG1)
        return np.linalg.solve(D, vs)

    def step(self, f, t, q, v, a1, dt):
        """(q, v) after one step; f(ts, qs, vs) → q̈ at a stage; a1 = q̈ at (t, q, v)."""
        h = 0.5 * dt
        k1d, k1v = v, a1
        v2 = v + h * k1v
        d2 = h * k1d
        k2d, k2v = self.rate(q, d2, v2), f(t + h, self.integrate(q, d2), v2)
        v3 = v + h * k2v
        d3 = h * k2d
        k3d, k3v = self.rate(q, d3, v3), f(t + h, self.integrate(q, d3), v3)
        v4 = v + dt * k3v
        d4 = dt * k3d
        k4d, k4v = self.rate(q, d4, v4), f(t + dt, self.integrate(q, d4), v4)
        q_new = self.integrate(q, dt / 6 * (k1d + 2 * k2d + 2 * k3d + k4d))
        v_new = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        return q_new, v_new


def simulate(
    system,
    controller,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    dt: float = 1e-3,
    control_period: float | None = None,
    baumgarte: float = 10.0,
    projection: bool = False,
    max_violation: float = 1e-3,
    min_margin: float = MIN_MARGIN,
    record_every: int = 1,
    t0: float = 0.0,
    progress: bool = False,
) -> SimulationResult:
    r"""Simulate the constrained plant ``system`` under ``controller`` from (q0, v0) for
    ``duration`` [s] with step ``dt`` [s].

    Args:
        controller: a :class:`~flatforce.controller.Controller` (``system``, ``split`` and
            ``ctrl(t, q, v)`` → :class:`~flatforce.ControlOutput`), e.g. a
            :class:`~flatforce.FlatController`.
        control_period: zero-order hold period [s] (a multiple of dt); None evaluates the
            control at every RK4 stage (continuous-time control).
        baumgarte: drift-control frequency ω_b [rad/s] (0: none).
        projection: project onto φ = 0, Jφ q̇ = 0 after each step.
        max_violation: stop when max |φ| exceeds this [m or rad].
        min_margin: stop when a margin of the law (rcond₁ of the chart or of [Jφᵀ R̄  P],
            :mod:`flatforce.margins`) falls below this, before torques blow up.
        record_every: keep every k-th step.
        progress: show a progress bar on stderr.
    """
    robot = system.robot
    q = np.array(q0, dtype=float)
    v = np.array(v0, dtype=float)
    system.check_state(q, v)
    for attr in ("system", "split"):
        if not hasattr(controller, attr) or not callable(controller):
            raise FlatforceError(
                f"controller must have .system, .split and be callable as ctrl(t, q, v) (the Controller "
                f"protocol); a {type(controller).__name__} has no {attr!r}"
            )
    for name, val in (("duration", duration), ("dt", dt)):
        if not np.isfinite(val) or val <= 0:
            raise DimensionError(f"{name} must be a positive finite number [s], got {val}")
    steps = int(round(duration / dt))
    if steps > MAX_STEPS:
        raise DimensionError(f"duration / dt = {steps} steps exceeds the limit of {MAX_STEPS}")
    hold = 0
    if control_period is not None:
        hold = int(round(control_period / dt))
        if hold < 1 or abs(hold * dt - control_period) > 1e-9 * control_period:
            raise DimensionError(f"control_period {control_period} s must be a multiple of dt = {dt} s")
    record_every = max(1, int(record_every))
    plant = Plant(system, baumgarte)
    rk4 = RK4(robot)
    policy = StopPolicy(min_margin, max_violation)
    rec = Recorder(plant, controller, steps // record_every + 1, held=bool(hold))
    names = {**system.names(), "tracked": [system.constraint_rows[i] for i in controller.split.rhat]}
    stop, message = STOP_COMPLETED, ""
    tau_held = None

    stage = [t0, q, v]  # the last stage state, to tell a NaN from a singularity

    shared = not hold and plant.shares_rows_with(controller)

    def control_and_plant(ts, qs, vs):
        out = controller(ts, qs, vs)
        return out, (plant.accel_after(controller, qs, vs, out) if shared else plant.accel(qs, vs, out.tau))

    def accel(ts, qs, vs):
        stage[0], stage[1], stage[2] = ts, qs, vs
        if hold:
            ps = plant.accel(qs, vs, tau_held)
        else:
            _, ps = control_and_plant(ts, qs, vs)
        policy.kkt(ts, ps.rcond)
        return ps.qdd

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", desc=f"simulate {robot.name}", leave=False, mininterval=0.5, delay=1.0)
    wall = _time.perf_counter()
    t = t0
    try:
        for k in range(steps + 1):
            t = t0 + k * dt
            if hold == 0:
                out, ps = control_and_plant(t, q, v)
            else:
                if k % hold == 0:
                    out = controller(t, q, v)
                    tau_held = out.tau
                ps = plant.accel(q, v, out.tau)
            policy.kkt(t, ps.rcond)
            if k % record_every == 0:
                rec.record(t, q, v, out, ps)
            policy.sample(t, out, ps.phi)
            if k == steps:
                break
            q, v = rk4.step(accel, t, q, v, ps.qdd, dt)
            policy.state(t + dt, q, v)
            if projection:
                q, v = project_state(system, q, v)
            if bar is not None and k % 200 == 0:
                bar.update(200 if k else 1)
    except _Stop as s:
        stop, message = s.reason, s.message
    except SingularityError as exc:
        if not (np.all(np.isfinite(stage[1])) and np.all(np.isfinite(stage[2]))):
            stop, message = STOP_NAN, f"t = {stage[0]:.6g} s: state became non-finite"
        elif isinstance(exc, NonOrthogonalityError):
            stop, message = STOP_NONORTH, f"t = {t:.6g} s: {exc}"
        else:
            stop, message = STOP_CHART, f"t = {t:.6g} s: {exc}"
    except KeyboardInterrupt:
        stop, message = STOP_INTERRUPTED, f"t = {t:.6g} s: interrupted"
    finally:
        if bar is not None:
            bar.close()
    wall = _time.perf_counter() - wall
    return rec.result(names, stop, message, wall, dt)
