r"""Which joints to actuate: the non-orthogonality margin of every actuator choice along a path.

The planned path q(t) depends only on φ and ψ_ref, not on the actuation P, so one plan serves
every choice.  For a set S of L joints, P_S is their identity columns; R̄ (the n − L rows whose
forces follow) is chosen at the path's first sample as for the system itself (column-pivoted
QR); then along the path

    margin(t) = rcond₁ [Jφ(t)ᵀ R̄  P_S]   (the controller's own measure, :mod:`flatforce.margins`)

and a sign change of det [Jφᵀ R̄  P_S] between two samples is a crossing of the singular set.
All subsets are evaluated up to ``max_subsets``; beyond, a greedy backward elimination from
all joints (drop the joint whose removal keeps the best margin, until L remain).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..model.actuation import Actuation
from ..errors import DimensionError, NonOrthogonalityError
from ..kernels.lu import batch_margins
from ..model.structure import choose_split


@dataclass
class ActuatorChoice:
    """One set of actuated joints along the path: the smallest margin (rcond₁) and its time,
    and every interval [t0, t1] between two samples where the determinant changed sign."""

    actuators: list
    min_margin: float
    t_min: float
    crossings: list

    def as_dict(self) -> dict:
        return {"actuators": list(self.actuators), "min_margin": self.min_margin, "t_min": self.t_min,
                "crossings": [list(c) for c in self.crossings]}  # fmt: skip


def _candidates(system) -> list[str]:
    """The joints that can carry an actuator: every 1-dof joint."""
    return [name for name, j in system.robot.joints.items() if j.nv == 1]


def _evaluate(system, t, J_phi, joints) -> ActuatorChoice:
    robot = system.robot
    act = Actuation.from_joints(robot, joints)
    try:
        split = choose_split(J_phi[0], act, system.constraint_rows)
    except NonOrthogonalityError:  # singular already at the start: margin 0 there
        return ActuatorChoice(list(joints), 0.0, float(t[0]), [])
    Rbar = split.Rbar
    A = np.concatenate([np.transpose(J_phi, (0, 2, 1)) @ Rbar, np.broadcast_to(act.P, (t.size,) + act.P.shape)], axis=2)
    rc, sign = np.zeros(t.size), np.zeros(t.size)
    batch_margins(np.ascontiguousarray(A), rc, sign)
    flips = np.flatnonzero(sign[1:] != sign[:-1])
    k = int(np.argmin(rc))
    crossings = [[float(t[i]), float(t[i + 1])] for i in flips]
    return ActuatorChoice(list(joints), 0.0 if crossings else float(rc[k]), float(t[k]), crossings)


def advise_actuators(system, times_or_plan, count: int | None = None, reference=None, q_guess=None,
                     branch=None, top: int | None = None, max_subsets: int = 3000) -> list[ActuatorChoice]:  # fmt: skip
    r"""Rank the sets of ``count`` actuated joints (default the system's l) by their
    non-orthogonality margin along a path, best first (no crossing, then the largest
    smallest margin).

    Args:
        times_or_plan: a :class:`~flatforce.Plan`, or times [s] to plan ``reference`` on.
        count: L, the number of actuators (n − r ≤ L ≤ the number of 1-dof joints).
        top: keep the K best.
        max_subsets: evaluate every subset up to this many; a greedy search beyond.
    """
    from .parametrization import Plan, plan

    if isinstance(times_or_plan, Plan):
        p = times_or_plan
    else:
        if reference is None:
            raise DimensionError("advise_actuators: give a Plan, or times and the reference to plan")
        p = plan(system, reference, times_or_plan, q_guess=q_guess, branch=branch, min_margin=0.0)
    cands = _candidates(system)
    L = system.l if count is None else int(count)
    if not system.n - system.r <= L <= len(cands):
        raise DimensionError(f"--count: L = {L} actuators; need n - r = {system.n - system.r} <= L <= {len(cands)} "
                             f"(the 1-dof joints {cands})")  # fmt: skip
    t = np.asarray(p.t, dtype=float)
    J_phi = np.array([system.kinematics(q).J_phi for q in p.q])
    if math.comb(len(cands), L) <= max_subsets:
        choices = [_evaluate(system, t, J_phi, s) for s in itertools.combinations(cands, L)]
    else:
        choices, current = [], list(cands)
        while len(current) > L:  # greedy: drop the joint whose removal hurts least
            trial = [_evaluate(system, t, J_phi, [j for j in current if j != d]) for d in current]
            best = max(trial, key=_rank)
            current = best.actuators
            choices = trial
    choices.sort(key=_rank, reverse=True)
    return choices[:top] if top else choices


def _rank(c: ActuatorChoice):
    return (-len(c.crossings), c.min_margin)
