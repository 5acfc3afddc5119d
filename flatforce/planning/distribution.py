r"""Force distribution: choose the tracked forces λ̂_ref(t) so that every contact holds.

Along a planned motion (q, q̇, q̈)(t) — which does not depend on λ̂ — the law's second
solve is affine in λ̂:

    [Jφᵀ R̄  P] (λ̄, τ̄) = b − Jφᵀ R̂ λ̂,   b = RNEA(q, q̇, q̈),
    λ = R̄ λ̄ + R̂ λ̂ = c(t) + D(t) λ̂,   τ̄ = e(t) + E(t) λ̂.

So at each time the best λ̂ is a small linear program (HiGHS, through highspy):

    maximise  s − w Σ|λ̂ − λ̂_prev|
    subject to, for every declared contact (:mod:`flatforce.model.contacts`) with world force f(λ):
        n·f ≥ s                                      (unilateral)
        μ cos(π/k) n·f − t_j·f ≥ s,  j = 1 … k       (friction: the inscribed k-sided pyramid)
        a sole's centre of pressure inside it and its yaw torque within the Coulomb bound,
    and every actuator within its URDF effort limit |τ̄| ≤ τ_max.

s [N] is the smallest force margin; because the pyramid is inscribed, the exact circular
cone's margin is at least s.  The smoothing weight w [1/N] (small) keeps λ̂_ref(t) from
jumping between equally good solutions.  The distribution is then interpolated by cubic
splines into a reference the controller tracks exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InfeasibleError, ReferenceSpecError
from ..linalg import linprog
from .parametrization import plan
from ..law.reference import Reference, Spline


@dataclass
class ForceDistribution:
    """λ̂_ref chosen on a time grid.

    Attributes:
        t (T,) [s]; lambda_hat (T, r − n + l) [N, N·m], columns in ``rows`` order;
        margin (T,) the smallest contact force margin s [N] the optimiser reached (≥ 0:
        every contact holds); binding (T,) the contact whose margin is the smallest;
        rows: the tracked constraint rows; solver: which solver was used.
    """

    t: np.ndarray
    lambda_hat: np.ndarray
    margin: np.ndarray
    binding: list
    rows: list
    solver: str = "HiGHS (highspy)"

    def signals(self) -> dict:
        """One cubic spline per tracked row through the distribution (not-a-knot ends)."""
        if self.t.size < 2:
            raise ReferenceSpecError("a force distribution needs at least two times to interpolate")
        return {row: Spline(self.t, self.lambda_hat[:, i], bc_type="not-a-knot") for i, row in enumerate(self.rows)}

    def reference(self, outputs) -> Reference:
        """A :class:`Reference` with the given output signals and these forces."""
        return Reference(outputs, self.signals())


_PYRAMIDS: dict = {}  # (normal's bytes, k) → its tangents: a point contact's normal is the same at every sample


def _pyramid(normal: np.ndarray, k: int) -> np.ndarray:
    """k unit tangent directions (k × 3) perpendicular to the normal (read-only)."""
    key = (np.asarray(normal, dtype=float).tobytes(), k)
    out = _PYRAMIDS.get(key)
    if out is None:
        a = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(normal, a)
        u /= np.linalg.norm(u)
        w = np.cross(normal, u)
        ang = 2 * np.pi * np.arange(k) / k
        out = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w
        out.flags.writeable = False
        if len(_PYRAMIDS) < 4096:  # a sole's normal turns with the sole: bounded
            _PYRAMIDS[key] = out
    return out


def _contact_rows(contacts, q, pyramid, shrink=None):
    """Linear forms of λ (r,) whose values must be ≥ s (margins) or ≥ 0 (hard): (G, names,
    soft) with the forms as the rows of G (m × r), each row's contact and whether it is a margin.
    ``shrink`` {contact: factor} scales a contact's friction coefficient and its sole about the
    sole's centre (an inner cone and rectangle), and keeps those contacts only."""
    blocks, names, soft = [], [], []
    r = contacts.system.r
    for f, row, c in contacts.items:
        if shrink and f.name in shrink:
            k = shrink[f.name]
            sole = None
            if c.sole is not None:
                cx, cy = 0.5 * (c.sole[0] + c.sole[1]), 0.5 * (c.sole[2] + c.sole[3])
                hx, hy = 0.5 * (c.sole[1] - c.sole[0]) * k, 0.5 * (c.sole[3] - c.sole[2]) * k
                sole = (cx - hx, cx + hx, cy - hy, cy + hy)
            c = type(c)(c.normal, None if c.friction is None else c.friction * k, sole)
        elif shrink is not None:
            continue
        _, Fc, Tc, n = f.contact_map(q, contacts.model, contacts.data)
        A = np.zeros((3, r))  # the force in the normal's frame, A λ
        A[:, row : row + f.dim] = Fc
        if Tc is not None:
            Tq = np.zeros((3, r))  # the torque in the sole frame, Tq λ
            Tq[:, row : row + f.dim] = Tc
        fn = n @ A
        blocks.append(fn[None, :])
        count = 1
        if c.friction is not None:  # the pyramid's k faces: margins
            mu = c.friction * np.cos(np.pi / pyramid)
            blocks.append(mu * fn - _pyramid(n, pyramid) @ A)
            count += pyramid
        names += [f.name] * count
        soft += [True] * count
        if c.sole is not None:
            xmin, xmax, ymin, ymax = c.sole
            fz, tx, ty = A[2], Tq[0], Tq[1]
            # CoP (−τ_y / f_z, τ_x / f_z) inside the rectangle, multiplied through by f_z > 0
            hard = [-ty - xmin * fz, xmax * fz + ty, tx - ymin * fz, ymax * fz - tx]
            if c.friction is not None:  # |yaw| bound: the four signs of the two absolute values
                mu = c.friction
                cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
                X, Y = 0.5 * (xmax - xmin), 0.5 * (ymax - ymin)
                fx, fy = A[0], A[1]
                tcx, tcy = tx - cy * fz, ty + cx * fz  # τ_c = τ − c × f, c = (cx, cy, 0)
                tcz = Tq[2] - (cx * fy - cy * fx)
                for s1 in (1.0, -1.0):
                    for s2 in (1.0, -1.0):
                        hard.append(mu * (X + Y) * fz - s1 * (Y * fx + mu * tcx) - s2 * (X * fy + mu * tcy) - tcz)
                        hard.append(mu * (X + Y) * fz - s1 * (Y * fx - mu * tcx) - s2 * (X * fy - mu * tcy) + tcz)
            blocks.append(np.array(hard))
            names += [f.name] * len(hard)
            soft += [False] * len(hard)
    G = np.vstack(blocks) if blocks else np.zeros((0, r))
    return G, names, np.array(soft, dtype=bool)


def distribute_forces(system, reference: Reference, times, q_guess=None, branch=None, split=None,
                      smooth: float = 1e-3, pyramid: int = 8) -> ForceDistribution:  # fmt: skip
    r"""λ̂_ref(t) on the grid ``times`` that maximises the smallest contact margin (see the
    module), within the actuators' effort limits.

    Args:
        reference: its outputs give the motion; its forces (if any) are ignored.
        split: the force split (default the system's at the first planned configuration).
        smooth: the weight w [1/N] of Σ|λ̂ − λ̂_prev| (0: none).
        pyramid: sides k ≥ 4 of the inscribed friction pyramid.

    Raises:
        InfeasibleError: at the first time where no distribution keeps every contact (the
            best margin is negative), naming the time, the binding contact and the margin.
    """
    contacts = system.contacts
    if not contacts:
        raise ReferenceSpecError("forces: auto needs declared contacts (a 'contact:' on the constraints)")
    if pyramid < 4:
        raise ReferenceSpecError(f"the friction pyramid needs at least 4 sides, got {pyramid}")
    times = np.asarray(times, dtype=float)
    if split is None:
        q0 = plan(system, Reference(reference.outputs, {}), times[:1], q_guess=q_guess, branch=branch,
                  split=system.fixed_split(), min_margin=0.0).q[0]  # fmt: skip
        split = system.structure(q0).split
    hat_rows = split.hat_names
    zero = Reference(reference.outputs, {row: 0.0 for row in hat_rows})
    p = plan(system, zero, times, q_guess=q_guess, branch=branch, split=split, min_margin=0.0)
    if not p.complete:
        raise InfeasibleError(f"forces: auto: the motion cannot be planned: {p.message}")
    eff = system.actuator_limits()
    data = system.model.createData()
    T = p.t.size
    lam_hat, margin, binding = np.zeros((T, len(hat_rows))), np.zeros(T), []
    prev = None
    for k in range(T):
        lp = LinearProgram.at(system, split, p.q[k], p.v[k], p.a[k], prev, smooth, pyramid, eff, data)
        x, s, name = lp.solve()
        if x is None or s < 0:
            worst = "the effort limits" if x is None else f"contact {name}"
            detail = "" if x is None else f" (best margin {s:.4g} N)"
            raise InfeasibleError(f"forces: auto: no force distribution keeps every contact at t = {p.t[k]:.4g} s: "
                                  f"{worst} binds{detail}")  # fmt: skip
        lam_hat[k], margin[k] = x, s
        binding.append(name)
        prev = x
    return ForceDistribution(p.t.copy(), lam_hat, margin, binding, hat_rows)


@dataclass
class LinearProgram:
    """The LP of one time, min costᵀz s.t. A_ub z ≤ b_ub, bounds, over z = (λ̂, s, u);
    ``names[i]`` is the contact of a soft (margin) row, None for a hard one."""

    cost: np.ndarray
    A_ub: np.ndarray
    b_ub: np.ndarray
    bounds: list
    names: list
    nh: int

    @classmethod
    def at(cls, system, split, q, v, a, prev=None, smooth=1e-3, pyramid=8, eff=None, data=None):
        """The LP at the planned state (q, q̇, q̈), λ̂_prev the previous time's solution."""
        nh = len(split.rhat)
        data = system.model.createData() if data is None else data
        eff = system.actuator_limits() if eff is None else eff
        c, D, e, E = _lp_maps(system, split, q, v, a, data)  # λ = c + D λ̂, τ̄ = e + E λ̂
        nz = 2 * nh + 1
        G, row_names, soft = _contact_rows(system.contacts, q, pyramid)  # g·λ ≥ s (soft) or ≥ 0
        A_c = np.zeros((G.shape[0], nz))
        A_c[:, :nh] = -(G @ D)
        A_c[:, nh] = soft
        lim = np.flatnonzero(np.isfinite(eff))  # |e + E λ̂| ≤ τ_max: rows +, − per limited actuator
        A_e = np.zeros((2 * lim.size, nz))
        A_e[0::2, :nh], A_e[1::2, :nh] = E[lim], -E[lim]
        b_e = np.empty(2 * lim.size)
        b_e[0::2], b_e[1::2] = eff[lim] - e[lim], eff[lim] + e[lim]
        w = smooth if prev is not None else 0.0
        k = nh if nh and w > 0 else 0  # u_i ≥ ±(λ̂_i − prev_i)
        A_s = np.zeros((2 * k, nz))
        i = np.arange(k)
        A_s[2 * i, i], A_s[2 * i + 1, i] = 1.0, -1.0
        A_s[2 * i, nh + 1 + i] = A_s[2 * i + 1, nh + 1 + i] = -1.0
        b_s = np.empty(2 * k)
        if k:
            b_s[0::2], b_s[1::2] = prev, -np.asarray(prev)
        names = [name if sf else None for name, sf in zip(row_names, soft)] + [None] * (2 * lim.size + 2 * k)
        cost = np.zeros(nz)
        cost[nh] = -1.0
        cost[nh + 1 :] = w
        bounds = [(None, None)] * (nh + 1) + [(0, None)] * nh
        lp = cls(cost, np.vstack([A_c, A_e, A_s]), np.concatenate([G @ c, b_e, b_s]), bounds, names, nh)
        lp._row_names, lp._G, lp._c, lp._D = row_names, G, c, D  # (for cap, at the same state; λ of a solution)
        return lp

    def solve(self, method: str = "highs"):
        """(λ̂, s, binding contact), or (None, −inf, None) when the hard rows are infeasible.
        ``method``: ``highs`` (HiGHS's choice, its dual simplex here) or ``highs-ipm`` (its
        interior point); ``self.result`` keeps x, the status (scipy's numbering) and the
        inequality rows' marginals (≤ 0: d(objective)/d(b_ub))."""
        res = self.result = linprog(self.cost, self.A_ub, self.b_ub, self.bounds, method)
        if res.status == 3:
            raise InfeasibleError("forces: auto: the contact margins are unbounded (no contact bears the load)")
        if res.status != 0:
            return None, -np.inf, None
        nh = self.nh
        slack = self.b_ub - self.A_ub @ res.x
        soft = [i for i, nm in enumerate(self.names) if nm is not None]
        binding = self.names[min(soft, key=lambda i: slack[i])] if soft else None
        return res.x[:nh], float(res.x[nh]), binding

    def cap(self, system, q, caps, pyramid):
        """A task's LP (:func:`distribute_task_forces`) at the state of :meth:`at`: ``caps``
        {contact: (bound [N], α)} bounds a ramping contact's normal force, weights its margins by α
        in the maximised one (α goes 1 → 0 along a release ramp and 0 → 1 after a touchdown, so the
        LP changes continuously), and keeps it inside its cone and sole shrunk towards half; every
        contact's centre-of-pressure and yaw rows are maximised with its force margins (in N and
        N·m: a run must not sit on a bound)."""
        c, D, nz = self._c, self._D, self.cost.size
        row_names = self._row_names  # the contact rows at this q (at): every margin maximised (CoP and yaw
        m = len(row_names)  # too: a task's run must not sit on a bound); a ramping contact's weighted by α → 0,
        alpha = [caps[name][1] if name in caps else 1.0 for name in row_names]  # its margins fading out with
        self.A_ub[:m, self.nh] = alpha  # its force, continuously
        self.names[:m] = [name if al > 0 else None for name, al in zip(row_names, alpha)]
        if not caps:
            return
        shrink = {name: 1.0 - 0.5 * (1.0 - al) for name, (_, al) in caps.items()}
        inner, _, _ = _contact_rows(system.contacts, q, pyramid, shrink=shrink)  # a ramping contact inside its
        first = {}  # cone shrunk towards half (and sole): slack ∝ its normal force, so the splines between
        for i, name in enumerate(row_names):  # samples stay in the real one; a contact's first row is its normal
            if name in caps and name not in first:  # force
                first[name] = i
        G = np.vstack([inner, self._G[list(first.values())]]) if first else inner
        if G.shape[0]:
            sign = np.concatenate([-np.ones(inner.shape[0]), np.ones(len(first))])
            extra = np.zeros((G.shape[0], nz))
            extra[:, : self.nh] = sign[:, None] * (G @ D)
            bound = np.array([caps[name][0] for name in first])
            self.A_ub = np.vstack([self.A_ub, extra])
            self.b_ub = np.concatenate([self.b_ub, G[: inner.shape[0]] @ c, bound - G[inner.shape[0] :] @ c])
            self.names += [None] * G.shape[0]
        if all(nm is None for nm in self.names):  # nothing left to maximise: keep s bounded
            self.bounds[self.nh] = (None, 0.0)

    def lam(self, x):
        """λ (r,) of the solution λ̂ = x."""
        return self._c + self._D @ x


def distribute_task_forces(controller, times, q_guess=None, branch=None, ramp: float = 0.3, smooth: float = 1e-3,
                           pyramid: int = 8) -> dict:  # fmt: skip
    r"""``forces: auto`` across a task's phases: per phase and sample, the LP of
    :func:`distribute_forces` on that phase's split, with

    * **ramp bounds**: over the last ``ramp`` [s] before a release, the released contact's normal
      force ≤ f_max (t_s − t)/ramp; over the first ``ramp`` [s] after a touchdown, the new
      contact's ≤ f_max (t − t_s)/ramp (f_max: the robot's weight; the ramping contact's own
      margins weighted by α in the maximised one, fading with it), so every release and touchdown meets the
      compatibility conditions (0 N at the switch) with no hand-made ramps;
    * **continuity**: a row tracked on both sides of a switch keeps its value, and a row that a
      handover newly tracks starts from λ_plan of the split before.

    ``controller``: a :class:`~flatforce.law.phased.PhasedController` (its splits; its forces are
    ignored).  Returns {row: (times, values)} on each row's tracked samples, and raises
    :class:`InfeasibleError` naming the phase, the time and the binding contact.
    """
    from .parametrization import plan_task

    task = controller.task
    robot = task.robot
    weight = float(-pin.computeTotalMass(robot.model) * robot.model.gravity.linear[2])
    tp = plan_task(controller, times, q_guess=q_guess, branch=branch)
    if not tp.complete:
        raise InfeasibleError(f"forces: auto: the motion cannot be planned: {tp.message}")
    out: dict[str, list] = {}
    last: dict[str, float] = {}  # each row's λ at the end of the previous phase (all rows: λ = c + D λ̂)
    for k, p in enumerate(tp.phases):
        ph, split = task.phases[k], controller.splits[k]
        sysm = ph.system
        hat = split.hat_names
        released = task.switches[k].released if k < len(task.switches) else []
        added = task.switches[k - 1].added if k else []
        fn_of = lambda rows: {f.name for f in sysm.constraints if f.contact is not None and set(f.rows) & set(rows)}  # noqa: E731
        rel, add = fn_of(released), fn_of(added)
        eff, data, prev = sysm.actuator_limits(), sysm.model.createData(), None
        for i, t in enumerate(p.t):
            caps = {}
            if rel and t >= ph.t_end - ramp:
                caps.update({c: min(1.0, max(ph.t_end - t, 0.0) / ramp) for c in rel})
            if add and t <= ph.t_start + ramp:
                caps.update({c: min(1.0, max(t - ph.t_start, 0.0) / ramp) for c in add})
            caps = {c: (weight * a, a) for c, a in caps.items()}  # (the normal-force bound [N], its fraction α)
            lp = LinearProgram.at(sysm, split, p.q[i], p.v[i], p.a[i], prev, smooth, pyramid, eff, data)
            lp.cap(sysm, p.q[i], caps, pyramid)
            if i == 0 and k:  # continuity across the switch: the rows the previous phase knew
                for j, r in enumerate(hat):
                    if r in last:
                        lp.bounds[j] = (last[r], last[r])
            x, s, name = lp.solve()
            if x is None or (s < -1e-9 and lp.nh):
                what = "the effort limits or the ramps" if x is None else f"contact {name}"
                raise InfeasibleError(f"forces: auto: phase {ph.name!r}: no force distribution keeps every contact at "
                                      f"t = {t:.4g} s: {what} binds" + ("" if x is None else f" (best margin {s:.4g} N)"))  # fmt: skip
            prev = x
            for j, r in enumerate(hat):
                out.setdefault(r, []).append((float(t), float(x[j])))
            lam = lp.lam(x)
        last = dict(zip(sysm.constraint_rows, lam))
    return {r: (np.array([a for a, _ in v]), np.array([b for _, b in v])) for r, v in out.items()}


def _lp_maps(system, split, q, v, a, data):
    """(c, D, e, E): λ = c + D λ̂ and τ̄ = e + E λ̂ at the planned state, from
    [Jφᵀ R̄  P] (λ̄, τ̄) = RNEA(q, q̇, q̈) − Jφᵀ R̂ λ̂."""
    n, l = system.n, system.l
    nb, nh = n - l, len(split.rhat)
    st = system.kinematics(q)
    b = pin.rnea(system.model, data, q, v, a)
    Rbar = split.Rbar
    A = np.hstack([st.J_phi.T @ Rbar, system.actuation.P])
    X0 = np.linalg.solve(A, b)
    X1 = -np.linalg.solve(A, st.J_phi.T @ split.Rhat) if nh else np.zeros((n, 0))
    return Rbar @ X0[:nb], Rbar @ X1[:nb] + split.Rhat, X0[nb:], X1[nb:]
