r"""A task assembled in one pass: the deck, the phases as given, and the reference's values at the switches.

:func:`assemble_task` turns the phases a user writes into the phases a :class:`~flatforce.Task`
runs, and builds the task once:

1. the deck of holonomic functions is bound to the robot once;
2. a phase with a :class:`Handover` becomes two: ``NAME`` until ``at`` and ``NAME@handover`` (the same
   rows with the new split);
3. a phase whose outputs are an :class:`~flatforce.model.atlas.Atlas` runs in its reference chart
   until the atlas is scheduled (that is how it is planned, :mod:`flatforce.planning.atlas`); once
   scheduled, it becomes one phase per chart segment, ``NAME@CHART`` (``NAME@CHART#2`` for a chart's
   second segment), with the same constraints, gains and split rule, so that R̄ is kept across the
   chart switches;
4. a touchdown event's nominal time (a phase ``until: {contact}`` without ``at``) is where the
   reference of its normal row, ``values(row, t)``, reaches the surface;
5. a target ``"at_switch"`` (a foot set down where it is) is resolved from ``values(row, t)``, the
   reference's value of an output row at the switch into the phase (at those nominal times): the
   function's target when it was released plus its output there, the normal row kept on its
   surface;
6. the :class:`~flatforce.Task` is built, one system per phase (twice with an ``at_switch``
   target: the targets depend on the switch times); ``task.origin[k]`` names the phase as given
   that phase k came from, ``task.charts[k]`` its chart (None outside an atlas) and
   ``task.margin_handovers`` the phases a handover by margin starts.

The application only reads YAML into these objects; the reference is the law's, so it is passed in
as a function of (row, t).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..errors import FlatforceError, PhaseError
from .actuation import Actuation
from .atlas import Atlas
from .functions import HolonomicFunction
from .task import Phase, Task


@dataclass(frozen=True)
class Handover:
    """A re-split of R̄/R̂ inside a phase.

    ``when="time"``: at task time ``at`` [s]; from then on the phase's rows track the forces
    ``controlled_forces`` (``"auto"``: chosen at the handover's start).

    ``when="margin"``: wherever the active R̄ nears its singular set: along the plan the split
    margin m = σ_min(Nᵀ Jφᵀ R̄) / σ_max(Nᵀ Jφᵀ) of every candidate R̄ (``candidates``: lists of
    n − l constraint rows; default every such set) is compared as an atlas's charts are
    (``hysteresis``, ``min_dwell`` [s], ``floor``: :func:`~flatforce.model.atlas.select_charts`);
    each newly tracked row takes its planned force at the handover (:mod:`flatforce.planning.atlas`).
    ``segments``, once scheduled: ``((tracked rows), t_end), …``."""

    at: float | None = None
    controlled_forces: str | Sequence[str] = "auto"
    when: str = "time"
    hysteresis: float = 0.25
    min_dwell: float = 0.0
    floor: float = 0.02
    candidates: tuple | None = None
    segments: tuple | None = None

    def __post_init__(self):
        if self.when not in ("time", "margin"):
            raise PhaseError(f"handover.when must be 'time' or 'margin', got {self.when!r}")
        if self.when == "time" and self.at is None:
            raise PhaseError("handover: when: time needs its time 'at' [s]")
        if self.when == "margin" and self.at is not None:
            raise PhaseError("handover: when: margin chooses its times; leave 'at' out")

    def scheduled(self, segments) -> Handover:
        return replace(self, segments=tuple((tuple(rows), float(t)) for rows, t in segments))


def assemble_task(robot, functions: Sequence[HolonomicFunction], phases: Sequence[Phase],
                  actuated: Sequence[str] | Actuation | None = None, *,
                  values: Callable[[str, float], float] | None = None) -> Task:  # fmt: skip
    """The complete :class:`~flatforce.Task` of ``phases`` over the deck ``functions`` (module
    docstring).  A phase's ``handover`` may be a :class:`Handover` and its ``outputs`` an
    :class:`~flatforce.model.atlas.Atlas`; ``values(row, t)`` gives the reference's output values
    that ``targets: {F: "at_switch"}`` needs.

    Raises:
        PhaseError: what :class:`~flatforce.Task` refuses, an atlas with a handover in one phase,
            an ``at_switch`` target without ``values`` or on a function that was no output.
    """
    funcs = [functions] if isinstance(functions, HolonomicFunction) else list(functions)
    bound = []
    for f in funcs:
        bound.append(f.bind(robot))
    built, origin, charts, margin_handovers = [], [], [], []
    for ph in phases:
        atlas = ph.outputs if isinstance(ph.outputs, Atlas) else None
        if atlas is not None and isinstance(ph.handover, Handover):
            raise PhaseError(f"phase {ph.name!r}: an atlas and a handover in one phase are not supported; split the phase")
        if isinstance(ph.handover, Handover) and ph.handover.when == "margin":
            segs = ph.handover.segments
            if segs is None:  # not scheduled yet: the phase as it starts (its path is all the schedule needs)
                built.append(replace(ph, handover=False))
                origin.append(ph.name)
                charts.append(None)
                continue
            for j, (hat, t_end) in enumerate(segs):
                last = j == len(segs) - 1
                name = ph.name if j == 0 else f"{ph.name}@handover" + (f"#{j}" if j > 1 else "")
                built.append(replace(ph, name=name, until=ph.until if last else {"time": float(t_end)},
                                     controlled_forces=list(hat), handover=j > 0,
                                     impact=ph.impact if j == 0 else None, targets=ph.targets if j == 0 else None))  # fmt: skip
                origin.append(ph.name)
                charts.append(None)
                if j > 0:
                    margin_handovers.append(len(built) - 1)
        elif isinstance(ph.handover, Handover):
            h = ph.handover
            built += [replace(ph, until={"time": float(h.at)}, handover=False),
                      Phase(f"{ph.name}@handover", ph.until, ph.constraints, ph.outputs, h.controlled_forces, ph.gains,
                            None, handover=True)]  # fmt: skip
            origin += [ph.name, ph.name]
            charts += [None, None]
        elif atlas is not None and atlas.segments is None:
            built.append(replace(ph, outputs=list(atlas.reference_rows)))
            origin.append(ph.name)
            charts.append(None)
        elif atlas is not None:
            seen: dict[int, int] = {}
            for j, (c, t_end) in enumerate(atlas.segments):
                seen[c] = seen.get(c, 0) + 1
                name = f"{ph.name}@{atlas.label(c)}" + (f"#{seen[c]}" if seen[c] > 1 else "")
                last = j == len(atlas.segments) - 1
                first = j == 0
                built.append(replace(ph, name=name, until=ph.until if last else {"time": float(t_end)},
                                     outputs=list(atlas.charts[c]), impact=ph.impact if first else None,
                                     targets=ph.targets if first else None))  # fmt: skip
                origin.append(ph.name)
                charts.append(atlas.label(c))
        else:
            built.append(ph)
            origin.append(ph.name)
            charts.append(None)
    at_switch = any(v == "at_switch" for ph in built for v in (ph.targets or {}).values())
    plain = [replace(ph, targets={k: v for k, v in ph.targets.items() if v != "at_switch"} or None) if ph.targets else ph
             for ph in built]  # fmt: skip
    task = Task(robot, bound, plain, actuated)
    if values is not None and task.events:
        nominal_touchdowns(task, values)
    if at_switch:  # the targets where the functions are at the (nominal) switches, then the task with them
        nominal = {k: e.at for k, e in task.events.items()}
        built = _at_switch({f.name: f for f in bound}, built, values, [p.t_start for p in task.phases])
        task = Task(robot, bound, built, actuated)
        if nominal:
            task.set_event_times(nominal)
    task.origin, task.charts = origin, charts
    task.margin_handovers = margin_handovers  # phases a handover by margin starts: their new rows take the plan's force
    return task


def nominal_touchdowns(task: Task, values: Callable[[str, float], float]) -> None:
    """The nominal time of each touchdown event of ``task`` that has none: the first time in
    [after, timeout] where ``values(row, t)`` of its normal row reaches the surface (the height
    sign × ψ_ref from > 0 to ≤ 0; sampled at 0.1 ms, refined by Brent's method).  ``values``
    takes a time [s] or an array of times (the samples, in one call) and returns a value of the
    same shape (the reference's signals do: :class:`~flatforce.law.signals.base.Signal`)."""
    todo = {k: e for k, e in task.events.items() if e.at is None}
    if not todo:
        return
    from scipy.optimize import brentq

    found = {}
    for k, e in todo.items():
        def h(t, e=e):
            return e.sign * float(values(e.row, float(t)))

        ts = np.arange(e.after, e.timeout + 1e-12, 1e-4)
        try:
            hs = e.sign * np.broadcast_to(np.asarray(values(e.row, ts), dtype=float), ts.shape)
        except KeyError:
            raise PhaseError(f"phase {task.phases[k].name!r}: no reference for {e.row!r}, whose touchdown ends it") from None
        below = np.flatnonzero(hs <= 0.0)
        if not below.size:
            raise PhaseError(f"phase {task.phases[k].name!r}: the reference of {e.row} never reaches the surface between "
                             f"after = {e.after:g} s and timeout = {e.timeout:g} s (keep it going past the nominal "
                             f"touchdown, so that a late contact still has a reference)")  # fmt: skip
        i = int(below[0])
        found[k] = float(ts[0]) if i == 0 else brentq(h, ts[i - 1], ts[i], xtol=1e-14)
    task.set_event_times(found)


def _at_switch(deck: dict, phases: list[Phase], values, starts: list[float]) -> list[Phase]:
    """The phases with each ``at_switch`` target resolved: at the switch into phase k (its start,
    ``starts[k]`` [s]), F's rows read target + ψ_ref (an output measured from the target it was
    released with); the tangential rows take that, the normal row (along F's contact normal) keeps
    its target."""
    if values is None:
        raise PhaseError("targets: at_switch needs the reference (where the function is at the switch)")
    out, current = [], {name: np.asarray(getattr(f, "target", np.zeros(0)), float) for name, f in deck.items()}
    for k, ph in enumerate(phases):
        targets = dict(ph.targets or {})
        for name, val in list(targets.items()):
            if name not in deck:
                raise PhaseError(f"phase {ph.name!r}: targets: unknown function {name!r}; functions {list(deck)}")
            if val != "at_switch":
                current[name] = np.asarray(val, float)
                continue
            f = deck[name]
            if k == 0 or not hasattr(f, "axes"):
                raise PhaseError(f"phase {ph.name!r}: targets: {name}: at_switch needs a frame_position-like function "
                                 f"that was an output before this phase")  # fmt: skip
            new = current[name].copy()
            n = None if f.contact is None or f.contact.normal is None else np.asarray(f.contact.normal, float)
            for i, row in enumerate(f.rows):
                if n is not None and abs(abs(float(f.axes[i] @ n)) - 1.0) < 1e-9:
                    continue  # the normal row stays on its surface
                try:
                    new[i] = current[name][i] + float(values(row, starts[k]))
                except KeyError:
                    raise PhaseError(f"phase {ph.name!r}: targets: {name}: no reference for {row} to take at_switch "
                                     f"from") from None  # fmt: skip
                except FlatforceError as exc:
                    raise PhaseError(f"phase {ph.name!r}: targets: {name}: {exc}") from None
            targets[name] = new.tolist()
            current[name] = new
        out.append(replace(ph, targets=targets or None))
    return out
