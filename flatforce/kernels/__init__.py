r"""Compiled kernels (numba, ``cache=True``) for the hot paths: the fused rows of φ/ψ, the
reference signals, the two solves of the control law (2.12) and the plant's KKT solve.

They hold no Python objects: every table they read is a flat NumPy array built once by
:mod:`flatforce.evaluator` and :mod:`flatforce.signals`, so one call per stage crosses
from Python into compiled code.  The NumPy implementation of the same quantities (the
functions' own ``evaluate`` and :meth:`FlatController.law_numpy`) is kept beside them as
their test oracle.
"""

import hashlib as _hashlib
from pathlib import Path as _Path


def _drop_stale_cache() -> None:
    """numba keys a cached kernel on its own file's time stamp only, though it freezes the
    globals it reads (the slot numbers of :mod:`.layout`) and the kernels it calls in other
    files into its machine code: a kernel compiled before layout.py or a callee changed would
    be reused stale.  A stamp of every kernel source beside the cache removes the cached
    kernels when any of them differs (a source checkout being edited; a fresh install has no
    cache)."""
    here = _Path(__file__).parent
    cache = here / "__pycache__"
    try:
        h = _hashlib.sha256()
        for src in sorted(here.glob("*.py")):
            h.update(src.name.encode() + src.read_bytes())
        digest = h.hexdigest()
        stamp = cache / "kernels.sha256"
        if stamp.exists() and stamp.read_text() == digest:
            return
        cache.mkdir(exist_ok=True)
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        pass


_drop_stale_cache()
