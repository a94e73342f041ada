"""Scores of an identified model on a test record.

NRMSE is ``sqrt(mean((yhat - y)^2)) / std(y)`` per output channel, over the samples after
the initialization window. A free run that diverges is reported by the sample where it
left the plausible range, never as a huge number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def nrmse(y_hat: np.ndarray, y: np.ndarray, start: int = 0) -> np.ndarray:
    """Normalized RMSE per channel over ``[start:]``; shape (channels,) (complex: on |.|).

    Examples
    --------
    >>> float(nrmse(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 4.0]))[0]) > 0
    True
    """
    y_hat, y = _as_2d(y_hat)[start:], _as_2d(y)[start:]
    scale = np.std(y, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    return np.sqrt(np.mean(np.abs(y_hat - y) ** 2, axis=0)) / scale


def _as_2d(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    return a[:, None] if a.ndim == 1 else a


@dataclass
class FreeRunScore:
    """Free-run score of one record.

    Attributes
    ----------
    nrmse : list of float or None
        Per channel; None when the run diverged.
    diverged_at : int or None
        First sample where the simulation left ``factor`` times the test range (or was
        not finite).
    """

    nrmse: list[float] | None
    diverged_at: int | None


def free_run_score(
    y_sim: np.ndarray, y: np.ndarray, start: int, factor: float = 10.0
) -> FreeRunScore:
    """Score a free run, detecting divergence: beyond ``factor`` x the test's peak deviation.

    Parameters
    ----------
    y_sim, y : ndarray, shape (N,) or (N, channels)
        Simulated and measured outputs.
    start : int
        Samples of initialization excluded from the score.
    factor : float
        A simulated sample farther from the measured mean than ``factor`` times the
        measured peak deviation counts as divergence.
    """
    y_sim, y = _as_2d(y_sim), _as_2d(y)
    centre = np.mean(y[start:], axis=0)
    peak = np.max(np.abs(y[start:] - centre), axis=0)
    bound = factor * np.where(peak > 0, peak, 1.0)
    bad = ~np.isfinite(y_sim[start:]).all(axis=1) | np.any(
        np.abs(y_sim[start:] - centre) > bound, axis=1
    )
    if np.any(bad):
        return FreeRunScore(nrmse=None, diverged_at=int(start + np.argmax(bad)))
    return FreeRunScore(nrmse=[float(v) for v in nrmse(y_sim, y, start)], diverged_at=None)
