"""Stable-Baselines3 glue: identify the plant from the agent's rollouts; train on a batched model.

Needs the ``rl`` extra (stable-baselines3). :class:`IdentifierCallback`: observations
must be the environment's raw ones (no ``VecNormalize``); the inputs are the actions the
environment received (``clipped_actions`` for on-policy agents, ``actions`` for
off-policy ones). :class:`SB3VectorEnv`: a Gymnasium vector environment (the batched
model environment) as SB3's ``VecEnv``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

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


class SB3VectorEnv(VecEnv):
    """A Gymnasium vector environment of same-step autoreset as an SB3 ``VecEnv``.

    ``SB3VectorEnv(gymnasium.make_vec("agents/HonuModel-v0", num_envs=N,
    vectorization_mode="vector_entry_point", autoreset_mode="same_step", ...))``: SB3
    then trains on N model runs stepped in one call. SB3's conventions: ``dones =
    terminated | truncated``, ``infos[i]["terminal_observation"]`` the final observation
    and ``infos[i]["TimeLimit.truncated"]`` for a truncation (the critic bootstraps).
    """

    def __init__(self, venv: VectorEnv) -> None:
        if venv.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
            raise ValueError(
                "SB3VectorEnv takes a vector environment of autoreset_mode='same_step' (SB3 "
                f"resets on the step an episode ends); got {venv.metadata.get('autoreset_mode')}"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Reset every sub-environment (with the seeds given to :meth:`seed`, if any)."""
        seeds = None if self._seeds[0] is None else list(self._seeds)
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the actions for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self):
        """Step every sub-environment; SB3's ``(obs, rewards, dones, infos)``."""
        if self._actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, info = self.venv.step(actions)
        dones = terminated | truncated
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        final = info.get("final_obs")
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = final[i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Close the vector environment."""
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        """The vector environment's attribute, once per index."""
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        """Set the vector environment's attribute (shared by every index)."""
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        """Call the vector environment's method once; its result per index."""
        method = getattr(self.venv, method_name)
        return [method(*args, **kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """No sub-environment is wrapped (one vector environment)."""
        return [False] * len(self._get_indices(indices))
