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


class Signal:
    """A scalar reference r(t) with ṙ(t) and r̈(t)."""

    def derivatives(self, t) -> np.ndarray:
        """Array (3, *shape(t)): r, ṙ, r̈ at t [s]."""
        raise NotImplementedError

    def __call__(self, t):
        return self.derivatives(t)[0]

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


class Sum(Signal):
    """r(t) = Σ rᵢ(t)."""

    def __init__(self, terms: Sequence[Signal]):
        self.terms = []
        for s in terms:
            self.terms += s.terms if isinstance(s, Sum) else [as_signal(s)]

    def derivatives(self, t):
        return sum(s.derivatives(t) for s in self.terms)


def as_signal(x) -> Signal:
    """A number becomes a :class:`Constant`; a Signal stays itself."""
    if isinstance(x, Signal):
        return x
    if isinstance(x, (int, float, np.floating, np.integer)):
        return Constant(float(x))
    raise ReferenceSpecError(f"not a reference signal: {x!r}")


@dataclass
class ReferenceSample:
    r"""ζ and its derivatives at time(s) t: ψ_ref, ψ̇_ref, ψ̈_ref, λ̂_ref, dλ̂_ref/dt.

    For a scalar t each is a vector (rows); for an array of T times each is (T, rows).
    """

    t: float | np.ndarray
    psi: np.ndarray
    dpsi: np.ndarray
    ddpsi: np.ndarray
    lam: np.ndarray
    dlam: np.ndarray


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


class BoundReference:
    """A :class:`Reference` with signals in the system's row order."""

    def __init__(self, psi: Sequence[Signal], lam: Sequence[Signal]):
        self.psi, self.lam = list(psi), list(lam)

    def __call__(self, t) -> ReferenceSample:
        t_arr = np.asarray(t, dtype=float)
        shape = t_arr.shape

        def stack(signals):
            if not signals:
                return np.zeros((3, *shape, 0))
            return np.stack([s.derivatives(t_arr) for s in signals], axis=-1)

        P = stack(self.psi)
        L = stack(self.lam)
        return ReferenceSample(t, P[0], P[1], P[2], L[0], L[1])
