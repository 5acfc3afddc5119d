r"""The flat structure at a configuration: rank conditions, R̄/R̂, singularity margins.

Two matrices decide everything (section 2 of the paper):

* the chart  [Jφ; Jψ]  (n × n): (φ, ψ) must be local coordinates of configuration
  space (footnote 2);
* non-orthogonality:  rank [Jφᵀ P] = n, i.e. [Jφᵀ R̄  P] (n × n) nonsingular (2.6).

Choosing R̄ (2.7).  With N a basis of the left null space of P, [Jφᵀ R̄  P] is
nonsingular iff the (n − l) × (n − l) matrix Nᵀ Jφᵀ R̄ is.  R̄ therefore picks n − l
columns of K = Nᵀ Jφᵀ ((n − l) × r): column-pivoted QR picks the best-conditioned ones,
the remaining r − n + l rows form R̂ and their forces λ̂ are tracked.

Margins are the one singularity measure of the package (:mod:`flatforce.margins`):
rcond₁ = 1 / (‖A‖₁ ‖A⁻¹‖₁) as LAPACK estimates it, the number the controller checks at
every step.  The singular values are reported beside them (ranks, worst directions).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg

from ..errors import (
    ChartSingularError,
    DimensionError,
    ForceSelectionError,
    NonOrthogonalityError,
    UnknownNameError,
    format_vector,
)

from ..linalg import rcond as _rcond1
from ..margins import MIN_MARGIN

#: The threshold below which a matrix counts as singular (= :data:`flatforce.margins.MIN_MARGIN`).
SINGULAR_TOL = MIN_MARGIN


@dataclass(frozen=True)
class ForceSplit:
    r"""λ = R̄ λ̄ + R̂ λ̂  (2.7): which constraint rows follow (λ̄) and which are tracked (λ̂).

    Attributes:
        rbar: indices of the n − l rows in λ̄ (determined by the dynamics).
        rhat: indices of the r − n + l rows in λ̂ (tracked, set by the reference).
        rows: all constraint row names.
    """

    rbar: tuple[int, ...]
    rhat: tuple[int, ...]
    rows: tuple[str, ...]

    @property
    def bar_names(self) -> list[str]:
        return [self.rows[i] for i in self.rbar]

    @property
    def hat_names(self) -> list[str]:
        return [self.rows[i] for i in self.rhat]

    @cached_property
    def Rbar(self) -> np.ndarray:
        """r × (n − l) columns of the identity (read-only, made once)."""
        return _identity_columns(len(self.rows), self.rbar)

    @cached_property
    def Rhat(self) -> np.ndarray:
        """r × (r − n + l) columns of the identity (read-only, made once)."""
        return _identity_columns(len(self.rows), self.rhat)


def _identity_columns(r: int, cols) -> np.ndarray:
    out = np.eye(r)[:, list(cols)]
    out.flags.writeable = False
    return out


def _rcond(s: np.ndarray) -> float:
    return float(s[-1] / s[0]) if s.size and s[0] > 0 else (1.0 if s.size == 0 else 0.0)


def _direction(vec: np.ndarray, names: Sequence[str]) -> dict[str, float]:
    """The largest components of a (null) direction, by name."""
    order = np.argsort(-np.abs(vec))
    return {names[i]: float(vec[i]) for i in order if abs(vec[i]) > 1e-3 * np.abs(vec).max()}


def _fmt_dir(d: dict[str, float]) -> str:
    return ", ".join(f"{k}: {v:+.3f}" for k, v in list(d.items())[:8])


def choose_split(
    J_phi: np.ndarray,
    actuation,
    rows: Sequence[str],
    controlled: Sequence[str] | None = None,
    tol: float = SINGULAR_TOL,
    allowed: Sequence[int] | None = None,
    alternatives: Sequence[tuple[str, np.ndarray]] = (),
) -> ForceSplit:
    r"""Choose R̄/R̂ at a configuration (or check the user's choice of tracked rows).

    Args:
        J_phi: r × n constraint Jacobian at the configuration.
        actuation: the :class:`~flatforce.model.actuation.Actuation`.
        rows: constraint row names.
        controlled: names of the rows to track (λ̂), or None for the automatic choice.
        allowed: for the automatic choice, the indices of the rows R̄ may use (a task keeps
            R̄ across its switches: only rows that stay constraints); default all.
        alternatives: (label, J_force) pairs, r × n force Jacobians R̄ must keep regular as
            well: a sliding contact's J_eff = Jφ − μσ ŝᵀJ_p for the directions ŝ it will slide
            in (its force columns turn with ŝ).  The automatic choice then takes the rows whose
            smallest rcond over Jφ and every alternative is the largest.

    Raises:
        ForceSelectionError: the named rows leave Nᵀ Jφᵀ R̄ singular.
        NonOrthogonalityError: no choice works (rank [Jφᵀ P] < n).
        DimensionError / UnknownNameError: wrong count or unknown names.
    """
    r, n = J_phi.shape
    l = actuation.l
    m_bar = n - l
    rows = tuple(rows)
    K = actuation.null.T @ J_phi.T  # (n - l) x r
    if controlled is not None:
        idx = []
        for name in controlled:
            if name not in rows:
                raise UnknownNameError("constraint row", name, rows, "controlled_forces")
            if rows.index(name) in idx:
                raise DimensionError(f"controlled_forces: row {name!r} listed twice")
            idx.append(rows.index(name))
        if len(idx) != r - m_bar:
            raise DimensionError(
                f"controlled_forces names {len(idx)} rows; exactly r - n + l = {r} - {n} + {l} = "
                f"{r - m_bar} force rows can be tracked"
            )
        rbar = tuple(i for i in range(r) if i not in idx)
        for label, Jf in alternatives if m_bar else ():
            sa = np.linalg.svd((actuation.null.T @ Jf.T)[:, list(rbar)], compute_uv=False)
            if _rcond(sa) < tol or sa[-1] < tol:
                raise ForceSelectionError(
                    f"controlled_forces {list(controlled)}: the rows left to follow {[rows[i] for i in rbar]} make "
                    f"[J_eff^T Rbar P] singular {label} (singular values {format_vector(sa)})",
                    rcond=_rcond(sa), singular_values=sa,
                )  # fmt: skip
        if m_bar:
            s = np.linalg.svd(K[:, list(rbar)], compute_uv=False)
            if _rcond(s) < tol or s[-1] < tol:
                auto = choose_split(J_phi, actuation, rows, None, tol)
                raise ForceSelectionError(
                    f"controlled_forces {list(controlled)}: the rows left to follow "
                    f"{[rows[i] for i in rbar]} make [Jphi^T Rbar P] singular "
                    f"(singular values of N^T Jphi^T Rbar {format_vector(s)}); "
                    f"the automatic choice tracks {auto.hat_names}",
                    rcond=_rcond(s),
                    singular_values=s,
                )
        return ForceSplit(rbar, tuple(idx), rows)
    if m_bar == 0:
        return ForceSplit((), tuple(range(r)), rows)
    if r < m_bar:
        raise DimensionError(f"l = {l} < n - r = {n} - {r}: not enough actuators")
    cand = list(range(r)) if allowed is None else sorted(int(i) for i in allowed)
    if len(cand) < m_bar:
        raise ForceSelectionError(
            f"R-bar needs n - l = {m_bar} following rows among {[rows[i] for i in cand]}, which has {len(cand)}",
            rcond=0.0, singular_values=np.zeros(0),
        )  # fmt: skip
    Ks = [K] + [actuation.null.T @ Jf.T for _, Jf in alternatives]
    _, _, piv = scipy.linalg.qr(np.vstack(Ks)[:, cand], pivoting=True, mode="economic")
    rbar = tuple(sorted(cand[int(i)] for i in piv[:m_bar]))
    if alternatives:
        rbar = _robust_rows(Ks, cand, m_bar, rbar, tol)
    s = np.linalg.svd(K[:, list(rbar)], compute_uv=False)
    if _rcond(s) < tol or s[-1] < tol:
        raise NonOrthogonalityError(
            f"non-orthogonality fails: no {m_bar} constraint rows complete P to a basis "
            f"(singular values of N^T Jphi^T {format_vector(np.linalg.svd(K, compute_uv=False))})",
            rcond=_rcond(s),
            singular_values=s,
        )
    rhat = tuple(i for i in range(r) if i not in rbar)
    return ForceSplit(rbar, rhat, rows)


def _worst_rcond(Ks, rbar) -> float:
    """The smallest of rcond and σ_min of Nᵀ J_forceᵀ R̄ over the force Jacobians (the two
    measures the split is checked with)."""
    worst = np.inf
    for Kk in Ks:
        sv = np.linalg.svd(Kk[:, list(rbar)], compute_uv=False)
        worst = min(worst, _rcond(sv), float(sv[-1]) if sv.size else 1.0)
    return worst


def _robust_rows(Ks, cand, m_bar, rbar, tol, max_subsets: int = 5000):
    """``rbar`` when it keeps every K in ``Ks`` regular, else the subset of ``cand`` whose
    smallest rcond over them is the largest (every subset, up to ``max_subsets`` of them)."""
    if _worst_rcond(Ks, rbar) >= tol:
        return rbar
    from itertools import combinations
    from math import comb

    if comb(len(cand), m_bar) > max_subsets:
        return rbar
    best = max(combinations(cand, m_bar), key=lambda sub: _worst_rcond(Ks, sub))
    return tuple(sorted(best)) if _worst_rcond(Ks, best) > _worst_rcond(Ks, rbar) else rbar


@dataclass
class Structure:
    r"""The flat structure of a constrained system at one configuration.

    Attributes:
        n, r, l: degrees of freedom, constraint rows, actuators.
        split: the R̄/R̂ choice (tracked rows ``split.hat_names``).
        sigma_nonorth: singular values of [Jφᵀ P] (n × (r + l)); rank n needed.
        sigma_split: singular values of [Jφᵀ R̄  P] (n × n), the matrix the controller solves.
        sigma_chart: singular values of [Jφ; Jψ] (n × n).
        margin_chart, margin_split: rcond₁ of [Jφ; Jψ] and of [Jφᵀ R̄  P] (the controller's
            margins); margin_nonorth: σ_n / σ_1 of the non-square [Jφᵀ P] (its rank margin).
        chart_direction / nonorth_direction: the worst direction, by velocity name.
    """

    n: int
    r: int
    l: int
    constraint_rows: list[str]
    output_rows: list[str]
    actuators: list[str]
    split: ForceSplit | None
    sigma_nonorth: np.ndarray
    sigma_split: np.ndarray
    sigma_chart: np.ndarray
    chart_direction: dict[str, float] = field(default_factory=dict)
    nonorth_direction: dict[str, float] = field(default_factory=dict)
    tol: float = SINGULAR_TOL
    split_error: str = ""
    margin_chart: float = 0.0
    margin_split: float = 0.0

    @property
    def margin_nonorth(self) -> float:
        """σ_n / σ_1 of [Jφᵀ P]: the rank margin of the non-orthogonality condition."""
        s = self.sigma_nonorth
        return float(s[self.n - 1] / s[0]) if s.size >= self.n and s[0] > 0 else 0.0

    @property
    def chart_ok(self) -> bool:
        return self.margin_chart >= self.tol

    @property
    def nonorth_ok(self) -> bool:
        return self.margin_nonorth >= self.tol and (self.split is not None) and self.margin_split >= self.tol

    @property
    def ok(self) -> bool:
        return self.chart_ok and self.nonorth_ok

    @property
    def tracked(self) -> list[str]:
        """λ̂ row names (the r − n + l tracked force rows)."""
        return self.split.hat_names if self.split else []

    @property
    def following(self) -> list[str]:
        """λ̄ row names (the n − l rows set by the dynamics)."""
        return self.split.bar_names if self.split else []

    def raise_if_singular(self) -> None:
        """Raise ChartSingularError or NonOrthogonalityError when a condition fails."""
        if not self.chart_ok:
            raise ChartSingularError(
                f"chart [Jphi; Jpsi] is singular: margin {self.margin_chart:.3g} < {self.tol:g}, "
                f"singular values {format_vector(self.sigma_chart)}; "
                f"direction along which (phi, psi) do not change: {_fmt_dir(self.chart_direction)}",
                self.margin_chart, self.sigma_chart, self.chart_direction,
            )  # fmt: skip
        if self.split is None and self.split_error and self.margin_nonorth >= self.tol:
            raise ForceSelectionError(self.split_error, self.margin_split, self.sigma_split)
        if not self.nonorth_ok:
            raise NonOrthogonalityError(
                f"non-orthogonality fails: rank [Jphi^T P] < n = {self.n} (margin "
                f"{self.margin_nonorth:.3g} < {self.tol:g}, singular values "
                f"{format_vector(self.sigma_nonorth)}); tangent direction no actuator reaches: "
                f"{_fmt_dir(self.nonorth_direction)}",
                self.margin_nonorth, self.sigma_nonorth, self.nonorth_direction,
            )  # fmt: skip

    def as_dict(self) -> dict:
        return {
            "n": self.n, "r": self.r, "l": self.l,
            "constraint_rows": self.constraint_rows, "output_rows": self.output_rows,
            "actuators": self.actuators, "tracked_forces": self.tracked,
            "following_forces": self.following,
            "margin_chart": self.margin_chart, "margin_nonorthogonality": self.margin_nonorth,
            "margin_split": self.margin_split,
            "sigma_chart": self.sigma_chart.tolist(), "sigma_nonorthogonality": self.sigma_nonorth.tolist(),
            "chart_ok": self.chart_ok, "nonorthogonality_ok": self.nonorth_ok,
        }  # fmt: skip

    def __str__(self) -> str:
        def ok(b):
            return "ok" if b else "SINGULAR"

        lines = [
            f"n = {self.n} (nv), r = {self.r} constraint rows, l = {self.l} actuators; "
            f"n - r = {self.n - self.r} outputs, r - n + l = {self.r - self.n + self.l} tracked forces",
            f"  constraints phi : {', '.join(self.constraint_rows) or '-'}",
            f"  outputs psi     : {', '.join(self.output_rows) or '-'}",
            f"  actuators       : {', '.join(self.actuators) or '-'}",
            f"  tracked   lambda_hat: {', '.join(self.tracked) or '-'}",
            f"  following lambda_bar: {', '.join(self.following) or '-'}",
            f"  chart [Jphi; Jpsi]      margin {self.margin_chart:.3e}  {ok(self.chart_ok)}",
            f"  non-orthogonality       margin {self.margin_nonorth:.3e}  {ok(self.nonorth_ok)}",
            f"  [Jphi^T Rbar P]         margin {self.margin_split:.3e}",
        ]
        return "\n".join(lines)


def analyse(J_phi, J_psi, actuation, constraint_rows, output_rows, v_names, split=None,
            controlled=None, tol=SINGULAR_TOL) -> Structure:  # fmt: skip
    """Compute the :class:`Structure` from the Jacobians at one configuration (never raises
    for singularity: check :attr:`Structure.ok` or call :meth:`Structure.raise_if_singular`)."""
    r, n = J_phi.shape
    chart = np.vstack([J_phi, J_psi])
    U, s_chart, Vt = np.linalg.svd(chart)
    chart_dir = _direction(Vt[-1], v_names)
    M_no = np.hstack([J_phi.T, actuation.P])
    U2, s_no, _ = np.linalg.svd(M_no)
    no_dir = _direction(U2[:, -1], v_names) if s_no.size >= n else {}
    split_error = ""
    if split is None:
        try:
            split = choose_split(J_phi, actuation, constraint_rows, controlled, tol)
        except NonOrthogonalityError as exc:
            split, split_error = None, str(exc)
    if split is not None:
        sq = np.hstack([J_phi.T @ split.Rbar, actuation.P])
        s_split = np.linalg.svd(sq, compute_uv=False)
        m_split = _rcond1(sq)
    else:
        s_split, m_split = np.zeros(n), 0.0
    return Structure(
        n, r, actuation.l, list(constraint_rows), list(output_rows), actuation.names, split,
        s_no, s_split, s_chart, chart_dir, no_dir, tol, split_error, _rcond1(chart), m_split,
    )  # fmt: skip
