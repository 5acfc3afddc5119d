r"""Compiled kernels (numba, ``cache=True``) for the hot paths: the fused rows of φ/ψ, the
reference signals, the two solves of the control law (2.12) and the plant's KKT solve.

They hold no Python objects: every table they read is a flat NumPy array built once by
:mod:`flatforce.model.evaluator` and :mod:`flatforce.law.signals`, so one call per stage crosses
from Python into compiled code.  The NumPy implementation of the same quantities (the
functions' own ``evaluate`` and :meth:`FlatController.law_numpy`) is kept beside them as
their test oracle.
"""

import hashlib as _hashlib
from pathlib import Path as _Path


def _probe():  # a function of this folder, to ask numba where the folder's kernels are cached
    pass


def cache_dir() -> _Path:
    """Where numba caches this folder's kernels: ``__pycache__`` beside them, or, when the
    package folder is not writable, numba's user-wide cache (``NUMBA_CACHE_DIR`` when set)."""
    try:
        from numba.core.caching import CompileResultCacheImpl

        return _Path(CompileResultCacheImpl(_probe)._locator.get_cache_path())
    except Exception:  # an older or newer numba without this API: the in-tree default
        return _Path(__file__).parent / "__pycache__"


def _digest() -> str:
    h = _hashlib.sha256()
    for src in sorted(_Path(__file__).parent.glob("*.py")):
        h.update(src.name.encode() + src.read_bytes())
    return h.hexdigest()


def _drop_stale_cache() -> None:
    """numba keys a cached kernel on its own file's time stamp only, though it freezes the
    globals it reads (the slot numbers of :mod:`.layout`) and the kernels it calls in other
    files into its machine code: a kernel compiled before layout.py or a callee changed would
    be reused stale.  A stamp of every kernel source beside the cache (wherever numba puts it,
    :func:`cache_dir`) removes the cached kernels when any of them differs (a source checkout
    being edited; a fresh install has no cache)."""
    try:
        digest = _digest()
        cache = cache_dir()
        stamp = cache / "kernels.sha256"
        if stamp.exists() and stamp.read_text() == digest:
            return
        cache.mkdir(parents=True, exist_ok=True)
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:  # nowhere to write: numba then compiles every run
        pass


def cache_is_cold() -> bool:
    """True when the kernels have not been compiled and cached yet (a first run): no cached
    index of the control step's kernels."""
    try:
        return not any(cache_dir().glob("step.control_split_plant-*.nbi"))
    except OSError:
        return False


_drop_stale_cache()
