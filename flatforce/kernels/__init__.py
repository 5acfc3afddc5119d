r"""Compiled kernels (numba, ``cache=True``) for the hot paths: the fused rows of φ/ψ, the
reference signals, the two solves of the control law (2.12) and the plant's KKT solve.

They hold no Python objects: every table they read is a flat NumPy array built once by
:mod:`flatforce.evaluator` and :mod:`flatforce.signals`, so one call per stage crosses
from Python into compiled code.  The NumPy implementation of the same quantities (the
functions' own ``evaluate`` and :meth:`FlatController.law_numpy`) is kept beside them as
their test oracle.
"""
