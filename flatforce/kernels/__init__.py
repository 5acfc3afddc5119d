r"""Compiled kernels (numba, ``cache=True``) for the hot paths: the fused rows of φ/ψ, the
reference signals, the two solves of the control law (2.12) and the plant's KKT solve.

They hold no Python objects: every table they read is a flat NumPy array built once by
:mod:`flatforce.model.evaluator` and :mod:`flatforce.law.signals`, so one call per stage crosses
from Python into compiled code.  The NumPy implementation of the same quantities (the
functions' own ``evaluate`` and :meth:`FlatController.law_numpy`) is kept beside them as
their test oracle.

**Where they are cached.**  By content, not by checkout: ``<root>/kernels-<key>``, the key a
hash of every kernel source of this folder and of the Python, numba, llvmlite and NumPy versions
(:func:`cache_key`); ``<root>`` is ``$NUMBA_CACHE_DIR/flatforce`` when that is set, else
``$XDG_CACHE_HOME/flatforce`` (``~/.cache/flatforce``).  numba's own locators key a cache on the
source folder's path, so a second checkout, a fresh clone or a reinstall of the same sources
compiled everything again (the test suite's kernels: 72 s of CPU on this project's host, the
user time of a cold and a warm run); here they load what the first
compiled, and different sources can never meet each other's kernels (another key, another
folder).  The six folders used last are kept.  Where ``<root>`` is not writable numba's own
locators apply (``__pycache__`` beside the sources).
"""

import hashlib as _hashlib
import os as _os
import sys as _sys
from pathlib import Path as _Path

_HERE = _Path(__file__).resolve().parent
_KEEP = 6  # content folders kept (the most recently used)


def _probe():  # a function of this folder, to ask numba where the folder's kernels are cached
    pass


def cache_dir() -> _Path:
    """Where numba caches this folder's kernels: their content folder (see the module), or, when
    it is not writable, numba's own choice (``__pycache__`` beside them, its user-wide cache)."""
    try:
        from numba.core.caching import CompileResultCacheImpl

        return _Path(CompileResultCacheImpl(_probe)._locator.get_cache_path())
    except Exception:  # an older or newer numba without this API: the in-tree default
        return _Path(__file__).parent / "__pycache__"


def _digest() -> str:
    """sha256 of this folder's kernel sources (their names and bytes)."""
    global _DIGEST
    if _DIGEST is None:
        h = _hashlib.sha256()
        for src in sorted(_HERE.glob("*.py")):
            h.update(src.name.encode() + src.read_bytes())
        _DIGEST = h.hexdigest()
    return _DIGEST


_DIGEST = None


def cache_key() -> str:
    """The content key of the kernels' cache folder: the kernel sources (:func:`_digest`) and the
    versions their machine code depends on."""
    import llvmlite
    import numba
    import numpy

    h = _hashlib.sha256(_digest().encode())
    h.update(f"{_sys.version_info[:2]} {numba.__version__} {llvmlite.__version__} {numpy.__version__}".encode())
    return h.hexdigest()[:20]


def _content_root() -> _Path:
    """``$NUMBA_CACHE_DIR/flatforce``, else ``$XDG_CACHE_HOME/flatforce`` (``~/.cache/flatforce``)."""
    numba_dir = _os.environ.get("NUMBA_CACHE_DIR")
    if numba_dir:
        return _Path(numba_dir) / "flatforce"
    return _Path(_os.environ.get("XDG_CACHE_HOME") or _Path.home() / ".cache") / "flatforce"


def _register_locator() -> None:
    """Put :class:`ContentLocator` before numba's own locators, for this folder's kernels only
    (numba's private API: without it, numba's locators as they are)."""
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover (numba is a dependency)
        return
    base = getattr(caching, "_CacheLocator", None)
    mixin = getattr(caching, "_SourceFileBackedLocatorMixin", None)
    impl = getattr(caching, "CacheImpl", None)
    if base is None or mixin is None or impl is None or not isinstance(getattr(impl, "_locator_classes", None), list):
        return

    class ContentLocator(mixin, base):
        """numba's cache locator for the kernels of this folder: one folder per content key
        (see the module); the source stamp is numba's own (the file's content hash)."""

        _path = None

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno

        def get_cache_path(self):
            if ContentLocator._path is None:
                ContentLocator._path = str(_content_root() / f"kernels-{cache_key()}")
            return ContentLocator._path

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                if _Path(py_file).resolve().parent != _HERE:
                    return None
                return super().from_function(py_func, py_file)  # (None where the folder is not writable)
            except Exception:  # no home folder, say: numba's own locators
                return None

    if not any(c.__name__ == "ContentLocator" for c in impl._locator_classes):
        impl._locator_classes.insert(0, ContentLocator)


def _prune(cache: _Path) -> None:
    """Keep the :data:`_KEEP` content folders used last beside ``cache`` (by their stamp's time)."""
    import shutil

    if not cache.name.startswith("kernels-"):
        return
    others = []
    for d in cache.parent.glob("kernels-*"):
        if d != cache and d.is_dir():
            stamp = d / "kernels.sha256"
            others.append((stamp.stat().st_mtime if stamp.exists() else 0.0, d))
    for _, d in sorted(others, reverse=True)[_KEEP - 1 :]:
        shutil.rmtree(d, ignore_errors=True)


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
            if cache.name.startswith("kernels-"):
                stamp.touch()  # (used: kept by _prune)
            return
        cache.mkdir(parents=True, exist_ok=True)
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)
        stamp.write_text(digest)
        _prune(cache)
    except OSError:  # nowhere to write: numba then compiles every run
        pass


def cache_is_cold(kernels=("step.control_split_plant",)) -> bool:
    """True when one of ``kernels`` (``module.function`` of this folder; default the control
    step's fused solve) has no cached index yet: a first run."""
    try:
        d = cache_dir()
        return any(not any(d.glob(f"{k}-*.nbi")) for k in kernels)
    except OSError:
        return False


_register_locator()
_drop_stale_cache()
