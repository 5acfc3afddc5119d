"""Reference signals r(t) with exact first and second derivatives.

One module per kind; each class declares its YAML tag and spec and its compiled terms (see
:mod:`flatforce.law.signals.base`).  :data:`SIGNALS` maps every YAML ``type`` to its class.
"""

from .base import SIGNALS, Signal, as_signal, finite, from_spec
from .constant import Constant
from .hermite import Hermite
from .minimum_jerk import MinimumJerk
from .polynomial import Polynomial
from .sine import Sine
from .spline import Spline
from .sum import Sum


def signal_spec():
    """The config schema of a signal: the union of every registered kind's spec (built, with
    pydantic, on the first call)."""
    global _SIGNAL_SPEC
    if _SIGNAL_SPEC is None:
        from ...schema import tagged_union

        _SIGNAL_SPEC = tagged_union(SIGNALS)
        Sum.Spec.model_rebuild(_types_namespace={"SignalSpec": _SIGNAL_SPEC})
    return _SIGNAL_SPEC


_SIGNAL_SPEC = None


__all__ = [
    "SIGNALS", "Constant", "Hermite", "MinimumJerk", "Polynomial", "Signal", "signal_spec", "Sine", "Spline",
    "Sum", "as_signal", "finite", "from_spec",
]  # fmt: skip
