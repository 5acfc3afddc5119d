r"""The stop policy of a run: when it ends early, with which reason and message."""

from __future__ import annotations

import numpy as np

from ..kernels.checks import output_checks
from ..margins import MIN_MARGIN
from ..model.dynamics import PlantState
from .result import STOP_CHART, STOP_DIVERGED, STOP_KKT, STOP_NAN, STOP_NONORTH, STOP_OUTPUT_JUMP, STOP_VIOLATION

#: the default bound on |e| of an output row: this many times the larger of the reference's span over
#: the run, the row's initial error and ERROR_FLOOR [m or rad]
ERROR_SCALE, ERROR_FLOOR = 10.0, 0.1
_NONE, _NO_ROWS, _NAN = np.zeros(0), np.zeros(0, np.int64), np.full(1, np.nan)  # (a check not watched)


class Stop(Exception):
    """Raised inside a run to end it: ``reason`` (a ``STOP_*`` of :mod:`.result`) and ``message``."""

    def __init__(self, reason: str, message: str):
        self.reason, self.message = reason, message
        super().__init__(message)


class StopPolicy:
    """When a run stops early, and why: a margin of the law below ``min_margin``, a singular
    KKT matrix, max |φ| above ``max_violation`` [m or rad], a non-finite state; and, once told
    what to watch, an angle output through its cut (:meth:`watch_outputs`) or an output's error
    past ``max_error`` (:meth:`watch_error`)."""

    def __init__(self, min_margin: float = MIN_MARGIN, max_violation: float = 1e-3, min_kkt: float = 1e-14,
                 max_error="auto"):  # fmt: skip
        self.min_margin, self.max_violation, self.min_kkt = float(min_margin), float(max_violation), min_kkt
        self.max_error = max_error  # "auto", a number [m or rad], {row: number}, or None (no bound)
        self._pending = None  # (reference, duration, rows) of watch_error, until the first sample fixes the bounds
        self._errors = None  # (bounds (an array over the rows), rows)
        self._last = None  # (t, sign det chart, sign det split) of the previous sample
        self._watch = None  # (output indices, their half ranges, their names) of bounded rows without a period
        self._psi = None  # (ψ, [t]) of the last sample checked, filled in place (checks)

    def watch_outputs(self, system) -> None:
        """Stop when a bounded output row without a period (an atan2 angle, a log3 row) jumps by
        more than half its range between two samples: it went through its cut, and its error
        with it (:func:`jump_message`)."""
        if not hasattr(system, "output_ranges"):
            return  # (a controller of another kind: nothing to watch)
        rng = system.output_ranges
        idx = np.flatnonzero((rng > 0) & ~(system.output_periods > 0))
        self._watch = (idx.astype(np.int64), rng[idx] / 2, [system.output_rows[i] for i in idx]) if idx.size else None

    def restart(self) -> None:
        """Forget the last sample's determinant signs: the law was re-formed (its chart and split
        are new, so a sign change from the old ones is no crossing)."""
        self._last = None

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
        self.check_outputs(t, out)
        worst = ps.violation
        if worst > self.max_violation:
            raise Stop(STOP_VIOLATION, f"t = {t:.6g} s: max |phi| = {worst:.3g} > {self.max_violation:g}")

    def check_outputs(self, t, out) -> None:
        """The output checks of one sample (t, the law's output): an angle through its cut
        (:meth:`watch_outputs`), an error past its bound (:meth:`watch_error`), each when watched
        (compiled: :func:`~flatforce.kernels.checks.output_checks`, its arrays :meth:`checks`)."""
        if self._pending is not None:
            self._bounds(t, np.asarray(out.e))
        if self._watch is None and self._errors is None:
            return
        psi = np.asarray(out.psi, float) if self._watch is not None else _NONE
        e = np.asarray(out.e, float) if self._errors is not None else _NONE
        self.raise_for(output_checks(psi, *self.checks(psi.size), t, e, self.error_bounds()), t, psi, e)

    def checks(self, n_psi: int) -> tuple:
        """The arrays of :func:`~flatforce.kernels.checks.output_checks` after ψ: ψ of the last
        sample checked, its time (NaN before the first), the watched rows, their half ranges;
        empty where nothing is watched (the error bounds: :meth:`error_bounds`)."""
        w = self._watch
        if w is None:
            return _NONE, _NAN, _NO_ROWS, _NONE  # (nothing watched: the kernel writes none of them)
        if self._psi is None or self._psi[0].size != n_psi:
            self._psi = (np.zeros(n_psi), np.full(1, np.nan))
        return (*self._psi, w[0], w[1])

    def error_bounds(self):
        """The error bounds of :func:`~flatforce.kernels.checks.output_checks` (empty: none), or
        None while they wait for the first sample."""
        if self._pending is not None:
            return None
        return self._errors[0] if self._errors is not None else _NONE

    def raise_for(self, code: int, t, psi, e) -> None:
        """The stop of an output check's ``code`` at t (k + 1: watched row k jumped from the last
        sample checked, whose ψ and time the check left as they were; −(k + 1): error row k past
        its bound; 0: none), with the sample's ψ and e."""
        if code > 0:
            w, (prev, prev_t) = self._watch, self._psi
            i = int(w[0][code - 1])
            raise Stop(STOP_OUTPUT_JUMP, jump_message(w[2][code - 1], float(psi[i] - prev[i]), 2 * float(w[1][code - 1]),
                                                      float(prev_t[0]), t))  # fmt: skip
        if code < 0:
            bounds, rows = self._errors
            k = -code - 1
            raise Stop(STOP_DIVERGED, f"t = {t:.6g} s: |e[{rows[k]}]| = {abs(float(e[k])):.4g} > {float(bounds[k]):.4g}: "
                                      f"the run left its reference (simulation.max_error; the default is {ERROR_SCALE:g} "
                                      f"x the larger of the reference's span, the initial error and {ERROR_FLOOR:g})")  # fmt: skip

    def watch_error(self, controller, duration: float) -> None:
        """Stop with ``diverged`` when an output's |e| passes its bound: ``max_error`` per row, or
        by default (``"auto"``) ERROR_SCALE × max(the reference's span over the run, the row's
        initial |e|, ERROR_FLOOR) [m or rad], fixed at the first sample.  A run that has left its
        task says so instead of ending ``completed``."""
        sysm, ref = getattr(controller, "system", None), getattr(controller, "reference", None)
        if self.max_error is None or sysm is None or not getattr(sysm, "output_rows", None):
            return
        self._pending = (ref, float(duration), list(sysm.output_rows))

    def _bounds(self, t0, e) -> None:
        ref, duration, rows = self._pending
        me, m = self.max_error, len(rows)
        if isinstance(me, dict):
            bounds = np.array([float(me.get(r, np.inf)) for r in rows])
        elif me != "auto":
            bounds = np.full(m, float(me))
        else:
            span = np.zeros(m)
            if callable(ref):
                try:
                    psi = np.atleast_2d(ref(t0 + np.linspace(0.0, duration, 201)).psi).reshape(201, m)
                    span = np.nanmax(psi, axis=0) - np.nanmin(psi, axis=0)
                except Exception:  # a reference that cannot be sampled ahead: the floor and the start
                    pass
            bounds = ERROR_SCALE * np.maximum.reduce([span, np.abs(e), np.full(m, ERROR_FLOOR)])
        self._pending, self._errors = None, (np.asarray(bounds, float), rows)

    def non_finite(self, t: float) -> None:
        raise Stop(STOP_NAN, f"t = {t:.6g} s: state became non-finite")


def jump_message(row: str, jump: float, width: float, t0: float, t1: float) -> str:
    """Why a run stopped at an output row's jump (an angle through its cut)."""
    return (f"output {row} jumped by {jump:.4g} between t = {t0:.6g} and {t1:.6g} s, more than half its range "
            f"{width:.6g}: an angle through its cut, whose error jumps with it; give the output period: {width!r} "
            f"(its error is then taken modulo the period)")
