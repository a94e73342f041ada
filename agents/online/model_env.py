"""A Gymnasium environment whose dynamics is a trained unit: learn on the model, not the plant.

``gymnasium.make("agents/HonuModel-v0", unit="pendulum.honu", plant="honu_gym/...")``
builds it from a saved unit file. The plant environment lends its spaces, its reset
distribution (its reset observation starts the model) and its reward: a plant of
``honu_gym`` gives it through ``reward_from_observation`` (observe its state, or use a
plant whose reward depends on its outputs); for any other plant pass ``reward_fn``.
The unit must predict the whole observation from the whole action (as a
:class:`agents.HonuIdentifier` with default entries learns it), in the same action
representation the agent uses.
"""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np

from agents.units.honu import HONU

RewardFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], float]


class ModelEnv(gym.Env):
    """Step a dynamic unit in place of the plant.

    Parameters
    ----------
    unit : HONU or path
        A unit, or the path of a file written by ``unit.save``.
    plant : str or gymnasium.Env
        The plant's id (made with ``plant_kwargs``) or an environment.
    plant_kwargs : dict, optional
    reward_fn : callable, optional
        ``reward_fn(obs, action, next_obs, task) -> float``; default: the plant's
        ``reward_from_observation(next_obs, action, task)``.
    max_episode_steps : int, optional
        Used when the plant's spec has none.

    Notes
    -----
    ``reset`` resets the plant (same seed, same options) and starts the model from its
    observation, held for ``max_lag`` samples under zero action (a plant at rest). Each
    ``step`` feeds the action and the model's own past outputs (a free run) and returns
    the predicted observation, clipped into the observation space. ``info["model"]`` is
    True; ``info["task"]`` is the plant's task.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        unit: HONU | str,
        plant: str | gym.Env,
        plant_kwargs: dict[str, Any] | None = None,
        reward_fn: RewardFn | None = None,
        max_episode_steps: int | None = None,
    ) -> None:
        self.unit = unit if isinstance(unit, HONU) else HONU.load(unit)
        self.plant_env = (
            plant if isinstance(plant, gym.Env) else gym.make(plant, **(plant_kwargs or {}))
        )
        self.observation_space = self.plant_env.observation_space
        self.action_space = self.plant_env.action_space
        lags = self.unit.lags
        n_obs, n_act = self.observation_space.shape[0], self.action_space.shape[0]
        if (lags.n_out, lags.n_in) != (n_obs, n_act):
            raise ValueError(
                f"the unit predicts {lags.n_out} output(s) from {lags.n_in} input(s); the plant "
                f"has {n_obs} observation and {n_act} action entries: identify the whole "
                "observation from the whole action"
            )
        if reward_fn is None and not hasattr(self.plant_env.unwrapped, "reward_from_observation"):
            raise ValueError("this plant has no reward_from_observation: pass reward_fn")
        self.reward_fn = reward_fn
        spec = self.plant_env.spec
        self.max_episode_steps = max_episode_steps or (spec.max_episode_steps if spec else None)
        self._y: np.ndarray | None = None
        self._u: np.ndarray | None = None
        self._task = np.zeros(0)
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the plant for its start and task; start the model's history there."""
        super().reset(seed=seed)
        obs, info = self.plant_env.reset(seed=seed, options=options)
        m = self.unit.max_lag
        self._y = np.repeat(np.asarray(obs, dtype=float)[None], m, axis=0)
        self._u = np.zeros((m, self.action_space.shape[0]))
        self._task = np.asarray(getattr(self.plant_env.unwrapped, "task", np.zeros(0)))
        self._steps = 0
        return obs.astype(self.observation_space.dtype), {"model": True, "task": self._task.copy()}

    def step(self, action: Any):
        """Predict the next observation with the unit; reward it as the plant would."""
        if self._y is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=float).reshape(self.action_space.shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        # the unit's regressor wants the newest sample last in time order: simulate the
        # next sample of the recording [history, current action]
        u = np.vstack([self._u[1:], a[None]]) if self._u.shape[0] > 1 else a[None]
        u_ext = np.vstack([u, a[None]])
        y_ext = np.vstack([self._y, self._y[-1:]])
        with np.errstate(all="ignore"):
            pred = self.unit.simulate(u_ext, y_ext[:-1])[-1]
        obs_space = self.observation_space
        next_obs = np.clip(np.nan_to_num(pred, nan=0.0), obs_space.low, obs_space.high)
        prev = self._y[-1]
        self._y = np.vstack([self._y[1:], next_obs[None]])
        self._u = u
        self._steps += 1
        if self.reward_fn is not None:
            reward = float(self.reward_fn(prev, a, next_obs, self._task))
        else:
            reward = self.plant_env.unwrapped.reward_from_observation(next_obs, a, self._task)
        truncated = self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        info = {"model": True, "task": self._task.copy()}
        return next_obs.astype(obs_space.dtype), reward, False, bool(truncated), info

    def close(self) -> None:
        """Close the plant environment."""
        self.plant_env.close()
