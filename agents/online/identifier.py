"""Identify any Gymnasium environment online: a wrapper that adapts a unit on every step.

On each ``step(a_k)``: the inner ``step`` runs first (an action the plant rejects changes
nothing here), then the model predicts ``y_{k+1}`` from the history *before* it (the
observation ``y_{k+1}`` is not in the state yet, so the prediction is honest), and the
observed ``y_{k+1}`` scores the prediction and adapts the model. ``info["identifier"]``
reports it.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.core.checks import check_choice
from agents.core.protocol import Model, check_model
from agents.learners.online import OnlineLearner
from agents.online.batched import BatchedIdentification, can_batch
from agents.online.engine import MODES, OnlineIdentification
from agents.online.novelty import LearningEntropy


def _indices(name: str, value: Sequence[int] | None, size: int, default_all: bool) -> np.ndarray:
    if value is None:
        return np.arange(size) if default_all else np.arange(0)
    idx = np.asarray(value, dtype=int).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= size):
        raise ValueError(f"{name} must index entries 0..{size - 1}, got {idx.tolist()}")
    return idx


def _check_box(name: str, space: gym.Space) -> None:
    if not isinstance(space, spaces.Box):
        raise TypeError(f"HonuIdentifier requires a Box {name} space, got {type(space).__name__}")


class Channels:
    """Which observation entries are outputs and which action/observation entries inputs."""

    def __init__(self, obs_space, act_space, outputs, inputs, obs_inputs) -> None:
        _check_box("observation", obs_space)
        _check_box("action", act_space)
        n_obs, n_act = obs_space.shape[-1], act_space.shape[-1]
        self.outputs = _indices("outputs", outputs, n_obs, True)
        self.inputs = _indices("inputs", inputs, n_act, True)
        self.obs_inputs = _indices("obs_inputs", obs_inputs, n_obs, False)
        if self.outputs.size == 0 or self.inputs.size + self.obs_inputs.size == 0:
            raise ValueError("the identifier needs at least one output and one input entry")
        # the common case, every action entry and no observation one: the action as it is
        self._action_only = self.obs_inputs.size == 0 and np.array_equal(
            self.inputs, np.arange(n_act)
        )

    def u(self, action: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The unit's input: chosen action entries, then chosen observation entries."""
        if self._action_only:
            return np.asarray(action, float).reshape(-1)
        return np.concatenate(
            [
                np.asarray(action, float).reshape(-1)[self.inputs],
                np.asarray(obs, float).reshape(-1)[self.obs_inputs],
            ]
        )

    def y(self, obs: np.ndarray) -> np.ndarray:
        """The unit's output: the chosen observation entries."""
        return np.asarray(obs).reshape(-1)[self.outputs]


def prepare(model: Model, channels: Channels) -> None:
    """Give the model the channel counts of the chosen entries (a fitted model checks them)."""
    check_model(model, "the identifier")
    model.prepare_stream(channels.inputs.size + channels.obs_inputs.size, channels.outputs.size)


class HonuIdentifier(gym.Wrapper):
    """Adapt a model on every step of any environment with Box spaces.

    Parameters
    ----------
    env : gymnasium.Env
        Box observation and action spaces.
    unit : Model
        Any model of the protocol (:mod:`agents.core.protocol`): a HONU of any kind, a
        :class:`agents.MechanismHONU`, a :class:`agents.TankCascadeHONU`; its channel
        counts are set (or checked) from the chosen entries.
    learner : OnlineLearner or None
        GD, NGD, RLS or Adam, for a model linear in its parameters; None: the model only
        predicts and is scored (a fixed model, or one not linear in its parameters).
    outputs : sequence of int, optional
        Observation entries the unit predicts (default: all).
    inputs : sequence of int, optional
        Action entries that are the unit's inputs (default: all).
    obs_inputs : sequence of int, optional
        Observation entries also fed as inputs (exogenous signals, eq 66).
    mode : {"static", "dynamic"}
        Regressors of measured (one-step) or the unit's own (free-run) outputs.
    learning : bool
        Adapt (True) or only predict (False, evaluation); settable later.
    novelty : LearningEntropy, optional
        A learning-entropy detector; its score is in ``info["identifier"]["novelty"]``.

    Notes
    -----
    ``info["identifier"]`` holds ``prediction`` (made before the step), ``error``,
    ``nrmse`` (exponentially weighted over about 1000 steps), ``n_updates``, ``refused``
    and ``diverged`` flags, ``novelty`` and ``novel``, and ``ready`` (False during the
    first samples of an episode, before the lags are filled). Episode boundaries reset
    the history, never the weights.

    Examples
    --------
    >>> import gymnasium, honu_gym
    >>> from agents import CNU, NGD, HonuIdentifier
    >>> plant = gymnasium.make("honu_gym/TorsionalPendulum-v0")
    >>> env = HonuIdentifier(plant, CNU(ny=2, nu=2), NGD())
    >>> obs, info = env.reset(seed=0)
    >>> for _ in range(3):
    ...     obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> info["identifier"]["ready"], info["identifier"]["n_updates"]
    (True, 2)
    """

    def __init__(
        self,
        env: gym.Env,
        unit: Model,
        learner: OnlineLearner | None,
        outputs: Sequence[int] | None = None,
        inputs: Sequence[int] | None = None,
        obs_inputs: Sequence[int] | None = None,
        mode: str = "static",
        learning: bool = True,
        novelty: LearningEntropy | None = None,
    ) -> None:
        super().__init__(env)
        self.channels = Channels(
            env.observation_space, env.action_space, outputs, inputs, obs_inputs
        )
        prepare(unit, self.channels)
        self.engine = OnlineIdentification(unit, learner, 1, True, mode, novelty)
        self.learning = learning
        self._obs: np.ndarray | None = None

    @property
    def unit(self) -> Model:
        """The adapting unit."""
        return self.engine.units[0]

    @property
    def learning(self) -> bool:
        """Whether steps adapt the unit."""
        return self.engine.learning

    @learning.setter
    def learning(self, value: bool) -> None:
        self.engine.learning = bool(value)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the environment and the history (not the weights)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.engine.reset_stream(0, self.channels.y(obs))
        self._obs = obs
        info = dict(info)
        info["identifier"] = self.engine.idle_info(0)  # the step's keys: code may read it always
        return obs, info

    def step(self, action: Any):
        """Step the environment, predict ``y_{k+1}`` from the state before, adapt on it."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        # the inner step first: an action the plant rejects (it raises) changes nothing here
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.engine.predict(0, self.channels.u(action, self._obs))
        info = dict(info)
        info["identifier"] = self.engine.observe(0, self.channels.y(obs))
        self._obs = obs
        return obs, reward, terminated, truncated, info


class VectorHonuIdentifier(gym.vector.VectorWrapper):
    """:class:`HonuIdentifier` for a vector environment (``gymnasium.make_vec``).

    ``shared=True`` adapts one unit on every sub-environment's steps; ``shared=False``
    gives each its own copy (``units[i]``), identical to a single identifier on it. The
    step after a sub-environment ended is its autoreset step (``NEXT_STEP``): it restarts
    that history instead of adapting. ``info["identifier"]`` is a dict of arrays with one
    row per sub-environment (the keys of :class:`HonuIdentifier`'s; ``prediction``,
    ``error`` and ``nrmse`` NaN where not ``ready``).

    A HONU with real weights under GD, NGD, RLS or Adam (and no novelty detector) runs
    batched (:mod:`agents.online.batched`): one numpy computation per step for all
    sub-environments, per-environment weights as one stack; a shared unit under GD or
    NGD then takes the mean of the sub-environments' increments each step. Other models
    and learners step each sub-environment in turn (a shared unit then adapts on one
    after the other).

    Parameters
    ----------
    env : gymnasium.vector.VectorEnv
        A vector environment with the ``NEXT_STEP`` autoreset.
    unit : Model
        As :class:`HonuIdentifier`.
    learner : OnlineLearner or None
        As :class:`HonuIdentifier` (copied per sub-environment when not shared).
    outputs, inputs, obs_inputs : sequences of int, optional
        As :class:`HonuIdentifier`, per sub-environment.
    mode : {"static", "dynamic"}
        As :class:`HonuIdentifier`.
    shared : bool
        One unit for every sub-environment (True) or one copy each (False).
    learning : bool
        Adapt (True) or only predict (False).
    novelty : LearningEntropy, optional
        As :class:`HonuIdentifier`.
    """

    def __init__(
        self,
        env: gym.vector.VectorEnv,
        unit: Model,
        learner: OnlineLearner | None,
        outputs: Sequence[int] | None = None,
        inputs: Sequence[int] | None = None,
        obs_inputs: Sequence[int] | None = None,
        mode: str = "static",
        shared: bool = True,
        learning: bool = True,
        novelty: LearningEntropy | None = None,
    ) -> None:
        super().__init__(env)
        mode_meta = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        if mode_meta != gym.vector.AutoresetMode.NEXT_STEP:
            raise ValueError(f"VectorHonuIdentifier supports NEXT_STEP autoreset, got {mode_meta}")
        self.channels = Channels(
            env.single_observation_space, env.single_action_space, outputs, inputs, obs_inputs
        )
        prepare(unit, self.channels)
        check_choice("mode", mode, MODES)
        if can_batch(unit, learner, shared, novelty):
            self.batched = BatchedIdentification(unit, learner, env.num_envs, shared, mode)
            self.engine = None
        else:
            self.batched = None
            self.engine = OnlineIdentification(unit, learner, env.num_envs, shared, mode, novelty)
        self.learning = learning
        self._obs: np.ndarray | None = None
        self._ended = np.zeros(env.num_envs, dtype=bool)

    @property
    def learning(self) -> bool:
        """Whether steps adapt the units."""
        return (self.batched or self.engine).learning

    @learning.setter
    def learning(self, value: bool) -> None:
        (self.batched or self.engine).learning = bool(value)

    @property
    def units(self) -> list[Model]:
        """The unit of each sub-environment (the same object when shared)."""
        if self.batched is not None:
            self.batched.sync_learners()  # the learners' counters and states, as saved
            units = self.batched.units
            return units * self.num_envs if self.batched.shared else list(units)
        return [self.engine.unit_of(i) for i in range(self.num_envs)]

    def reset(self, *, seed=None, options=None):
        """Reset every sub-environment and its history."""
        obs, info = self.env.reset(seed=seed, options=options)
        if self.batched is not None:
            y = np.asarray(obs, float).reshape(self.num_envs, -1)[:, self.channels.outputs]
            self.batched.restart(np.ones(self.num_envs, dtype=bool), y)
        else:
            for i in range(self.num_envs):
                self.engine.reset_stream(i, self.channels.y(obs[i]))
        self._obs, self._ended[:] = obs, False
        return obs, info

    def step(self, actions):
        """Predict, step all, adapt each sub-environment (restart those autoresetting)."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        obs, rewards, terminated, truncated, infos = self.env.step(actions)  # may refuse
        if self.batched is not None:
            return self._step_batched(actions, obs, rewards, terminated, truncated, infos)
        for i in range(self.num_envs):
            if not self._ended[i]:
                self.engine.predict(i, self.channels.u(actions[i], self._obs[i]))
        records = []
        for i in range(self.num_envs):
            if self._ended[i]:  # this step was the sub-environment's reset
                self.engine.reset_stream(i, self.channels.y(obs[i]))
                records.append(
                    {
                        "ready": False,
                        "prediction": None,
                        "error": None,
                        "nrmse": None,
                        "refused": False,
                        "novelty": 0.0,
                        "novel": False,
                        "n_updates": self.engine.n_updates(i),
                    }
                )
            else:
                records.append(self.engine.observe(i, self.channels.y(obs[i])))
        self._ended = np.logical_or(terminated, truncated)
        self._obs = obs
        infos = dict(infos)
        infos["identifier"] = _as_arrays(records, self.channels.outputs.size)
        return obs, rewards, terminated, truncated, infos

    def _step_batched(self, actions, obs, rewards, terminated, truncated, infos):
        n, ch = self.num_envs, self.channels
        active = ~self._ended
        a = np.asarray(actions, float).reshape(n, -1)[:, ch.inputs]
        if ch.obs_inputs.size:
            previous = np.asarray(self._obs, float).reshape(n, -1)[:, ch.obs_inputs]
            a = np.concatenate([a, previous], axis=1)
        y = np.asarray(obs, float).reshape(n, -1)[:, ch.outputs]
        self.batched.predict(a, active)
        record = self.batched.observe(y, active)
        if self._ended.any():  # these steps were the sub-environments' resets
            self.batched.restart(self._ended, y)
        self._ended = np.logical_or(terminated, truncated)
        self._obs = obs
        infos = dict(infos)
        infos["identifier"] = record
        return obs, rewards, terminated, truncated, infos


def _as_arrays(records: list[dict[str, Any]], n_out: int) -> dict[str, np.ndarray]:
    """The per-sub-environment records as one dict of arrays (NaN where not ready)."""
    blank = np.full(n_out, np.nan)

    def column(key, default):
        return np.array([default if r.get(key) is None else r[key] for r in records])

    return {
        "ready": column("ready", False).astype(bool),
        "prediction": np.array(
            [blank if r["prediction"] is None else r["prediction"] for r in records]
        ),
        "error": np.array([blank if r["error"] is None else r["error"] for r in records]),
        "nrmse": column("nrmse", np.nan).astype(float),
        "n_updates": column("n_updates", 0).astype(np.int64),
        "refused": column("refused", False).astype(bool),
        "diverged": column("diverged", False).astype(bool),
        "novelty": column("novelty", 0.0).astype(float),
        "novel": column("novel", False).astype(bool),
    }
