r"""Sliding contacts with Coulomb friction: the effective constraint Jacobian J_eff.

A one-row contact (a ``frame_position`` row along the contact normal n, ``contact: {normal,
friction: μ}``) constrains the normal motion and leaves the tangential one free: the point
slides.  Coulomb's law gives it the tangential force −μ f_n ŝ, with f_n = σ λ_i the normal force
of its row i (σ = a_i·n = ±1, the row's axis along the normal) and ŝ the sliding direction.  The
force acts through the frame's world-aligned linear Jacobian J_p, so the generalized constraint
force stays linear in λ (``shared/notes/friction.md`` §1):

.. math::
    J_\phi^\top \lambda - \sum_k \mu_k \sigma_k \lambda_{i_k} J_{p,k}^\top \hat s_k = J_\mathrm{eff}^\top \lambda,
    \qquad J_{\mathrm{eff}, i_k} = J_{\phi, i_k} - \mu_k \sigma_k \hat s_k^\top J_{p,k}.

ŝ = v_t/|v_t| with v_t = (I − nnᵀ) J_p q̇ while the point slides faster than the rest speed; at
rest, the direction of the tangential acceleration a_t = (I − nnᵀ)(J_p q̈ + J̇_p q̇) (for the law:
the one it commands), or 0 when that is below the rest acceleration.  A pad (a ``frame_placement`` on rows z, rx, ry) slides
the same way, its friction acting over its face: a translating pad's −μ p ŝ per unit area sums to
−μ f_n ŝ at its centre of pressure r, whose moment about the frame, r × (−μ f_n ŝ) = μ (τ_t·ŝ) n, is
linear in the tilt rows' torque τ_t = Σ_j λ_j τ_j (τ_j the torque axis of tilt row j at the target):
J_eff gains μ (τ_j·ŝ) nᵀJ_ω on each tilt row j (J_ω the frame's angular Jacobian).  Exact for a
pad that does not turn about its normal while it slides (a turning one feels a torsional friction
this leaves out).  The law (2.12) keeps its
form with J_eff in the force columns, [J_effᵀ R̄  P](λ̄, τ̄) = M q̈* + H − J_effᵀ R̂ λ̂_ref; the chart,
q̈* and the drift do not change.  The plant's KKT system [[M, −J_effᵀ], [Jφ, 0]] is not symmetric.

This module is the NumPy reference (the law's oracle, the plant); the compiled law forms J_eff
in :mod:`flatforce.kernels.friction`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

#: [m/s²] below this commanded tangential acceleration a contact at rest is left without friction
REST_ACCEL = 1e-6
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class SlidingContact:
    """One sliding contact: its normal row i among the constraints, its frame, μ, σ = a_i·n and n;
    for a pad also its tilt rows and their torque axes τ_j (world, per unit λ_j: the target's own
    x and y axes, exact on the constraint surface)."""

    name: str
    row: int
    frame_id: int
    mu: float
    sigma: float
    normal: np.ndarray
    tilt_rows: tuple[int, ...] = ()
    tilt_axes: np.ndarray | None = None  # (len(tilt_rows) × 3)

    def tangent_basis(self) -> np.ndarray:
        """T (3 × 2): an orthonormal basis of the tangent plane (n × T₁ = T₂)."""
        n = self.normal
        e = np.eye(3)[int(np.argmin(np.abs(n)))]
        t1 = np.cross(n, e)
        t1 /= np.linalg.norm(t1)
        return np.column_stack([t1, np.cross(n, t1)])


def is_sliding(f) -> bool:
    """A contact with a friction coefficient that slides: a one-row ``frame_position`` along its
    normal, or a pad (a ``frame_placement`` on rows z, rx, ry with a sole)."""
    c = getattr(f, "contact", None)
    if c is None or c.friction is None:
        return False
    if getattr(f, "is_pad", False):
        return c.sole is not None
    return c.normal is not None and c.sole is None and f.dim == 1 and hasattr(f, "frame_id") and hasattr(f, "axes")


def sliding_contacts(constraints) -> list[SlidingContact]:
    """The sliding contacts among bound constraint functions, with their rows.  A pad's is its
    normal row (z, its first): its friction −μ f_n ŝ acts at the frame origin, which is the
    pad's centre of pressure while its tilt moments (rows rx, ry) are zero."""
    out, row = [], 0
    for f in constraints:
        if is_sliding(f):
            tilt, axes = (), None
            if getattr(f, "is_pad", False):
                n = np.asarray(f.rotation_target[:, 2], dtype=float)
                sigma = float(np.sign(n[2]))  # the z row's axis is world z
                tilt, axes = (row + 1, row + 2), np.array(f.rotation_target[:, :2].T)  # rows rx, ry: torque about R_t e_x, R_t e_y
            else:
                n = np.asarray(f.contact.normal, dtype=float)
                sigma = float(np.sign(f.axes[0] @ n))
            out.append(SlidingContact(f.name, row, int(f.frame_id), float(f.contact.friction), sigma, n, tilt, axes))
        row += f.dim
    return out


def frictionless(f):
    """The function itself, or for a sliding contact a copy whose contact has no friction (a law
    that ignores the table's friction)."""
    if not is_sliding(f):
        return f
    import copy

    from .contacts import Contact

    g = copy.copy(f)
    g.contact = Contact(f.contact.normal, None, f.contact.sole)
    return g


def frame_motion(model, data, frame_id):
    """(J_p (3 × nv), J̇_p q̇ (3), J_ω (3 × nv)) of a frame after a kinematics pass with q̈ = 0
    (world-aligned)."""
    J = pin.getFrameJacobian(model, data, frame_id, LWA)
    acc = pin.getFrameClassicalAcceleration(model, data, frame_id, LWA).linear
    return J[:3], np.array(acc), J[3:]


def slip_direction(Jp, acc, n, v, qdd, rest_speed=0.0, rest_accel=REST_ACCEL):
    """(ŝ (3), |v_t|): the sliding direction (see the module) at (q̇, q̈)."""
    P = np.eye(3) - np.outer(n, n)
    vt = P @ (Jp @ v)
    speed = float(np.linalg.norm(vt))
    if speed > rest_speed and speed > 0.0:
        return vt / speed, speed
    at = P @ (Jp @ qdd + acc)
    a = float(np.linalg.norm(at))
    return (at / a if a > rest_accel and a > 0.0 else np.zeros(3)), speed


def effective_jacobian(contacts, J_phi, motions, s_list) -> np.ndarray:
    """J_eff (r × nv) from Jφ, each contact's (J_p, J̇_p q̇, J_ω) (:func:`frame_motion`) and its ŝ:
    the normal row's update, and a pad's tilt rows' μ (τ_j·ŝ) nᵀJ_ω (see the module)."""
    J = np.array(J_phi, dtype=float)
    for c, (Jp, _, Jw), s in zip(contacts, motions, s_list):
        slide_rows(J, c, Jp, Jw, s)
    return J


def slide_rows(J, c: SlidingContact, Jp, Jw, s) -> None:
    """Contact c sliding along ŝ, in place on J's rows: J_i −= μσ ŝᵀJ_p, and on a pad's tilt
    rows J_j += μ (τ_j·ŝ) nᵀJ_ω."""
    J[c.row] -= c.mu * c.sigma * (s @ Jp)
    if c.tilt_rows:
        nJw = c.normal @ Jw
        for j, tau in zip(c.tilt_rows, c.tilt_axes):
            J[j] += c.mu * float(tau @ s) * nJw
