"""Short reprs for models: the class, the settings that differ from the defaults, the size."""

from __future__ import annotations

import inspect
from typing import Any


def settings_repr(model: Any, names: tuple[str, ...], fitted: str = "") -> str:
    """``Class(dt=0.05, coulomb=True; fitted: 6 parameters)``, the numpy way: one line.

    ``names``: the constructor's settings (attributes of the same names); the first is
    always shown, the rest only where they differ from the constructor's default.
    """
    defaults = {
        k: p.default
        for k, p in inspect.signature(type(model).__init__).parameters.items()
        if p.default is not inspect.Parameter.empty
    }
    parts = []
    for i, name in enumerate(names):
        value = getattr(model, name, None)
        if i == 0 or name not in defaults or _differs(value, defaults[name]):
            parts.append(f"{name}={value!r}")
    tail = f"; {fitted}" if fitted else "; not fitted"
    return f"{type(model).__name__}({', '.join(parts)}{tail})"


def _differs(value: Any, default: Any) -> bool:
    try:
        return bool(value != default)
    except (TypeError, ValueError):  # arrays: compare as lists
        return list(value) != list(default)
