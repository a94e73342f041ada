"""The running score of an online identification, for one stream or a stack of them.

Exponentially weighted NRMSE over about ``window`` samples: with ``a_k = max(1 / k,
1 / window)`` (so the first sample sets the sums and the first ``window`` average evenly),

    e2 <- (1 - a) e2 + a |e|^2,   mean <- mean + a (y - mean),
    var <- (1 - a) (var + a |y - mean|^2),   NRMSE = max_o sqrt(e2_o) / std_o

(``std`` 0 counts as 1). :func:`ewma` and :func:`nrmse` are the equations, written once for
floats (one channel: Python numbers are ~18x cheaper than arrays) and for arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def ewma(e2, mean, var, a, m2, y):
    """One sample's update of ``(e2, mean, var)`` with weight ``a`` and ``m2 = |e|^2``."""
    delta = y - mean
    d = abs(delta)
    return (1 - a) * e2 + a * m2, mean + a * delta, (1 - a) * (var + a * (d * d))


def nrmse(e2, var):
    """``sqrt(e2) / std`` of the worst channel (floats, or arrays reduced on the last axis)."""
    if isinstance(var, np.ndarray):
        std = np.sqrt(var)
        return np.max(np.sqrt(e2) / np.where(std > 0, std, 1.0), axis=-1)
    std = var**0.5
    return e2**0.5 / (std if std > 0 else 1.0)


class Score:
    """The score of one stream: :meth:`add` one error and output, get the NRMSE."""

    def __init__(self, window: int = 1000) -> None:
        self.window, self.count = window, 0
        self.e2: Any = 0.0
        self.mean: Any = 0.0
        self.var: Any = 0.0

    def add(self, e: np.ndarray, y: np.ndarray) -> float:
        """Add one error and output; return the current NRMSE (the worst channel)."""
        self.count += 1
        a = max(1.0 / self.count, 1.0 / self.window)
        if e.size == 1:  # one channel: the same sums on floats (18 -> 1 us a step)
            e, y = e.item(), np.asarray(y).item()
        m = abs(e)  # a product overflows to inf; a float's ** 2 raises OverflowError
        self.e2, self.mean, self.var = ewma(self.e2, self.mean, self.var, a, m * m, y)
        return float(nrmse(self.e2, self.var))


class StackScore:
    """The scores of ``n`` streams with ``n_out`` channels, each as :class:`Score`."""

    def __init__(self, n: int, n_out: int, window: int = 1000) -> None:
        self.window = window
        self.count = np.zeros(n)
        self.e2, self.mean, self.var = (np.zeros((n, n_out)) for _ in range(3))

    def add(self, e: np.ndarray, y: np.ndarray, ready: np.ndarray) -> np.ndarray:
        """Add the ``ready`` streams' errors ``e`` and outputs ``y`` (n, n_out); NaN elsewhere."""
        self.count[ready] += 1
        a = np.maximum(1.0 / np.maximum(self.count, 1.0), 1.0 / self.window)[:, None]
        m = np.abs(e)
        new = ewma(self.e2, self.mean, self.var, a, m * m, y)
        if ready.all():  # the common step: no masks
            self.e2, self.mean, self.var = new
            return nrmse(self.e2, self.var)
        r = ready[:, None]
        self.e2, self.mean, self.var = (
            np.where(r, n, o) for n, o in zip(new, (self.e2, self.mean, self.var), strict=True)
        )
        return np.where(ready, nrmse(self.e2, self.var), np.nan)
