r"""Reference trajectories ζ(t) = (ψ_ref(t), λ̂_ref(t)) with exact derivatives.

A :class:`Reference` names one signal (:mod:`flatforce.law.signals`) per output row of ψ and per
tracked force row of λ̂; :meth:`Reference.bind` orders them as a system's rows, and the
:class:`BoundReference` it returns evaluates all compiled rows in one kernel call, at a
scalar time or over an array of times.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ReferenceSpecError
from ..kernels.signals import eval_rows, eval_rows_times
from .signals import (  # noqa: F401 (re-exported: flatforce.law.reference.Sine ...)
    Constant,
    Hermite,
    MinimumJerk,
    Polynomial,
    Signal,
    Sine,
    Spline,
    Sum,
    as_signal,
)


@dataclass
class ReferenceSample:
    r"""ζ and its derivatives at time(s) t: ψ_ref, ψ̇_ref, ψ̈_ref and λ̂_ref.

    For a scalar t each is a vector (rows); for an array of T times each is (T, rows).
    """

    t: float | np.ndarray
    psi: np.ndarray
    dpsi: np.ndarray
    ddpsi: np.ndarray
    lam: np.ndarray


class Reference:
    r"""ζ(t) = (ψ_ref(t), λ̂_ref(t)): one signal per output row and per tracked force row.

    Args:
        outputs: output row name → signal (or number) [m, rad].
        forces: tracked constraint row name → signal (or number) [N, N·m].
    """

    def __init__(self, outputs: Mapping[str, Signal | float], forces: Mapping[str, Signal | float] | None = None):
        self.outputs = {k: as_signal(s) for k, s in outputs.items()}
        self.forces = {k: as_signal(s) for k, s in (forces or {}).items()}

    def bind(self, output_rows: Sequence[str], force_rows: Sequence[str]) -> BoundReference:
        """Order the signals as the system's rows; every row needs exactly one signal."""
        for what, given, want, hint in (
            ("outputs", self.outputs, list(output_rows), "output rows of psi"),
            ("forces", self.forces, list(force_rows), "tracked force rows (lambda_hat)"),
        ):
            missing = [r for r in want if r not in given]
            extra = [r for r in given if r not in want]
            if missing or extra:
                parts = []
                if missing:
                    parts.append(f"no signal for {missing}")
                if extra:
                    parts.append(f"signals for rows that are not {hint}: {extra}")
                raise ReferenceSpecError(
                    f"reference {what}: " + "; ".join(parts) + f" (the {hint} are {want or 'none'})"
                )
        return BoundReference([self.outputs[r] for r in output_rows], [self.forces[r] for r in force_rows])


def compile_signals(signals: Sequence[Signal]):
    """Tables of the compiled reference: (rows (k + 1), ext (k), terms (t × 2), params);
    ``ext[i]`` marks a row whose signal does not compile (evaluated in Python)."""
    rows, ext, terms, pars = [0], [], [], []
    off = 0
    for sig in signals:
        c = sig.compile()
        ext.append(c is None)
        for kind, par in c or []:
            par = np.asarray(par, dtype=float).ravel()
            terms.append((kind, off))
            pars.append(par)
            off += par.size
        rows.append(len(terms))
    return (np.array(rows, dtype=np.int64), np.array(ext, dtype=np.int64),
            np.array(terms, dtype=np.int64).reshape(-1, 2),
            np.concatenate(pars) if pars else np.zeros(0))  # fmt: skip


class BoundReference:
    """A :class:`Reference` with signals in the system's row order: ψ rows, then λ̂ rows.

    ``ref(t)`` for a scalar t evaluates every compiled row in one kernel call; for an
    array of times, one call over the whole grid.  Rows whose signal is a user's own
    Python :class:`Signal` are evaluated by its ``derivatives``.
    """

    def __init__(self, psi: Sequence[Signal], lam: Sequence[Signal]):
        self.psi, self.lam = list(psi), list(lam)
        self.signals = self.psi + self.lam
        self.tables = compile_signals(self.signals)
        self.external = [i for i, e in enumerate(self.tables[1]) if e]

    def fill(self, t: float, out: np.ndarray) -> None:
        """out (3, rows) = (value, rate, acceleration) of every row at the scalar time t [s]."""
        rows, ext, terms, par = self.tables
        eval_rows(t, rows, ext, terms, par, out)
        for i in self.external:
            out[:, i] = self.signals[i].derivatives(float(t))

    def sample(self, t) -> np.ndarray:
        """(3, rows) at a scalar t, or (T, 3, rows) at an array of times."""
        t_arr = np.asarray(t, dtype=float)
        k = len(self.signals)
        if t_arr.ndim == 0:
            out = np.zeros((3, k))
            self.fill(float(t_arr), out)
            return out
        flat = t_arr.ravel()
        out = np.zeros((flat.size, 3, k))
        rows, ext, terms, par = self.tables
        eval_rows_times(flat, rows, ext, terms, par, out)
        for i in self.external:
            out[:, :, i] = self.signals[i].derivatives(flat).T
        return out.reshape(*t_arr.shape, 3, k)

    def __call__(self, t) -> ReferenceSample:
        S = self.sample(t)
        m = len(self.psi)
        P, L = S[..., :m], S[..., m:]
        return ReferenceSample(t, P[..., 0, :], P[..., 1, :], P[..., 2, :], L[..., 0, :])
