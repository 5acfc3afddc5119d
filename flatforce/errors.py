"""The package's errors: one root class, one subclass per kind of failure.

Every error a user can cause is a :class:`FlatforceError`.  Each message names the
offending field, joint, frame or row and gives the numbers (ranks, singular values,
row counts) that decided it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class FlatforceError(Exception):
    """Root of every flatforce error."""


class RobotLoadError(FlatforceError):
    """A URDF file or example-robot-data name could not be loaded."""


class UnknownNameError(FlatforceError):
    """A joint, frame or row name that does not exist.

    Attributes:
        kind: what was looked up (``"joint"``, ``"frame"``, ``"constraint row"`` ...).
        name: the name asked for.
        known: the names that do exist.
    """

    def __init__(self, kind: str, name: str, known: Sequence[str], where: str = ""):
        self.kind, self.name, self.known = kind, name, list(known)
        shown = ", ".join(self.known[:40]) + (" ..." if len(self.known) > 40 else "")
        prefix = f"{where}: " if where else ""
        super().__init__(f"{prefix}unknown {kind} {name!r}; known {kind}s: {shown}")


class DimensionError(FlatforceError):
    """Wrong number of rows or columns (outputs, actuation, gains, references)."""


class GainsError(FlatforceError):
    """Gain matrices that are not symmetric positive definite or have the wrong size."""


class ExpressionError(FlatforceError):
    """An expression outside the safe whitelist, or one that does not parse."""


class ReferenceSpecError(FlatforceError):
    """A reference that does not match the system's output or force rows."""


class InfeasibleError(FlatforceError):
    """No configuration satisfies the constraints and the requested outputs."""


class ConfigError(FlatforceError):
    """A configuration file with a missing, unknown or ill-typed key."""


class SingularityError(FlatforceError):
    """A matrix the control law must invert is singular (or nearly) at this state.

    Attributes:
        rcond: reciprocal condition number of the matrix (0 = singular, 1 = perfect).
        singular_values: its singular values, largest first.
        direction: the worst direction, by joint velocity name (null vector), if known.
    """

    what = "matrix"

    def __init__(
        self,
        message: str,
        rcond: float = float("nan"),
        singular_values: np.ndarray | None = None,
        direction: dict[str, float] | None = None,
    ):
        self.rcond = float(rcond)
        self.singular_values = (
            np.asarray(singular_values) if singular_values is not None else np.array([])
        )
        self.direction = dict(direction or {})
        super().__init__(message)


class ChartSingularError(SingularityError):
    """[Jφ; Jψ] is singular: (φ, ψ) is not a local chart of configuration space here."""

    what = "chart [Jphi; Jpsi]"


class NonOrthogonalityError(SingularityError):
    """rank [Jφᵀ P] < n: a tangent direction of the constraint surface is unactuated."""

    what = "non-orthogonality [Jphi^T Rbar P]"


class ForceSelectionError(NonOrthogonalityError):
    """The chosen tracked force rows (λ̂) leave [Jφᵀ R̄  P] singular."""


class PhaseError(FlatforceError):
    """A task's phases or switches are ill-formed (an unknown row, a phase that cannot be flat,
    a released row that is no output afterwards) or incompatible (a switch that would jump)."""


class ConstraintViolationError(FlatforceError):
    """The state left the constraint surface by more than allowed."""


def format_vector(x: np.ndarray, digits: int = 3) -> str:
    """Short text form of a vector for error messages."""
    return "[" + ", ".join(f"{v:.{digits}g}" for v in np.ravel(x)) + "]"
