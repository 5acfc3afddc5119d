"""A rest-to-rest minimum-jerk move."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from ...errors import DimensionError
from ...kernels.signals import SIG_MINIMUM_JERK
from ...registry import lazy_spec
from .base import Signal, finite


class MinimumJerk(Signal, tag="minimum_jerk"):
    r"""Rest-to-rest minimum-jerk move from ``start`` to ``end`` over [t0, t0 + duration]:

        r = start + (end − start)(10s³ − 15s⁴ + 6s⁵),  s = (t − t0)/duration ∈ [0, 1],

    constant before and after (zero velocity and acceleration at both ends).
    """

    @lazy_spec
    def Spec():
        from pydantic import Field

        from ...schema import SpecModel

        class Spec(SpecModel):
            """Rest-to-rest move from start to end over [t0, t0 + duration] [s]."""

            type: Literal["minimum_jerk"]
            start: float
            end: float
            duration: Annotated[float, Field(gt=0)]
            t0: float = 0.0

        return Spec

    def __init__(self, start: float, end: float, duration: float, t0: float = 0.0):
        self.start, self.end = finite(start, "start"), finite(end, "end")
        self.duration, self.t0 = finite(duration, "duration"), finite(t0, "t0")
        if self.duration <= 0:
            raise DimensionError(f"minimum-jerk duration must be > 0, got {self.duration}")

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        T = self.duration
        s = np.clip((t - self.t0) / T, 0.0, 1.0)
        inside = ((t - self.t0) > 0) & ((t - self.t0) < T)
        d = self.end - self.start
        p = self.start + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
        dp = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / T * inside
        ddp = d * (60 * s - 180 * s**2 + 120 * s**3) / T**2 * inside
        return np.stack([p, dp, ddp])

    def compile(self):
        return [(SIG_MINIMUM_JERK, [self.start, self.end, self.duration, self.t0])]
