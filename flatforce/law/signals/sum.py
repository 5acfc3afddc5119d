"""The sum of signals."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

from ...registry import lazy_spec
from .base import Signal, as_signal, from_spec


class Sum(Signal, tag="sum"):
    """r(t) = Σ rᵢ(t)."""

    @lazy_spec
    def Spec():
        from ...schema import SpecModel

        class Spec(SpecModel):
            """Σ of the listed signals (numbers are constants); the union of every kind's spec is
            filled in when the package has registered them all (:mod:`flatforce.law.signals`)."""

            type: Literal["sum"]
            terms: list[SignalSpec]  # noqa: F821 (resolved by model_rebuild)

        return Spec

    @classmethod
    def from_spec(cls, spec):
        return cls([from_spec(s) for s in spec.terms])

    def __init__(self, terms: Sequence[Signal]):
        self.terms = []
        for s in terms:
            self.terms += s.terms if isinstance(s, Sum) else [as_signal(s)]

    def derivatives(self, t):
        return sum(s.derivatives(t) for s in self.terms)

    def compile(self):
        out = []
        for s in self.terms:
            c = s.compile()
            if c is None:
                return None
            out += c
        return out
