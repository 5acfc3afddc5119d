r"""Kernel variants: one source, compiled again with other callees.

numba compiles every function a kernel calls, whether or not a given problem ever reaches
that call.  The orientation rows (log3, Jlog3 and its rate) are the largest such part, and some
configs (the paper's arm, the five-bar) have none; :func:`variant` gives the kernels that
evaluate rows a second, ``*_basic`` version in which the global ``WITH_ORIENTATION`` of
:func:`~flatforce.kernels.rows.write_rows` is False, a constant numba prunes the orientation
branch on before it types it, so such a config never compiles it
(:attr:`flatforce.model.evaluator.Evaluator.kernels` picks the version).  A variant is the same
source compiled again, not a copy: the full version's machine code is unchanged.
"""

from __future__ import annotations

import types

from numba import njit


def variant(kernel, name: str, **callees):
    """The kernel ``kernel`` (a numba dispatcher) under the name ``name`` with some of the
    globals its body reads (callees, constants) replaced by ``callees``; it is cached on its own (numba names a cache
    entry after the function's qualified name), compiled on first use."""
    f = kernel.py_func
    missing = [k for k in callees if k not in f.__code__.co_names]
    if missing:
        raise NameError(f"{f.__name__} reads no global {missing}")
    g = dict(f.__globals__)
    g.update(callees)
    new = types.FunctionType(f.__code__, g, name, f.__defaults__, f.__closure__)
    new.__qualname__, new.__doc__, new.__module__ = name, f.__doc__, f.__module__
    return njit(cache=True, **{k: v for k, v in kernel.targetoptions.items() if k in ("error_model", "fastmath")})(new)
