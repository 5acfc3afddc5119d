r"""The chart ξ = (φ, ψ) of configuration space, solved for q: the configurations of a
:class:`~flatforce.ConstrainedSystem` with given output values, and the nearest consistent state.

* :func:`newton_chart`: Newton on the manifold for ξ(q) = (0, ψ*) (steps through ``pin.integrate``);
* :func:`solve_configuration`: that Newton from several starts, on a requested branch;
* :func:`project_state`: q moved onto φ = 0 and q̇ onto Jφ q̇ = 0 (min-norm steps).

They need the system alone (its rows and Jacobians): the law, the planner and the simulator
all start from here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import DimensionError, InfeasibleError
from .functions import joint_angle


def wrap_angles(robot, q: np.ndarray) -> np.ndarray:
    """Revolute joint angles brought into (−π, π] where the joint limits allow it."""
    q = q.copy()
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    for j in robot.joints.values():
        if j.nq == 1 and j.kind.startswith("JointModelR"):
            i = j.idx_q
            w = (q[i] + np.pi) % (2 * np.pi) - np.pi
            if w == -np.pi:
                w = np.pi
            if lo[i] <= w <= hi[i]:
                q[i] = w
    return q


def _wrapped_if_same(system, psi, q: np.ndarray, tol: float) -> np.ndarray:
    """q with its revolute angles in (−π, π] (:func:`wrap_angles`) when that is the same point of
    the chart: still φ = 0 and ψ = psi.  An output that reads a joint's own angle past π (a crank
    turning round) keeps it: wrapped, ψ would be off by 2π."""
    w = wrap_angles(system.robot, q)
    if np.array_equal(w, q):
        return q
    st = system.kinematics(w)
    err = wrap(st.psi - psi, system.output_periods)
    return w if max(np.abs(st.phi).max(initial=0.0), np.abs(err).max(initial=0.0)) < tol else q


def _branch_ok(robot, q, branch: Mapping[str, str] | None) -> bool:
    if not branch:
        return True
    for name, sign in branch.items():
        th = joint_angle(robot.joint(name), q)
        if (sign == "positive" and th <= 0) or (sign == "negative" and th >= 0):
            return False
    return True


def _check_branch(robot, branch):
    for name, sign in (branch or {}).items():
        j = robot.joint(name, where="branch")
        if j.nv != 1:
            raise DimensionError(f"branch: joint {name!r} is not a 1-dof joint")
        if sign not in ("positive", "negative"):
            raise DimensionError(f"branch.{name} must be 'positive' or 'negative', got {sign!r}")


def wrap(e: np.ndarray, periods: np.ndarray) -> np.ndarray:
    """e taken modulo each row's period P into [−P/2, P/2) where P > 0 (a wrapping output's
    error: ``ConstrainedSystem.output_periods``); the other rows unchanged."""
    if not np.any(periods > 0):
        return e
    P = np.where(periods > 0, periods, 1.0)
    return np.where(periods > 0, e - P * np.floor(e / P + 0.5), e)


def newton_chart(system, psi_target, q0, tol=1e-12, max_iter=60, data=None):
    r"""Newton on the manifold for ξ(q) = (0, ψ*):  q ← q ⊕ (−[Jφ; Jψ]⁺ (ξ(q) − ξ*)).

    Least-squares steps (min-norm at a singular start) with backtracking on ‖ξ − ξ*‖.
    Returns (q, residual norm, iterations).
    """
    robot = system.robot
    target = np.concatenate([np.zeros(system.r), np.asarray(psi_target, dtype=float)])
    per = np.concatenate([np.zeros(system.r), system.output_periods])  # a wrapping output's residual modulo its period
    q = np.array(q0, dtype=float)
    st = system.kinematics(q, None, data)
    err = wrap(np.concatenate([st.phi, st.psi]) - target, per)
    nrm = np.linalg.norm(err)
    for it in range(max_iter):
        if nrm < tol:
            return q, nrm, it
        dq = np.linalg.lstsq(st.J_chart, -err, rcond=1e-12)[0]
        step = 1.0
        while step > 1e-4:
            q_new = robot.integrate(q, step * dq)
            st_new = system.kinematics(q_new, None, data)
            err_new = wrap(np.concatenate([st_new.phi, st_new.psi]) - target, per)
            if np.linalg.norm(err_new) < nrm:
                break
            step *= 0.5
        else:
            return q, nrm, it
        q, st, err, nrm = q_new, st_new, err_new, np.linalg.norm(err_new)
    return q, nrm, max_iter


def project_state(system, q: np.ndarray, v: np.ndarray | None = None, iters: int = 8, tol: float = 1e-13):
    r"""The nearest consistent state: q moved onto φ = 0 by min-norm Newton steps
    (q ← q ⊕ (−Jφ⁺ φ)), and v projected onto Jφ v = 0 (v ← v − Jφ⁺ Jφ v).

    Returns (q, v) (v = 0 if not given).  Only the constraint rows are used: the
    outputs ψ move as little as the least-squares step makes them.
    """
    robot = system.robot
    q = np.array(q, dtype=float)
    v = np.zeros(system.n) if v is None else np.array(v, dtype=float)
    for _ in range(iters):
        st = system.kinematics(q)
        if np.abs(st.phi).max(initial=0.0) < tol:
            break
        q = robot.integrate(q, -np.linalg.lstsq(st.J_phi, st.phi, rcond=None)[0])
    st = system.kinematics(q)
    if system.r:
        v = v - np.linalg.lstsq(st.J_phi, st.J_phi @ v, rcond=None)[0]
    return q, v


def solve_configuration(
    system,
    psi: Sequence[float],
    q_guess: np.ndarray | None = None,
    branch: Mapping[str, str] | None = None,
    tol: float = 1e-11,
    attempts: int = 40,
    seed: int = 0,
) -> np.ndarray:
    r"""A configuration q with φ(q) = 0 and ψ(q) = psi, on the requested branch.

    Args:
        psi: the output values (n − r) [m, rad].
        q_guess: where Newton starts (default the robot's reference posture).
        branch: joint → ``"positive"`` / ``"negative"``: the sign the joint coordinate
            must have (e.g. elbow up or down).
        attempts: further seeded random starts if the first one fails.

    Raises:
        InfeasibleError: no start converged to a point on the branch (the numbers say
            how close the best one came).
    """
    robot = system.robot
    psi = np.asarray(psi, dtype=float)
    if psi.shape != (system.n - system.r,) or not np.all(np.isfinite(psi)):
        raise DimensionError(f"psi must be {system.n - system.r} finite numbers, got {psi.tolist()}")
    _check_branch(robot, branch)
    q0 = robot.q_reference.copy() if q_guess is None else np.asarray(q_guess, dtype=float)
    system.check_state(q0)
    rng = np.random.default_rng(seed)
    starts = [q0]
    if branch:
        flipped = q0.copy()
        for name, sign in branch.items():
            j = robot.joint(name)
            if j.nq == 1:
                mag = abs(flipped[j.idx_q]) or 0.5
                flipped[j.idx_q] = mag if sign == "positive" else -mag
        starts.append(flipped)
    best = (np.inf, None)
    for k in range(attempts + len(starts)):
        if k < len(starts):
            start = starts[k]
        else:
            start = robot.integrate(q0, rng.normal(scale=0.3 + 0.05 * k, size=robot.nv))
        q, res, _ = newton_chart(system, psi, start, tol=tol * 1e-2)
        q = _wrapped_if_same(system, psi, q, tol)
        if res < tol and _branch_ok(robot, q, branch):
            return q
        if res < best[0]:
            best = (res, q)
    raise InfeasibleError(
        f"no configuration with phi = 0 and psi = {np.round(psi, 6).tolist()}"
        + (f" on branch {dict(branch)}" if branch else "")
        + f" found from {attempts + len(starts)} starts (best residual {best[0]:.3g})"
    )
