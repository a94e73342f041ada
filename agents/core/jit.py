"""numba's ``njit`` with its cache where it can have one, and in memory where it cannot.

``@njit`` is ``numba.njit(cache=True)``: compiled kernels are kept on disk (next to the
sources or in ``NUMBA_CACHE_DIR``) and load in milliseconds on the next start. Where no
cache directory is writable (a read-only install, an unwritable ``NUMBA_CACHE_DIR`` or
HOME), numba refuses ``cache=True`` at import; then the kernels compile in memory (as
fast, but again at every start) and one warning says how to give them a cache.

A damaged cache file (a truncated index or data file: a full disk, a killed process)
makes numba raise ``UnpicklingError`` at the kernel's first call. :func:`tolerate_damage`
makes such a file a cache miss instead: the kernel compiles again and the file is
overwritten (one warning says so).
"""

from __future__ import annotations

import pickle
import warnings
from typing import Any, Callable

import numba

_WARNED = [False]
_DAMAGE_WARNED = [False]
_DAMAGE = (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError)


def _damaged(path: Any, exc: BaseException) -> None:
    if not _DAMAGE_WARNED[0]:
        _DAMAGE_WARNED[0] = True
        warnings.warn(
            f"a damaged numba cache file ({path}: {type(exc).__name__}) is recompiled and "
            "overwritten",
            RuntimeWarning,
            stacklevel=4,
        )


def tolerate_damage() -> bool:
    """Make a damaged cache index or data file a cache miss (numba's own cache classes).

    Returns False, changing nothing, when this numba has no such classes (then a
    damaged file raises as numba does).
    """
    try:
        from numba.core.caching import IndexDataCacheFile
    except ImportError:  # pragma: no cover - another numba layout
        return False
    if getattr(IndexDataCacheFile, "_honu_tolerant", False):
        return True
    # numba's cache has no public hook for a damaged file: its two readers are wrapped
    load_index = IndexDataCacheFile._load_index  # noqa: SLF001
    load_data = IndexDataCacheFile._load_data  # noqa: SLF001

    def _load_index(self):
        try:
            return load_index(self)
        except _DAMAGE as exc:  # the next save writes a fresh index
            _damaged(self._index_path, exc)
            return {}

    def _load_data(self, name):
        try:
            return load_data(self, name)
        except _DAMAGE as exc:  # a miss: compiled again, the same data file rewritten
            _damaged(name, exc)
            raise OSError(f"damaged cache data {name}") from exc  # numba's load: a miss

    IndexDataCacheFile._load_index = _load_index  # noqa: SLF001
    IndexDataCacheFile._load_data = _load_data  # noqa: SLF001
    IndexDataCacheFile._honu_tolerant = True  # noqa: SLF001
    return True


tolerate_damage()


def njit(function: Callable | None = None, **options: Any) -> Any:
    """``numba.njit(cache=True, **options)``, falling back to no cache (warned once)."""

    def decorate(f: Callable) -> Any:
        try:
            return numba.njit(cache=True, **options)(f)
        except RuntimeError as exc:  # "cannot cache function ...: no locator available"
            if not _WARNED[0]:
                _WARNED[0] = True
                warnings.warn(
                    f"numba cannot cache the compiled kernels here ({exc}); they compile in "
                    "memory at every start. Set NUMBA_CACHE_DIR to a writable directory to "
                    "keep them",
                    RuntimeWarning,
                    stacklevel=3,
                )
            return numba.njit(cache=False, **options)(f)

    return decorate if function is None else decorate(function)
