"""Online identification of a stream of measurements: the engine behind the wrappers.

For each stream (an environment, or one sub-environment of a vector) it keeps the
model's step state (:mod:`agents.core.protocol`); :meth:`OnlineIdentification.predict`
asks the model for ``y_{k+1}`` *before* the plant answers, :meth:`OnlineIdentification.observe`
takes the answer, scores the prediction and, for a model linear in its parameters,
adapts it with the online learner. Used by :class:`agents.online.identifier.HonuIdentifier`,
its vector form and the Stable-Baselines3 callback, so all three identify alike. It calls
the model's public step API only: any model that speaks the protocol works.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from agents.core.checks import check_choice
from agents.core.protocol import Model, check_model, is_linear
from agents.learners.online import OnlineLearner
from agents.online.novelty import LearningEntropy
from agents.online.score import Score

MODES = ("static", "dynamic")


class OnlineIdentification:
    """Predict-then-adapt identification of ``n_streams`` measurement streams.

    Parameters
    ----------
    model : Model
        Any model of the protocol, with its channel counts set. Its parameters adapt in
        place.
    learner : OnlineLearner or None
        The online learner (its state is created for the model if it has none); needs a
        model linear in its parameters. None: predict and score only.
    n_streams : int
        Independent streams (sub-environments).
    shared : bool
        One model and learner for all streams (default), or a copy per stream.
    mode : {"static", "dynamic"}
        Static: every measured output enters the model's state (one-step prediction).
        Dynamic: the model runs free on its own predictions after the first samples of an
        episode.
    novelty : LearningEntropy or None
        A learning-entropy detector fed with every accepted parameter increment.
    """

    def __init__(
        self,
        model: Model,
        learner: OnlineLearner | None,
        n_streams: int = 1,
        shared: bool = True,
        mode: str = "static",
        novelty: LearningEntropy | None = None,
    ) -> None:
        check_model(model, "the online engine")
        if learner is not None and not isinstance(learner, OnlineLearner):
            name = type(learner).__name__
            raise TypeError(
                f"learner must be an online learner (GD, NGD, RLS, Adam) or None, got {name}"
            )
        if learner is not None and not is_linear(model):
            raise TypeError(
                f"{type(model).__name__} is not linear in its parameters: online learners "
                "cannot adapt it (pass learner=None to predict and score only)"
            )
        check_choice("mode", mode, MODES)
        self.mode = mode
        if learner is not None:
            shape = model.parameters.shape
            if learner.shape != shape:
                learner.reset(shape, model.parameters.dtype)
            model.learner = learner  # a HONU saves its learner's state with it
        copies = 1 if shared else n_streams
        self.units = [model] + [copy.deepcopy(model) for _ in range(copies - 1)]
        self.learners = [learner] + [copy.deepcopy(learner) for _ in range(copies - 1)]
        for m, lrn in zip(self.units[1:], self.learners[1:], strict=True):
            m.learner = lrn
        self.detectors = [
            None if novelty is None else (novelty if k == 0 else copy.deepcopy(novelty))
            for k in range(copies)
        ]
        self.scores = [Score() for _ in range(copies)]
        self.shared = shared
        self.states: list[Any] = [None] * n_streams
        self.pending: list[np.ndarray | None] = [None] * n_streams
        self.learning = True

    def _owner(self, i: int) -> int:
        return 0 if self.shared else i

    def unit_of(self, i: int) -> Model:
        """The model that identifies stream ``i``."""
        return self.units[self._owner(i)]

    def n_updates(self, i: int) -> int:
        """Accepted updates of stream ``i``'s learner (0 without one)."""
        learner = self.learners[self._owner(i)]
        return 0 if learner is None else learner.n_updates

    def reset_stream(self, i: int, y0: np.ndarray) -> None:
        """Start an episode on stream ``i`` from output ``y0``: state restarted, weights kept."""
        self.states[i] = self.unit_of(i).start(np.asarray(y0)[None])
        self.pending[i] = None

    def idle_info(self, i: int) -> dict[str, Any]:
        """The info of a step that predicted nothing (a reset): the keys of :meth:`observe`."""
        return {
            "ready": False,
            "refused": False,
            "novelty": 0.0,
            "novel": False,
            "prediction": None,
            "error": None,
            "nrmse": None,
            "n_updates": self.n_updates(i),
            "diverged": False,
            "outlier": False,
            "outliers": getattr(self.states[i], "outliers", 0),
        }

    def predict(self, i: int, u: np.ndarray) -> np.ndarray | None:
        """Take the input ``u_k`` of stream ``i``; return the prediction of ``y_{k+1}``.

        None until the episode has enough history for the model.
        """
        prediction = self.units[self._owner(i)].step(self.states[i], u)
        self.pending[i] = prediction
        return prediction

    def observe(self, i: int, y: np.ndarray) -> dict[str, Any]:
        """Take the measured ``y_{k+1}`` of stream ``i``: score and (if learning) adapt.

        Returns the identifier's info: prediction, error, running NRMSE, update count,
        whether this update was refused, the novelty score.
        """
        k = self._owner(i)
        model, learner, state = self.units[k], self.learners[k], self.states[i]
        prediction = self.pending[i]
        self.pending[i] = None
        if prediction is None:
            model.observe(state, y)  # the history fills with measurements
            return self.idle_info(i)
        info: dict[str, Any] = {"ready": True, "refused": False, "novelty": 0.0, "novel": False}
        if self.learning and learner is not None:
            row = model.adaptation(state, y)
            if row is not None:
                weights = model.parameters
                w_new, accepted = learner.update(weights, *row)
                info["refused"] = not accepted
                if accepted:
                    detector = self.detectors[k]
                    if detector is not None:
                        info["novelty"] = detector.update(w_new - weights)
                        info["novel"] = detector.is_novel
                    model.parameters = w_new
        outliers = getattr(state, "outliers", None)  # a model that gates its measurements
        if self.mode == "static":  # dynamic: the model's own prediction stays in its state
            model.observe(state, y)
        glitch = outliers is not None and state.outliers > outliers
        error = y - prediction
        info["prediction"] = prediction
        info["error"] = error
        info["outlier"] = glitch  # refused by the model's gate: not scored, not learned
        info["outliers"] = 0 if outliers is None else state.outliers
        info["nrmse"] = None if glitch else self.scores[k].add(error, y)
        info["n_updates"] = 0 if learner is None else learner.n_updates
        finite = (
            math.isfinite(abs(prediction.item()))  # one output: a float test (1.5 -> 0.1 us)
            if prediction.size == 1
            else bool(np.isfinite(prediction).all())
        )
        info["diverged"] = info["refused"] or not finite
        return info
