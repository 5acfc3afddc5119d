r"""The per-sample contact check of a run: point contacts' world forces F = G λ, then for each
contact k the unilateral margin n_k·f_k and the friction-cone margin μ_k n_k·f_k − ‖f_k − (n_k·f_k) n_k‖
(μ_k < 0: no friction condition)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def point_violation(G, N, mu, lam, out, tol):
    """The first violated point contact: returns k·2 + c (c = 0 unilateral, 1 friction) and its
    margin in out[0], or −1 when every contact holds (a margin ≥ −tol holds)."""
    K = N.shape[0]
    r = lam.shape[0]
    for k in range(K):
        f0 = f1 = f2 = 0.0
        for j in range(r):
            f0 += G[3 * k, j] * lam[j]
            f1 += G[3 * k + 1, j] * lam[j]
            f2 += G[3 * k + 2, j] * lam[j]
        fn = f0 * N[k, 0] + f1 * N[k, 1] + f2 * N[k, 2]
        if fn < -tol:
            out[0] = fn
            return 2 * k
        if mu[k] >= 0.0:
            t0, t1, t2 = f0 - fn * N[k, 0], f1 - fn * N[k, 1], f2 - fn * N[k, 2]
            m = mu[k] * fn - np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            if m < -tol:
                out[0] = m
                return 2 * k + 1
    return -1
