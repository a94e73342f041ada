"""Stable-Baselines3 callback: identify the plant from the agent's own rollouts.

Needs the ``rl`` extra (stable-baselines3). Observations must be the environment's raw
ones (no ``VecNormalize``); the inputs are the actions the environment received
(``clipped_actions`` for on-policy agents, ``actions`` for off-policy ones).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.core.protocol import Model
from agents.learners.online import OnlineLearner
from agents.online.engine import OnlineIdentification
from agents.online.identifier import Channels, prepare
from agents.online.novelty import LearningEntropy


class IdentifierCallback(BaseCallback):
    """Adapt a unit on every environment step of an SB3 agent's training.

    The step's true next observation is ``infos[i]["terminal_observation"]`` when the
    episode ended (SB3's vector env has already reset it). Logs ``identifier/nrmse`` and
    ``identifier/abs_error`` to SB3's logger: means over the sub-environments and over the
    steps since the last dump (one value per rollout).

    Parameters
    ----------
    unit, learner, outputs, inputs, obs_inputs, mode, novelty
        As :class:`agents.HonuIdentifier`; one unit shared by all sub-environments.

    Attributes
    ----------
    errors : list of float
        Mean absolute one-step error of each step (ready streams only).
    """

    def __init__(
        self,
        unit: Model,
        learner: OnlineLearner | None,
        outputs: Sequence[int] | None = None,
        inputs: Sequence[int] | None = None,
        obs_inputs: Sequence[int] | None = None,
        mode: str = "static",
        novelty: LearningEntropy | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self._spec = (unit, learner, outputs, inputs, obs_inputs, mode, novelty)
        self.engine: OnlineIdentification | None = None
        self.channels: Channels | None = None
        self.errors: list[float] = []
        self.nrmse: list[float] = []

    def _on_training_start(self) -> None:
        unit, learner, outputs, inputs, obs_inputs, mode, novelty = self._spec
        env = self.training_env
        self.channels = Channels(
            env.observation_space, env.action_space, outputs, inputs, obs_inputs
        )
        prepare(unit, self.channels)
        self.engine = OnlineIdentification(unit, learner, env.num_envs, True, mode, novelty)
        last = self.model._last_obs  # noqa: SLF001 - SB3 keeps the last observation only there
        for i in range(env.num_envs):
            self.engine.reset_stream(i, self.channels.y(last[i]))

    def _on_step(self) -> bool:
        engine, ch = self.engine, self.channels
        # still the observation the actions answered (SB3 exposes it nowhere else)
        previous = self.model._last_obs  # noqa: SLF001
        actions = self.locals.get("clipped_actions", self.locals["actions"])
        new_obs, dones, infos = self.locals["new_obs"], self.locals["dones"], self.locals["infos"]
        errs, scores = [], []
        for i in range(len(dones)):
            engine.predict(i, ch.u(actions[i], previous[i]))
            final = infos[i].get("terminal_observation") if dones[i] else None
            rec = engine.observe(i, ch.y(new_obs[i] if final is None else final))
            if rec["ready"]:
                errs.append(float(np.mean(np.abs(rec["error"]))))
                scores.append(rec["nrmse"])
            if dones[i]:
                engine.reset_stream(i, ch.y(new_obs[i]))
        if errs:
            self.errors.append(float(np.mean(errs)))
            self.nrmse.append(float(np.mean(scores)))
            self.logger.record_mean("identifier/abs_error", self.errors[-1])
            self.logger.record_mean("identifier/nrmse", self.nrmse[-1])
        return True
