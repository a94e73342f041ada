"""Excitation signals for identification experiments, each seeded by a Generator.

Every function returns a float64 array of ``n`` samples (one per sampling period).
"""

from __future__ import annotations

import numpy as np


def _check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    return int(n)


def _check_hold(hold_min: int, hold_max: int) -> None:
    if not (1 <= hold_min <= hold_max):
        raise ValueError(
            f"hold times must satisfy 1 <= hold_min <= hold_max, got {hold_min}, {hold_max}"
        )


def _check_range(low: float, high: float) -> None:
    if not (np.isfinite(low) and np.isfinite(high) and low <= high):
        raise ValueError(f"amplitude range must be finite with low <= high, got {low}, {high}")


def random_steps(
    rng: np.random.Generator,
    n: int,
    low: float,
    high: float,
    hold_min: int,
    hold_max: int,
) -> np.ndarray:
    """Random steps: amplitude uniform in [low, high], held a uniform number of samples.

    The thesis's training data: step k holds ``u = a_j`` for ``h_j`` samples,
    ``a_j ~ U(low, high)``, ``h_j ~ U{hold_min, ..., hold_max}``.

    Examples
    --------
    >>> import numpy as np
    >>> u = random_steps(np.random.default_rng(0), 10, -1.0, 1.0, 3, 3)
    >>> bool(u[0] == u[2] and u[2] != u[3])
    True
    """
    n = _check_n(n)
    _check_hold(hold_min, hold_max)
    _check_range(low, high)
    out = np.empty(n)
    k = 0
    while k < n:
        hold = int(rng.integers(hold_min, hold_max + 1))
        out[k : k + hold] = rng.uniform(low, high)
        k += hold
    return out


def aprbs(
    rng: np.random.Generator,
    n: int,
    low: float,
    high: float,
    hold_min: int,
    hold_max: int,
    levels: int | None = None,
) -> np.ndarray:
    """Amplitude-modulated pseudo-random binary signal (APRBS).

    Like :func:`random_steps`, but the amplitudes are drawn from ``levels`` equally
    spaced values in [low, high] (None: continuous amplitudes), each new one different
    from the last, so that every hold is a real step.
    """
    n = _check_n(n)
    _check_hold(hold_min, hold_max)
    _check_range(low, high)
    if levels is not None and levels < 2:
        raise ValueError(f"levels must be >= 2 or None, got {levels!r}")
    grid = None if levels is None else np.linspace(low, high, levels)
    out = np.empty(n)
    k, last = 0, None
    while k < n:
        hold = int(rng.integers(hold_min, hold_max + 1))
        value = last
        while value is None or value == last:
            value = float(rng.uniform(low, high) if grid is None else rng.choice(grid))
        out[k : k + hold] = value
        last = value
        k += hold
    return out


def multisine(
    rng: np.random.Generator,
    n: int,
    dt: float,
    f_max: float,
    amplitude: float = 1.0,
    f_min: float | None = None,
) -> np.ndarray:
    """Random-phase multisine with a flat spectrum on the DFT lines in [f_min, f_max].

    ``u_k = sum_l cos(2 pi f_l k dt + phi_l)``, ``f_l = l / (n dt)``,
    ``phi_l ~ U[0, 2 pi)``, scaled to an RMS of ``amplitude``: periodic over the record
    (the Schoukens multisine).
    """
    n = _check_n(n)
    if not (dt > 0 and f_max > 0):
        raise ValueError(f"dt and f_max must be > 0, got dt={dt}, f_max={f_max}")
    df = 1.0 / (n * dt)
    lines = np.arange(max(1, int(np.ceil((f_min or df) / df))), int(f_max / df) + 1)
    if lines.size == 0:
        raise ValueError(f"no DFT line in [{f_min}, {f_max}] Hz for n={n}, dt={dt}")
    phases = rng.uniform(0.0, 2.0 * np.pi, size=lines.size)
    k = np.arange(n)[:, None]
    u = np.cos(2.0 * np.pi * lines[None, :] * df * k * dt + phases).sum(axis=1)
    return amplitude * u / np.sqrt(np.mean(u**2))


def chirp(n: int, dt: float, f0: float, f1: float, amplitude: float = 1.0) -> np.ndarray:
    """Linear sweep from f0 to f1 Hz over the record: ``A sin(2 pi (f0 t + c t^2 / 2))``.

    Deterministic (no Generator): ``c = (f1 - f0) / T``, ``T = n dt``.
    """
    n = _check_n(n)
    if not (dt > 0 and f0 >= 0 and f1 >= 0):
        raise ValueError(f"dt must be > 0 and frequencies >= 0, got dt={dt}, f0={f0}, f1={f1}")
    t = np.arange(n) * dt
    c = (f1 - f0) / (n * dt)
    return amplitude * np.sin(2.0 * np.pi * (f0 * t + 0.5 * c * t**2))
