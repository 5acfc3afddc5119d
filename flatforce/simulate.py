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

import sys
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
from .kernels.rk4 import block_rate, combine, stage
from .kernels.step import out_layout
from .perturbation import EffectsRuntime, PerturbedPlant
from .plant import Plant, PlantState
from .planning import project_state

STOP_COMPLETED = "completed"
STOP_CHART = "singular_chart"
STOP_NONORTH = "non_orthogonal"
STOP_KKT = "singular_kkt"
STOP_NAN = "nan"
STOP_VIOLATION = "constraint_violation"
STOP_CONTACT = "contact_violation"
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
        rcond_chart, rcond_split (T,) the controller's health; det_sign_chart,
        det_sign_split (T,) the signs of the two determinants; tau_applied (T, nv) the effort
        the plant applied (saturated, delayed; with plant effects only), beside ``tau``, the
        one asked for; lambda_hat_cmd (T, r − n + l) the force-feedback loop's command;
        names: coordinate and row names; contacts: per declared contact, the smallest
        margins of the plant's forces and the first violation (:mod:`flatforce.contacts`);
        warnings: contact violations that did not stop the run; stop_reason, message;
        wall_time [s].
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
    det_sign_chart: np.ndarray | None = None
    det_sign_split: np.ndarray | None = None
    tau_applied: np.ndarray | None = None
    lambda_hat_cmd: np.ndarray | None = None
    names: dict = field(default_factory=dict)
    contacts: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    stop_reason: str = STOP_COMPLETED
    message: str = ""
    wall_time: float = 0.0
    dt: float = 0.0

    @property
    def completed(self) -> bool:
        return self.stop_reason == STOP_COMPLETED

    def summary(self, transient: float = 0.0) -> dict:
        """Residuals of the run: max |e| after ``transient`` [s] (None when no sample is that
        late), RMS errors, max |λ̂ − λ̂_ref|, max |φ|, smallest margins, contacts, stop reason."""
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
            "max_abs_e_after_transient": mx(self.e, after) if after.any() else None,
            "transient": transient,
            "rms_e": {r: float(np.sqrt(np.mean(self.e[:, i] ** 2))) for i, r in enumerate(rows_e)}
            if self.t.size else {},
            "max_abs_lambda_hat_error": mx(self.lambda_hat - self.lambda_hat_ref),
            "max_abs_phi": mx(self.phi),
            "min_rcond_chart": float(self.rcond_chart.min()) if self.t.size else float("nan"),
            "min_rcond_split": float(self.rcond_split.min()) if self.t.size else float("nan"),
            **({"contacts": self.contacts} if self.contacts else {}),
            **({"warnings": list(self.warnings)} if self.warnings else {}),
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
        self._last = None  # (t, sign det chart, sign det split) of the previous sample

    def kkt(self, t: float, rc: float) -> None:
        if rc < self.min_kkt:
            raise _Stop(STOP_KKT, f"t = {t:.6g} s: KKT matrix singular (rcond {rc:.3g}): constraint rows dependent")

    def sample(self, t: float, out, ps: PlantState) -> None:
        rc_c, rc_s = out.rcond_chart, out.rcond_split
        sc, ss = out.det_sign_chart, out.det_sign_split
        last = self._last
        self._last = (t, sc, ss)
        if last is not None:  # a determinant that changed sign: the path crossed its singular set
            if sc != last[1]:
                raise _Stop(STOP_CHART, f"det [Jphi; Jpsi] changed sign between t = {last[0]:.6g} and "
                                        f"{t:.6g} s: the path crossed the chart's singular set")  # fmt: skip
            if ss != last[2]:
                raise _Stop(STOP_NONORTH, f"det [Jphi^T Rbar P] changed sign between t = {last[0]:.6g} and "
                                          f"{t:.6g} s: the path crossed the non-orthogonality singular set")  # fmt: skip
        if rc_c < self.min_margin:
            raise _Stop(STOP_CHART, f"t = {t:.6g} s: chart [Jphi; Jpsi] margin {rc_c:.3g} < {self.min_margin:g}")
        if rc_s < self.min_margin:
            raise _Stop(STOP_NONORTH, f"t = {t:.6g} s: [Jphi^T Rbar P] margin {rc_s:.3g} < {self.min_margin:g} (non-orthogonality)")
        worst = ps.violation
        if worst > self.max_violation:
            raise _Stop(STOP_VIOLATION, f"t = {t:.6g} s: max |phi| = {worst:.3g} > {self.max_violation:g}")

    def non_finite(self, t: float) -> None:
        raise _Stop(STOP_NAN, f"t = {t:.6g} s: state became non-finite")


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
        res["e"] = res["psi"] - res["psi_ref"]
        res = {key: np.ascontiguousarray(val) for key, val in res.items()}
        return SimulationResult(**res, names=names, stop_reason=stop, message=message, wall_time=wall, dt=dt)


class RK4:
    r"""Classical RK4 on the manifold (Runge–Kutta–Munthe-Kaas): stage configurations
    q ⊕ δ by ``pin.integrate``; on Lie groups the stage velocity is mapped to δ̇ through
    the inverse of ``pin.dIntegrate`` (identity for Euclidean robots, where q ⊕ δ = q + δ).
    The arithmetic runs in :mod:`flatforce.kernels.rk4` on preallocated stage buffers; only
    the blocks of dIntegrate that belong to Lie-group joints (a free-flyer) are solved."""

    C = (0.0, 0.5, 0.5, 1.0)

    def __init__(self, robot):
        self.robot = robot
        self.model = robot.model
        self.euclidean = robot.is_euclidean
        nv = self.model.nv
        self.Kd, self.Kv = np.zeros((4, nv)), np.zeros((4, nv))
        self.d, self.qs, self.vs = np.zeros(nv), np.zeros(robot.nq), np.zeros(nv)
        self.dq = np.zeros(nv)
        self.lie = _lie_group_indices(self.model)
        k = self.lie.size
        self._At, self._iw, self._fw = np.zeros((k, k)), np.zeros(2 * k + 4, np.int32), np.zeros(5 * k + 2)

    def integrate(self, q, delta):
        return q + delta if self.euclidean else pin.integrate(self.model, q, delta)

    def rate(self, q, delta, vs, out=None):
        """δ̇ for the stage velocity vs at q ⊕ δ (into ``out`` when given)."""
        out = np.empty(vs.shape[0]) if out is None else out
        if self.euclidean:
            out[:] = vs
            return out
        D = pin.dIntegrate(self.model, q, delta, pin.ArgumentPosition.ARG1)
        block_rate(D, vs, self.lie, self._At, self._iw, self._fw, out)
        return out

    def step(self, f, t, q, v, a1, dt):
        """(q, v, finite) after one step; f(ts, qs, vs) → q̈ at a stage; a1 = q̈ at (t, q, v);
        ``finite`` is False when the new state is not."""
        Kd, Kv, d, vs, eu = self.Kd, self.Kv, self.d, self.vs, self.euclidean
        a = a1
        for i in (1, 2, 3):
            c = self.C[i] * dt
            stage(q, v, Kd, Kv, i, c, eu, d, self.qs, vs, a)
            if eu:
                qs = self.qs
            else:
                qs = pin.integrate(self.model, q, d)
                self.rate(q, d, vs, Kd[i])
            a = f(t + c, qs, vs)
        q_new, v_new = np.empty_like(q), np.empty_like(v)
        finite = combine(q, v, Kd, Kv, dt, eu, self.dq, q_new, v_new, a)
        if not eu:
            q_new = pin.integrate(self.model, q, self.dq)
        return q_new, v_new, finite


def _lie_group_indices(model) -> np.ndarray:
    """Velocity indices of the joints whose block of dIntegrate is not the identity (free-flyer,
    spherical, planar ...), found by evaluating it at a generic increment."""
    rng = np.random.default_rng(0)
    delta = rng.uniform(0.2, 0.6, model.nv)
    D = pin.dIntegrate(model, pin.neutral(model), delta, pin.ArgumentPosition.ARG1)
    idx = []
    for j in model.joints[1:]:
        a, b = j.idx_v, j.idx_v + j.nv
        if not np.allclose(D[a:b, a:b], np.eye(j.nv), rtol=0, atol=1e-12):
            idx += range(a, b)
    return np.array(idx, dtype=np.int64)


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
    stop_on_contact_violation: bool = True,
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
        progress: show a progress bar on stderr (only when it is a terminal).
        stop_on_contact_violation: stop when a declared contact of the plant would lift off,
            slip or tip (:mod:`flatforce.contacts`); False records the first one as a warning.
    """
    effects = None
    if isinstance(system, PerturbedPlant):
        system, effects = system.system, system.effects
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
    rt = EffectsRuntime(system, effects, controller.split.rhat) if effects is not None and effects.active else None
    if rt is not None and effects.delay and not hold:
        raise DimensionError(f"a delay of {effects.delay} control samples needs a control_period (the zero-order hold)")
    fb = getattr(controller, "force_feedback", None)
    if fb is not None:
        fb.reset()
    rhat = list(controller.split.rhat)
    plant = Plant(system, baumgarte)
    rk4 = RK4(robot)
    policy = StopPolicy(min_margin, max_violation)
    rec = Recorder(plant, controller, steps // record_every + 1, held=bool(hold) or rt is not None)
    tau_applied = np.zeros((steps // record_every + 1, system.n)) if rt is not None else None
    names = {**system.names(), "tracked": [system.constraint_rows[i] for i in controller.split.rhat]}
    stop, message = STOP_COMPLETED, ""
    tau_held = None

    last = [t0, q, v]  # the last stage state, to tell a NaN from a singularity

    shared = not hold and rt is None and plant.shares_rows_with(controller)

    def command(ts, qs, vs):
        """The control at a stage or sample: measured state in, (output, applied τ) out."""
        if rt is None:
            out = controller(ts, qs, vs)
            return out, out.tau
        out = controller(ts, *rt.measure(qs, vs))
        return out, rt.saturate(out.tau_bar)

    if rt is not None:
        def control_and_plant(ts, qs, vs):
            out, tau = command(ts, qs, vs)
            return out, plant.accel(qs, vs, tau + rt.friction(vs))
    elif shared and hasattr(controller, "step_and_plant"):
        fused = controller.step_and_plant

        def control_and_plant(ts, qs, vs):
            return fused(ts, qs, vs, plant)
    else:
        def control_and_plant(ts, qs, vs):
            out = controller(ts, qs, vs)
            return out, (plant.accel_after(controller, qs, vs, out) if shared else plant.accel(qs, vs, out.tau))

    min_kkt = policy.min_kkt

    def accel(ts, qs, vs):
        """q̈ at a stage (the control evaluated there, or held)."""
        last[0], last[1], last[2] = ts, qs, vs
        if hold:
            ps = plant.accel(qs, vs, tau_held if rt is None else tau_held + rt.friction(vs))
        else:
            ps = control_and_plant(ts, qs, vs)[1]
        if ps.rcond < min_kkt:
            policy.kkt(ts, ps.rcond)
        return ps.qdd

    contacts = system.contacts
    warnings: list[str] = []
    bar = None
    if progress and sys.stderr.isatty():  # a progress bar only on a terminal, never in a log
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", desc=f"simulate {robot.name}", leave=False, mininterval=0.5, delay=1.0)
    wall = _time.perf_counter()
    t = t0
    try:
        ps = None
        for k in range(steps + 1):
            t = t0 + k * dt
            if fb is not None and ps is not None and (hold == 0 or k % hold == 0):
                meas = ps.lam[rhat] if rt is None else rt.measure_force(ps.lam[rhat])
                fb.update(t, controller.reference(t).lam, meas)  # the sensor's last sample
            if hold == 0:
                out, ps = control_and_plant(t, q, v)
                applied = out.tau if rt is None else None
            else:
                if k % hold == 0:
                    out, tau_cmd = command(t, q, v)
                    tau_held = tau_cmd if rt is None else rt.delayed(tau_cmd)
                applied = tau_held
                ps = plant.accel(q, v, tau_held if rt is None else tau_held + rt.friction(v))
            policy.kkt(t, ps.rcond)
            if k % record_every == 0:
                if tau_applied is not None:
                    tau_applied[rec.k] = applied if applied is not None else rt.saturate(out.tau_bar)
                rec.record(t, q, v, out, ps)
            policy.sample(t, out, ps)
            if contacts:
                bad = contacts.violation(q, ps.lam)
                if bad is not None:
                    if stop_on_contact_violation:
                        raise _Stop(STOP_CONTACT, f"t = {t:.6g} s: {bad}")
                    if not warnings:
                        warnings.append(f"t = {t:.6g} s: {bad} (the run went on: stop_on_contact_violation is off)")
            if k == steps:
                break
            q, v, finite = rk4.step(accel, t, q, v, ps.qdd, dt)
            if not finite:
                policy.non_finite(t + dt)
            if projection:
                q, v = project_state(system, q, v)
            if bar is not None and k % 200 == 0:
                bar.update(200 if k else 1)
    except _Stop as s:
        stop, message = s.reason, s.message
    except SingularityError as exc:
        if not (np.all(np.isfinite(last[1])) and np.all(np.isfinite(last[2]))):
            stop, message = STOP_NAN, f"t = {last[0]:.6g} s: state became non-finite"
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
    res = rec.result(names, stop, message, wall, dt)
    res.warnings = warnings
    if tau_applied is not None:
        res.tau_applied = tau_applied[: res.t.size]
    if fb is not None and res.t.size:  # the recorded λ̂_ref was the outer loop's command
        res.lambda_hat_cmd = res.lambda_hat_ref
        res.lambda_hat_ref = np.ascontiguousarray(controller.reference(res.t).lam.reshape(res.t.size, -1))
    if contacts and res.t.size:
        res.contacts = {m.name: m.summary() for m in contacts.margins(res.t, res.q, res.lam)}
    return res
