r"""Sliding friction along a plan: the sliding direction, the friction force, the reversals and
the Painlevé condition of each sliding contact (:mod:`flatforce.model.sliding`).

Along the flat parametrization (q, q̇, q̈)(t) of a plan:

* ŝ(t) from the planned tangential velocity (at rest: the planned tangential acceleration), as
  the law takes it; the friction force μ f_n [N] with f_n = σ λ_i the planned normal force;
* the reversals: the samples where ŝ turns back (ŝ_k · ŝ_{k−1} < 0), each with the jump of τ̄
  across it, |Δτ̄| [N·m, N] (about 2 μ f_n |J_t| when fully actuated): "the model lacks
  smoothness" means this jump, the trajectory stays smooth;
* the Painlevé ratio of each sliding row, (Jφ M⁻¹ J_effᵀ)_ii / (Jφ M⁻¹ Jφᵀ)_ii: the plant's
  contact force is unique only while G_eff = Jφ M⁻¹ J_effᵀ is nonsingular, and for one sliding
  contact that is this ratio staying > 0 (μ beyond G_nn / ŝᵀG_tn is Painlevé's paradox); with
  several, ``det_ratio`` = det G_eff / det G keeps its sign.  M⁻¹ is applied by a Cholesky solve.

The rank of [J_effᵀ R̄  P] along the plan is the law's own ``rcond_split`` there (the plan runs the
law's step, with J_eff); λ_n ≥ 0 is the contact's normal-force margin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.linalg

from ..model.functions.base import kinematics_pass
from ..model.sliding import effective_jacobian, frame_motion, slip_direction, sliding_contacts

#: a Painlevé ratio below this fails ``check`` (the contact force is nearly indeterminate there)
PAINLEVE_MIN = 0.05


@dataclass
class SlidingAlongPlan:
    """One sliding contact along a plan: t (T,), ``direction`` ŝ (T × 3), ``friction`` μ f_n (T,)
    [N], ``painleve`` (T,), ``reversals`` [(t, |Δτ̄|)] and, with several sliding contacts,
    ``det_ratio`` (T,) of all of them."""

    name: str
    mu: float
    t: np.ndarray
    direction: np.ndarray
    friction: np.ndarray
    painleve: np.ndarray
    reversals: list = field(default_factory=list)
    det_ratio: np.ndarray | None = None

    def problems(self, threshold: float = PAINLEVE_MIN) -> list[str]:
        """One line per failed condition, naming the time and the direction."""
        out = []
        bad = np.flatnonzero(~(self.painleve > threshold))
        if bad.size:
            k = int(bad[np.argmin(self.painleve[bad])])
            out.append(f"{self.name}: Painleve ratio {self.painleve[k]:.3g} <= {threshold:g} at t = {self.t[k]:.4g} s "
                       f"sliding along {np.round(self.direction[k], 3).tolist()} (mu {self.mu:g}: the contact force is "
                       f"not determined)")  # fmt: skip
        if self.det_ratio is not None:  # several sliding contacts: G_eff itself must stay regular
            bad = np.flatnonzero(~(self.det_ratio > 0.0))
            if bad.size:
                k = int(bad[0])
                out.append(f"det (Jphi M^-1 J_eff^T) / det (Jphi M^-1 Jphi^T) = {self.det_ratio[k]:.3g} <= 0 at "
                           f"t = {self.t[k]:.4g} s (the sliding contacts' forces are not determined)")  # fmt: skip
        return out


def sign_changes(sign: np.ndarray, t: np.ndarray, along: list[SlidingAlongPlan] = ()) -> np.ndarray:
    """The samples i where ``sign`` (a determinant's, along the plan times ``t``) changes
    between i and i + 1, except across a planned reversal of a sliding contact in ``along``:
    there [J_effᵀ R̄ P] jumps with the slip direction, which is no crossing of the singular set."""
    jumps = {int(np.searchsorted(t, tr)) - 1 for sl in along for tr, _ in sl.reversals}
    flips = np.flatnonzero(sign[1:] != sign[:-1])
    return np.array([i for i in flips if i not in jumps], dtype=int)


def sliding_along(system, plan) -> list[SlidingAlongPlan]:
    """The module's quantities for every sliding contact of ``system`` along ``plan``."""
    contacts = sliding_contacts(system.constraints)
    if not contacts or not plan.t.size:
        return []
    model = system.model
    data = model.createData()
    T, K = plan.t.size, len(contacts)
    S, pain, det = np.zeros((T, K, 3)), np.zeros((T, K)), np.zeros(T)
    for i in range(T):
        q, v, a = plan.q[i], plan.v[i], plan.a[i]
        kinematics_pass(model, data, q, v)  # (the contacts' frames' motion)
        st = system.kinematics(q, v)  # Jφ of the compiled rows, the law's own
        motions = [frame_motion(model, data, c.frame_id) for c in contacts]
        for k, (c, m) in enumerate(zip(contacts, motions)):
            S[i, k] = slip_direction(m[0], m[1], c.normal, v, a, 1e-12)[0]
        Jeff = effective_jacobian(contacts, st.J_phi, motions, S[i])
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        MiJ = scipy.linalg.cho_solve(scipy.linalg.cho_factor(M), st.J_phi.T)  # M⁻¹ Jφᵀ
        G = st.J_phi @ MiJ
        G_eff = Jeff @ MiJ  # = (Jφ M⁻¹ J_effᵀ)ᵀ: the same diagonal and determinant
        for k, c in enumerate(contacts):
            pain[i, k] = G_eff[c.row, c.row] / G[c.row, c.row]
        det[i] = np.linalg.det(G_eff) / np.linalg.det(G) if G.size else 1.0
    out = []
    lam = plan.lam
    for k, c in enumerate(contacts):
        turns = np.flatnonzero(np.einsum("ij,ij->i", S[1:, k], S[:-1, k]) < 0.0) + 1
        revs = [(float(plan.t[j]), float(np.abs(plan.tau_bar[j] - plan.tau_bar[j - 1]).max(initial=0.0))) for j in turns]
        out.append(SlidingAlongPlan(c.name, c.mu, plan.t, S[:, k], c.mu * c.sigma * lam[:, c.row], pain[:, k], revs,
                                    det if K > 1 else None))  # (one contact: its Painlevé ratio is that ratio)
    return out
