r"""An atlas: alternative output sets ψ_c (charts) of one phase, chosen by their margins.

The seed paper's remark after (2.12): ψ need make [Jφ; Jψ] nonsingular only locally, and one may
switch between local flat outputs with the operating point.  On the constraint surface S = {φ = 0},
with T(q) an orthonormal basis of ker Jφ (n × (n − r)),

    [Jφ; Jψ] is nonsingular  ⇔  Jψ T ((n − r) × (n − r)) is,

and the chart's *tangent margin* is m_c = σ_min(Jψ_c T) [the output's unit per rad of joint
motion along S].  It does not depend on how φ is scaled or how many rows it has, so charts of one
atlas compare by it (their outputs must share units: all lengths, or all angles).

Selection, on the control grid t_i of a plan: keep the active chart c until another chart c′ has
m_c′ ≥ (1 + hysteresis) m_c and the active one has been held for ``min_dwell`` [s], or at once
when m_c < ``floor`` (then the best chart is taken).  A sample where no chart reaches ``floor``
is not covered: an error naming its time and the margins.

The chart switches are fixed on the plan (:mod:`flatforce.planning.atlas`) and become phases of
the task with the same constraints and R̄ (:func:`flatforce.model.assembly.assemble_task`); the
reference of every chart is carried over from the plan in the reference chart, so a switch at zero
error is exact: the flat parametrization (q, λ, τ̄)(t) does not depend on the chart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import PhaseError


@dataclass(frozen=True)
class Select:
    """How an atlas picks its chart along the plan.

    Args:
        margin: ``"tangent"``: σ_min(Jψ T), T an orthonormal basis of ker Jφ.
        hysteresis: h ≥ 0: another chart takes over when its margin is (1 + h) × the active one's.
        min_dwell: the least time [s] a chart is held (unless it falls below ``floor``).
        floor: a chart below this margin is left at once; no chart above it: the sample is not
            covered.
        schedule: ``"plan"``: the switch times are fixed on the plan (the only one built).
    """

    margin: str = "tangent"
    hysteresis: float = 0.25
    min_dwell: float = 0.0
    floor: float = 0.05
    schedule: str = "plan"

    def __post_init__(self):
        if self.margin != "tangent":
            raise PhaseError(f"atlas select.margin: only 'tangent' (sigma_min(J_psi T)) is built, got {self.margin!r}")
        if self.schedule != "plan":
            raise PhaseError(f"atlas select.schedule: only 'plan' (switch times fixed on the plan) is built, got "
                             f"{self.schedule!r}")  # fmt: skip
        for name in ("hysteresis", "min_dwell", "floor"):
            x = getattr(self, name)
            if not (np.isfinite(x) and x >= 0):
                raise PhaseError(f"atlas select.{name} must be finite and >= 0, got {x!r}")


@dataclass(frozen=True)
class Atlas:
    """A phase's output charts: each a list of n − r deck rows (or functions), and the chart the
    reference is given in (``reference``: deck rows; default the first chart).

    ``segments`` is the schedule once it is fixed: ``((chart index, t_end), …)`` in time order, the
    last ``t_end`` the phase's own end (None: not scheduled yet; the phase then runs in its
    reference chart, which is how it is planned)."""

    charts: tuple[tuple[str, ...], ...]
    reference: tuple[str, ...] | None = None
    select: Select = field(default_factory=Select)
    segments: tuple[tuple[int, float], ...] | None = None

    def __post_init__(self):
        charts = tuple(tuple(c) for c in self.charts)
        object.__setattr__(self, "charts", charts)
        if len(charts) < 1 or any(not c for c in charts):
            raise PhaseError(f"atlas: give at least one chart, each a non-empty list of output rows, got {list(charts)}")
        if len(set(charts)) != len(charts):
            raise PhaseError(f"atlas: charts are named twice: {list(charts)}")
        if self.reference is not None:
            object.__setattr__(self, "reference", tuple(self.reference))

    @property
    def reference_rows(self) -> tuple[str, ...]:
        return self.reference if self.reference is not None else self.charts[0]

    def label(self, c: int) -> str:
        """A chart's name: its rows joined by ','."""
        return ",".join(self.charts[c])

    def scheduled(self, segments: Sequence[tuple[int, float]]) -> Atlas:
        return Atlas(self.charts, self.reference, self.select, tuple((int(c), float(t)) for c, t in segments))


def tangent_basis(J_phi: np.ndarray, n: int) -> np.ndarray:
    """An orthonormal basis T (n × (n − r)) of ker Jφ (the SVD's last right singular vectors)."""
    if J_phi.shape[0] == 0:
        return np.eye(n)
    _, s, vt = np.linalg.svd(J_phi)
    rank = int(np.sum(s > 1e-12 * max(1.0, s[0])))
    return vt[rank:].T


def tangent_margin(J_phi: np.ndarray, J_psi: np.ndarray) -> float:
    """m = σ_min(Jψ T): the chart's margin on the constraint surface (0: singular there)."""
    T = tangent_basis(J_phi, J_psi.shape[1])
    if T.shape[1] != J_psi.shape[0]:
        return 0.0
    return float(np.linalg.svd(J_psi @ T, compute_uv=False)[-1])


def select_charts(t: np.ndarray, margins: np.ndarray, select: Select, start: int | None = None,
                  labels: Sequence[str] | None = None, what: str = "atlas: no chart") -> list[tuple[int, float]]:  # fmt: skip
    """The schedule ``[(chart, t_end), …]`` on the grid t (T,) from the margins (T, C): the best
    chart at t[0] (or ``start``), then switches by hysteresis, dwell and floor (module docstring);
    each switch is at a grid time, the last segment ends at t[-1].

    Raises:
        PhaseError: a sample where no chart reaches the floor (its time and every margin)."""
    t, m = np.asarray(t, float), np.asarray(margins, float)
    labels = list(labels) if labels is not None else [str(c) for c in range(m.shape[1])]
    best = m.max(axis=1)
    bad = np.flatnonzero(best < select.floor)
    if bad.size:
        i = int(bad[0])
        ms = ", ".join(f"[{lab}] {x:.3g}" for lab, x in zip(labels, m[i]))
        raise PhaseError(f"{what} covers t = {t[i]:.6g} s (margins {ms}; floor {select.floor:g}): add one that is "
                         f"regular there")  # fmt: skip
    active = int(np.argmax(m[0])) if start is None else int(start)
    since, out = t[0], []
    h = 1.0 + select.hysteresis
    for i in range(1, t.size - 1):  # no switch at the phase's own ends
        ma = m[i, active]
        c = int(np.argmax(m[i]))
        if c == active:
            continue
        forced = ma < select.floor
        if forced or (m[i, c] >= h * ma and t[i] - since >= select.min_dwell - 1e-12):
            out.append((active, float(t[i])))
            active, since = c, t[i]
    out.append((active, float(t[-1])))
    return out
