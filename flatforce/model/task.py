r"""A task: a sequence of phases, each a constraint set over one deck of holonomic functions.

Every holonomic function is declared once (the *deck*); a phase says which of its rows are
constraints φ and which are outputs ψ.  A function keeps its identity across phases and only
changes its role, so at a switch the chart [Jφ; Jψ] is the same matrix with its rows
reordered, and [Jφᵀ R̄  P] is unchanged when R̄ is kept (:meth:`Task.choose_splits`).

Phase k runs on [t_k, t_{k+1}) of the task clock [s]; its own
:class:`~flatforce.ConstrainedSystem` is built once, here.  At the switch k → k+1 the rows

* D = C_k \ C_{k+1} are *released* (each must be an output of phase k+1), and
* A = C_{k+1} \ C_k are *added* (a touchdown: each should have been an output of phase k).

What makes a switch exact (τ̄ continuous) is checked along a plan by
:mod:`flatforce.planning.switching`; this module checks only what is structural: names,
r_k ≥ n − l in every phase, the output count, released rows becoming outputs.
"""

from __future__ import annotations

import bisect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import FlatforceError, PhaseError
from .actuation import Actuation
from .functions import HolonomicFunction
from .structure import SINGULAR_TOL, ForceSplit, choose_split
from .system import ConstrainedSystem


@dataclass
class Phase:
    """One phase of a :class:`Task`.

    Args:
        name: the phase's name (unique in the task).
        until: when it ends: ``{"time": T}`` (task time [s]) or ``{"duration": d}`` [s]; None
            for the last phase (it ends with the run).
        constraints, outputs: items of the deck: a function's name (all of its rows) or one
            row's name (``HR_FOOT.z``); ``outputs`` may be an :class:`~flatforce.model.atlas.Atlas`
            (alternative output sets, expanded by :func:`~flatforce.assemble_task`).
        controlled_forces: ``"auto"`` (R̄ kept across the task's switches,
            :meth:`Task.choose_splits`) or the constraint rows whose forces λ̂ are tracked (a
            function's name: all of its rows).
        gains: this phase's :class:`~flatforce.Gains` (None: the task's).
        impact: ``"plastic"``: a touchdown into this phase may come with velocity; the plant
            applies the plastic impact map (:func:`~flatforce.model.dynamics.plastic_impact`)
            over every row active after it.  None: a touchdown with velocity stops the run.
        handover: this phase continues the previous one's constraints and outputs with another
            split (a re-split of R̄/R̂ at its start, e.g. before the next release): its
            automatic split does not keep the previous R̄, and the switch into it is checked as
            a handover (:mod:`flatforce.planning.switching`).  A
            :class:`~flatforce.model.assembly.Handover` (a re-split at a time inside this phase)
            is expanded into this phase and ``NAME@handover`` by :func:`~flatforce.assemble_task`.
        targets: ``{function: values}``: new targets from this phase on (a foot that lands
            somewhere new: its constraint's target there); while a function is an output its rows
            are measured against the target it had when it was released.
    """

    name: str
    until: Mapping[str, float] | None = None
    constraints: Sequence[str] = ()
    outputs: Sequence[str] = ()
    controlled_forces: str | Sequence[str] = "auto"
    gains: object = None
    impact: str | None = None
    handover: object = False
    targets: Mapping[str, Sequence[float]] | None = None


@dataclass
class PhaseInfo:
    """A phase as built: its time interval [s], rows and system."""

    name: str
    t_start: float
    t_end: float
    system: ConstrainedSystem
    gains: object = None

    @property
    def constraint_rows(self) -> list[str]:
        return self.system.constraint_rows

    @property
    def output_rows(self) -> list[str]:
        return self.system.output_rows


@dataclass
class SwitchInfo:
    """The switch from phase ``before`` to phase ``after`` at ``t`` [s]: the released rows D
    and the added rows A (row names)."""

    index: int  # the switch between phases index and index + 1
    t: float
    before: str
    after: str
    released: list[str] = field(default_factory=list)
    added: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Event:
    """A phase that ends at a touchdown: when the normal row ``row`` of ``function`` reaches its
    surface (its height ``sign`` × value falls from > 0 to ≤ 0) after ``after`` [s], at the latest
    at ``timeout`` [s]; ``at`` is the nominal time (the plan's), None until it is known."""

    function: str
    row: str
    sign: float
    after: float
    timeout: float
    at: float | None = None


def _times(phases: Sequence[Phase], nominal: Mapping[int, float] | None = None) -> list[tuple[float, float]]:
    """[t_start, t_end) of each phase from the ``until`` of its predecessors; an event phase
    ends at its nominal time (``nominal``, else its ``at``, else its timeout)."""
    out, t = [], 0.0
    nominal = nominal or {}
    for k, ph in enumerate(phases):
        last = k == len(phases) - 1
        u = ph.until
        if u is None:
            if not last:
                raise PhaseError(f"phase {ph.name!r}: only the last phase may leave out 'until' ({{time: T}} or {{duration: d}})")
            out.append((t, np.inf))
            break
        if isinstance(u, Mapping) and "contact" in u:
            after, timeout = float(u.get("after", t)), float(u.get("timeout", np.nan))
            if not (t <= after < timeout) or not np.isfinite(timeout):
                raise PhaseError(f"phase {ph.name!r}: until {{contact}} needs {t:g} <= after < timeout [s], got "
                                 f"after {after:g}, timeout {timeout:g}")  # fmt: skip
            end = float(nominal.get(k, u.get("at") or timeout))
            out.append((t, end))
            t = end
            continue
        if not isinstance(u, Mapping) or len(u) != 1 or next(iter(u)) not in ("time", "duration"):
            raise PhaseError(f"phase {ph.name!r}: until must be {{time: T}}, {{duration: d}} or {{contact: F, after: T0, "
                             f"timeout: T1}}, got {u!r}")  # fmt: skip
        key, val = next(iter(u.items()))
        val = float(val)
        end = val if key == "time" else t + val
        if not np.isfinite(end) or end <= t:
            raise PhaseError(f"phase {ph.name!r}: until {key} = {val:g} s gives the interval [{t:g}, {end:g}) s: a phase must last > 0 s")
        out.append((t, end))
        t = end
    return out


class Task:
    r"""A robot, one deck of holonomic functions and a sequence of phases over it.

    Args:
        robot: a :class:`flatforce.Robot`.
        functions: the deck: every holonomic function once (unique names).
        phases: the :class:`Phase` list, in time order (at least one).
        actuated: the active joints or an :class:`~flatforce.Actuation` (as for a system).

    One :class:`~flatforce.ConstrainedSystem` per phase is built here (``phases[k].system``);
    a switch swaps systems, it never changes one.

    Raises:
        PhaseError: an unknown function or row, a row named twice in a phase, a phase that
            cannot be flat (r < n − l, wrong output count), a released row that is no
            output afterwards, a phase with no positive duration.
    """

    def __init__(self, robot, functions: Sequence[HolonomicFunction], phases: Sequence[Phase],
                 actuated: Sequence[str] | Actuation | None = None):  # fmt: skip
        self.robot = robot
        funcs = [functions] if isinstance(functions, HolonomicFunction) else list(functions)
        names = [f.name for f in funcs]
        dup = sorted({x for x in names if names.count(x) > 1})
        if dup:
            raise PhaseError(f"functions: names must be unique; repeated: {dup}")
        self.functions = {f.name: f.bind(robot) for f in funcs}
        self._row_of = {row: (f.name, i) for f in self.functions.values() for i, row in enumerate(f.rows)}
        if not phases:
            raise PhaseError("a task needs at least one phase")
        pnames = [p.name for p in phases]
        dup = sorted({x for x in pnames if pnames.count(x) > 1})
        if dup:
            raise PhaseError(f"phases: names must be unique; repeated: {dup}")
        self.actuation = actuated if isinstance(actuated, Actuation) else Actuation.from_joints(robot, actuated)
        self.specs = list(phases)
        self.origin: list[str] = [p.name for p in phases]  # the phase as given each one came from (assemble_task)
        self.charts: list[str | None] = [None] * len(phases)  # each phase's atlas chart, if any
        self.margin_handovers: list[int] = []  # the phases a handover by margin starts (assemble_task)
        self.phases: list[PhaseInfo] = []
        self._current = dict(self.functions)  # each function with the target it has now
        self._deck_at: list[dict] = []  # … and in each phase
        for ph in phases:
            if not isinstance(ph.handover, bool) or not isinstance(ph.outputs, (list, tuple)):
                raise PhaseError(f"phase {ph.name!r}: a handover at a time or an atlas of outputs is expanded by "
                                 f"flatforce.assemble_task, not by Task")  # fmt: skip
            if ph.impact not in (None, "plastic"):
                raise PhaseError(f"phase {ph.name!r}: impact must be 'plastic' or none, got {ph.impact!r}")
        for ph, (t0, t1) in zip(phases, _times(phases)):
            for fname, values in (ph.targets or {}).items():
                if fname not in self.functions:
                    raise PhaseError(f"phase {ph.name!r}: targets: unknown function {fname!r}; functions {list(self.functions)}")
                try:
                    self._current[fname] = self.functions[fname].retarget(values)
                except FlatforceError as exc:
                    raise PhaseError(f"phase {ph.name!r}: targets: {exc}") from None
            cons, outs = self._items(ph, "constraints"), self._items(ph, "outputs")
            taken = [r for f in cons + outs for r in f.rows]
            twice = sorted({r for r in taken if taken.count(r) > 1})
            if twice:
                raise PhaseError(f"phase {ph.name!r}: rows {twice} are named twice (a row is a constraint or an output, once)")
            n, r, l = robot.nv, len([x for f in cons for x in f.rows]), self.actuation.l
            if r < n - l:
                raise PhaseError(f"phase {ph.name!r}: l = {l} < n - r = {n} - {r} = {n - r}: no flat output "
                                 f"(constraints {[x for f in cons for x in f.rows] or 'none'})")  # fmt: skip
            cf = ph.controlled_forces
            if not isinstance(cf, str):  # a function's name stands for its rows in this phase's constraints
                crow = [x for f in cons for x in f.rows]
                rows_of = {item: [r for r in crow if self._row_of.get(r, ("",))[0] == item] for item in cf if item in self.functions}
                gone = [item for item, rows in rows_of.items() if not rows]  # a function that is no constraint here
                if gone:
                    raise PhaseError(f"phase {ph.name!r}: controlled_forces: {gone[0]!r} is not a constraint of this phase "
                                     f"(its constraint rows: {crow or 'none'})")  # fmt: skip
                cf = [x for item in cf for x in rows_of.get(item, [item])]
            try:
                system = ConstrainedSystem(robot, cons, outs, self.actuation, cf)
            except FlatforceError as exc:
                raise PhaseError(f"phase {ph.name!r}: {exc}") from None
            self.phases.append(PhaseInfo(ph.name, t0, t1, system, ph.gains))
            self._deck_at.append(dict(self._current))
        self.switches = [self._switch(k) for k in range(len(self.phases) - 1)]
        self._starts = tuple(p.t_start for p in self.phases[1:])
        self.events = {k: self._event(k) for k, ph in enumerate(phases) if isinstance(ph.until, Mapping) and "contact" in ph.until}

    def _items(self, ph: Phase, section: str, current: Mapping | None = None) -> list[HolonomicFunction]:
        """The phase's functions for ``constraints`` or ``outputs``: whole functions, or the
        named rows of one (rows of one function named apart are merged, in row order), with the
        targets of ``current`` (default: those the deck has now, while the phases are built)."""
        current = self._current if current is None else current
        picked: dict[str, list[int]] = {}
        for item in getattr(ph, section) or ():
            if item in self.functions:
                idx = list(range(self.functions[item].dim))
            elif item in self._row_of:
                fname, i = self._row_of[item]
                idx = [i]
                item = fname
            else:
                raise PhaseError(f"phase {ph.name!r}: {section}: unknown function or row {item!r}; functions "
                                 f"{list(self.functions)}, rows {list(self._row_of)}")  # fmt: skip
            have = picked.setdefault(item, [])
            again = [self.functions[item].rows[i] for i in idx if i in have]
            if again:
                raise PhaseError(f"phase {ph.name!r}: {section}: rows {again} are named twice")
            have += idx
        out = []
        for fname, idx in picked.items():
            try:
                out.append(current[fname].select(sorted(idx)))
            except FlatforceError as exc:
                raise PhaseError(f"phase {ph.name!r}: {section}: {exc}") from None
        return out

    def functions_at(self, k: int, rows: Sequence[str]) -> list[HolonomicFunction]:
        """The deck's functions restricted to ``rows`` (functions or rows), as they are in phase
        k (with the targets they have there): an atlas chart's outputs."""
        return self._items(Phase(self.phases[k].name, outputs=list(rows)), "outputs", self._deck_at[k])

    def _event(self, k: int) -> Event:
        """The touchdown event ending phase k: a contact function of the deck whose normal row is
        an output of phase k and a constraint of phase k + 1."""
        ph, u = self.phases[k], self.specs[k].until
        name = u["contact"]
        f = self.functions.get(name)
        c = None if f is None else f.contact
        if f is None or c is None or c.normal is None or not hasattr(f, "axes"):
            raise PhaseError(f"phase {ph.name!r}: until contact: {name!r} must be a point or sliding contact of the deck "
                             f"(a frame_position with contact: {{normal: ...}})")  # fmt: skip
        n = np.asarray(c.normal, float)
        dots = f.axes @ n
        i = int(np.argmax(np.abs(dots)))
        if abs(abs(dots[i]) - 1.0) > 1e-9:
            raise PhaseError(f"phase {ph.name!r}: until contact: {name!r} has no row along its normal {list(c.normal)}")
        row = f.rows[i]
        if k + 1 >= len(self.phases) or row not in ph.output_rows or row not in self.phases[k + 1].constraint_rows:
            raise PhaseError(f"phase {ph.name!r}: until contact: {row} must be an output of {ph.name!r} and a constraint "
                             f"of the next phase")  # fmt: skip
        return Event(name, row, float(np.sign(dots[i])), float(u.get("after", ph.t_start)), float(u["timeout"]),
                     None if u.get("at") is None else float(u["at"]))  # fmt: skip

    def set_event_times(self, nominal: Mapping[int, float]) -> None:
        """The nominal times of the touchdown events (phase index → t [s], the plan's), and the
        phases' intervals and switch times that follow from them."""
        for k, t in nominal.items():
            ev = self.events[k]
            if not ev.after <= t <= ev.timeout:
                raise PhaseError(f"phase {self.phases[k].name!r}: nominal touchdown at {t:g} s outside [after, timeout] = "
                                 f"[{ev.after:g}, {ev.timeout:g}] s")  # fmt: skip
            self.events[k] = Event(ev.function, ev.row, ev.sign, ev.after, ev.timeout, float(t))
        times = _times(self.specs, {k: e.at for k, e in self.events.items() if e.at is not None})
        for ph, (t0, t1) in zip(self.phases, times):
            ph.t_start, ph.t_end = t0, t1
        for sw in self.switches:
            sw.t = self.phases[sw.index].t_end
        self._starts = tuple(p.t_start for p in self.phases[1:])

    def _switch(self, k: int) -> SwitchInfo:
        a, b = self.phases[k], self.phases[k + 1]
        if self.specs[k + 1].handover and (sorted(a.constraint_rows) != sorted(b.constraint_rows)
                                           or sorted(a.output_rows) != sorted(b.output_rows)):  # fmt: skip
            raise PhaseError(f"phase {b.name!r}: a handover keeps the constraints and outputs of {a.name!r} and changes "
                             f"only the split")  # fmt: skip
        D = [x for x in a.constraint_rows if x not in b.constraint_rows]
        A = [x for x in b.constraint_rows if x not in a.constraint_rows]
        lost = [x for x in D if x not in b.output_rows]
        if lost:
            raise PhaseError(f"switch {a.name!r} -> {b.name!r} at t = {a.t_end:g} s: released rows {lost} are not outputs "
                             f"of {b.name!r} (a released constraint keeps its identity as an output; outputs of "
                             f"{b.name!r}: {b.output_rows})")  # fmt: skip
        return SwitchInfo(k, a.t_end, a.name, b.name, D, A)

    def with_robot(self, robot, functions: Sequence[HolonomicFunction] | None = None) -> Task:
        """The same phases on another robot model, with the same deck or the given one (e.g. a
        plant with mass errors and offset surfaces: :func:`~flatforce.perturbed_plant`)."""
        act = self.actuation
        actuated = Actuation.from_matrix(robot, act.P, act.names)
        specs = self.specs
        if functions is not None and any(sp.targets for sp in specs):
            shift = {f.name: _target_shift(self.functions[f.name], f) for f in functions}  # an offset moves them too
            specs = [replace(sp, targets={k: np.asarray(v, float) + shift[k] for k, v in sp.targets.items()})
                     if sp.targets else sp for sp in specs]  # fmt: skip
        task = Task(robot, list(self.functions.values()) if functions is None else functions, specs, actuated)
        task.origin, task.charts = list(self.origin), list(self.charts)
        task.margin_handovers = list(self.margin_handovers)
        return task

    # ---------------------------------------------------------------- sizes and time
    @property
    def n(self) -> int:
        return self.robot.nv

    @property
    def l(self) -> int:
        return self.actuation.l

    @property
    def model(self):
        return self.robot.model

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.phases]

    def phase_index(self, t) -> int | np.ndarray:
        """The phase that task time t [s] (scalar or array) is in: phase k holds [t_k, t_{k+1})."""
        if isinstance(t, (float, int)):  # a control call: bisect on the precomputed starts
            return bisect.bisect_right(self._starts, t)
        k = np.searchsorted(np.array(self._starts), np.asarray(t, dtype=float), side="right")
        return int(k) if np.ndim(k) == 0 else k

    def deck(self, role: str) -> list[HolonomicFunction]:
        """Every deck function with the rows that are constraints (``role="constraints"``) or
        outputs (``"outputs"``) in some phase, restricted to them, in deck order (the plant's
        environment, the viewer's surfaces)."""
        rows = set(self.rows(role))
        out = []
        for f in self.functions.values():
            idx = [i for i, x in enumerate(f.rows) if x in rows]
            if idx:
                out.append(f.select(idx))
        return out

    def event_height(self, k: int):
        """``height(q)`` [m] of the touchdown event ending phase k: its contact's normal row,
        signed to be > 0 above the surface (this task's function: a plant's real surface)."""
        from .evaluator import Evaluator

        e = self.events[k]
        f = self.functions[e.function]
        ev = Evaluator(self.robot, [f.select([f.rows.index(e.row)])])
        zero = np.zeros(self.robot.nv)

        def height(q):
            ev.evaluate(q, zero)
            return e.sign * float(ev.value[0])

        return height

    def rows(self, role: str) -> list[str]:
        """Every row that is a constraint (``role="constraints"``) or an output
        (``"outputs"``) in some phase, in deck order."""
        used = {x for p in self.phases for x in (p.constraint_rows if role == "constraints" else p.output_rows)}
        return [x for x in self._row_of if x in used]

    def unreached(self, duration: float, t0: float = 0.0) -> list[str]:
        """The phases a run from t0 over ``duration`` [s] ends before (they start at or after
        its end)."""
        end = t0 + duration
        return [p.name for p in self.phases[1:] if p.t_start >= end - 1e-12]

    # ---------------------------------------------------------------- force splits
    def choose_splits(self, q_starts: Sequence[np.ndarray], tol: float = SINGULAR_TOL) -> list[ForceSplit]:
        r"""R̄/R̂ of every phase, keeping R̄ across switches where the phases allow it.

        A phase with ``controlled_forces`` named keeps the user's rows.  For an automatic
        phase, the previous phase's R̄ is kept when all of its rows are still constraints;
        otherwise R̄ is chosen by column-pivoted QR at ``q_starts[k]`` (the configuration at
        the phase's start) among the rows that stay constraints for as many of the
        following phases as still leave n − l of them of full rank, so the next release can keep
        it too.  With sliding contacts it is kept regular against their J_eff too, for sliding in
        eight directions around each one's tangent plane (a phase's slip directions are not
        known before its plan; reversals included).
        Whether each split is nonsingular along the phase is checked along a plan.
        """
        out: list[ForceSplit] = []
        n, l = self.n, self.l
        nb = n - l
        prev: list[str] | None = None
        for k, ph in enumerate(self.phases):
            sysm = ph.system
            rows = sysm.constraint_rows
            fixed = sysm.fixed_split()
            if fixed is not None:
                split = fixed
            elif prev is not None and all(x in rows for x in prev) and not self.specs[k].handover:
                rbar = tuple(rows.index(x) for x in prev)
                split = ForceSplit(tuple(sorted(rbar)), tuple(i for i in range(len(rows)) if i not in rbar), tuple(rows))
            else:
                keep = list(rows)
                J = sysm.kinematics(q_starts[k]).J_phi
                K = sysm.actuation.null.T @ J.T  # R̄ picks n − l independent columns of Nᵀ Jφᵀ
                for later in self.phases[k + 1 :]:
                    nxt = [x for x in keep if x in later.constraint_rows]
                    if len(nxt) < nb or (nb and np.linalg.matrix_rank(K[:, [rows.index(x) for x in nxt]], tol * 10) < nb):
                        break  # too few rows stay, or they cannot carry R̄ (solo12: any two feet)
                    keep = nxt
                alts = sysm.slip_alternatives(q_starts[k], J, _all_directions(sysm)) if nb else []
                try:
                    split = choose_split(J, sysm.actuation, rows, None, tol, allowed=[rows.index(x) for x in keep],
                                         alternatives=alts)  # fmt: skip
                except FlatforceError as exc:
                    raise PhaseError(f"phase {ph.name!r}: controlled_forces auto: {exc}") from None
            prev = split.bar_names
            out.append(split)
        return out

    def __repr__(self) -> str:
        parts = ", ".join(f"{p.name} [{p.t_start:g}, {p.t_end:g}) s: r={p.system.r}" for p in self.phases)
        return f"Task({self.robot.name}: n={self.n}, l={self.l}; {parts})"


def _target_shift(f, g) -> np.ndarray | float:
    """How far g's target is from f's (a plant's offset function against the model's)."""
    tf, tg = getattr(f, "target", None), getattr(g, "target", None)
    if tf is None or tg is None or np.shape(tf) != np.shape(tg) or np.ndim(tf) != 1:
        return 0.0
    return np.asarray(tg, float) - np.asarray(tf, float)


def switch_steps(task: Task, t0: float, dt: float, hold: int, steps: int) -> list[tuple[int, int]]:
    """(switch index, step index k) of each switch inside the run (t0, t0 + steps dt) on the
    grid t0 + k dt; a switch off the grid (or off the control grid, every ``hold`` steps) is
    refused with the nearest grid times, whether the run reaches it or not."""
    out = []
    period = dt * max(hold, 1)
    first_event = min(task.events, default=len(task.phases))
    for sw in task.switches:
        if sw.index >= first_event:  # at and after a touchdown event the switches follow the actual time
            break
        x = (sw.t - t0) / period
        j = int(round(x))
        if abs(j - x) * period > 1e-9 * max(1.0, abs(sw.t)):
            lo, hi = t0 + np.floor(x) * period, t0 + np.ceil(x) * period
            grid = "control grid (control_period)" if hold else "step grid (dt)"
            raise PhaseError(f"phase {sw.after!r}: its switch time {sw.t:.9g} s is not on the {grid} of {period:g} s; "
                             f"the nearest grid times are {lo:.9g} s and {hi:.9g} s")  # fmt: skip
        k = j * max(hold, 1)
        if 0 < k < steps:
            out.append((sw.index, k))
    return out


def _all_directions(system, count: int = 8) -> dict:
    """{sliding contact: ``count`` unit directions evenly around its tangent plane} of a system."""
    from .sliding import sliding_contacts

    ang = 2 * np.pi * np.arange(count) / count
    out = {}
    for c in sliding_contacts(system.constraints):
        T = c.tangent_basis()
        out[c.name] = np.cos(ang)[:, None] * T[:, 0] + np.sin(ang)[:, None] * T[:, 1]
    return out
