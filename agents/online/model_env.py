"""A Gymnasium environment whose dynamics is a trained unit: learn on the model, not the plant.

``gymnasium.make("agents/HonuModel-v0", unit="pendulum.honu", plant="honu_gym/...")``
builds it from a saved unit file. The plant environment lends its spaces, its reset
distribution (its reset observation starts the model) and its reward: a plant of
``honu_gym`` gives it through ``reward_from_observation`` (observe its state, or use a
plant whose reward depends on its outputs); for any other plant pass ``reward_fn``.
The unit is any model of the protocol (:mod:`agents.core.protocol`): a HONU steps its
lagged outputs, a :class:`agents.MechanismHONU` its hidden velocity, a
:class:`agents.TankCascadeHONU` its hidden levels. It must predict the whole observation
from the whole action (as a :class:`agents.HonuIdentifier` with default entries learns
it), in the same action representation the agent uses.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from agents.core.checks import check_int
from agents.core.protocol import Model, check_model
from agents.data.saved import load_model

RewardFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], float]


def model_of(unit: Model | str) -> Model:
    """``unit`` itself, or the model a path names (any class's file, read once)."""
    if isinstance(unit, (str, bytes)) or hasattr(unit, "__fspath__"):
        return load_model(unit)
    return unit


def sampling_period_of(env: gym.Env, fps: bool = True) -> float | None:
    """An environment's step in seconds, or None if none is known.

    ``dt`` of it or of its ``plant``, else (with ``fps``) 1 / its render_fps.
    """
    base = env.unwrapped
    for holder in (base, getattr(base, "plant", None)):
        dt = getattr(holder, "dt", None)
        if isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0:
            return float(dt)
    rate = (env.metadata or {}).get("render_fps") if fps else None
    return 1.0 / float(rate) if isinstance(rate, (int, float)) and rate > 0 else None


class ModelEnv(gym.Env):
    """Step a dynamic unit in place of the plant.

    Parameters
    ----------
    unit : Model or path
        A model, or the path of a file written by its ``save`` (any model class).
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
    ``step`` is one free-run step of the model (``model.step``) and returns the
    predicted observation. A prediction that is not finite or leaves the observation
    space ends the episode: ``truncated=True``, ``info["model_diverged"] = True`` (the
    observation returned is the last one inside the space), counted in
    :attr:`n_diverged`, with one warning per environment. ``info["model"]`` is True;
    ``info["task"]`` is the plant's task. :attr:`state` is the model's state of the
    running episode (None before the first reset).

    ``gymnasium.make_vec("agents/HonuModel-v0", num_envs=N, vectorization_mode=
    "vector_entry_point", ...)`` steps N copies in one call
    (:class:`agents.online.model_vector_env.ModelVectorEnv`).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        unit: Model | str,
        plant: str | gym.Env,
        plant_kwargs: dict[str, Any] | None = None,
        reward_fn: RewardFn | None = None,
        max_episode_steps: int | None = None,
    ) -> None:
        self.unit = model_of(unit)
        check_model(self.unit, "ModelEnv")
        self.plant_env = (
            plant if isinstance(plant, gym.Env) else gym.make(plant, **(plant_kwargs or {}))
        )
        self.observation_space = self.plant_env.observation_space
        self.action_space = self.plant_env.action_space
        n_obs, n_act = self.observation_space.shape[0], self.action_space.shape[0]
        # identify the whole observation from the whole action
        self.unit.prepare_stream(n_act, n_obs, source="the plant")
        if reward_fn is None and not hasattr(self.plant_env.unwrapped, "reward_from_observation"):
            raise ValueError("this plant has no reward_from_observation: pass reward_fn")
        if reward_fn is None:
            self._check_reward()
        self._check_period()
        self.reward_fn = reward_fn
        # looked up once: ``unwrapped`` walks the wrappers at every call
        self._plant_reward = getattr(self.plant_env.unwrapped, "reward_from_observation", None)
        space = self.observation_space
        self._bounds = list(zip(space.low.tolist(), space.high.tolist(), strict=True))
        spec = self.plant_env.spec
        if max_episode_steps is not None:  # the batched env builds its episodes from these
            max_episode_steps = check_int("max_episode_steps", max_episode_steps, 1)
        self.max_episode_steps = max_episode_steps or (spec.max_episode_steps if spec else None)
        self.state: Any = None  # the model's, of the running episode
        self._obs: np.ndarray | None = None
        self._task = np.zeros(0)
        self._steps = 0
        self.n_diverged = 0

    def _check_period(self) -> None:
        """A model sampled at another period than the plant would run at the wrong speed."""
        # a declared dt only: a render rate is no promise of the step (never refuse on it)
        plant_dt = sampling_period_of(self.plant_env, fps=False)
        model_dt = getattr(self.unit, "dt", None)
        if plant_dt is not None and model_dt is not None:
            if not np.isclose(float(plant_dt), float(model_dt), rtol=1e-9, atol=0.0):
                raise ValueError(
                    f"the model's sampling period is {model_dt} s, the plant's {plant_dt} s: "
                    "identify it at the plant's period"
                )

    def _check_reward(self) -> None:
        """Refuse now, not at the first step inside a trainer, a reward the model cannot give.

        The plant's reward of a model's observation is tried once on the observation
        space's centre: a plant whose reward needs a state the model does not predict
        (an angles-only model of a plant rewarding angle and velocity) says so here.
        """
        space = self.observation_space
        bounded = np.isfinite(space.low) & np.isfinite(space.high)
        obs = np.where(
            bounded, np.where(bounded, space.low, 0) / 2 + np.where(bounded, space.high, 0) / 2, 0.0
        )
        task = getattr(self.plant_env.unwrapped, "task", None)
        task = np.zeros(0) if task is None else np.asarray(task)
        try:
            self.plant_env.unwrapped.reward_from_observation(
                obs, np.zeros(self.action_space.shape), task
            )
        except ValueError as exc:
            raise ValueError(
                f"the model environment cannot reward this model's predictions: {exc}"
            ) from exc
        except Exception:  # noqa: BLE001 - anything else needs a reset first; step will tell
            pass

    def reset_plant(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the plant; return its observation, the model's head from it and the task.

        The head is the observation held for ``max_lag`` samples under zero action (a
        plant at rest): ``(obs, y_head, u_head, task)``.
        """
        obs, _ = self.plant_env.reset(seed=seed, options=options)
        m = self.unit.max_lag
        head = np.repeat(np.asarray(obs, dtype=float)[None], m, axis=0)
        task = np.asarray(getattr(self.plant_env.unwrapped, "task", np.zeros(0)))
        return obs, head, np.zeros((m - 1, self.action_space.shape[0])), task

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the plant for its start and task; start the model's history there."""
        super().reset(seed=seed)
        obs, head, u_head, self._task = self.reset_plant(seed, options)
        self.state = self.unit.start(head, u_head)
        self._obs = np.asarray(obs, dtype=float)
        self._steps = 0
        return obs.astype(self.observation_space.dtype), {"model": True, "task": self._task.copy()}

    def step(self, action: Any):
        """Predict the next observation with the unit; reward it as the plant would."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        raw = np.asarray(action)
        if raw.dtype.kind not in "biuf":  # as the plants: no parsing, no truncation
            raise ValueError(f"action must hold real numbers, got {raw.dtype.name} {action!r}")
        a = raw.astype(float).reshape(self.action_space.shape)
        if not math.isfinite(a.sum()):  # one float test a step (a NaN or inf sums to one)
            raise ValueError(f"action must be finite, got {action!r}")
        space = self.action_space  # np.clip's result at a third of its cost
        a = np.minimum(np.maximum(a, space.low), space.high)
        with np.errstate(all="ignore"):
            pred = np.asarray(self.unit.step(self.state, a), dtype=float).reshape(-1)
        obs_space = self.observation_space
        # on floats (a few entries: a third of numpy's cost); NaN fails the comparisons,
        # an inf inside infinite bounds fails v - v == 0
        values = pred.tolist()
        diverged = len(values) != len(self._bounds) or not all(
            lo <= v <= hi and v - v == 0.0 for v, (lo, hi) in zip(values, self._bounds, strict=True)
        )
        prev = self._obs
        next_obs = prev if diverged else pred
        if diverged:
            self.n_diverged += 1
            if self.n_diverged == 1:
                warnings.warn(
                    f"the model's free run left the observation space at step {self._steps + 1} "
                    "(truncated; info['model_diverged'] is True): a model that diverges is no "
                    "place to train an agent",
                    RuntimeWarning,
                    stacklevel=2,
                )
        self._obs = next_obs
        self._steps += 1
        if self.reward_fn is not None:
            reward = float(self.reward_fn(prev, a, next_obs, self._task))
        else:
            reward = self._plant_reward(next_obs, a, self._task)
        truncated = diverged or (
            self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        )
        info = {"model": True, "task": self._task.copy(), "model_diverged": diverged}
        return next_obs.astype(obs_space.dtype), reward, False, bool(truncated), info

    def close(self) -> None:
        """Close the plant environment."""
        self.plant_env.close()
