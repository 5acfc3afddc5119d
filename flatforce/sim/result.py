r"""What a run recorded, and why it ended: :class:`SimulationResult` and the stop reasons."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STOP_COMPLETED = "completed"
STOP_CHART = "singular_chart"
STOP_NONORTH = "non_orthogonal"
STOP_KKT = "singular_kkt"
STOP_NAN = "nan"
STOP_VIOLATION = "constraint_violation"
STOP_CONTACT = "contact_violation"
STOP_INTERRUPTED = "interrupted"
STOP_TOUCHDOWN_POSITION = "touchdown_position"
STOP_TOUCHDOWN_VELOCITY = "touchdown_velocity"
STOP_INCONSISTENT_IMPACT = "inconsistent_impact"
STOP_TOUCHDOWN_TIMEOUT = "touchdown_timeout"
STOP_OUTPUT_JUMP = "output_jump"  # an angle output through its cut, without a period
STOP_DIVERGED = "diverged"  # an output's error past its bound (simulation.max_error)
STOP_CONTACT_LOST = "contact_lost"  # MuJoCo: a contact the law holds carries no force, its frame off its surface
STOP_NO_LAW = "no_valid_law"  # on_contact_loss: adapt found no law on the contacts that remain
STOP_CHATTER = "contact_chatter"  # the unilateral plant: more contact events in one step than it isolates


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
        margins of the plant's forces and the first violation (:mod:`flatforce.model.contacts`);
        warnings: contact violations that did not stop the run; friction_events: the own
        plant's Coulomb events (t [s], coordinate, ``stick`` | ``slip`` | ``reversal`` |
        ``breakaway``), each isolated inside its step; sliding: per sliding contact its reversals,
        time stuck, τ̄ jump at reversals (:mod:`flatforce.sim.sliding_report`); contact_events:
        MuJoCo's lost contacts, (t [s], contact, ``lost``, its gap [m]) (``simulation.on_contact_loss``);
        stop_reason, message;
        wall_time [s].

        Of a task (:class:`~flatforce.Task`): phase (T,) the phase index of each sample
        (``names["phases"]`` their names); the row fields span every row of the task
        (``names``), NaN where a row is not active in the sample's phase; switches: one dict
        per switch (planned and actual time, the two phases, released and added rows, max
        |Δτ̄| of the two laws at the same state, the plant's force on the released rows just
        before, φ and J v of the added rows); phase_contacts: the contacts' margins per phase.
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
    phase: np.ndarray | None = None
    switches: list = field(default_factory=list)
    phase_contacts: list = field(default_factory=list)
    measured: dict | None = None
    friction_events: list = field(default_factory=list)
    sliding: dict = field(default_factory=dict)
    contact_events: list = field(default_factory=list)
    adaptations: list = field(default_factory=list)
    impacts: list = field(default_factory=list)

    @property
    def completed(self) -> bool:
        return self.stop_reason == STOP_COMPLETED

    def summary(self, transient: float = 0.0) -> dict:
        """Residuals of the run: max |e| after ``transient`` [s] (None when no sample is that
        late), RMS errors, max |λ̂ − λ̂_ref| [N, N·m] over the whole run and after the transient
        (a force-feedback loop or a model error shows in the difference), max |φ|, smallest
        margins, contacts, stop reason."""
        after = self.t >= self.t[0] + transient if self.t.size else np.zeros(0, bool)
        phased = self.phase is not None

        def mx(x, mask=None):
            x = x if mask is None else x[mask]
            x = x[~np.isnan(x)] if phased or self.adaptations else x  # a task's rows hold NaN where they are inactive
            return float(np.abs(x).max()) if x.size else 0.0

        rows_e = self.names.get("outputs", [])
        return {
            "samples": int(self.t.size),
            "t_end": float(self.t[-1]) if self.t.size else 0.0,
            "stop_reason": self.stop_reason,
            "message": self.message,
            "max_abs_e_after_transient": mx(self.e, after) if after.any() else None,
            "transient": transient,
            "rms_e": {r: float(np.sqrt((np.nanmean if phased else np.mean)(self.e[:, i] ** 2))) for i, r in enumerate(rows_e)}
            if self.t.size else {},
            "max_abs_lambda_hat_error": mx(self.lambda_hat - self.lambda_hat_ref),
            "max_abs_lambda_hat_error_after_transient": mx(self.lambda_hat - self.lambda_hat_ref, after)
            if after.any() else None,
            "max_abs_phi": mx(self.phi),
            "min_rcond_chart": float(self.rcond_chart.min()) if self.t.size else float("nan"),
            "min_rcond_split": float(self.rcond_split.min()) if self.t.size else float("nan"),
            **({"contacts": self.contacts} if self.contacts else {}),
            **({"warnings": list(self.warnings)} if self.warnings else {}),
            **({"switches": list(self.switches), "phases": self.phase_summaries(transient)} if phased else {}),
            **({"mujoco": self.contact_summary(transient)} if self.measured else {}),
            **({"sliding": self.sliding} if self.sliding else {}),
            **({"friction_events": len(self.friction_events)} if self.friction_events else {}),
            **({"contact_events": [list(e) for e in self.contact_events]} if self.contact_events else {}),
            **({"adaptations": list(self.adaptations)} if self.adaptations else {}),
            "wall_time": self.wall_time,
        }  # fmt: skip

    def contact_summary(self, transient: float = 0.0) -> dict:
        """What only a real contact shows (a MuJoCo run's ``measured``): per contact the deepest
        penetration [m], the slip [m] of a contact with friction (the tangential path of its frame
        while it pushes; a frictionless contact slides by design: None), the lift-off intervals [s]
        (no normal force while the law has it as a constraint, once any contact carries load: the
        start, at zero penetration, settles first); the force error against the rigid prediction max |λ − λ_expected|
        [N, N·m] over the whole run and after ``transient`` [s]."""
        m = self.measured
        out = {"engine": m.get("engine", "mujoco"), "max_penetration": {}, "slip": {}, "liftoff": {}}
        rows = self.names.get("constraints", [])
        loaded = np.flatnonzero((m["normal_force"] > 0.0).any(axis=1)) if self.t.size else np.zeros(0, int)
        settle = int(loaded[0]) if loaded.size else self.t.size  # before any contact carries load: settling
        for k, name in enumerate(m["contacts"]):
            out["max_penetration"][name] = float(m["penetration"][:, k].max(initial=0.0))
            frictional = m.get("frictional", [True] * len(m["contacts"]))[k]
            out["slip"][name] = (float(m["slip"][-1, k]) if self.t.size else 0.0) if frictional else None
            cols = [i for i, r in enumerate(rows) if r == name or r.startswith(name + ".")]
            active = ~np.isnan(self.lambda_expected[:, cols]).all(axis=1) if cols else np.ones(self.t.size, bool)
            off = active & ~(m["normal_force"][:, k] > 0.0)
            off[:settle] = False
            out["liftoff"][name] = _intervals(self.t, off)
        err = np.abs(self.lam - self.lambda_expected)
        after = self.t >= self.t[0] + transient if self.t.size else np.zeros(0, bool)

        def mx(x):
            x = x[~np.isnan(x)]
            return float(x.max()) if x.size else 0.0

        out["force_error"] = {"whole_run": mx(err), "after_transient": mx(err[after]) if after.any() else None}
        touch = []  # a task's touchdowns: when the real contact first carried load, against the plan
        for sw in self.switches:
            for name in m["contacts"]:
                if any(r == name or r.startswith(name + ".") for r in sw.get("added", [])):
                    k = m["contacts"].index(name)
                    loaded = self.t[(self.t >= sw["t_planned"] - 1e-9) & (m["normal_force"][:, k] > 0.0)]
                    first = float(loaded[0]) if loaded.size else None
                    touch.append({"contact": name, "planned": float(sw["t_planned"]), "first_load": first,
                                  "delay": None if first is None else first - float(sw["t_planned"])})  # fmt: skip
        if touch:
            out["touchdowns"] = touch
        return out

    def phase_summaries(self, transient: float = 0.0) -> list[dict]:
        """Per phase of a task: its interval, max |e| after ``transient`` [s] from the phase's
        start (None when the phase is shorter), max |λ̂ − λ̂_ref|, max |φ| and its contacts'
        smallest margins, each over the phase's own rows."""
        out = []
        names = self.names.get("phases", [])
        per_contacts = self.phase_contacts
        for j, name in enumerate(names):
            sel = self.phase == j
            if not sel.any():
                continue
            t = self.t[sel]

            def mx(x, mask=None):
                x = x[sel] if mask is None else x[sel][mask]
                x = x[~np.isnan(x)]
                return float(np.abs(x).max()) if x.size else 0.0

            late = t >= t[0] + transient
            nxt = self.t[self.phase > j]
            out.append({
                "name": name, "t_start": float(t[0]), "t_end": float(nxt[0] if nxt.size else t[-1]),
                "max_abs_e_after_transient": mx(self.e, late) if late.any() else None,
                "max_abs_lambda_hat_error": mx(self.lambda_hat - self.lambda_hat_ref),
                "max_abs_phi": mx(self.phi),
                "contacts": per_contacts[j] if j < len(per_contacts) else {},
            })  # fmt: skip
        return out


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """[t_first, t_last] [s] of each run of True samples."""
    out, k = [], np.flatnonzero(mask)
    if not k.size:
        return out
    breaks = np.flatnonzero(np.diff(k) > 1)
    starts, ends = np.r_[k[0], k[breaks + 1]], np.r_[k[breaks], k[-1]]
    return [[float(t[a]), float(t[b])] for a, b in zip(starts, ends)]
