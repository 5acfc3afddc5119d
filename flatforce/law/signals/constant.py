"""A constant reference."""

from __future__ import annotations

from typing import Literal

import numpy as np

from ...kernels.signals import SIG_CONSTANT
from ...registry import lazy_spec
from .base import Signal, finite


class Constant(Signal, tag="constant"):
    """r(t) = value."""

    @lazy_spec
    def Spec():
        from ...schema import SpecModel

        class Spec(SpecModel):
            type: Literal["constant"]
            value: float

        return Spec

    def __init__(self, value: float):
        self.value = finite(value, "constant value")

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        z = np.zeros_like(t)
        return np.stack([z + self.value, z, z])

    def compile(self):
        return [(SIG_CONSTANT, [self.value])]

    def __repr__(self):
        return f"Constant({self.value})"
