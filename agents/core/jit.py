"""numba's ``njit`` with its cache where it can have one, and in memory where it cannot.

``@njit`` is ``numba.njit(cache=True)``: compiled kernels are kept on disk (next to the
sources or in ``NUMBA_CACHE_DIR``) and load in milliseconds on the next start. Where no
cache directory is writable (a read-only install, an unwritable ``NUMBA_CACHE_DIR`` or
HOME), numba refuses ``cache=True`` at import; then the kernels compile in memory (as
fast, but again at every start) and one warning says how to give them a cache.
"""

from __future__ import annotations

import warnings
from typing import Any, Callable

import numba

_WARNED = [False]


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
