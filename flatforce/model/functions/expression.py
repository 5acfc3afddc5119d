"""A scalar expression in joint coordinates (parsed safely), e.g. the paper's (3.15)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np

from ..expressions import Expression
from ...registry import lazy_spec
from .base import HolonomicFunction, Op
from .joint_coordinate import joint_angle


class ExpressionFunction(HolonomicFunction, tag="expression"):
    r"""A scalar expression in joint names:  f(q) = expr(θ), e.g. the paper's (3.15)

        φ(q) = cos θ₁ + cos(θ₁ + θ₂) − L.

    Parsed safely (:class:`flatforce.model.expressions.Expression`); Jacobian ∇f placed at the
    joints' velocity indices, drift θ̇ᵀ ∇²f θ̇, both exact.

    Args:
        expr: the expression text; names are 1-dof joint names, parameters or ``pi``/``e``.
        parameters: named numbers used in the text.
    """

    @lazy_spec
    def Spec():
        from ...schema import FunctionSpecModel

        class Spec(FunctionSpecModel):
            """A scalar expression in joint names and named parameters (safe whitelist)."""

            type: Literal["expression"]
            name: str
            expr: str
            parameters: dict[str, float] = {}

        return Spec

    uses_kinematics = False  # a function of joint coordinates: no Pinocchio pass for its rows

    def __init__(self, expr: str, parameters: Mapping[str, float] | None = None, name: str | None = None):
        self.expr = str(expr)
        self.parameters = dict(parameters or {})
        self.name = name or "expr"

    @property
    def rows(self) -> list[str]:
        return [self.name]

    @property
    def value_range(self) -> np.ndarray:
        """2π for an expression that is an ``atan2(…)`` (its value in (−π, π]), else 0."""
        import ast

        try:
            node = ast.parse(self.expr.strip(), mode="eval").body
        except SyntaxError:
            return np.zeros(1)
        angle = isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "atan2"
        return np.array([2 * np.pi if angle else 0.0])

    def _bind(self, robot):
        scalar = [n for n, j in robot.joints.items() if j.nv == 1]
        self._expression = Expression(self.expr, scalar, self.parameters)
        self._joints = [robot.joint(n) for n in self._expression.used]
        self._iv = np.array([j.idx_v for j in self._joints], dtype=int)
        #: every joint a plain coordinate (nq = 1): θ read in one gather
        self._iq = np.array([j.idx_q for j in self._joints], dtype=int) if all(j.nq == 1 for j in self._joints) else None

    def _evaluate(self, model, data, q, v):
        x = q[self._iq] if self._iq is not None else np.array([joint_angle(j, q) for j in self._joints])
        jet = self._expression.jet_at(x)
        J = np.zeros((1, self.nv))
        J[0, self._iv] = jet.g
        dth = v[self._iv]
        return np.array([jet.f]), J, np.array([dth @ jet.h @ dth])

    def compile(self, frames):
        """One expression op (:data:`~flatforce.kernels.rows.KIND_EXPRESSION`): each variable's
        joint (idx_q, idx_v, nq), then the tape's nodes and constants."""
        from ...kernels.rows import KIND_EXPRESSION

        ex = self._expression
        joints = np.array([[j.idx_q, j.idx_v, j.nq] for j in self._joints], dtype=float).reshape(-1, 3)
        params = np.concatenate([joints.ravel(), ex._ops.astype(float).ravel(), ex._consts])
        return [Op(KIND_EXPRESSION, 0, 1, 0, 0, params, ia=len(self._joints), ib=ex._ops.shape[0])]

    def offset(self, delta: float) -> ExpressionFunction:
        return ExpressionFunction(f"({self.expr}) - ({float(delta)!r})", self.parameters, self.name)
