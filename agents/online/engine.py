"""Online identification of a stream of measurements: the engine behind the wrappers.

For each stream (an environment, or one sub-environment of a vector) it keeps the
history of outputs and inputs; :meth:`OnlineIdentification.predict` forms ``x_k`` from it
and predicts ``y_{k+1}`` *before* the plant answers, :meth:`OnlineIdentification.observe`
takes the answer, scores the prediction and adapts the unit. Used by
:class:`agents.online.identifier.HonuIdentifier`, its vector form and the Stable-Baselines3
callback, so all three identify alike.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from agents.learners.online import OnlineLearner
from agents.online.novelty import LearningEntropy
from agents.units.honu import HONU

MODES = ("static", "dynamic")


class _Stream:
    """History of one stream: newest first, ``y_buf[0] = y_k``, ``u_buf[0] = u_k``."""

    def __init__(self, ny: int, nu: int, n_out: int, n_in: int, dtype) -> None:
        self.y_buf = np.zeros((max(ny, 1), n_out), dtype=dtype)
        self.u_buf = np.zeros((max(nu, 1), n_in), dtype=dtype)
        self.n_y = self.n_u = 0
        self.pending: tuple | None = None  # predict's results, kept until observe


class _Score:
    """Exponentially weighted NRMSE: ``sqrt(mean e^2) / std(y)`` over about ``window`` samples."""

    def __init__(self, window: int = 1000) -> None:
        self.window, self.count = window, 0
        self.e2 = self.mean = self.var = None

    def add(self, e: np.ndarray, y: np.ndarray) -> float:
        """Add one error and output; return the current NRMSE (the worst channel)."""
        self.count += 1
        a = max(1.0 / self.count, 1.0 / self.window)
        e2, y = np.abs(e) ** 2, np.asarray(y)
        if self.count == 1:
            self.e2 = e2.astype(float)
            self.mean = y.astype(np.result_type(y, float))
            self.var = np.zeros(e2.shape)
        else:
            self.e2 = (1 - a) * self.e2 + a * e2
            delta = y - self.mean
            self.mean = self.mean + a * delta
            self.var = (1 - a) * (self.var + a * np.abs(delta) ** 2)
        std = np.sqrt(self.var)
        return float(np.max(np.sqrt(self.e2) / np.where(std > 0, std, 1.0)))


class OnlineIdentification:
    """Predict-then-adapt identification of ``n_streams`` measurement streams.

    Parameters
    ----------
    unit : HONU
        The unit (any type), with its channel counts set. Its weights adapt in place.
    learner : OnlineLearner
        The online learner; its state is created for the unit if it has none.
    n_streams : int
        Independent streams (sub-environments).
    shared : bool
        One unit and learner for all streams (default), or a copy per stream.
    mode : {"static", "dynamic"}
        Static: the regressor holds measured outputs (one-step prediction). Dynamic: the
        unit's own predictions after the first ``ny`` measured outputs of an episode.
    novelty : LearningEntropy or None
        A learning-entropy detector fed with every accepted weight increment.
    """

    def __init__(
        self,
        unit: HONU,
        learner: OnlineLearner,
        n_streams: int = 1,
        shared: bool = True,
        mode: str = "static",
        novelty: LearningEntropy | None = None,
    ) -> None:
        if not isinstance(unit, HONU):
            raise TypeError(f"unit must be a HONU (or subclass), got {type(unit).__name__}")
        if not isinstance(learner, OnlineLearner):
            name = type(learner).__name__
            raise TypeError(f"learner must be an online learner (GD, NGD, RLS, Adam), got {name}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if unit.normalize and unit.scaling is None:
            raise ValueError("a normalize=True unit needs its scaling: fit it offline first")
        self.mode = mode
        lags = unit.lags
        if learner.shape != unit.weights.shape:
            learner.reset(unit.weights.shape, unit.dtype)
        unit.learner = learner
        copies = 1 if shared else n_streams
        self.units = [unit] + [copy.deepcopy(unit) for _ in range(copies - 1)]
        for u in self.units[1:]:
            u.learner = copy.deepcopy(learner)
        self.detectors = [
            None if novelty is None else (novelty if k == 0 else copy.deepcopy(novelty))
            for k in range(copies)
        ]
        self.scores = [_Score() for _ in range(copies)]
        self.shared = shared
        self.streams = [
            _Stream(lags.ny, lags.nu, lags.n_out, lags.n_in, unit.dtype) for _ in range(n_streams)
        ]
        self.learning = True

    def _owner(self, i: int) -> int:
        return 0 if self.shared else i

    def unit_of(self, i: int) -> HONU:
        """The unit that identifies stream ``i``."""
        return self.units[self._owner(i)]

    def reset_stream(self, i: int, y0: np.ndarray) -> None:
        """Start an episode on stream ``i`` from output ``y0``: history cleared, weights kept."""
        s = self.streams[i]
        s.n_y = s.n_u = 0
        s.pending = None
        self._push_y(i, y0)

    def _push_y(self, i: int, y: np.ndarray) -> None:
        s, unit = self.streams[i], self.unit_of(i)
        z = np.asarray(y, dtype=unit.dtype)
        if unit.scaling is not None:
            z = (z - unit.scaling["y_mean"]) / unit.scaling["y_std"]
        s.y_buf[1:] = s.y_buf[:-1]
        s.y_buf[0] = z
        s.n_y += 1

    def predict(self, i: int, u: np.ndarray) -> np.ndarray | None:
        """Take the input ``u_k`` of stream ``i``; return the prediction of ``y_{k+1}``.

        None until the episode has ``ny`` outputs and ``nu`` inputs of history.
        """
        s, unit = self.streams[i], self.unit_of(i)
        lags = unit.lags
        z = np.asarray(u, dtype=unit.dtype).reshape(lags.n_in)
        if unit.scaling is not None:
            z = (z - unit.scaling["u_mean"]) / unit.scaling["u_std"]
        s.u_buf[1:] = s.u_buf[:-1]
        s.u_buf[0] = z
        s.n_u += 1
        if s.n_y < lags.ny or s.n_u < lags.nu:
            s.pending = None
            return None
        x = np.empty(lags.n, dtype=unit.dtype)
        x[0] = 1.0
        if lags.ny:
            x[lags.y_slice] = s.y_buf[: lags.ny].ravel()
        if lags.nu:
            x[lags.y_slice.stop :] = s.u_buf[: lags.nu].ravel()
        yhat, direct = unit.basis.step(x, unit.weights)
        prediction = self._outward(unit, yhat)
        s.pending = (x, unit.weights, yhat, direct, prediction)
        return prediction

    @staticmethod
    def _outward(unit: HONU, z: np.ndarray) -> np.ndarray:
        if unit.scaling is None:
            return z.copy()
        return z * unit.scaling["y_std"] + unit.scaling["y_mean"]

    def observe(self, i: int, y: np.ndarray) -> dict[str, Any]:
        """Take the measured ``y_{k+1}`` of stream ``i``: score and (if learning) adapt.

        Returns the identifier's info: prediction, error, running NRMSE, update count,
        whether this update was refused, the novelty score.
        """
        s, k = self.streams[i], self._owner(i)
        unit = self.units[k]
        pending = s.pending
        s.pending = None
        info: dict[str, Any] = {
            "ready": pending is not None,
            "refused": False,
            "novelty": 0.0,
            "novel": False,
        }
        if pending is None:
            self._push_y(i, y)
            info.update(prediction=None, error=None, nrmse=None, n_updates=unit.learner.n_updates)
            return info
        x, weights_then, yhat, direct, prediction = pending
        z = np.asarray(y, dtype=unit.dtype)
        if unit.scaling is not None:
            z = (z - unit.scaling["y_mean"]) / unit.scaling["y_std"]
        if self.learning:
            # a shared unit may have adapted on another stream since this prediction: the
            # update uses the error of the current weights (the report keeps the honest one)
            y_now, direct = (
                (yhat, direct) if unit.weights is weights_then else unit.basis.step(x, unit.weights)
            )
            w_new, accepted = unit.learner.update(unit.weights, direct, z - y_now)
            info["refused"] = not accepted
            if accepted:
                detector = self.detectors[k]
                if detector is not None:
                    info["novelty"] = detector.update(w_new - unit.weights)
                    info["novel"] = detector.is_novel
                unit._weights = w_new
        error = np.asarray(y) - prediction
        info.update(
            prediction=prediction,
            error=error,
            nrmse=self.scores[k].add(error, y),
            n_updates=unit.learner.n_updates,
        )
        info["diverged"] = info["refused"] or not bool(np.all(np.isfinite(prediction)))
        # static: the measured output enters the history; dynamic: the unit's own
        self._push_y(i, y if self.mode == "static" or s.n_y < unit.lags.ny else prediction)
        return info
