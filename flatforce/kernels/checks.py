r"""The per-sample output checks of a run (:class:`~flatforce.sim.stops.StopPolicy`), compiled."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def output_checks(psi, prev, prev_t, idx, half, t, e, bounds) -> int:
    """One sample's output checks at time t: a watched row ``idx[k]`` of ψ that moved by more
    than ``half[k]`` from ``prev``, the ψ of the last sample checked (at ``prev_t[0]``; NaN: none
    yet), returns k + 1 (an angle through its cut); an error row k with |e_k| past ``bounds[k]``
    returns −(k + 1); else 0.  ``prev``, ``prev_t`` are set to this sample's ψ and t where rows
    are watched.  NaN passes both (a non-finite state has its own stop)."""
    if idx.shape[0] and not np.isnan(prev_t[0]):
        for k in range(idx.shape[0]):
            d = psi[idx[k]] - prev[idx[k]]
            if d > half[k] or d < -half[k]:
                return k + 1
    if idx.shape[0]:
        for i in range(psi.shape[0]):
            prev[i] = psi[i]
        prev_t[0] = t
    for k in range(bounds.shape[0]):
        if e[k] > bounds[k] or e[k] < -bounds[k]:
            return -(k + 1)
    return 0
