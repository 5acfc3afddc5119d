"""A cubic spline through waypoints."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Literal

import numpy as np

from ...errors import DimensionError
from ...kernels.signals import SIG_PPOLY
from ...registry import lazy_spec
from .base import Signal


class Spline(Signal, tag="spline"):
    r"""Cubic spline through waypoints (tᵢ, rᵢ) (scipy ``CubicSpline``).

    ``bc_type="clamped"`` (default) starts and ends at rest; outside [t₀, t_N] the end
    value is held.
    """

    @lazy_spec
    def Spec():
        from pydantic import Field

        from ...schema import SpecModel

        class Spec(SpecModel):
            """Cubic spline through (times, values); clamped ends by default."""

            type: Literal["spline"]
            times: Annotated[list[float], Field(min_length=2)]
            values: Annotated[list[float], Field(min_length=2)]
            bc_type: Literal["clamped", "natural", "not-a-knot"] = "clamped"

        return Spec

    def __init__(self, times: Sequence[float], values: Sequence[float], bc_type: str = "clamped"):
        t = np.asarray(times, dtype=float)
        y = np.asarray(values, dtype=float)
        if t.ndim != 1 or t.shape != y.shape or t.size < 2:
            raise DimensionError(
                f"spline needs matching 1-D times and values (>= 2), got {t.shape} and {y.shape}"
            )
        if not np.all(np.isfinite(t)) or not np.all(np.isfinite(y)):
            raise DimensionError("spline times and values must be finite")
        if np.any(np.diff(t) <= 0):
            raise DimensionError(f"spline times must increase strictly, got {t.tolist()}")
        from scipy.interpolate import CubicSpline  # on use: scipy.interpolate costs 0.2 s to import

        self.spline = CubicSpline(t, y, bc_type=bc_type)
        self.t_range = (t[0], t[-1])

    @classmethod
    def pchip(cls, times, values) -> Spline:
        """A shape-preserving piecewise cubic through the points (scipy ``PchipInterpolator``: C¹,
        no overshoot between samples, so a force that stays ≥ 0 at the samples stays ≥ 0)."""
        from scipy.interpolate import PchipInterpolator

        sig = cls(times, values)
        sig.spline = PchipInterpolator(np.asarray(times, float), np.asarray(values, float))
        return sig

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, *self.t_range)
        inside = (t >= self.t_range[0]) & (t <= self.t_range[1])
        return np.stack([self.spline(tc), self.spline(tc, 1) * inside, self.spline(tc, 2) * inside])

    def compile(self):
        x, c = self.spline.x, self.spline.c  # PPoly: c[k, i] multiplies (t − x_i)^(3 − k)
        return [(SIG_PPOLY, [c.shape[1], *x, *c.ravel()])]
