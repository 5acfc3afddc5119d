r"""The singularity margin: one metric, one default, used by structure, controller,
simulate and ``flatforce check``.

The law (2.12) solves two n × n systems, the chart [Jφ; Jψ] and [Jφᵀ R̄  P]
(non-orthogonality).  Each one's margin is its reciprocal 1-norm condition number
rcond₁ = 1 / (‖A‖₁ ‖A⁻¹‖₁) as LAPACK estimates it (:func:`flatforce.linalg.rcond`): 1 is
perfect, 0 singular, and a margin m amplifies relative errors of the right-hand side by
up to 1/m.  Below :data:`MIN_MARGIN` a state counts as singular: the controller raises,
a simulation stops, a check fails.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Default smallest margin (rcond₁) of the chart and of [Jφᵀ R̄  P].
MIN_MARGIN = 1e-6


@dataclass(frozen=True)
class Margins:
    """The two margins of the law at one state (rcond₁, see the module docstring)."""

    chart: float
    split: float

    def ok(self, min_margin: float = MIN_MARGIN) -> bool:
        return self.chart >= min_margin and self.split >= min_margin
