"""The building blocks of the config schema that the kinds of functions and signals share.

Every spec is a pydantic model that forbids unknown keys and non-finite numbers.  A kind of
holonomic function (:mod:`flatforce.model.functions`) or reference signal (:mod:`flatforce.law.signals`)
declares its own spec next to its class; :func:`tagged_union` makes the ``type:``-discriminated
union the config reads.
"""

from __future__ import annotations

import math
from typing import Annotated, Union

from pydantic import BaseModel, ConfigDict, Field, model_validator


class SpecModel(BaseModel):
    """Base of every config section: unknown keys and NaN/inf are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=False)


Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class FunctionSpecModel(SpecModel):
    """Base of the holonomic functions' specs: ``period`` [m or rad] of an output whose value
    wraps (an angle: 2π), one for every row or one per row (null: that row does not wrap)."""

    period: Annotated[float, Field(gt=0)] | list[Annotated[float, Field(gt=0)] | None] | None = None


class RotationSpec(SpecModel):
    """A rotation: exactly one of rpy [rad], rpy_deg [deg], quaternion (x, y, z, w) or a 3×3
    matrix.  An rpy angle above 2π in magnitude is refused (degrees given as radians)."""

    rpy: Vec3 | None = None
    rpy_deg: Vec3 | None = None
    quaternion: Annotated[list[float], Field(min_length=4, max_length=4)] | None = None
    matrix: list[Vec3] | None = None

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("rpy", "rpy_deg", "quaternion", "matrix") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of rpy, rpy_deg, quaternion, matrix (got {given or 'none'})")
        if self.rpy is not None and max(abs(a) for a in self.rpy) > 2 * math.pi:
            raise ValueError(f"rpy {self.rpy} is in radians and has an angle above 2 pi; for degrees write rpy_deg: {self.rpy}")
        return self

    def value(self):
        if self.rpy_deg is not None:
            return [math.radians(a) for a in self.rpy_deg]
        return self.rpy if self.rpy is not None else (self.quaternion if self.quaternion is not None else self.matrix)


class SoleSpec(SpecModel):
    """A rectangular sole in the sole frame [m]: x: [x_min, x_max], y: [y_min, y_max]."""

    x: Annotated[list[float], Field(min_length=2, max_length=2)]
    y: Annotated[list[float], Field(min_length=2, max_length=2)]


def tagged_union(kinds):
    """The pydantic union of the specs of registered kinds (``{tag: class}``), told apart by
    their ``type`` key."""
    specs = tuple(k.Spec for k in kinds.values())
    return Annotated[Union[specs], Field(discriminator="type")]  # noqa: UP007 (a runtime tuple)
