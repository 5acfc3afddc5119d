r"""The stop policy of a run: when it ends early, with which reason and message."""

from __future__ import annotations

from ..margins import MIN_MARGIN
from ..model.dynamics import PlantState
from .result import STOP_CHART, STOP_KKT, STOP_NAN, STOP_NONORTH, STOP_VIOLATION


class Stop(Exception):
    """Raised inside a run to end it: ``reason`` (a ``STOP_*`` of :mod:`.result`) and ``message``."""

    def __init__(self, reason: str, message: str):
        self.reason, self.message = reason, message
        super().__init__(message)


class StopPolicy:
    """When a run stops early, and why: a margin of the law below ``min_margin``, a singular
    KKT matrix, max |φ| above ``max_violation`` [m or rad], a non-finite state."""

    def __init__(self, min_margin: float = MIN_MARGIN, max_violation: float = 1e-3, min_kkt: float = 1e-14):
        self.min_margin, self.max_violation, self.min_kkt = float(min_margin), float(max_violation), min_kkt
        self._last = None  # (t, sign det chart, sign det split) of the previous sample

    def kkt(self, t: float, rc: float) -> None:
        if rc < self.min_kkt:
            raise Stop(STOP_KKT, f"t = {t:.6g} s: KKT matrix singular (rcond {rc:.3g}): constraint rows dependent")

    def sample(self, t: float, out, ps: PlantState, jumped: bool = False) -> None:
        """The checks at one sample; ``jumped``: the law's split matrix jumped since the last
        sample (a sliding contact reversed, J_eff with it), so a sign change of its determinant
        is no crossing."""
        rc_c, rc_s = out.rcond_chart, out.rcond_split
        sc, ss = out.det_sign_chart, out.det_sign_split
        last = self._last
        if jumped and last is not None:
            last = (last[0], last[1], ss)
        self._last = (t, sc, ss)
        if last is not None:  # a determinant that changed sign: the path crossed its singular set
            if sc != last[1]:
                raise Stop(STOP_CHART, f"det [Jphi; Jpsi] changed sign between t = {last[0]:.6g} and "
                                        f"{t:.6g} s: the path crossed the chart's singular set")  # fmt: skip
            if ss != last[2]:
                raise Stop(STOP_NONORTH, f"det [Jphi^T Rbar P] changed sign between t = {last[0]:.6g} and "
                                          f"{t:.6g} s: the path crossed the non-orthogonality singular set")  # fmt: skip
        if rc_c < self.min_margin:
            raise Stop(STOP_CHART, f"t = {t:.6g} s: chart [Jphi; Jpsi] margin {rc_c:.3g} < {self.min_margin:g}")
        if rc_s < self.min_margin:
            raise Stop(STOP_NONORTH, f"t = {t:.6g} s: [Jphi^T Rbar P] margin {rc_s:.3g} < {self.min_margin:g} (non-orthogonality)")
        worst = ps.violation
        if worst > self.max_violation:
            raise Stop(STOP_VIOLATION, f"t = {t:.6g} s: max |phi| = {worst:.3g} > {self.max_violation:g}")

    def non_finite(self, t: float) -> None:
        raise Stop(STOP_NAN, f"t = {t:.6g} s: state became non-finite")
