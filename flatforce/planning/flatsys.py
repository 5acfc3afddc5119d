r"""The python-control ``flatsys`` view of a constrained system (python-control, optional).

:func:`to_flatsys` exports the flat parametrization as a ``control.flatsys.FlatSystem`` with

* state x = (q, q̇) (2n; Euclidean robots, nq = nv), input u = τ̄ (l);
* flat output z = (ψ, λ̂): the n − r outputs and the r − n + l tracked forces, l in all, as
  ``FlatSystem`` needs (as many flat outputs as inputs); each flag holds (z, ż, z̈);
* ``forward(x, u)``: ψ, ψ̇ = Jψ q̇, ψ̈ = Jψ q̈ + J̇ψ q̇ with q̈ and λ from the constrained
  dynamics (the plant's KKT solve, no drift control); λ̂ with zero derivatives (the flag of a
  force needs only its value);
* ``reverse(zflag)``: q from ξ(q) = (0, ψ) by Newton (warm-started at the last solution),
  q̇ = [Jφ; Jψ]⁻¹ (0, ψ̇), and τ̄ from the flat law at zero error — the same code as
  :func:`~flatforce.plan`.

So python-control's planners (``point_to_point``, optimal flat trajectories) plan motions of
a flatforce system, and :class:`FlatTrajectory` turns their result into a reference the
:class:`~flatforce.FlatController` tracks.
"""

from __future__ import annotations

import numpy as np

from ..kernels.signals import SIG_PPOLYK
from ..law.controller import FlatController
from ..errors import DimensionError, FlatforceError, InfeasibleError
from ..law.gains import Gains
from ..model.dynamics import Plant
from ..model.chart import newton_chart
from ..law.reference import Reference
from ..law.signals import Signal


def _flatsys():
    try:
        import control.flatsys as fs
    except ImportError as exc:
        raise FlatforceError("to_flatsys needs python-control (pip install 'flatforce[control]')") from exc
    return fs


def to_flatsys(system, split=None, q_guess=None, name: str | None = None):
    """The ``control.flatsys.FlatSystem`` of ``system`` (see the module); ``q_guess`` seeds the
    Newton of ``reverse`` (and, with no ``split``, picks the force split)."""
    fs = _flatsys()
    robot = system.robot
    if robot.nq != robot.nv:
        raise DimensionError("to_flatsys: python-control's state is a vector: robots with nq = nv only (no free-flyer)")
    n, r = system.n, system.r
    m = n - r
    q_guess = robot.q_reference.copy() if q_guess is None else np.asarray(q_guess, dtype=float)
    if split is None:  # as FlatController chooses it: fixed by the system, else at q_guess
        split = system.fixed_split() or system.structure(q_guess).split
        if split is None:
            raise FlatforceError(f"to_flatsys: no force split at q_guess = {np.round(q_guess, 4).tolist()} (non-orthogonal)")
    rhat = list(split.rhat)
    zero = Reference({row: 0.0 for row in system.output_rows}, {system.constraint_rows[i]: 0.0 for i in rhat})
    ctrl = FlatController(system, zero, Gains.critical(1.0), split=split, min_margin=0.0)
    plant = Plant(system, baumgarte=0.0)
    P = system.actuation.P
    last = {"q": q_guess.copy()}

    def dynamics(q, v, u):
        return plant.accel(q, v, P @ np.asarray(u, dtype=float))

    def forward(x, u, params=None):
        q, v = np.asarray(x[:n], float), np.asarray(x[n:], float)
        ps = dynamics(q, v, u)
        st = system.kinematics(q, v)
        ddpsi = st.J_psi @ ps.qdd + st.drift_psi
        flags = [np.array([st.psi[i], st.J_psi[i] @ v, ddpsi[i]]) for i in range(m)]
        flags += [np.array([ps.lam[k], 0.0, 0.0]) for k in rhat]
        return flags

    def reverse(zflag, params=None):
        psi = np.array([zflag[i][0] for i in range(m)])
        q, res, _ = newton_chart(system, psi, last["q"])
        if res > 1e-9:
            raise InfeasibleError(f"to_flatsys.reverse: no configuration for psi = {psi.tolist()} (residual {res:.3g})")
        last["q"] = q
        st = system.kinematics(q)
        v = np.linalg.solve(st.J_chart, np.concatenate([np.zeros(r), [zflag[i][1] for i in range(m)]]))
        S = np.zeros((3, m + len(rhat)))
        for i in range(m):
            S[:, i] = zflag[i][:3]
        for k in range(len(rhat)):
            S[0, m + k] = zflag[m + k][0]
        out = ctrl.step(0.0, q, v, S)
        return np.concatenate([q, v]), out.tau_bar.copy()

    def updfcn(t, x, u, params=None):
        q, v = np.asarray(x[:n], float), np.asarray(x[n:], float)
        return np.concatenate([v, dynamics(q, v, u).qdd])

    def outfcn(t, x, u, params=None):
        z = forward(x, u)
        return np.array([f[0] for f in z])

    labels = system.output_rows + [system.constraint_rows[i] for i in rhat]
    return fs.FlatSystem(forward, reverse, updfcn=updfcn, outfcn=outfcn, inputs=system.actuation.names,
                         outputs=labels, states=[f"q_{c}" for c in robot.v_names] + [f"v_{c}" for c in robot.v_names],
                         name=name or robot.name)  # fmt: skip


class FlatTrajectory(Signal):
    r"""One flat output of a python-control ``SystemTrajectory`` (from ``point_to_point`` on a
    :func:`to_flatsys` system) as a flatforce signal: value, rate and acceleration from its
    basis functions, exactly; held at the end values outside [t0, t1]."""

    def __init__(self, traj, index: int, t0: float, t1: float):
        self.traj, self.index, self.t0, self.t1 = traj, int(index), float(t0), float(t1)
        self._taylor = self._polynomial()

    def _polynomial(self):
        """A polynomial basis (``PolyFamily``): the component as its Taylor polynomial about t0,
        p(t) = Σ_k p⁽ᵏ⁾(t0) (t − t0)^k / k!, its k-th derivative from the basis's own (exact for
        a polynomial of degree < the number of coefficients); None for any other basis."""
        import math

        from control.flatsys import PolyFamily

        b = self.traj.basis
        if type(b) is not PolyFamily:
            return None
        c, n = self.traj.coeffs[self.index], b.var_ncoefs(self.index)
        coef = [sum(c[j] * b.eval_deriv(j, k, self.t0, var=self.index) for j in range(n)) / math.factorial(k)
                for k in range(n)]  # fmt: skip
        p = np.polynomial.Polynomial(coef)
        return p, p.deriv(1), p.deriv(2)

    def compile(self):
        """A ``PolyFamily`` component as one piece of the compiled degree-k piecewise polynomial
        (its Taylor coefficients about t0, highest power first; held outside [t0, t1], as
        :meth:`derivatives`): the law then evaluates it with the other compiled rows, not in
        Python at every stage.  None (Python) for any other basis."""
        if self._taylor is None:
            return None
        c = self._taylor[0].coef
        return [(SIG_PPOLYK, [1, c.size - 1, self.t0, self.t1, *c[::-1]])]

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        flat = np.atleast_1d(t).ravel()
        if self._taylor is not None:  # vectorized: one Horner pass per derivative
            tc = np.clip(flat, self.t0, self.t1)
            inside = tc == flat
            out = np.stack([self._taylor[0](tc - self.t0), self._taylor[1](tc - self.t0) * inside,
                            self._taylor[2](tc - self.t0) * inside])  # fmt: skip
            return out.reshape((3,) + t.shape)
        out = np.zeros((3, flat.size))
        b, c = self.traj.basis, self.traj.coeffs[self.index]
        for k, tk in enumerate(flat):
            tc = min(max(tk, self.t0), self.t1)
            for d in range(3):
                if d > 0 and tc != tk:
                    continue  # held outside: no rate, no acceleration
                out[d, k] = sum(c[j] * b.eval_deriv(j, d, tc, var=self.index) for j in range(b.var_ncoefs(self.index)))
        return out.reshape((3,) + t.shape)


def trajectory_reference(system, traj, t0: float, t1: float, split=None) -> Reference:
    """A :class:`Reference` (ψ rows and tracked λ̂ rows) from a ``point_to_point`` trajectory of
    :func:`to_flatsys` (the same flat-output order)."""
    labels = list(traj.system.output_labels)
    m = system.n - system.r
    outputs = {labels[i]: FlatTrajectory(traj, i, t0, t1) for i in range(m)}
    forces = {labels[i]: FlatTrajectory(traj, i, t0, t1) for i in range(m, len(labels))}
    return Reference(outputs, forces)
