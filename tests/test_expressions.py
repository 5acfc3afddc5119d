"""The safe expression parser: whitelist, clear errors, exact derivatives (vs FD)."""

import math

import numpy as np
import pytest

import flatforce as ff
from conftest import ROOT
from flatforce.model.expressions import Expression

VARS = ["a", "b", "c"]

EXPRS = [
    "cos(a) + cos(a + b) - L",
    "a * b / (c + 3) - a ** 3 + 2 ** b",
    "sqrt(a * a + 1) * exp(-b) + log(c + 4)",
    "atan2(sin(a), 2 + cos(b)) + tanh(c) - atan(a * b)",
    "tan(a / 3) + sinh(b / 2) * cosh(c / 2) + abs(c + 10) + asin(a / 5) + acos(b / 5)",
    "-a + +b - (c ** 2) ** 0.5 * pi / e",
    "a ** b + c",  # variable exponent (a > 0 at the test points)
]


def fd_grad_hess(fun, x, h=1e-5):
    k = len(x)
    g = np.zeros(k)
    H = np.zeros((k, k))
    for i in range(k):
        ei = np.zeros(k)
        ei[i] = h
        g[i] = (fun(x + ei) - fun(x - ei)) / (2 * h)
        for j in range(k):
            ej = np.zeros(k)
            ej[j] = h
            H[i, j] = (fun(x + ei + ej) - fun(x + ei - ej) - fun(x - ei + ej) + fun(x - ei - ej)) / (4 * h * h)
    return g, H


@pytest.mark.parametrize("text", EXPRS)
def test_derivatives_against_finite_differences(text):
    ex = Expression(text, VARS, {"L": 1.2})
    rng = np.random.default_rng(abs(hash(text)) % 2**32)
    for _ in range(5):
        x = rng.uniform(0.2, 1.5, 3)
        vals = dict(zip(VARS, x))
        jet = ex.jet(vals)
        used = ex.used

        def fun(y):
            d = dict(vals)
            d.update(zip(used, y))
            return ex(d)

        y0 = np.array([vals[u] for u in used])
        g, H = fd_grad_hess(fun, y0)
        assert abs(jet.f - fun(y0)) == 0.0
        assert np.abs(jet.g - g).max() < 1e-7 * max(1, np.abs(g).max())
        assert np.abs(jet.h - H).max() < 1e-4 * max(1, np.abs(H).max())


@pytest.mark.parametrize("text", EXPRS)
def test_the_compiled_tape_is_the_jet_arithmetic(text):
    """The tape (flatforce.kernels.expression) against the Jet tree it replaces in the hot loop,
    the same rules in the same order: value, gradient and Hessian to rounding."""
    ex = Expression(text, VARS, {"L": 1.2})
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.uniform(0.2, 1.5, len(ex.used))
        a, b = ex.jet_at(x), ex.jet_tree(dict(zip(ex.used, x)))
        scale = max(1.0, abs(b.f), np.abs(b.g).max(initial=0.0), np.abs(b.h).max(initial=0.0))
        assert abs(a.f - b.f) <= 1e-14 * scale
        assert np.abs(a.g - b.g).max(initial=0.0) <= 1e-14 * scale and np.abs(a.h - b.h).max(initial=0.0) <= 1e-14 * scale


def test_the_tape_hands_a_point_outside_a_domain_to_the_tree():
    """sqrt' at 0, a division by zero, atan2(0, 0): the tree's own error naming the point."""
    for text in ("sqrt(a - 1)", "b / (a - 1)", "atan2(a - 1, a - 1)"):
        ex = Expression(text, VARS)
        with pytest.raises(ff.ExpressionError, match="undefined at .*a = 1"):
            ex.jet_at(np.array([{"a": 1.0, "b": 0.3}[n] for n in ex.used]))


def test_value_matches_python_math():
    ex = Expression("cos(a) + cos(a + b) - L", VARS, {"L": 1.2})
    assert ex({"a": 0.3, "b": 0.4}) == pytest.approx(math.cos(0.3) + math.cos(0.7) - 1.2, abs=1e-15)
    assert ex.used == ["a", "b"]


@pytest.mark.parametrize(
    "text, match",
    [
        ("__import__('os').system('x')", "call of anything but a plain function name"),
        ("__import__('os')", "call of '__import__'"),
        ("a.real", "attribute access '.real'"),
        ("().__class__", "attribute access '.__class__'"),
        ("[a][0]", "List|Subscript"),
        ("'abc'", "literal 'abc'"),
        ("lambda: 1", "Lambda"),
        ("a if b else c", "IfExp"),
        ("a < b", "Compare"),
        ("sin(a, b)", "takes 1 argument"),
        ("sin(x=a)", "keyword"),
        ("open('f')", "call of 'open'"),
        ("a // b", "FloorDiv"),
        ("a +", "does not parse"),
        ("True + a", "literal True"),
        ("foo + a", "unknown name 'foo'"),
        ("(a).__globals__", "attribute access"),
    ],
)
def test_whitelist_rejects(text, match):
    with pytest.raises(ff.ExpressionError, match=match):
        Expression(text, VARS)


def test_import_is_never_executed(tmp_path, monkeypatch):
    marker = tmp_path / "pwned"
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ff.ExpressionError):
        Expression(f"__import__('os').system('touch {marker}')", VARS)
    assert not marker.exists()


def test_undefined_point_is_a_clear_error():
    ex = Expression("log(a - 1)", VARS)
    with pytest.raises(ff.ExpressionError, match="undefined at a = 0.5"):
        ex.jet({"a": 0.5})


def test_bad_parameters():
    with pytest.raises(ff.ExpressionError, match="parameter 'L' must be a number"):
        Expression("a - L", VARS, {"L": "x"})
    with pytest.raises(ff.ExpressionError, match="shadow joint names"):
        Expression("a", VARS, {"a": 1.0})


def test_a_compiled_expression_row_undefined_at_a_point_is_the_same_clear_error():
    """An expression row compiled into the packed rows (its kernel writes NaN outside a node's
    domain) raises the expression's own error, naming the point, where the NumPy rows raised it:
    in the rows' evaluation and in the law's step (not a singular chart); where it is defined the
    law steps on, and the plant of constraints that stay defined does too."""
    from flatforce.model.dynamics import Plant
    from flatforce.model.evaluator import Evaluator

    arm = ff.Robot.from_urdf(ROOT / "robots" / "two_link_arm.urdf")
    line = ff.ExpressionFunction("cos(joint1) + cos(joint1 + joint2) - 1.2", name="line")
    x = ff.ExpressionFunction("log(joint1 + 1.0)", name="x")
    ev = Evaluator(arm, [line.bind(arm), x.bind(arm)])
    assert ev.compiled and [f.name for f, _ in ev.expressions] == ["line", "x"]
    with pytest.raises(ff.ExpressionError, match=r"'log\(joint1 \+ 1.0\)' undefined at joint1 = -1.3: math domain error"):
        ev.evaluate(np.array([-1.3, 1.2]), np.zeros(2))
    sysm = ff.ConstrainedSystem(arm, [line], [x])
    ctrl = ff.FlatController(sysm, ff.Reference({"x": ff.Constant(-0.3)}, {"line": ff.Constant(5.0)}), ff.Gains.critical(5.0))
    assert np.isfinite(ctrl.step(0.0, np.array([0.3, 1.2]), np.zeros(2)).tau).all()
    with pytest.raises(ff.ExpressionError, match=r"undefined at joint1 = -1.3"):
        ctrl.step(0.0, np.array([-1.3, 1.2]), np.zeros(2))
    assert np.isfinite(Plant(sysm).accel(np.array([-1.3, 1.2]), np.zeros(2), np.zeros(2)).qdd).all()


def test_a_variable_exponent_in_the_packed_rows_is_the_numpy_rows():
    """u**w with a variable exponent: the tape handed it to the Jet tree, which the packed rows'
    kernel cannot call, so it wrote NaN where the expression is defined and the evaluation
    raised nothing (joint1 ** joint2 at (0.5, 0.3): NaN against 0.8122524). The tape forms
    exp(w log u) as the Jet does: the compiled rows equal the NumPy rows there (value, J, J̇v).
    Where the tape and the expression's own evaluation still disagree, the evaluation says so
    instead of returning NaN.  A negative base under a non-integer power (Python's power turns
    complex: the NumPy rows returned 4.3e-17+0.707j) is the expression's own error in both."""
    arm = ff.Robot.from_urdf(ROOT / "robots" / "two_link_arm.urdf")
    x = ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")
    v = np.array([0.1, -0.2])
    for text, q in (("joint1 ** joint2", [0.5, 0.3]), ("joint1 ** joint2", [2.0, -1.5]), ("2 ** joint1 - 1.5", [0.5, 0.3]),
                    ("sin(joint2) ** (joint1 * joint2 + 1)", [0.7, 1.1])):  # fmt: skip
        sysm = ff.ConstrainedSystem(arm, [ff.ExpressionFunction(text, name="c")], [x])
        a, b = sysm.kinematics(np.array(q), v), sysm.kinematics(np.array(q), v, backend="numpy")
        for got, want in ((a.phi, b.phi), (a.J_phi, b.J_phi), (a.drift_phi, b.drift_phi)):
            assert np.isfinite(got).all() and np.abs(got - want).max() <= 1e-14 * max(1.0, np.abs(want).max()), (text, q)
    sysm = ff.ConstrainedSystem(arm, [ff.ExpressionFunction("(joint1 - 1) ** 0.5", name="c")], [x])
    for backend in ("compiled", "numpy"):
        with pytest.raises(ff.ExpressionError, match=r"undefined at joint1 = 0.5: x\*\*c with a non-integer c = 0.5 needs x >= 0"):
            sysm.kinematics(np.array([0.5, 0.3]), v, backend=backend)
    from flatforce.model.evaluator import Evaluator

    ev = Evaluator(arm, [ff.ExpressionFunction("2 ** joint1", name="c").bind(arm)])
    ev.evaluate(np.array([0.5, 0.3]), v)
    ev.value[ev.expressions[0][1]] = np.nan  # as a tape that disagrees with the expression would leave it
    with pytest.raises(ff.FlatforceError, match=r"c: its compiled tape is undefined at q = \[0.5, 0.3\], where its own evaluation is not"):
        ev.explain(np.array([0.5, 0.3]), v)


def _random_expression(rnd, depth):
    """A random expression of joint1, joint2 over every operator and function the parser takes."""
    if depth == 0 or rnd.random() < 0.25:
        return rnd.choice(["joint1", "joint2", f"{rnd.uniform(-2, 2):.3f}", "pi"])
    r = rnd.random()
    if r < 0.45:
        op = rnd.choice(["+", "-", "*", "/", "**"])
        right = _random_expression(rnd, depth - 1) if op != "**" or rnd.random() < 0.5 else rnd.choice(["2", "3", "0.5", "-1", "1.5"])
        return f"({_random_expression(rnd, depth - 1)} {op} {right})"
    if r < 0.9:
        fn = rnd.choice(["sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "log", "sqrt", "abs"])
        return f"{fn}({_random_expression(rnd, depth - 1)})"
    if r < 0.95:
        return f"atan2({_random_expression(rnd, depth - 1)}, {_random_expression(rnd, depth - 1)})"
    return f"-({_random_expression(rnd, depth - 1)})"


def test_random_expressions_compile_to_their_numpy_rows():
    """400 random expressions (seeded; every operator and function, variable and constant
    exponents, depth 4) at 3 random points each: the packed rows' kernel and the expression's
    own NumPy rows give the same value, J and J̇v to 1e-12 relative, or both the same error class
    (measured: 1200 points, 307 outside a domain, no disagreement; before the variable exponent
    was formed in the tape, every u**w row disagreed)."""
    import random

    arm = ff.Robot.from_urdf(ROOT / "robots" / "two_link_arm.urdf")
    x = ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")
    rnd, v, checked = random.Random(3), np.array([0.13, -0.21]), 0
    for _ in range(400):
        text = _random_expression(rnd, 4)
        try:
            sysm = ff.ConstrainedSystem(arm, [ff.ExpressionFunction(text, name="c")], [x])
        except ff.FlatforceError:  # (a constant expression: no joint to differentiate)
            continue
        for _ in range(3):
            q = np.array([rnd.uniform(-2, 2), rnd.uniform(-2, 2)])
            out = []
            for backend in ("compiled", "numpy"):
                try:
                    st = sysm.kinematics(q, v, backend=backend)
                    out.append(np.concatenate([st.phi, st.J_phi[0], st.drift_phi]))
                except ff.FlatforceError as exc:
                    out.append(type(exc))
            a, b = out
            if isinstance(b, np.ndarray):
                assert isinstance(a, np.ndarray) and np.isfinite(a).all(), (text, q, a)
                assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max()), (text, q, a, b)
            else:
                assert a is b, (text, q, a, b)
            checked += 1
    assert checked > 1000
