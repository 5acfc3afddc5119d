"""A quintic Hermite through values, rates and accelerations: C², exact at its samples."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Literal

import numpy as np

from ...errors import DimensionError
from ...kernels.signals import SIG_PPOLYK
from ...registry import lazy_spec
from .base import Signal


class Hermite(Signal, tag="hermite"):
    r"""The piecewise quintic through (tᵢ, rᵢ, ṙᵢ, r̈ᵢ) (scipy ``BPoly.from_derivatives``): on
    each [tᵢ, tᵢ₊₁] the one quintic with those values, rates and accelerations at both ends, so
    r, ṙ and r̈ are continuous and exact at every sample (C²; its third derivative may jump).
    Outside [t₀, t_N] the end value is held.

    The reference of an atlas chart carried over from the plan in the reference chart is one
    (:mod:`flatforce.planning.atlas`): ψ_c(q_plan), Jψ_c v_plan, Jψ_c a_plan + J̇ψ_c v_plan.
    """

    @lazy_spec
    def Spec():
        from pydantic import Field

        from ...schema import SpecModel

        class Spec(SpecModel):
            """Quintic Hermite through (times, values, rates, accelerations)."""

            type: Literal["hermite"]
            times: Annotated[list[float], Field(min_length=2)]
            values: Annotated[list[float], Field(min_length=2)]
            rates: Annotated[list[float], Field(min_length=2)]
            accelerations: Annotated[list[float], Field(min_length=2)]

        return Spec

    def __init__(self, times: Sequence[float], values: Sequence[float], rates: Sequence[float],
                 accelerations: Sequence[float]):  # fmt: skip
        t = np.asarray(times, dtype=float)
        y = np.stack([np.asarray(a, dtype=float) for a in (values, rates, accelerations)], axis=1) \
            if len({np.shape(a) for a in (times, values, rates, accelerations)}) == 1 else None
        if t.ndim != 1 or t.size < 2 or y is None:
            raise DimensionError(f"hermite needs matching 1-D times, values, rates and accelerations (>= 2), got "
                                 f"{[np.shape(a) for a in (times, values, rates, accelerations)]}")  # fmt: skip
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise DimensionError("hermite times, values, rates and accelerations must be finite")
        if np.any(np.diff(t) <= 0):
            raise DimensionError("hermite times must increase strictly")
        from scipy.interpolate import BPoly, PPoly

        self.poly = PPoly.from_bernstein_basis(BPoly.from_derivatives(t, y))
        self.t_range = (t[0], t[-1])

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, *self.t_range)
        inside = (t >= self.t_range[0]) & (t <= self.t_range[1])
        return np.stack([self.poly(tc), self.poly(tc, 1) * inside, self.poly(tc, 2) * inside])

    def compile(self):
        x, c = self.poly.x, self.poly.c  # c[j, i] multiplies (t − x_i)^(k − j)
        return [(SIG_PPOLYK, [c.shape[1], c.shape[0] - 1, *x, *c.ravel()])]

    def __repr__(self):
        return f"Hermite({self.poly.x.size} samples on [{self.t_range[0]:g}, {self.t_range[1]:g}] s)"
