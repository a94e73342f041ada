"""Argument checks shared by every wing: one message per kind of bad value."""

from __future__ import annotations

from typing import Any

import numpy as np


def is_int(value: Any) -> bool:
    """Whether ``value`` is an integer (numpy's too), not a bool."""
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


def check_int(name: str, value: Any, low: int = 1, high: int | None = None) -> int:
    """``value`` as an int, or a ValueError naming ``name`` unless an integer in [low, high].

    ``high`` bounds counts a file or a caller could make absurd (a model with 10^9
    substeps hangs its first run; one of 10^7 tanks allocates gigabytes).
    """
    if not is_int(value) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be an integer <= {high}, got {value!r}")
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    """``value`` as a bool, or a ValueError unless it is True or False (a file's "false" is not)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_count(name: str, value: Any) -> int:
    """``value`` as an int, or a ValueError unless it is a positive integer (a count)."""
    if not is_int(value) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_choice(name: str, value: Any, choices: tuple) -> Any:
    """``value``, or a ValueError naming ``name`` unless it is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def check_positive(name: str, value: Any, upper: float | None = None) -> float:
    """``value`` as a float, or a ValueError unless finite, > 0 (and <= ``upper``)."""
    ok = isinstance(value, (int, float, np.floating)) and not isinstance(value, bool)
    ok = ok and bool(np.isfinite(value)) and value > 0
    if not ok or (upper is not None and value > upper):
        bound = f"in (0, {upper}]" if upper is not None else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return float(value)


def check_optional_positive(name: str, value: Any) -> float | None:
    """None, or ``value`` as a positive finite float (:func:`check_positive`)."""
    return None if value is None else check_positive(name, value)


def check_real(name: str, value: Any) -> np.ndarray:
    """``value`` as a float array, or a ValueError if it is not real numbers (complex, text)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"{name} must be real numbers, got {arr.dtype} values")
    return arr.astype(float)


def check_array(name: str, value: Any, shape: tuple, dtype: Any = float) -> np.ndarray:
    """``value`` as an array of ``shape``, or a ValueError saying which condition failed."""
    if np.iscomplexobj(value) and not np.issubdtype(np.dtype(dtype), np.complexfloating):
        raise ValueError(f"{name} must be real numbers, got complex values")
    arr = np.asarray(value, dtype=dtype)
    if arr.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ValueError(
            f"{name} must be finite: {int(bad.sum())} of its {arr.size} entries are not "
            f"(the first at index {np.unravel_index(int(np.argmax(bad)), arr.shape)})"
        )
    return arr
