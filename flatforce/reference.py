r"""Reference trajectories ζ(t) = (ψ_ref(t), λ̂_ref(t)) with exact derivatives.

A :class:`Signal` is a scalar function of time [s] that returns its value and first
two derivatives; signals add (``Sine(...) + Constant(...)``).  A :class:`Reference`
names one signal per output row of ψ and per tracked force row of λ̂.

All signals accept a scalar time or an array of times.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from .errors import DimensionError, ReferenceSpecError
from .kernels.signals import (
    SIG_CONSTANT,
    SIG_MINIMUM_JERK,
    SIG_POLYNOMIAL,
    SIG_PPOLY,
    SIG_SINE,
    eval_rows,
    eval_rows_times,
)


class Signal:
    """A scalar reference r(t) with ṙ(t) and r̈(t)."""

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
        return Sum([self, as_signal(other)])

    __radd__ = __add__


def _finite(x, what: str) -> float:
    x = float(x)
    if not np.isfinite(x):
        raise DimensionError(f"{what} must be finite, got {x}")
    return x


class Constant(Signal):
    """r(t) = value."""

    def __init__(self, value: float):
        self.value = _finite(value, "constant value")

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        z = np.zeros_like(t)
        return np.stack([z + self.value, z, z])

    def compile(self):
        return [(SIG_CONSTANT, [self.value])]

    def __repr__(self):
        return f"Constant({self.value})"


class Sine(Signal):
    r"""r(t) = offset + amplitude · sin(2π f t + phase);  f in Hz, phase in rad."""

    def __init__(self, amplitude: float, frequency: float, offset: float = 0.0, phase: float = 0.0):
        self.amplitude = _finite(amplitude, "sine amplitude")
        self.frequency = _finite(frequency, "sine frequency")
        self.offset = _finite(offset, "sine offset")
        self.phase = _finite(phase, "sine phase")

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


class Polynomial(Signal):
    r"""r(t) = Σ c_k t^k (coefficients in ascending powers)."""

    def __init__(self, coefficients: Sequence[float]):
        c = np.asarray(coefficients, dtype=float).ravel()
        if c.size == 0 or not np.all(np.isfinite(c)):
            raise DimensionError(f"polynomial coefficients must be finite numbers, got {coefficients!r}")
        self.poly = np.polynomial.Polynomial(c)

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        return np.stack([self.poly(t), self.poly.deriv(1)(t), self.poly.deriv(2)(t)])

    def compile(self):
        c = self.poly.coef
        return [(SIG_POLYNOMIAL, [c.size, *c])]


class MinimumJerk(Signal):
    r"""Rest-to-rest minimum-jerk move from ``start`` to ``end`` over [t0, t0 + duration]:

        r = start + (end − start)(10s³ − 15s⁴ + 6s⁵),  s = (t − t0)/duration ∈ [0, 1],

    constant before and after (zero velocity and acceleration at both ends).
    """

    def __init__(self, start: float, end: float, duration: float, t0: float = 0.0):
        self.start, self.end = _finite(start, "start"), _finite(end, "end")
        self.duration, self.t0 = _finite(duration, "duration"), _finite(t0, "t0")
        if self.duration <= 0:
            raise DimensionError(f"minimum-jerk duration must be > 0, got {self.duration}")

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        T = self.duration
        s = np.clip((t - self.t0) / T, 0.0, 1.0)
        inside = ((t - self.t0) > 0) & ((t - self.t0) < T)
        d = self.end - self.start
        p = self.start + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
        dp = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / T * inside
        ddp = d * (60 * s - 180 * s**2 + 120 * s**3) / T**2 * inside
        return np.stack([p, dp, ddp])

    def compile(self):
        return [(SIG_MINIMUM_JERK, [self.start, self.end, self.duration, self.t0])]


class Spline(Signal):
    r"""Cubic spline through waypoints (tᵢ, rᵢ) (scipy ``CubicSpline``).

    ``bc_type="clamped"`` (default) starts and ends at rest; outside [t₀, t_N] the end
    value is held.
    """

    def __init__(self, times: Sequence[float], values: Sequence[float], bc_type: str = "clamped"):
        t = np.asarray(times, dtype=float)
        y = np.asarray(values, dtype=float)
        if t.ndim != 1 or t.shape != y.shape or t.size < 2:
            raise DimensionError(f"spline needs matching 1-D times and values (>= 2), got {t.shape} and {y.shape}")
        if not np.all(np.isfinite(t)) or not np.all(np.isfinite(y)):
            raise DimensionError("spline times and values must be finite")
        if np.any(np.diff(t) <= 0):
            raise DimensionError(f"spline times must increase strictly, got {t.tolist()}")
        self.spline = CubicSpline(t, y, bc_type=bc_type)
        self.t_range = (t[0], t[-1])

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, *self.t_range)
        inside = (t >= self.t_range[0]) & (t <= self.t_range[1])
        return np.stack([self.spline(tc), self.spline(tc, 1) * inside, self.spline(tc, 2) * inside])

    def compile(self):
        x, c = self.spline.x, self.spline.c  # PPoly: c[k, i] multiplies (t − x_i)^(3 − k)
        return [(SIG_PPOLY, [c.shape[1], *x, *c.ravel()])]


class Sum(Signal):
    """r(t) = Σ rᵢ(t)."""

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


def as_signal(x) -> Signal:
    """A number becomes a :class:`Constant`; a Signal stays itself."""
    if isinstance(x, Signal):
        return x
    if isinstance(x, (int, float, np.floating, np.integer)):
        return Constant(float(x))
    raise ReferenceSpecError(f"not a reference signal: {x!r}")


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
