r"""Safe expressions in joint names, with exact first and second derivatives.

An expression such as ``cos(joint1) + cos(joint1 + joint2) - L`` is parsed with Python's
:mod:`ast` and checked against a whitelist: numbers, the names of variables and
parameters, ``+ - * / **``, unary ``±`` and calls of the functions in :data:`FUNCTIONS`.
Nothing is ever passed to ``eval``: anything else (attributes, subscripts, strings,
lambdas, keyword arguments, unknown names or calls) is an :class:`ExpressionError`.

Derivatives are exact, by second-order forward automatic differentiation: every
intermediate is a :class:`Jet` carrying the value f, the gradient ∇f and the Hessian
∇²f with respect to the k variables.  For a function of joint coordinates θ the drift
term of section 2 is then  F = θ̇ᵀ ∇²f θ̇.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ExpressionError
from ..kernels.expression import tape_jet


@dataclass
class Jet:
    """Value, gradient (k,) and Hessian (k, k) of a scalar function of k variables."""

    f: float
    g: np.ndarray
    h: np.ndarray

    # unary chain rule: φ(u) with φ', φ''
    def chain(self, f0: float, d1: float, d2: float) -> Jet:
        return Jet(f0, d1 * self.g, d1 * self.h + d2 * np.outer(self.g, self.g))

    def __add__(self, o: Jet) -> Jet:
        return Jet(self.f + o.f, self.g + o.g, self.h + o.h)

    def __sub__(self, o: Jet) -> Jet:
        return Jet(self.f - o.f, self.g - o.g, self.h - o.h)

    def __neg__(self) -> Jet:
        return Jet(-self.f, -self.g, -self.h)

    def __mul__(self, o: Jet) -> Jet:
        cross = np.outer(self.g, o.g)
        return Jet(
            self.f * o.f, self.f * o.g + o.f * self.g, self.f * o.h + o.f * self.h + cross + cross.T
        )

    def reciprocal(self) -> Jet:
        if self.f == 0.0:
            raise ZeroDivisionError("division by zero")
        return self.chain(1.0 / self.f, -1.0 / self.f**2, 2.0 / self.f**3)

    def __truediv__(self, o: Jet) -> Jet:
        return self * o.reciprocal()

    def is_constant(self) -> bool:
        return not (self.g.any() or self.h.any())


def _binary(u: Jet, w: Jet, f0, fu, fw, fuu, fww, fuw) -> Jet:
    """Chain rule for φ(u, w) given its partial derivatives at (u, w)."""
    cross = np.outer(u.g, w.g)
    h = fu * u.h + fw * w.h + fuu * np.outer(u.g, u.g) + fww * np.outer(w.g, w.g)
    return Jet(f0, fu * u.g + fw * w.g, h + fuw * (cross + cross.T))


def _power(u: Jet, w: Jet) -> Jet:
    if w.is_constant():
        c = w.f
        if c == 0:
            return Jet(1.0, 0 * u.g, 0 * u.h)
        if u.f == 0 and c < 2 and c not in (1.0,):
            raise ZeroDivisionError("derivative of x**c at x = 0")
        if u.f < 0 and c != math.floor(c):  # (Python's power would turn complex)
            raise ValueError(f"x**c with a non-integer c = {c:g} needs x >= 0")
        return u.chain(u.f**c, c * u.f ** (c - 1), c * (c - 1) * u.f ** (c - 2) if c != 1 else 0.0)
    if u.f <= 0:
        raise ValueError("x**y with a variable exponent needs x > 0")
    return _exp(w * _log(u))


def _exp(u: Jet) -> Jet:
    e = math.exp(u.f)
    return u.chain(e, e, e)


def _log(u: Jet) -> Jet:
    return u.chain(math.log(u.f), 1.0 / u.f, -1.0 / u.f**2)


def _sqrt(u: Jet) -> Jet:
    s = math.sqrt(u.f)
    if s == 0:
        raise ZeroDivisionError("derivative of sqrt at 0")
    return u.chain(s, 0.5 / s, -0.25 / (s * u.f))


def _atan2(y: Jet, x: Jet) -> Jet:
    r2 = x.f**2 + y.f**2
    if r2 == 0:
        raise ZeroDivisionError("atan2(0, 0)")
    xy = x.f * y.f
    return _binary(
        y, x, math.atan2(y.f, x.f), x.f / r2, -y.f / r2,
        -2 * xy / r2**2, 2 * xy / r2**2, (y.f**2 - x.f**2) / r2**2,
    )  # fmt: skip


def _unary(fn, d1, d2) -> Callable[[Jet], Jet]:
    return lambda u: u.chain(fn(u.f), d1(u.f), d2(u.f))


#: The functions an expression may call, with their (exact) derivatives.
FUNCTIONS: dict[str, tuple[int, Callable[..., Jet]]] = {
    "sin": (1, _unary(math.sin, math.cos, lambda x: -math.sin(x))),
    "cos": (1, _unary(math.cos, lambda x: -math.sin(x), lambda x: -math.cos(x))),
    "tan": (1, _unary(math.tan, lambda x: 1 / math.cos(x) ** 2,
                      lambda x: 2 * math.tan(x) / math.cos(x) ** 2)),
    "asin": (1, _unary(math.asin, lambda x: 1 / math.sqrt(1 - x * x),
                       lambda x: x / (1 - x * x) ** 1.5)),
    "acos": (1, _unary(math.acos, lambda x: -1 / math.sqrt(1 - x * x),
                       lambda x: -x / (1 - x * x) ** 1.5)),
    "atan": (1, _unary(math.atan, lambda x: 1 / (1 + x * x),
                       lambda x: -2 * x / (1 + x * x) ** 2)),
    "sinh": (1, _unary(math.sinh, math.cosh, math.sinh)),
    "cosh": (1, _unary(math.cosh, math.sinh, math.cosh)),
    "tanh": (1, _unary(math.tanh, lambda x: 1 - math.tanh(x) ** 2,
                       lambda x: -2 * math.tanh(x) * (1 - math.tanh(x) ** 2))),
    "exp": (1, _exp),
    "log": (1, _log),
    "sqrt": (1, _sqrt),
    "abs": (1, _unary(abs, lambda x: math.copysign(1.0, x), lambda x: 0.0)),
    "atan2": (2, _atan2),
}  # fmt: skip

#: Named constants an expression may use.
CONSTANTS = {"pi": math.pi, "e": math.e}

_BINOPS = {
    ast.Add: Jet.__add__,
    ast.Sub: Jet.__sub__,
    ast.Mult: Jet.__mul__,
    ast.Div: Jet.__truediv__,
    ast.Pow: _power,
}


class Expression:
    r"""A scalar function f(x₁, …, x_k) of named variables, parsed safely.

    Args:
        text: the expression, e.g. ``"cos(joint1) + cos(joint1 + joint2) - L"``.
        variables: the names that are variables (joint names), in order.
        parameters: named constants used in the text (e.g. ``{"L": 1.2}``).

    Only the variables that occur in the text are differentiated; :attr:`used` lists them.

    Raises:
        ExpressionError: a syntax error, a name that is neither a variable, a parameter
            nor a constant, or any construct outside the whitelist.
    """

    def __init__(
        self,
        text: str,
        variables: Sequence[str],
        parameters: Mapping[str, float] | None = None,
    ):
        self.text = str(text)
        self.parameters = {}
        for k, val in (parameters or {}).items():
            try:
                fv = float(val)
            except (TypeError, ValueError):
                raise ExpressionError(
                    f"expression {self.text!r}: parameter {k!r} must be a number, got {val!r}"
                ) from None
            if not math.isfinite(fv):
                raise ExpressionError(f"expression {self.text!r}: parameter {k!r} is {fv}")
            self.parameters[k] = fv
        clash = set(self.parameters) & set(variables)
        if clash:
            raise ExpressionError(
                f"expression {self.text!r}: parameters {sorted(clash)} shadow joint names"
            )
        try:
            tree = ast.parse(self.text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ExpressionError(
                f"expression {self.text!r} does not parse: {exc.msg} (column {exc.offset})"
            ) from None
        self._variables = list(variables)
        self.used: list[str] = []
        self._code = self._compile(tree.body)
        rows, consts = [], []
        self._tape(tree.body, rows, consts)  # the same tree as a compiled tape (flatforce.kernels.expression)
        k, N = len(self.used), len(rows)
        self._ops, self._consts = np.array(rows, dtype=np.int64).reshape(N, 3), np.array(consts)
        self._F, self._G, self._H = np.zeros(N), np.zeros((N, k)), np.zeros((N, k, k))

    def _tape(self, node: ast.AST, rows: list, consts: list) -> int:
        """Append the (already checked) tree in post-order; returns the node's index."""
        from ..kernels import expression as X

        def emit(op, a=0, b=0, c=0.0):
            rows.append((op, a, b))
            consts.append(c)
            return len(rows) - 1

        if isinstance(node, ast.Constant):
            return emit(X.CONST, c=float(node.value))
        if isinstance(node, ast.Name):
            if node.id in self.used:
                return emit(X.VAR, self.used.index(node.id))
            return emit(X.CONST, c=self.parameters.get(node.id, CONSTANTS.get(node.id)))
        if isinstance(node, ast.BinOp):
            a, b = self._tape(node.left, rows, consts), self._tape(node.right, rows, consts)
            op = {ast.Add: X.ADD, ast.Sub: X.SUB, ast.Mult: X.MUL, ast.Div: X.DIV, ast.Pow: X.POW}[type(node.op)]
            return emit(op, a, b)
        if isinstance(node, ast.UnaryOp):
            a = self._tape(node.operand, rows, consts)
            return emit(X.NEG, a) if isinstance(node.op, ast.USub) else a
        args = [self._tape(x, rows, consts) for x in node.args]  # a call (checked by _compile)
        return emit(X.CALLS[node.func.id], *args)

    # -- compile the AST into closures once; evaluation never touches the AST again
    def _fail(self, node: ast.AST, what: str) -> ExpressionError:
        col = getattr(node, "col_offset", None)
        where = f" at column {col + 1}" if col is not None else ""
        return ExpressionError(f"expression {self.text!r}: {what}{where} is not allowed")

    def _compile(self, node: ast.AST) -> Callable[[dict[str, Jet]], Jet]:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise self._fail(node, f"the literal {node.value!r}")
            c = float(node.value)
            return lambda env: env["__const__"](c)
        if isinstance(node, ast.Name):
            name = node.id
            if name in self._variables:
                if name not in self.used:
                    self.used.append(name)
                return lambda env: env[name]
            if name in self.parameters or name in CONSTANTS:
                c = self.parameters.get(name, CONSTANTS.get(name))
                return lambda env: env["__const__"](c)
            known = ", ".join(self._variables + list(self.parameters) + list(CONSTANTS))
            raise ExpressionError(
                f"expression {self.text!r}: unknown name {name!r} at column "
                f"{node.col_offset + 1} (known: {known})"
            )
        if isinstance(node, ast.BinOp):
            op = _BINOPS.get(type(node.op))
            if op is None:
                raise self._fail(node, f"the operator {type(node.op).__name__}")
            a, b = self._compile(node.left), self._compile(node.right)
            return lambda env: op(a(env), b(env))
        if isinstance(node, ast.UnaryOp):
            a = self._compile(node.operand)
            if isinstance(node.op, ast.USub):
                return lambda env: -a(env)
            if isinstance(node.op, ast.UAdd):
                return a
            raise self._fail(node, f"the operator {type(node.op).__name__}")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise self._fail(node, "a call of anything but a plain function name")
            if node.func.id not in FUNCTIONS:
                raise ExpressionError(
                    f"expression {self.text!r}: call of {node.func.id!r} at column "
                    f"{node.col_offset + 1} is not allowed (allowed: {', '.join(FUNCTIONS)})"
                )
            if node.keywords:
                raise self._fail(node, "a keyword argument")
            arity, fn = FUNCTIONS[node.func.id]
            if len(node.args) != arity:
                raise ExpressionError(
                    f"expression {self.text!r}: {node.func.id} takes {arity} argument(s), "
                    f"got {len(node.args)}"
                )
            args = [self._compile(a) for a in node.args]
            return lambda env: fn(*(a(env) for a in args))
        if isinstance(node, ast.Attribute):
            raise self._fail(node, f"attribute access '.{node.attr}'")
        raise self._fail(node, f"the construct {type(node).__name__}")

    def jet(self, values: Mapping[str, float]) -> Jet:
        """Value, gradient and Hessian w.r.t. :attr:`used`, at the given variable values."""
        return self.jet_at(np.array([float(values[n]) for n in self.used]))

    def jet_at(self, x: np.ndarray) -> Jet:
        """:meth:`jet` at the values x (k,) of :attr:`used`, in their order: the compiled tape
        (:mod:`flatforce.kernels.expression`); at a point outside a node's domain, the
        :class:`Jet` tree, which raises the error naming it."""
        if tape_jet(self._ops, self._consts, x, self._F, self._G, self._H) == 0:
            return Jet(float(self._F[-1]), self._G[-1].copy(), self._H[-1].copy())
        return self.jet_tree(dict(zip(self.used, x.tolist())))

    def jet_tree(self, values: Mapping[str, float]) -> Jet:
        """:meth:`jet` by the :class:`Jet` arithmetic over the tree (the tape's reference)."""
        k = len(self.used)
        zg, zh = np.zeros(k), np.zeros((k, k))
        env: dict = {"__const__": lambda c: Jet(c, zg, zh)}
        for i, name in enumerate(self.used):
            g = np.zeros(k)
            g[i] = 1.0
            env[name] = Jet(float(values[name]), g, zh)
        try:
            out = self._code(env)
        except (ZeroDivisionError, ValueError, OverflowError) as exc:
            point = ", ".join(f"{n} = {values[n]:.6g}" for n in self.used)
            raise ExpressionError(f"expression {self.text!r} undefined at {point}: {exc}") from None
        return out

    def __call__(self, values: Mapping[str, float]) -> float:
        return self.jet(values).f

    def __repr__(self) -> str:
        return f"Expression({self.text!r}, parameters={self.parameters})"
