"""Learning entropy: novelty detection from unusually large weight updates (Bukovsky).

An adaptive unit that has learned its plant makes small, habitual weight updates; a
change in the plant (a new payload, a fault) makes it learn again, and its updates grow
beyond their recent magnitudes. Learning entropy counts how many weights update unusually:

    LE_k = 1 / (n_w n_alpha) sum_alpha sum_i [ |dw_i(k)| > alpha * mean_m |dw_i(k - m)| ]

the mean over the last ``window`` updates, for detection sensitivities ``alpha``
(Bukovsky, "Learning entropy: multiscale measure for incremental learning", Entropy 2013).
LE lies in [0, 1]; a sample is novel when LE exceeds ``threshold``.
"""

from __future__ import annotations

import numpy as np

from agents.core.checks import check_int


class LearningEntropy:
    """Online learning-entropy detector.

    Parameters
    ----------
    window : int
        Past updates whose mean magnitude is the habit of each weight.
    alphas : tuple of float
        Sensitivities: an update is unusual at alpha when it exceeds alpha times the habit.
    threshold : float
        Novelty when ``LE > threshold``.
    warmup : int
        Updates before any detection (the habit needs a full window).
    """

    def __init__(
        self,
        window: int = 100,
        alphas: tuple[float, ...] = (3.0, 6.0, 12.0, 24.0),
        threshold: float = 0.1,
        warmup: int | None = None,
    ) -> None:
        check_int("window", window, 2)
        if not alphas or any(not (a > 0) for a in alphas):
            raise ValueError(f"alphas must be positive numbers, got {alphas!r}")
        if not (0 <= threshold < 1):
            raise ValueError(f"threshold must be in [0, 1), got {threshold!r}")
        self.window, self.alphas, self.threshold = (
            window,
            np.asarray(alphas, float),
            float(threshold),
        )
        self.warmup = window if warmup is None else int(warmup)
        self.reset()

    def reset(self) -> None:
        """Forget the habit (the buffer of past update magnitudes)."""
        self._buf: np.ndarray | None = None
        self._sum: np.ndarray | None = None
        self._pos = 0
        self.count = 0
        self.score = 0.0

    @property
    def is_novel(self) -> bool:
        """Whether the last update was novel."""
        return self.score > self.threshold

    def update(self, dw: np.ndarray) -> float:
        """Take one weight increment (any shape); return its learning entropy."""
        mag = np.abs(np.asarray(dw)).ravel()
        if self._buf is None:
            self._buf = np.zeros((self.window, mag.size))
            self._sum = np.zeros(mag.size)
        if self.count >= self.warmup:
            habit = self._sum / min(self.count, self.window)
            # [ |dw_i| > alpha * habit_i ] averaged over weights and alphas
            unusual = mag[None, :] > self.alphas[:, None] * (habit[None, :] + 1e-300)
            self.score = float(np.mean(unusual))
        else:
            self.score = 0.0
        # slide the window: drop the oldest magnitude, keep the newest
        self._sum += mag - self._buf[self._pos]
        self._buf[self._pos] = mag
        self._pos = (self._pos + 1) % self.window
        self.count += 1
        return self.score
