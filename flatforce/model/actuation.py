r"""The actuation matrix P of (2.5):  τ = P τ̄.

P is n × l.  Built from joint names it holds the columns of the identity for the
active velocity coordinates; a general full-column-rank matrix is also accepted
(e.g. a differential or tendon drive).  :attr:`Actuation.null` is a basis N of the
left null space of P (Nᵀ P = 0): the directions no actuator pushes on; for identity
columns these are the passive joints.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg

from ..errors import DimensionError, format_vector


class Actuation:
    """τ = P τ̄ with P (n × l) of full column rank.

    Attributes:
        P: the n × l matrix.
        names: one name per actuator (column of P): the joint (velocity) name.
        null: N, an orthonormal n × (n − l) basis of the left null space of P.
    """

    def __init__(self, P: np.ndarray, names: Sequence[str], v_names: Sequence[str]):
        self.P = np.asarray(P, dtype=float)
        self.names = list(names)
        self.v_names = list(v_names)
        n, l = self.P.shape
        if l:
            s = np.linalg.svd(self.P, compute_uv=False)
            if s[-1] <= 1e-10 * max(1.0, s[0]):
                raise DimensionError(
                    f"actuation matrix P ({n} x {l}) is not of full column rank: "
                    f"singular values {format_vector(s)}"
                )
        self.null = scipy.linalg.null_space(self.P.T) if l else np.eye(n)

    @property
    def l(self) -> int:
        """Number of actuators."""
        return self.P.shape[1]

    @classmethod
    def from_joints(cls, robot, joints: Sequence[str] | None = None) -> Actuation:
        """Identity columns of the named joints (default: every joint but a free-flyer root).

        A joint with several velocity coordinates contributes all of them.
        """
        if joints is None:
            joints = [n for n, j in robot.joints.items() if not j.is_free_flyer]
        if isinstance(joints, str):
            joints = [joints]
        seen = set()
        cols, names = [], []
        for name in joints:
            if name in seen:
                raise DimensionError(f"actuated: joint {name!r} is listed twice")
            seen.add(name)
            j = robot.joint(name, where="actuated")
            for k in range(j.nv):
                cols.append(j.idx_v + k)
                names.append(robot.v_names[j.idx_v + k])
        P = np.zeros((robot.nv, len(cols)))
        P[cols, range(len(cols))] = 1.0
        return cls(P, names, robot.v_names)

    @classmethod
    def from_matrix(cls, robot, P, names: Sequence[str] | None = None) -> Actuation:
        """A general n × l actuation matrix (full column rank)."""
        P = np.atleast_2d(np.asarray(P, dtype=float))
        if P.shape[0] != robot.nv:
            raise DimensionError(f"actuation matrix P has {P.shape[0]} rows; the robot has n = nv = {robot.nv}")
        if not np.all(np.isfinite(P)):
            raise DimensionError("actuation matrix P has non-finite entries")
        if names is None:
            names = [f"u{k}" for k in range(P.shape[1])]
        if len(names) != P.shape[1]:
            raise DimensionError(f"actuation: {len(names)} names for {P.shape[1]} columns of P")
        return cls(P, names, robot.v_names)

    def __repr__(self) -> str:
        return f"Actuation(l={self.l}, actuators={self.names})"
