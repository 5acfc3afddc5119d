r"""The joints' own dynamics in the law's second solve (:mod:`flatforce.model.joint_dynamics`).

:func:`add_joint_dynamics` adds, in place, to b = RNEA(q, q̇, q̈*) = M q̈* + H

    b_j += D_j (q̇_j + h q̈*_j) + F_j ŝ_j,   ŝ_j = sign(q̇_j) if |q̇_j| > rest_speed else sign(q̈*_j),

with D the damping [N·m·s/rad], F the Coulomb friction [N·m], h the timestep of a plant that
integrates damping implicitly (0 for an explicit plant) [s].  Then [Jφᵀ R̄  P] (λ̄, τ̄) = b −
Jφᵀ R̂ λ̂_ref gives the torques that overcome them.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, error_model="numpy")
def add_joint_dynamics(b, v, qdd, D, F, h, rest_speed):
    """b += D (q̇ + h q̈*) + F ŝ (see the module), over the velocity coordinates."""
    for j in range(b.size):
        vj = v[j]
        if vj > rest_speed:
            s = 1.0
        elif vj < -rest_speed:
            s = -1.0
        elif qdd[j] > 0.0:
            s = 1.0
        elif qdd[j] < 0.0:
            s = -1.0
        else:
            s = 0.0
        b[j] += D[j] * (vj + h * qdd[j]) + F[j] * s
