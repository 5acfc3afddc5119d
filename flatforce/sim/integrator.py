r"""The integrator: classical RK4 on the configuration manifold (Runge–Kutta–Munthe-Kaas)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..kernels.rk4 import block_rate, combine, stage


class RK4:
    r"""Classical RK4 on the manifold (Runge–Kutta–Munthe-Kaas): stage configurations
    q ⊕ δ by ``pin.integrate``; on Lie groups the stage velocity is mapped to δ̇ through
    the inverse of ``pin.dIntegrate`` (identity for Euclidean robots, where q ⊕ δ = q + δ).
    The arithmetic runs in :mod:`flatforce.kernels.rk4` on preallocated stage buffers; only
    the blocks of dIntegrate that belong to Lie-group joints (a free-flyer) are solved."""

    C = (0.0, 0.5, 0.5, 1.0)

    def __init__(self, robot):
        self.robot = robot
        self.model = robot.model
        self.euclidean = robot.is_euclidean
        nv = self.model.nv
        self.Kd, self.Kv = np.zeros((4, nv)), np.zeros((4, nv))
        self.d, self.qs, self.vs = np.zeros(nv), np.zeros(robot.nq), np.zeros(nv)
        self.dq = np.zeros(nv)
        self.lie = _lie_group_indices(self.model)
        k = self.lie.size
        self._At, self._iw, self._fw = np.zeros((k, k)), np.zeros(2 * k + 4, np.int32), np.zeros(5 * k + 2)

    def integrate(self, q, delta):
        return q + delta if self.euclidean else pin.integrate(self.model, q, delta)

    def rate(self, q, delta, vs, out=None):
        """δ̇ for the stage velocity vs at q ⊕ δ (into ``out`` when given)."""
        out = np.empty(vs.shape[0]) if out is None else out
        if self.euclidean:
            out[:] = vs
            return out
        D = pin.dIntegrate(self.model, q, delta, pin.ArgumentPosition.ARG1)
        block_rate(D, vs, self.lie, self._At, self._iw, self._fw, out)
        return out

    def step(self, f, t, q, v, a1, dt):
        """(q, v, finite) after one step; f(ts, qs, vs) → q̈ at a stage; a1 = q̈ at (t, q, v);
        ``finite`` is False when the new state is not."""
        Kd, Kv, d, vs, eu = self.Kd, self.Kv, self.d, self.vs, self.euclidean
        a = a1
        for i in (1, 2, 3):
            c = self.C[i] * dt
            stage(q, v, Kd, Kv, i, c, eu, d, self.qs, vs, a)
            if eu:
                qs = self.qs
            else:
                qs = pin.integrate(self.model, q, d)
                self.rate(q, d, vs, Kd[i])
            a = f(t + c, qs, vs)
        q_new, v_new = np.empty_like(q), np.empty_like(v)
        finite = combine(q, v, Kd, Kv, dt, eu, self.dq, q_new, v_new, a)
        if not eu:
            q_new = pin.integrate(self.model, q, self.dq)
        return q_new, v_new, finite


def _lie_group_indices(model) -> np.ndarray:
    """Velocity indices of the joints whose block of dIntegrate is not the identity (free-flyer,
    spherical, planar ...), found by evaluating it at a generic increment."""
    rng = np.random.default_rng(0)
    delta = rng.uniform(0.2, 0.6, model.nv)
    D = pin.dIntegrate(model, pin.neutral(model), delta, pin.ArgumentPosition.ARG1)
    idx = []
    for j in model.joints[1:]:
        a, b = j.idx_v, j.idx_v + j.nv
        if not np.allclose(D[a:b, a:b], np.eye(j.nv), rtol=0, atol=1e-12):
            idx += range(a, b)
    return np.array(idx, dtype=np.int64)
