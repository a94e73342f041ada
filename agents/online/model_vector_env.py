"""N copies of the model environment stepped in one call: train on many model runs at once.

``gymnasium.make_vec("agents/HonuModel-v0", num_envs=N, vectorization_mode=
"vector_entry_point", unit=..., plant=...)`` makes a :class:`ModelVectorEnv`. Each
sub-environment is a :class:`agents.online.model_env.ModelEnv` for its resets (its own
plant gives its start and task, seeded as a ``SyncVectorEnv`` of N model environments
seeds them); the steps of all N go through one call of the model
(:class:`agents.core.protocol.RowStepping`, the mechanism's compiled step over a stack of
states) and one vectorized call of the plant's reward.
"""

from __future__ import annotations

import copy
import math
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from agents.core.protocol import Model, steps_rows
from agents.online.model_env import ModelEnv, RewardFn, model_of


class ModelVectorEnv(gym.vector.VectorEnv):
    """Step ``num_envs`` free runs of one model, reward them as the plant would.

    Parameters
    ----------
    unit, plant, plant_kwargs, reward_fn, max_episode_steps
        As :class:`agents.online.model_env.ModelEnv` (a plant given as an environment is
        copied for every sub-environment).
    num_envs : int
        Sub-environments.
    autoreset_mode : {"next_step", "same_step"}
        Gymnasium's autoreset modes. ``"next_step"`` (default, as ``SyncVectorEnv``): a
        sub-environment that ended on the previous step is reset instead of stepped
        (reward 0, not ended). ``"same_step"``: it is reset on the step it ends, that step
        returning the reset observation and ``info["final_obs"]`` (as SB3's vector
        environments do; :class:`agents.online.sb3.SB3VectorEnv` trains SB3 on it).
    outside : {"truncate", "clip"}
        A finite prediction outside the observation space: ``"truncate"`` (default) ends
        the run as diverged; ``"clip"`` clips it into the space and sets the run's
        model there (a real environment's observation cannot leave its box: a velocity
        bound is a saturation; and an agent rewarded with negative rewards learns to end
        its runs early where leaving the box ends them). Not finite: diverged either way.

    Notes
    -----
    Step for step what N :class:`ModelEnv` in a ``SyncVectorEnv`` give (tested).
    ``reset(seed=s)`` seeds sub-environment i with ``s + i``. A model of
    :class:`agents.core.protocol.RowStepping` steps all N in one call; any other model
    steps its N states in turn (correct, not fast).
    ``info``: ``model_diverged`` (N,) as the single environment's, ``task`` (N, k).
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        unit: Model | str,
        plant: str | gym.Env,
        plant_kwargs: dict[str, Any] | None = None,
        reward_fn: RewardFn | None = None,
        max_episode_steps: int | None = None,
        num_envs: int = 1,
        autoreset_mode: str | AutoresetMode = "next_step",
        outside: str = "truncate",
    ) -> None:
        if outside not in ("truncate", "clip"):
            raise ValueError(f"outside must be 'truncate' or 'clip', got {outside!r}")
        self.outside = outside
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        # a name or gymnasium's enum
        mode = modes.get(autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        if mode not in modes.values():
            raise ValueError(
                f"autoreset_mode must be 'next_step' or 'same_step', got {autoreset_mode!r}"
            )
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        model = model_of(unit)  # read once, shared: the sub-environments differ only in plants

        def plant_copy(i: int) -> str | gym.Env:
            return plant if isinstance(plant, str) or i == 0 else copy.deepcopy(plant)

        self.envs = [
            ModelEnv(model, plant_copy(i), plant_kwargs, reward_fn, max_episode_steps)
            for i in range(int(num_envs))
        ]
        first = self.envs[0]
        self.unit, self.reward_fn = model, reward_fn
        self.num_envs = int(num_envs)
        self.max_episode_steps = first.max_episode_steps
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rows: np.ndarray | None = None  # the states as rows (a RowStepping model)
        self._states: list[Any] = [None] * self.num_envs  # or as the model's objects
        self._obs = np.zeros((self.num_envs, *self.single_observation_space.shape))
        self._task = np.zeros((self.num_envs, 0))
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._done = np.zeros(self.num_envs, dtype=bool)
        self._started = False
        # looked up once, off the per-step path (``unwrapped`` walks the wrappers)
        self._row_stepping = steps_rows(model)
        plant = first.plant_env.unwrapped
        self._batched_reward = (
            getattr(plant, "rewards_from_observations", None) if reward_fn is None else None
        )
        self._plant_rewards = (
            [env.plant_env.unwrapped.reward_from_observation for env in self.envs]
            if reward_fn is None and self._batched_reward is None
            else []
        )
        self.n_diverged = 0

    def _start(self, i: int, seed: int | None, options: dict[str, Any] | None) -> None:
        """Reset sub-environment ``i``'s plant and start its model run there."""
        if self._row_stepping:  # the start as a row: no state object (10x cheaper)
            obs, head, u_head, task = self.envs[i].reset_plant(seed, options)
            row = self.unit.start_row(head, u_head)
            if self._rows is None:
                self._rows = np.zeros((self.num_envs, row.size))
            self._rows[i] = row
        else:
            obs, info = self.envs[i].reset(seed=seed, options=options)
            self._states[i], task = self.envs[i].state, info["task"]
        task = np.asarray(task, dtype=float).reshape(-1)
        if self._task.shape[1] != task.size:
            self._task = np.zeros((self.num_envs, task.size))
        self._obs[i], self._task[i], self._steps[i] = obs, task, 0

    def reset(self, *, seed: int | list[int | None] | None = None, options=None):
        """Reset every sub-environment; an int ``seed`` seeds sub-environment i with seed + i."""
        if seed is None or isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        elif isinstance(seed, (list, tuple)) and len(seed) == self.num_envs:
            seeds = list(seed)
        else:
            raise ValueError(
                f"seed must be an int, None or a list of {self.num_envs} ints or None, got {seed!r}"
            )
        for i in range(self.num_envs):
            self._start(i, seeds[i], options)
        self._done[:] = False
        self._started = True
        return self._obs.copy(), self._info(np.zeros(self.num_envs, dtype=bool))

    def step(self, actions: Any):
        """Step every model run; runs that ended on the previous step are reset instead."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        raw = np.asarray(actions)
        if raw.dtype.kind not in "biuf":
            raise ValueError(f"actions must hold real numbers, got {raw.dtype.name}")
        space = self.single_action_space
        a = raw.astype(float).reshape(self.num_envs, *space.shape)
        if not math.isfinite(a.sum()):
            raise ValueError("actions must be finite")
        a = np.minimum(np.maximum(a, space.low), space.high)
        with np.errstate(all="ignore"):
            pred = self._advance(a.reshape(self.num_envs, -1))
        obs_space = self.single_observation_space
        inside = ((pred >= obs_space.low) & (pred <= obs_space.high)).all(axis=1)
        finite = np.isfinite(pred).all(axis=1)
        if self.outside == "clip" and not inside.all():
            pred = self._clip(pred, finite & ~inside)
            inside = finite
        diverged = ~(inside & finite) & ~self._done
        prev = self._obs
        next_obs = np.where(diverged[:, None], prev, pred)
        self._obs = next_obs
        self._steps += 1
        reward = self._rewards(prev, a, next_obs)
        if diverged.any():
            self._warn(int(self._steps[np.flatnonzero(diverged)[0]]))
            self.n_diverged += int(diverged.sum())
        if self.max_episode_steps is None:
            truncated = diverged.copy()
        else:
            truncated = diverged | (self._steps >= self.max_episode_steps)
        terminated = np.zeros(self.num_envs, dtype=bool)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            info = self._info(diverged)
            ended = np.flatnonzero(truncated)
            if ended.size:
                final = np.empty(self.num_envs, dtype=object)
                final[ended] = list(self._obs[ended].copy())
                info["final_obs"], info["_final_obs"] = final, truncated.copy()
            for i in ended:
                self._start(i, None, None)
            return self._obs.copy(), reward, terminated, truncated, info
        for i in np.flatnonzero(self._done):  # the next-step autoreset
            self._start(i, None, None)
        reward[self._done] = 0.0
        truncated[self._done] = False
        self._done = truncated.copy()
        return self._obs.copy(), reward, terminated, truncated, self._info(diverged)

    def _advance(self, u: np.ndarray) -> np.ndarray:
        """Every run's next observation under its action: one call for a RowStepping model."""
        if self._rows is not None:
            self._rows, y = self.unit.step_rows(self._rows, u)
            return np.asarray(y, dtype=float)
        steps = zip(self._states, u, strict=True)
        return np.stack([np.asarray(self.unit.step(s, a), float).reshape(-1) for s, a in steps])

    def _clip(self, pred: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """``pred`` with ``rows`` clipped into the observation space, their runs set there.

        A state row that begins with the observation (a mechanism of ``outputs="state"``:
        ``[q, q', ...]``) has those entries clipped; any other run is restarted from the
        clipped observation held over the model's lags.
        """
        space = self.single_observation_space
        clipped = pred.copy()
        k, m = pred.shape[1], self.unit.max_lag
        u_head = np.zeros((m - 1, self.single_action_space.shape[0]))
        for i in np.flatnonzero(rows):
            clipped[i] = np.clip(pred[i], space.low, space.high)
            if self._rows is not None and np.array_equal(self._rows[i, :k], pred[i]):
                self._rows[i, :k] = clipped[i]
                continue
            head = np.repeat(clipped[i][None], m, axis=0)
            if self._rows is not None:
                self._rows[i] = self.unit.start_row(head, u_head)
            else:
                self._states[i] = self.unit.start(head, u_head)
        return clipped

    def _rewards(self, prev: np.ndarray, a: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """The plant's rewards of the predictions: one vectorized call where the plant has it."""
        if self._batched_reward is not None:
            return self._batched_reward(next_obs, a, self._task).astype(np.float64)
        if self.reward_fn is not None:
            rows = zip(prev, a, next_obs, self._task, strict=True)
            values = [self.reward_fn(p, x, n, t) for p, x, n, t in rows]
        else:
            rows = zip(self._plant_rewards, a, next_obs, self._task, strict=True)
            values = [reward(n, x, t) for reward, x, n, t in rows]
        return np.asarray(values, dtype=np.float64)

    def _warn(self, step: int) -> None:
        if self.n_diverged == 0:
            warnings.warn(
                f"a model run left the observation space at step {step} (truncated; "
                "info['model_diverged'] is True): a model that diverges is no place to train "
                "an agent",
                RuntimeWarning,
                stacklevel=3,
            )

    def _info(self, diverged: np.ndarray) -> dict[str, Any]:
        every = np.ones(self.num_envs, dtype=bool)
        return {
            "model": every.copy(),
            "_model": every.copy(),
            "model_diverged": diverged.copy(),
            "_model_diverged": every.copy(),
            "task": self._task.copy(),
            "_task": every.copy(),
        }

    def close(self, **kwargs: Any) -> None:
        """Close every sub-environment's plant."""
        for env in self.envs:
            env.close()
