r"""What a run did at its sliding contacts (one-row contacts with Coulomb friction), for either
plant: per contact, from the recorded states,

* ``reversals``: the times [s] the tangential velocity v_t turned back (the own plant's events,
  isolated inside their steps: a reversal, or a stick after which it slides back, as under a
  held law; in MuJoCo the samples where v_t · v_t,prev < 0, across samples at rest);
* ``stuck_time`` [s]: the own plant's time between each stick event and the next breakaway;
  otherwise (MuJoCo, or a plant that took the law's ŝ) the time of the samples that begin and end
  with |v_t| ≤ 1 µm/s;
* ``max_abs_dtau_reversal`` [N·m, N]: the largest one-sample jump of τ̄ across a reversal (from
  the last sample moving one way to the one after the first moving back), the price of
  Coulomb's discontinuity (about 2 μ λ_n |J_t| fully actuated);
* ``friction_ratio`` (MuJoCo): the measured |f_t| / (μ f_n) while it slides faster than 5 cm/s
  (1 for Coulomb; the explicit model applies it, the native one solves it);
* ``model``: ``rigid`` (the own plant), ``explicit`` or ``native`` (MuJoCo).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model.sliding import sliding_contacts

STUCK_SPEED, SLIDING_SPEED = 1e-6, 0.05  # [m/s]


def tangential_velocities(robot, contacts, q, v) -> np.ndarray:
    """v_t (T × k × 3) [m/s] of the sliding contacts along a trajectory."""
    model = robot.model
    data = model.createData()
    out = np.zeros((q.shape[0], len(contacts), 3))
    for i in range(q.shape[0]):
        pin.forwardKinematics(model, data, q[i], v[i])
        for k, c in enumerate(contacts):
            vel = pin.getFrameVelocity(model, data, c.frame_id, pin.LOCAL_WORLD_ALIGNED).linear
            out[i, k] = vel - (vel @ c.normal) * c.normal
    return out


def sliding_report(system, res, model_name: str = "rigid", tangential_force=None, events: bool = True) -> dict:
    """The per-contact report of the module for a result of ``system`` (a system, or a task:
    every phase's sliding contacts, measured while the phase runs); ``events``: the plant
    isolated its friction events (else, as with a fused law and plant, reversals come from the
    recorded states)."""
    use_events = events
    phases = getattr(system, "phases", None)
    systems = [p.system for p in phases] if phases is not None else [system]
    out = {}
    t = res.t
    if not t.size:
        return out
    for j, sysm in enumerate(systems):
        contacts = sliding_contacts(sysm.constraints)
        if not contacts:
            continue
        mask = np.ones(t.size, bool) if res.phase is None or phases is None else res.phase == j
        idx = np.flatnonzero(mask)
        if not idx.size:
            continue
        vt = tangential_velocities(sysm.robot, contacts, res.q[idx], res.v[idx])
        dt = np.diff(t, append=t[-1] + (t[1] - t[0] if t.size > 1 else 0.0))[idx]
        for k, c in enumerate(contacts):
            speed = np.linalg.norm(vt[:, k], axis=1)
            events = [e for e in res.friction_events if e[1] == c.name and e[2] == "reversal"]
            moving = np.flatnonzero(speed > STUCK_SPEED)  # a reversal may pass through rest: compare moving samples
            dots = np.einsum("ij,ij->i", vt[moving[1:], k], vt[moving[:-1], k])
            turn = moving[1:][dots < 0.0]
            from_events = model_name == "rigid" and use_events
            if from_events:  # the plant's reversal events, and a stick after which it slid back (a held law)
                sticks = [e[0] for e in res.friction_events if e[1] == c.name and e[2] == "stick"]
                reversals = [float(e[0]) for e in events]
                for i0, i1 in zip(moving[:-1][dots < 0.0], turn):
                    ta, tb = t[idx[i0]], t[idx[i1]]
                    if not any(ta < tr <= tb for tr in reversals):
                        reversals += [float(ts) for ts in sticks if ta <= ts <= tb][:1]
                reversals.sort()
            else:
                reversals = [float(t[idx[i]]) for i in turn]
            # τ̄'s largest one-sample jump from the last sample moving one way to the sample after the
            # first moving back (a held law turns its ŝ there)
            tb = res.tau_bar
            jumps = [float(np.abs(np.diff(tb[idx[i0] : min(idx[i1] + 2, len(tb))], axis=0)).max())
                     for i0, i1 in zip(moving[:-1][dots < 0.0], turn) if idx[i1] > idx[i0]]  # fmt: skip
            rep = out.setdefault(c.name, {"model": model_name, "mu": c.mu, "reversals": [], "stuck_time": 0.0,
                                          "max_abs_dtau_reversal": 0.0})  # fmt: skip
            rep["reversals"] += reversals
            if from_events:  # the own plant's stick events to the next breakaway of the contact
                mine = [e for e in res.friction_events if e[1] == c.name and e[2] in ("stick", "breakaway")]
                t_end = float(t[idx[-1]])
                rep["stuck_time"] += sum((b[0] if b is not None else t_end) - a[0] for a, b in
                                         zip(mine, [*mine[1:], None]) if a[2] == "stick")  # fmt: skip
            else:  # at rest over a whole sample (a reversal passes through rest between two samples)
                still = (speed[:-1] <= STUCK_SPEED) & (speed[1:] <= STUCK_SPEED)
                rep["stuck_time"] += float(dt[:-1][still].sum())
            rep["max_abs_dtau_reversal"] = max(rep["max_abs_dtau_reversal"], max(jumps, default=0.0))
            if tangential_force is not None and c.name in tangential_force:
                ft, fn = tangential_force[c.name]
                sl = (speed > SLIDING_SPEED) & (fn[idx] > 0)
                rep["friction_ratio"] = float(np.median(ft[idx][sl] / (c.mu * fn[idx][sl]))) if sl.any() else None
    return out
