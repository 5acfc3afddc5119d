"""A polynomial in time."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Literal

import numpy as np

from ...errors import DimensionError
from ...kernels.signals import SIG_POLYNOMIAL
from ...registry import lazy_spec
from .base import Signal


class Polynomial(Signal, tag="polynomial"):
    r"""r(t) = Σ c_k t^k (coefficients in ascending powers)."""

    @lazy_spec
    def Spec():
        from pydantic import Field

        from ...schema import SpecModel

        class Spec(SpecModel):
            """Σ c_k t^k, coefficients in ascending powers."""

            type: Literal["polynomial"]
            coefficients: Annotated[list[float], Field(min_length=1)]

        return Spec

    def __init__(self, coefficients: Sequence[float]):
        c = np.asarray(coefficients, dtype=float).ravel()
        if c.size == 0 or not np.all(np.isfinite(c)):
            raise DimensionError(
                f"polynomial coefficients must be finite numbers, got {coefficients!r}"
            )
        self.poly = np.polynomial.Polynomial(c)
        P = np.polynomial.polynomial
        self._coef = (c, P.polyder(c, 1), P.polyder(c, 2))  # (r, ṙ, r̈: formed once, not per call)

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        polyval = np.polynomial.polynomial.polyval  # (Horner, as Polynomial's own call on its identity domain)
        return np.array([polyval(t, c) for c in self._coef])  # (3, *shape(t)), as np.stack

    def compile(self):
        c = self.poly.coef
        return [(SIG_POLYNOMIAL, [c.size, *c])]
