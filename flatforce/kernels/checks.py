r"""The per-sample output checks of a run (:class:`~flatforce.sim.stops.StopPolicy`), compiled."""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def output_checks(psi, prev, idx, half, e, bounds) -> int:
    """One sample's output checks: a watched row ``idx[k]`` of ψ that moved by more than
    ``half[k]`` from ``prev`` (its last sample's ψ; an angle through its cut) returns k + 1; an
    error row k with |e_k| past ``bounds[k]`` returns −(k + 1); else 0, ``prev`` set to ψ (when
    it has ψ's size).  NaN passes both (a non-finite state has its own stop)."""
    for k in range(idx.shape[0]):
        d = psi[idx[k]] - prev[idx[k]]
        if d > half[k] or d < -half[k]:
            return k + 1
    for k in range(bounds.shape[0]):
        if e[k] > bounds[k] or e[k] < -bounds[k]:
            return -(k + 1)
    if prev.shape[0] == psi.shape[0]:
        for i in range(psi.shape[0]):
            prev[i] = psi[i]
    return 0
