r"""An expression's second-order forward derivatives, compiled: a tape of nodes in post-order
(:meth:`flatforce.model.expressions.Expression`), each row (op, a, b) with its operands' node
indices, evaluated into F (N,), G (N, k), H (N, k, k): value, gradient and Hessian of every node
with respect to the k variables.  The same rules as the :class:`~flatforce.model.expressions.Jet`
arithmetic, in the same order of operations:

    chain φ(u):   f = φ(u), g = φ' ∇u, H = φ' ∇²u + φ'' ∇u ∇uᵀ
    u·w:          g = u ∇w + w ∇u, H = u ∇²w + w ∇²u + ∇u ∇wᵀ + ∇w ∇uᵀ
    u / w:        u · (1/w), 1/w by the chain rule (−1/w², 2/w³)

A node outside its domain (a division by zero, sqrt' at 0, log of x ≤ 0, asin(x > 1), u**w
with u ≤ 0 and a variable w, u**c with u < 0 and a non-integer c …) or a non-finite value stops
the tape with status 1: the caller evaluates the :class:`Jet` tree instead, which raises the
error that names the point.  u**w with a variable exponent is exp(w log u), formed as the Jet
forms it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

(CONST, VAR, ADD, SUB, MUL, DIV, NEG, POW, SIN, COS, TAN, ASIN, ACOS, ATAN, SINH, COSH, TANH, EXP, LOG, SQRT, ABS,
 ATAN2) = range(22)  # fmt: skip
#: function name → op code (the unary ones and atan2)
CALLS = {"sin": SIN, "cos": COS, "tan": TAN, "asin": ASIN, "acos": ACOS, "atan": ATAN, "sinh": SINH, "cosh": COSH,
         "tanh": TANH, "exp": EXP, "log": LOG, "sqrt": SQRT, "abs": ABS, "atan2": ATAN2}  # fmt: skip


@njit(cache=True)
def _chain(i, a, f0, d1, d2, F, G, H):
    k = G.shape[1]
    F[i] = f0
    for p in range(k):
        G[i, p] = d1 * G[a, p]
    for p in range(k):
        for s in range(k):
            H[i, p, s] = d1 * H[a, p, s] + d2 * (G[a, p] * G[a, s])


@njit(cache=True)
def _mul(i, a, fb, gb, hb, F, G, H):
    """Node i = node a × (fb, gb, hb)."""
    k = G.shape[1]
    fa = F[a]
    for p in range(k):
        for s in range(k):
            H[i, p, s] = fa * hb[p, s] + fb * H[a, p, s] + G[a, p] * gb[s] + gb[p] * G[a, s]
    for p in range(k):
        G[i, p] = fa * gb[p] + fb * G[a, p]
    F[i] = fa * fb


@njit(cache=True)
def tape_jet(ops, consts, x, F, G, H) -> int:
    """Evaluate the tape at the variables x (k,); 0, or 1 at a node outside its domain."""
    k = x.shape[0]
    rg, rh = np.zeros(k), np.zeros((k, k))
    for i in range(ops.shape[0]):
        op, a, b = ops[i, 0], ops[i, 1], ops[i, 2]
        if op == CONST or op == VAR:
            F[i] = consts[i] if op == CONST else x[a]
            G[i, :] = 0.0
            H[i, :, :] = 0.0
            if op == VAR:
                G[i, a] = 1.0
            continue
        if op == ADD or op == SUB:  # (element loops: an array assigned into a slice costs numba ~10 s to compile)
            sg = 1.0 if op == ADD else -1.0
            F[i] = F[a] + sg * F[b]
            for p in range(k):
                G[i, p] = G[a, p] + sg * G[b, p]
                for s in range(k):
                    H[i, p, s] = H[a, p, s] + sg * H[b, p, s]
        elif op == NEG:
            F[i] = -F[a]
            for p in range(k):
                G[i, p] = -G[a, p]
                for s in range(k):
                    H[i, p, s] = -H[a, p, s]
        elif op == MUL:
            _mul(i, a, F[b], G[b].copy(), H[b].copy(), F, G, H)
        elif op == DIV:
            u = F[b]
            if u == 0.0:
                return 1
            d1, d2 = -1.0 / u**2, 2.0 / u**3
            for p in range(k):
                rg[p] = d1 * G[b, p]
            for p in range(k):
                for s in range(k):
                    rh[p, s] = d1 * H[b, p, s] + d2 * (G[b, p] * G[b, s])
            _mul(i, a, 1.0 / u, rg, rh, F, G, H)
        elif op == POW:
            const = True
            for p in range(k):
                if G[b, p] != 0.0:
                    const = False
                for s in range(k):
                    if H[b, p, s] != 0.0:
                        const = False
            if not const:  # u**w = exp(w log u), as the Jet forms it: L = log u, M = w L, exp M
                u = F[a]
                if u <= 0.0:
                    return 1
                fl, d1, d2 = math.log(u), 1.0 / u, -1.0 / u**2
                for p in range(k):
                    rg[p] = d1 * G[a, p]
                for p in range(k):
                    for s in range(k):
                        rh[p, s] = d1 * H[a, p, s] + d2 * (G[a, p] * G[a, s])
                _mul(i, b, fl, rg, rh, F, G, H)  # node i = M = w L
                e = math.exp(F[i])
                for p in range(k):
                    rg[p] = G[i, p]
                    for s in range(k):
                        rh[p, s] = H[i, p, s]
                F[i] = e
                for p in range(k):
                    G[i, p] = e * rg[p]
                for p in range(k):
                    for s in range(k):
                        H[i, p, s] = e * rh[p, s] + e * (rg[p] * rg[s])
                if not math.isfinite(F[i]):
                    return 1
                continue
            c, u = F[b], F[a]
            if c == 0.0:
                F[i] = 1.0
                G[i, :] = 0.0
                H[i, :, :] = 0.0
            else:
                if u == 0.0 and c < 2 and c != 1.0:
                    return 1
                if u < 0.0 and c != math.floor(c):
                    return 1
                _chain(i, a, u**c, c * u ** (c - 1), c * (c - 1) * u ** (c - 2) if c != 1 else 0.0, F, G, H)
        elif op == ATAN2:
            y, xx = F[a], F[b]
            r2 = xx**2 + y**2
            if r2 == 0.0:
                return 1
            xy = xx * y
            fu, fw = xx / r2, -y / r2
            fuu, fww, fuw = -2 * xy / r2**2, 2 * xy / r2**2, (y**2 - xx**2) / r2**2
            for p in range(k):
                for s in range(k):
                    cross = G[a, p] * G[b, s] + G[b, p] * G[a, s]
                    H[i, p, s] = (fu * H[a, p, s] + fw * H[b, p, s] + fuu * (G[a, p] * G[a, s])
                                  + fww * (G[b, p] * G[b, s])) + fuw * cross  # fmt: skip
            for p in range(k):
                G[i, p] = fu * G[a, p] + fw * G[b, p]
            F[i] = math.atan2(y, xx)
        else:
            u = F[a]
            if op == SIN:
                f0, d1, d2 = math.sin(u), math.cos(u), -math.sin(u)
            elif op == COS:
                f0, d1, d2 = math.cos(u), -math.sin(u), -math.cos(u)
            elif op == TAN:
                f0, d1, d2 = math.tan(u), 1 / math.cos(u) ** 2, 2 * math.tan(u) / math.cos(u) ** 2
            elif op == ASIN or op == ACOS:
                if not (-1.0 < u < 1.0):
                    return 1
                sg = 1.0 if op == ASIN else -1.0
                f0 = math.asin(u) if op == ASIN else math.acos(u)
                d1, d2 = sg / math.sqrt(1 - u * u), sg * u / (1 - u * u) ** 1.5
            elif op == ATAN:
                f0, d1, d2 = math.atan(u), 1 / (1 + u * u), -2 * u / (1 + u * u) ** 2
            elif op == SINH:
                f0, d1, d2 = math.sinh(u), math.cosh(u), math.sinh(u)
            elif op == COSH:
                f0, d1, d2 = math.cosh(u), math.sinh(u), math.cosh(u)
            elif op == TANH:
                t = math.tanh(u)
                f0, d1, d2 = t, 1 - t**2, -2 * t * (1 - t**2)
            elif op == EXP:
                e = math.exp(u)
                f0, d1, d2 = e, e, e
            elif op == LOG:
                if u <= 0.0:
                    return 1
                f0, d1, d2 = math.log(u), 1.0 / u, -1.0 / u**2
            elif op == SQRT:
                if u <= 0.0:
                    return 1
                s = math.sqrt(u)
                f0, d1, d2 = s, 0.5 / s, -0.25 / (s * u)
            else:  # ABS
                f0, d1, d2 = abs(u), math.copysign(1.0, u), 0.0
            _chain(i, a, f0, d1, d2, F, G, H)
        if not math.isfinite(F[i]):
            return 1
    return 0
