r"""Contacts that only push, in the own plant: releases and touchdowns as unplanned events.

A declared contact (:class:`~flatforce.model.contacts.Contact`) pushes, it never pulls: while it
holds, its normal force f_n (n·f of its world force, a sole's f_z in its own frame) is ≥ 0.
With ``simulation.on_contact_loss: continue`` or ``adapt`` the own plant is unilateral:

* a held contact whose f_n would fall below −``tol`` is **released**: its rows leave the KKT
  system (λ = 0 there, :meth:`~flatforce.model.dynamics.Plant.set_active`) at the time f_n
  crosses −tol, isolated inside its step by bisection on the step re-integrated from its start
  (to :data:`EVENT_TOL`), the way touchdown events are (:mod:`.phased`);
* a released contact whose gap g = w·φ (its frame's height above its surface along the normal
  [m], :func:`~flatforce.model.contacts.gap_weights`) has risen above ``band`` and comes back to
  0, or one that sinks more than ``band`` below it, **touches down**: its rows rejoin the KKT
  system, and q̇ jumps by the plastic impact map over every held row
  (:func:`~flatforce.model.dynamics.plastic_impact`) when it arrives moving;
* a contact whose gap is above ``band`` at the start begins released: no surface is there.

Between two events the contact set is fixed and the KKT plant exact.  Each event is recorded
as (t [s], contact, kind, value): ``released`` with f_n [N] where it was found (−tol at an event
isolated inside a step; at a sample — the start, a new held effort — the pull the held
contact would carry),
``touchdown`` with the normal speed it arrived at [m/s] (< 0: towards the surface),
``no_contact`` with its gap [m] at the start.
"""

from __future__ import annotations

import numpy as np

from ..model.contacts import gap_weights

#: [s] the width to which a release or touchdown is isolated; [N] and [m] the default bands
EVENT_TOL, RELEASE_TOL, GAP_BAND = 1e-12, 1e-9, 1e-9


class UnilateralContacts:
    """The declared contacts of a plant's system, which of them hold, and their events.

    Args:
        system: the plant's :class:`~flatforce.ConstrainedSystem`.
        plant: its :class:`~flatforce.model.dynamics.Plant` (its active rows are set here), or
            None (a law's contacts, :func:`expected_pulls`).
        tol: [N] a held contact is released when f_n < −tol.
        band: [m] a released contact touches down when its gap, once above ``band``, reaches 0
            (or when it falls below −band); it begins released when its gap is above ``band``.
    """

    def __init__(self, system, plant, tol: float = RELEASE_TOL, band: float = GAP_BAND):
        self.system, self.plant, self.tol, self.band = system, plant, float(tol), float(band)
        self.model, self.data = system.model, system.model.createData()
        self.names, self.rows, self.funcs, self._wn, self._wg = [], [], [], [], []
        row = 0
        for f in system.constraints:
            c = getattr(f, "contact", None)
            if c is not None and (c.normal is not None or c.sole is not None or hasattr(f, "rotation_target")):
                self.names.append(f.name)
                self.rows.append(np.arange(row, row + f.dim))
                self.funcs.append(f)
                point = c.sole is None and c.normal is not None and hasattr(f, "axes")
                self._wn.append(f.axes @ np.asarray(c.normal, float) if point else None)  # f_n = (A n)·λ
                self._wg.append(gap_weights(f))
            row += f.dim
        K = len(self.names)
        self.held, self.armed = np.ones(K, bool), np.zeros(K, bool)
        self.fn, self.gap = np.zeros(K), np.zeros(K)
        self.events: list[tuple[float, str, str, float]] = []
        self.impacts: list[dict] = []  # per touchdown that arrived moving: the plastic impact

    def __bool__(self) -> bool:
        return bool(self.names)

    def measure(self, q, lam, phi) -> None:
        """f_n [N] and the gap [m] of every contact at one plant evaluation (into ``fn``, ``gap``)."""
        for k, (idx, wg) in enumerate(zip(self.rows, self._wg)):
            self.gap[k] = wg @ phi[idx]
        self.normal_forces(q, lam, self.fn)

    def normal_forces(self, q, lam, out) -> np.ndarray:
        """f_n [N] of every contact under the forces λ (r) at q, into ``out``."""
        for k, (idx, wn) in enumerate(zip(self.rows, self._wn)):
            if wn is not None:
                out[k] = wn @ lam[idx]
            else:  # a sole or a pad: f_z in its own frame
                _, Fc, _, _ = self.funcs[k].contact_map(q, self.model, self.data)
                out[k] = (Fc @ lam[idx])[2]
        return out

    def pending(self) -> tuple[np.ndarray, np.ndarray]:
        """(release, touchdown) masks at the last :meth:`measure`: held contacts pulling below
        −tol; released ones back at their surface (armed) or sunk below −band."""
        released = ~self.held
        return self.held & (self.fn < -self.tol), released & ((self.armed & (self.gap <= 0.0)) | (self.gap < -self.band))

    def event(self) -> bool:
        rel, td = self.pending()
        return bool(rel.any() or td.any())

    def arm(self) -> None:
        """Released contacts that have left their surface by more than ``band`` may touch down."""
        self.armed |= ~self.held & (self.gap > self.band)

    def set_held(self, k: int, held: bool) -> None:
        self.held[k] = held
        self.armed[k] = False
        if self.plant is not None:
            self.plant.set_active(np.concatenate([self.rows[i] for i in np.flatnonzero(self.held)] or [np.zeros(0, int)]))

    def carry(self, other: "UnilateralContacts") -> None:
        """The released state of ``other`` (another phase's contacts) for the contacts of the same
        name here: released, and armed as they were; nothing recorded (the release was the other's event)."""
        for name in other.lost:
            if name in self.names:
                k = self.names.index(name)
                self.set_held(k, False)
                self.armed[k] = other.armed[other.names.index(name)]

    def release(self, t: float, k: int, kind: str = "released") -> None:
        """Contact k released at t [s] and recorded: ``released`` (its f_n) or ``no_contact`` (its gap)."""
        self.events.append((float(t), self.names[k], kind, float(self.gap[k] if kind == "no_contact" else self.fn[k])))
        self.set_held(k, False)

    def touch(self, t: float, k: int, J_phi, v) -> None:
        """Contact k touching down at t [s] (Jφ (r × nv) and q̇ there), recorded with its normal speed."""
        self.events.append((float(t), self.names[k], "touchdown", float(self._wg[k] @ (J_phi[self.rows[k]] @ v))))
        self.set_held(k, True)

    def held_rows(self) -> list[str]:
        """The constraint rows of the contacts that hold and of the constraints that are no contact."""
        out = set(self.system.constraint_rows)
        for k in np.flatnonzero(~self.held):
            out -= set(self.funcs[k].rows)
        return [x for x in self.system.constraint_rows if x in out]

    @property
    def lost(self) -> list[str]:
        """The names of the contacts released now."""
        return [self.names[k] for k in np.flatnonzero(~self.held)]


def event_warnings(events) -> list[str]:
    """One line per unplanned contact event, for a result's warnings."""
    what = {"released": "released (it would pull: f_n = {:.4g} N)", "touchdown": "touched down again (at {:.4g} m/s)",
            "no_contact": "found no surface at the start ({:.4g} m above its real surface)",
            "lost": "lost ({:.4g} m above its surface, no force)"}  # fmt: skip
    return [f"t = {t:.6g} s: contact {name} " + what.get(kind, kind + " {:.4g}").format(val) for t, name, kind, val in events]
