r"""Gains Λ0, Λ1 of the closed loop  ë + Λ1 ė + Λ0 e = 0  (2.14).

Both must be symmetric positive definite (n − r × n − r).  :meth:`Gains.critical`
gives per-row natural frequency ω [rad/s] and damping ratio ζ:

    Λ0 = diag(ω²),  Λ1 = diag(2 ζ ω).
"""

from __future__ import annotations

import numpy as np

from ..errors import GainsError


def _check_spd(M: np.ndarray, name: str) -> None:
    if M.size == 0:  # no output rows (n = r): nothing to check
        return
    if not np.all(np.isfinite(M)):
        raise GainsError(f"{name} has non-finite entries")
    asym = np.abs(M - M.T).max() if M.size else 0.0
    if asym > 1e-10 * max(1.0, np.abs(M).max()):
        raise GainsError(f"{name} is not symmetric (max |{name} - {name}^T| = {asym:.3g})")
    ev = np.linalg.eigvalsh(M) if M.size else np.ones(1)
    if ev.min() <= 0:
        raise GainsError(
            f"{name} is not positive definite: smallest eigenvalue {ev.min():.6g} "
            f"(eigenvalues {np.array2string(ev, precision=4)})"
        )


class Gains:
    r"""Λ0 [1/s²] and Λ1 [1/s], as matrices, per-row vectors (diagonal) or scalars (× I).

    The size is fixed when the gains meet a system (:meth:`matrices`).
    """

    def __init__(self, Lambda0, Lambda1):
        self.Lambda0 = np.asarray(Lambda0, dtype=float)
        self.Lambda1 = np.asarray(Lambda1, dtype=float)
        for name, M in (("Lambda0", self.Lambda0), ("Lambda1", self.Lambda1)):
            if M.ndim > 2:
                raise GainsError(f"{name} must be a scalar, a vector or a matrix, got shape {M.shape}")
            if M.ndim == 2:
                if M.shape[0] != M.shape[1]:
                    raise GainsError(f"{name} must be square, got shape {M.shape}")
                _check_spd(M, name)
            elif np.any(~np.isfinite(M)) or np.any(M <= 0):
                raise GainsError(f"{name} must be positive, got {M.tolist()}")

    @classmethod
    def critical(cls, omega) -> Gains:
        """Critically damped: Λ0 = ω², Λ1 = 2ω (ω [rad/s], scalar or per row)."""
        return cls.from_frequency(omega, 1.0)

    @classmethod
    def from_frequency(cls, omega, damping=1.0) -> Gains:
        """Λ0 = ω², Λ1 = 2 ζ ω with natural frequency ω [rad/s] and damping ratio ζ."""
        w = np.asarray(omega, dtype=float)
        z = np.asarray(damping, dtype=float)
        if np.any(~np.isfinite(w)) or np.any(w <= 0):
            raise GainsError(f"natural_frequency must be > 0, got {w.tolist()}")
        if np.any(~np.isfinite(z)) or np.any(z <= 0):
            raise GainsError(f"damping_ratio must be > 0, got {z.tolist()}")
        g = cls(w**2, 2 * z * w)
        g.omega, g.zeta = w, z
        return g

    def matrices(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """(Λ0, Λ1) as m × m SPD matrices."""
        out = []
        for name, M in (("Lambda0", self.Lambda0), ("Lambda1", self.Lambda1)):
            if M.ndim == 0:
                M = M * np.eye(m)
            elif M.ndim == 1:
                if M.size != m:
                    raise GainsError(f"{name} has {M.size} entries; the outputs have n - r = {m} rows")
                M = np.diag(M)
            elif M.shape != (m, m):
                raise GainsError(f"{name} is {M.shape[0]} x {M.shape[1]}; the outputs need {m} x {m}")
            out.append(M)
        return out[0], out[1]

    def __repr__(self) -> str:
        return f"Gains(Lambda0={self.Lambda0.tolist()}, Lambda1={self.Lambda1.tolist()})"
