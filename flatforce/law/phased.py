r"""The flat law of a :class:`~flatforce.Task`: one :class:`~flatforce.FlatController` per phase.

Phase k's law is (2.12) on phase k's system, with the reference rows the phase uses: the
signal of a row serves while the row is an output (ψ_ref) and while it is a tracked force
(λ̂_ref), on one task clock.  All controllers are built, and their tables compiled, when the
task's controller is built; a switch only changes which one is called.  The law has no state
(no force-feedback loop in a task yet), so the error simply restarts from the state at the
switch: e(t_s⁺) = ψ_{k+1}(q) − ψ_ref(t_s), ė likewise.

With a kept R̄ and the compatibility conditions of :mod:`flatforce.planning.switching`, both
matrices of the law are the same just before and just after a switch, and τ̄ is continuous.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import PhaseError
from ..margins import MIN_MARGIN
from ..model.structure import ForceSplit
from ..model.task import Task
from .controller import FlatController
from .gains import Gains
from .protocol import ControlOutput
from .reference import Reference


def phase_reference(task: Task, reference: Reference, k: int, split: ForceSplit, forces=None) -> Reference:
    """The part of the task's ``reference`` phase k uses: its output rows and tracked rows;
    ``forces`` {row: signal} overrides the task's force signals in this phase (a handover by
    margin's newly tracked rows)."""
    ph = task.phases[k]
    if forces:
        reference = Reference(reference.outputs, {**reference.forces, **forces})
    missing = [r for r in ph.output_rows if r not in reference.outputs]
    missing_f = [r for r in split.hat_names if r not in reference.forces]
    if missing or missing_f:
        what = ([f"output rows {missing} (reference.outputs)"] if missing else []) + (
            [f"tracked force rows {missing_f} (reference.forces)"] if missing_f else [])  # fmt: skip
        raise PhaseError(f"phase {ph.name!r}: no signal for " + " and ".join(what))
    return Reference({r: reference.outputs[r] for r in ph.output_rows},
                     {r: reference.forces[r] for r in split.hat_names})  # fmt: skip


def check_reference_rows(task: Task, reference: Reference, splits: Sequence[ForceSplit]) -> None:
    """Every signal of the task's reference must serve some phase."""
    outs = set(task.rows("outputs"))
    tracked = {x for s in splits for x in s.hat_names}
    extra = [r for r in reference.outputs if r not in outs]
    extra_f = [r for r in reference.forces if r not in tracked]
    if extra or extra_f:
        parts = ([f"outputs {extra} are outputs in no phase (output rows: {sorted(outs)})"] if extra else []) + (
            [f"forces {extra_f} are tracked in no phase (tracked rows: {sorted(tracked)})"] if extra_f else [])  # fmt: skip
        raise PhaseError("reference: " + "; ".join(parts))


def nominal_touchdowns(task: Task, reference: Reference) -> None:
    """The nominal time of each touchdown event of ``task`` that has none, from the reference of
    its normal row (:func:`flatforce.model.assembly.nominal_touchdowns`; a task assembled from a
    config has them already)."""
    from ..model.assembly import nominal_touchdowns as from_values

    from_values(task, lambda row, t: reference.outputs[row].derivatives(t)[0])  # (a time or an array of times)


def default_splits(task: Task, q_starts: Sequence[np.ndarray] | None = None) -> list[ForceSplit]:
    """Each phase's R̄/R̂: :meth:`Task.choose_splits` at ``q_starts``, or without them the splits
    the phases fix by themselves (l = n, n − l = r, named rows)."""
    if q_starts is not None:
        return task.choose_splits(q_starts)
    fixed = [p.system.fixed_split() for p in task.phases]
    if any(f is None for f in fixed):
        raise PhaseError("the automatic force split depends on q: give q_starts (each phase's start) or splits")
    return fixed


class PhasedController:
    r"""The flat law of a task: phase k's :class:`~flatforce.FlatController` on [t_k, t_{k+1}).

    Args:
        task: the :class:`~flatforce.Task`.
        reference: one :class:`~flatforce.Reference` on the task clock, keyed by row; a row's
            signal is used while the row is an output, or a tracked force.
        gains: the :class:`~flatforce.Gains` of every phase that has none of its own.
        splits: R̄/R̂ per phase (default :meth:`Task.choose_splits` at ``q_starts``).
        q_starts: the configuration at each phase's start (for the automatic splits; not
            needed when every split is fixed: l = n, or n − l = r, or named rows).
        min_margin, backend: as for :class:`~flatforce.FlatController`.
        phase_forces: {phase index: {row: signal}}: force signals of one phase that override
            the task's (the planned force a handover by margin's newly tracked rows hold).

    Implements the :class:`~flatforce.law.protocol.Controller` protocol: ``system`` is the
    task, ``split`` the first phase's, ``ctrl(t, q, v)`` the law of the phase t is in.
    """

    def __init__(self, task: Task, reference: Reference, gains: Gains, splits: Sequence[ForceSplit] | None = None,
                 q_starts: Sequence[np.ndarray] | None = None, min_margin: float = MIN_MARGIN,
                 backend: str = "compiled", rest_speed: float = 0.0, damping_timestep: float = 0.0,
                 phase_forces=None):  # fmt: skip
        self.task = self.system = task
        nominal_touchdowns(task, reference)
        splits = default_splits(task, q_starts) if splits is None else splits
        if len(splits) != len(task.phases):
            raise PhaseError(f"{len(splits)} splits for {len(task.phases)} phases")
        self.splits = list(splits)
        check_reference_rows(task, reference, self.splits)
        self.reference = reference
        self.gains = gains
        self.phase_forces = dict(phase_forces or {})
        #: each phase's own reference (its rows; with its overrides)
        self.phase_refs = [phase_reference(task, reference, k, self.splits[k], self.phase_forces.get(k))
                           for k in range(len(task.phases))]  # fmt: skip
        self.controllers = [
            FlatController(ph.system, self.phase_refs[k], ph.gains or gains,
                           split=self.splits[k], min_margin=min_margin, backend=backend, rest_speed=rest_speed,
                           damping_timestep=damping_timestep)
            for k, ph in enumerate(task.phases)
        ]  # fmt: skip
        self.split = self.splits[0]
        self._span, self._law = (np.inf, -np.inf, None), self.controllers[0]  # the last call's phase [t_k, t_{k+1})
        self.force_feedback = None
        self.min_margin = float(min_margin)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> ControlOutput:
        """The law of the phase t [s] is in (phase k holds [t_k, t_{k+1})); the last phase's
        interval is kept, so that a call inside it looks nothing up (the task's phase starts are
        read again when they change: a touchdown's actual time)."""
        lo, hi, starts = self._span
        if lo <= t < hi and starts is self.task._starts:
            return self._law(t, q, v)
        k = self.task.phase_index(t)
        starts = self.task._starts
        self._span = (starts[k - 1] if k else -np.inf, starts[k] if k < len(starts) else np.inf, starts)
        self._law = self.controllers[k]
        return self._law(t, q, v)

    def __repr__(self) -> str:
        return f"PhasedController({self.task!r})"
