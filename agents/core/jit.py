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

import os
import pickle
import sys
import warnings
from pathlib import Path
from typing import Any, Callable

import numba

_WARNED = [False]
_DAMAGE_WARNED = [False]
UNCOMPILED: list[str] = []  # kernels with no cache file yet: their first call compiles
_COMPILE_TOLD = [False]


def _has_cache(f: Callable) -> bool:
    """Whether numba's index file for ``f`` sits next to its source (the default place).

    With ``NUMBA_CACHE_DIR`` set the files live elsewhere: counted as cached (no notice).
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    source = Path(f.__code__.co_filename)
    pattern = f"{source.stem}.{f.__qualname__}-{f.__code__.co_firstlineno}.py*.nbi"
    return any((source.parent / "__pycache__").glob(pattern))


def cache_refused() -> bool:
    """Whether numba refused its disk cache here: compiled kernels die with the process."""
    return _WARNED[0]


def tell_first_compile() -> None:
    """Say once, on stderr, that kernels will compile at their first call, and how to do it ahead.

    Called after ``import agents``: a fresh install's first fits and runs would
    otherwise be silent for a minute or more.
    """
    warming = "agents.warmup" in getattr(sys, "orig_argv", [])  # it says so itself, with a bar
    if UNCOMPILED and not _COMPILE_TOLD[0] and not warming:
        _COMPILE_TOLD[0] = True
        if _WARNED[0]:  # no writable cache: nothing is kept, the warning said how to mend it
            kept = "at every start: no cache is writable here, see the warning"
        else:
            kept = "once: numba keeps them on disk"
        print(
            f"honu-gym: {len(UNCOMPILED)} numba kernels are not compiled yet; the first fits "
            f"and runs compile what they use (1-3 minutes in all, {kept}). "
            "`python -m agents.warmup` compiles them all now, with a bar.",
            file=sys.stderr,
            flush=True,
        )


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
        if not _has_cache(f):
            UNCOMPILED.append(f"{f.__module__}.{f.__qualname__}")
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
