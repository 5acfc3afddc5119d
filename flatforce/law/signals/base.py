r"""The interface every reference signal has, and the registry of kinds.

A :class:`Signal` is a scalar function of time r(t) [s → m, rad, N or N·m] that returns its
value and first two derivatives, at a scalar time or an array of times; signals add
(``Sine(...) + Constant(...)``).

**One place per kind.**  A kind is one class in its own module of this package, defined
with ``class …(Signal, tag="sine")`` and its pydantic ``Spec`` (a
:class:`~flatforce.registry.lazy_spec`: its YAML keys, read by config through :data:`SIGNALS`).  It implements ``derivatives`` and, for the compiled
reference, ``compile`` (its terms in :mod:`flatforce.kernels.signals`; None: Python).
"""

from __future__ import annotations


import numpy as np

from ...errors import DimensionError, ReferenceSpecError
from ...registry import Kind, Registry

SIGNALS = Registry("signal")
"""The registered kinds: YAML ``type`` tag → class."""


class Signal(Kind):
    """A scalar reference r(t) with ṙ(t) and r̈(t)."""

    registry = SIGNALS

    def derivatives(self, t) -> np.ndarray:
        """Array (3, *shape(t)): r, ṙ, r̈ at t [s]."""
        raise NotImplementedError

    def __call__(self, t):
        return self.derivatives(t)[0]

    def compile(self):
        """The terms ``[(kind, params), ...]`` of the compiled reference
        (:mod:`flatforce.kernels.signals`), or None (the default) to evaluate this signal
        in Python."""
        return None

    def __add__(self, other) -> Signal:
        return SIGNALS["sum"]([self, as_signal(other)])

    __radd__ = __add__


def finite(x, what: str) -> float:
    """x as a float; a DimensionError naming ``what`` when it is NaN or infinite."""
    x = float(x)
    if not np.isfinite(x):
        raise DimensionError(f"{what} must be finite, got {x}")
    return x


def as_signal(x) -> Signal:
    """A number becomes a :class:`~flatforce.law.signals.Constant`; a Signal stays itself."""
    if isinstance(x, Signal):
        return x
    if isinstance(x, (int, float, np.floating, np.integer)):
        return SIGNALS["constant"](float(x))
    raise ReferenceSpecError(f"not a reference signal: {x!r}")


def from_spec(spec) -> Signal:
    """The signal a validated config spec (or a plain number: a constant) describes."""
    if isinstance(spec, (int, float)):
        return SIGNALS["constant"](float(spec))
    return SIGNALS.from_spec(spec)
