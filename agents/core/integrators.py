"""The one Runge-Kutta step of ``agents`` (the plants keep their own: neither imports the other)."""

from __future__ import annotations

from typing import Callable

import numpy as np


def rk4_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    """One classical RK4 step of ``x' = f(x)`` with step ``h`` (the input held by ``f``).

    ``x_+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4)``, ``k1 = f(x)``, ``k2 = f(x + h/2 k1)``,
    ``k3 = f(x + h/2 k2)``, ``k4 = f(x + h k3)``; ``x`` may carry a batch axis.
    """
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
