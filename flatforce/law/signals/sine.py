"""A sinusoidal reference."""

from __future__ import annotations

from typing import Literal

import numpy as np

from ...kernels.signals import SIG_SINE
from ...registry import lazy_spec
from .base import Signal, finite


class Sine(Signal, tag="sine"):
    r"""r(t) = offset + amplitude · sin(2π f t + phase);  f in Hz, phase in rad."""

    @lazy_spec
    def Spec():
        from ...schema import SpecModel

        class Spec(SpecModel):
            """offset + amplitude sin(2π frequency t + phase); frequency [Hz], phase [rad]."""

            type: Literal["sine"]
            amplitude: float
            frequency: float
            offset: float = 0.0
            phase: float = 0.0

        return Spec

    def __init__(self, amplitude: float, frequency: float, offset: float = 0.0, phase: float = 0.0):
        self.amplitude = finite(amplitude, "sine amplitude")
        self.frequency = finite(frequency, "sine frequency")
        self.offset = finite(offset, "sine offset")
        self.phase = finite(phase, "sine phase")

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        w = 2 * np.pi * self.frequency
        s, c = np.sin(w * t + self.phase), np.cos(w * t + self.phase)
        a = self.amplitude
        return np.stack([self.offset + a * s, a * w * c, -a * w * w * s])

    def compile(self):
        return [(SIG_SINE, [self.amplitude, self.frequency, self.offset, self.phase])]

    def __repr__(self):
        return f"Sine(amplitude={self.amplitude}, frequency={self.frequency}, offset={self.offset}, phase={self.phase})"
