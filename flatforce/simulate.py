r"""Constrained-dynamics simulation of a plant driven by a controller.

The plant (a :class:`~flatforce.ConstrainedSystem`, possibly different from the
controller's: mass errors, constraint offsets) obeys

.. math::
    M(q)\,\ddot q + H(q, \dot q) = J_\phi^\top \lambda + \tau, \qquad
    \ddot\phi = J_\phi \ddot q + \dot J_\phi \dot q = -2\omega_b \dot\phi - \omega_b^2 \phi,

the second line being Baumgarte drift control (ω_b [rad/s]; ``baumgarte=0`` keeps the
plain index-1 form φ̈ = 0).  Each evaluation solves the KKT system

    [M  Jφᵀ] [ q̈]   [τ − H]
    [Jφ  0 ] [−λ] = [γ    ]   (M from CRBA, H from RNEA, LU with a condition check),

and the state advances by classical RK4 on the manifold (Runge–Kutta–Munthe-Kaas: the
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

from .controller import _lu_solve
from .planning import project_state
from .errors import (
    ChartSingularError,
    DimensionError,
    NonOrthogonalityError,
    SingularityError,
)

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


class _Plant:
    """Constrained forward dynamics of a system (KKT per evaluation)."""

    def __init__(self, system, baumgarte: float):
        self.system = system
        self.model = system.model
        self.data = system.model.createData()
        self.wb = float(baumgarte)
        n, r = system.n, system.r
        self.K = np.zeros((n + r, n + r))

    def accel(self, q, v, tau):
        """(q̈, λ, φ, ψ, kkt rcond)."""
        sysm = self.system
        st = sysm.kinematics(q, v, self.data)
        M = pin.crba(self.model, self.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(self.model, self.data, q, v)
        n = sysm.n
        K = self.K
        K[:n, :n] = M
        K[:n, n:] = st.J_phi.T
        K[n:, :n] = st.J_phi
        gamma = -st.drift_phi - 2 * self.wb * (st.J_phi @ v) - self.wb**2 * st.phi
        x, rc = _lu_solve(K, np.concatenate([tau - h, gamma]))
        return x[:n], -x[n:], st, rc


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
    min_rcond: float = 1e-7,
    record_every: int = 1,
    t0: float = 0.0,
    progress: bool = False,
) -> SimulationResult:
    r"""Simulate the constrained plant ``system`` under ``controller`` (a
    :class:`~flatforce.FlatController`, or any callable ``(t, q, v)`` returning an object
    with ``tau``) from (q0, v0) for ``duration`` [s] with step ``dt`` [s].

    Args:
        control_period: zero-order hold period [s] (a multiple of dt); None evaluates the
            control at every RK4 stage (continuous-time control).
        baumgarte: drift-control frequency ω_b [rad/s] (0: none).
        projection: project onto φ = 0, Jφ q̇ = 0 after each step.
        max_violation: stop when max |φ| exceeds this [m or rad].
        min_rcond: stop when the controller's reciprocal condition of the chart or of
            [Jφᵀ R̄  P] falls below this (the singularity margin), before torques blow up.
        record_every: keep every k-th step.
        progress: show a progress bar on stderr.
    """
    robot = system.robot
    q = np.array(q0, dtype=float)
    v = np.array(v0, dtype=float)
    system.check_state(q, v)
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
    plant = _Plant(system, baumgarte)
    euclid = robot.is_euclidean
    sysc = getattr(controller, "system", system)
    names = system.names()

    T = steps // record_every + 1
    rec = {
        "t": np.zeros(T), "q": np.zeros((T, robot.nq)), "v": np.zeros((T, system.n)),
        "tau": np.zeros((T, system.n)), "tau_bar": np.zeros((T, system.l)),
        "lam": np.zeros((T, system.r)), "lambda_expected": np.zeros((T, sysc.r)),
        "psi": np.zeros((T, system.n - system.r)), "psi_ref": np.zeros((T, system.n - system.r)),
        "e_dot": np.zeros((T, system.n - system.r)), "phi": np.zeros((T, system.r)),
        "rcond_chart": np.zeros(T), "rcond_split": np.zeros(T),
        "lambda_hat_ref": None,
    }  # fmt: skip
    rhat = None
    k_rec = 0
    stop, message = STOP_COMPLETED, ""
    held = None

    def f(t, qs, vs, tau):
        a, lam, st, rc = plant.accel(qs, vs, tau)
        if rc < 1e-14:
            raise _Stop(STOP_KKT, f"t = {t:.6g} s: KKT matrix singular (rcond {rc:.3g}): constraint rows dependent")
        return a, lam, st

    def stage(q_base, tau_held, delta, vs, ts):
        """One RK4 stage at q_base ⊕ delta: (δ̇ = dIntegrate⁻¹ v, q̈)."""
        qs = robot.integrate(q_base, delta)
        tau_s = tau_held if hold else controller(ts, qs, vs).tau
        a, _, _ = f(ts, qs, vs, tau_s)
        if euclid:
            return vs, a
        return np.linalg.solve(pin.dIntegrate(robot.model, q_base, delta, pin.ArgumentPosition.ARG1), vs), a

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", desc=f"simulate {robot.name}", leave=False, mininterval=0.5, delay=1.0)
    wall = _time.perf_counter()
    t = t0
    try:
        for k in range(steps + 1):
            t = t0 + k * dt
            if hold == 0 or k % hold == 0 or held is None:
                out = controller(t, q, v)
                held = out
            else:
                out = held
            tau = out.tau
            a1, lam1, st1 = f(t, q, v, tau)
            if k % record_every == 0:
                if rhat is None:
                    split = getattr(controller, "split", None)
                    rhat = list(split.rhat) if split is not None else []
                    rec["lambda_hat_ref"] = np.zeros((T, len(rhat)))
                    names["tracked"] = [system.constraint_rows[i] for i in rhat]
                i = k_rec
                rec["t"][i], rec["q"][i], rec["v"][i] = t, q, v
                rec["tau"][i], rec["tau_bar"][i] = tau, out.tau_bar
                rec["lam"][i], rec["lambda_expected"][i] = lam1, out.lambda_expected
                rec["lambda_hat_ref"][i] = out.lambda_hat_ref
                rec["psi"][i], rec["psi_ref"][i] = st1.psi, out.psi_ref
                rec["e_dot"][i] = st1.J_psi @ v - out.psi_ref_dot
                rec["phi"][i] = st1.phi
                rec["rcond_chart"][i], rec["rcond_split"][i] = out.rcond_chart, out.rcond_split
                k_rec += 1
            rc_c, rc_s = getattr(out, "rcond_chart", 1.0), getattr(out, "rcond_split", 1.0)
            if rc_c < min_rcond:
                raise _Stop(STOP_CHART, f"t = {t:.6g} s: chart [Jphi; Jpsi] margin {rc_c:.3g} < {min_rcond:g}")
            if rc_s < min_rcond:
                raise _Stop(STOP_NONORTH, f"t = {t:.6g} s: [Jphi^T Rbar P] margin {rc_s:.3g} < {min_rcond:g} (non-orthogonality)")
            if np.abs(st1.phi).max(initial=0.0) > max_violation:
                raise _Stop(STOP_VIOLATION, f"t = {t:.6g} s: max |phi| = {np.abs(st1.phi).max():.3g} > {max_violation:g}")
            if k == steps:
                break
            # ---- RK4 (Munthe-Kaas) step
            k1d, k1v = v, a1
            k2d, k2v = stage(q, tau, 0.5 * dt * k1d, v + 0.5 * dt * k1v, t + 0.5 * dt)
            k3d, k3v = stage(q, tau, 0.5 * dt * k2d, v + 0.5 * dt * k2v, t + 0.5 * dt)
            k4d, k4v = stage(q, tau, dt * k3d, v + dt * k3v, t + dt)
            q_new = robot.integrate(q, dt / 6 * (k1d + 2 * k2d + 2 * k3d + k4d))
            v_new = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            if not (np.all(np.isfinite(q_new)) and np.all(np.isfinite(v_new))):
                raise _Stop(STOP_NAN, f"t = {t + dt:.6g} s: state became non-finite")
            if projection:
                q_new, v_new = project_state(system, q_new, v_new)
            q, v = q_new, v_new
            if bar is not None and k % 200 == 0:
                bar.update(200 if k else 1)
    except _Stop as s:
        stop, message = s.reason, s.message
    except ChartSingularError as exc:
        stop, message = STOP_CHART, f"t = {t:.6g} s: {exc}"
    except NonOrthogonalityError as exc:
        stop, message = STOP_NONORTH, f"t = {t:.6g} s: {exc}"
    except SingularityError as exc:
        stop, message = STOP_CHART, f"t = {t:.6g} s: {exc}"
    except KeyboardInterrupt:
        stop, message = STOP_INTERRUPTED, f"t = {t:.6g} s: interrupted"
    finally:
        if bar is not None:
            bar.close()
    wall = _time.perf_counter() - wall
    n = k_rec
    if rec["lambda_hat_ref"] is None:
        rec["lambda_hat_ref"] = np.zeros((T, 0))
        names.setdefault("tracked", [])
        rhat = []
    res = {key: val[:n] for key, val in rec.items()}
    res["lambda_hat"] = res["lam"][:, rhat]
    res["e"] = res["psi"] - res["psi_ref"]
    return SimulationResult(**res, names=names, stop_reason=stop, message=message, wall_time=wall, dt=dt)


class _Stop(Exception):
    def __init__(self, reason: str, message: str):
        self.reason, self.message = reason, message
        super().__init__(message)
