"""The machinery every plant shares: a batched plant model and its two environments.

A :class:`Plant` is the physics and the task of one plant type, written for a batch of B
plants at once (leading axis). :class:`PlantEnv` steps one plant (B = 1) and
:class:`PlantVectorEnv` steps N plants in one numpy call; both run the same code, so a
vector of N plants equals N single environments seeded alike.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

OBSERVE_MODES = ("output", "state")


class Plant:
    """Base of the plant models: a batched discrete-time transition, its output and task.

    Subclasses set the attributes in ``__init__`` and override the methods. Every method
    works on a batch: ``x`` (B, nx), ``u`` (B, nu), ``t`` (B,), ``task`` (B, nk).

    Attributes
    ----------
    dt : float
        Sampling period (s).
    state_names, output_names, action_names : tuple of str
        Names of the state, output and action entries (with units).
    action_low, action_high : ndarray, shape (nu,)
        Physical action limits; actions outside are clipped.
    option_keys : tuple of str
        Keys that ``reset(options=...)`` accepts besides ``"state"``.
    state_bound, output_bound : ndarray, shape (nx,), (ny,)
        Finite envelope of the observation space, ``|x_i - centre_i| <= bound_i``: what
        the plant reaches from rest under admissible inputs (a physical estimate, not a
        clip: values are never altered).
    output_centre : ndarray, shape (ny,)
        Centre of the output envelope (the output at rest).
    """

    dt: float = 1.0
    state_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    action_names: tuple[str, ...] = ()
    action_low: np.ndarray
    action_high: np.ndarray
    option_keys: tuple[str, ...] = ()
    state_bound: np.ndarray
    output_bound: np.ndarray

    @property
    def output_centre(self) -> np.ndarray:
        """Centre of the output envelope; zero unless the plant has an output offset."""
        return np.zeros(len(self.output_names))

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """Draw the starting state of one plant, shape (nx,)."""
        raise NotImplementedError

    @property
    def random_start(self) -> bool:
        """Whether :meth:`initial_state` draws from its generator.

        False: it returns the same state and never touches the generator, so a vector of
        plants starts (and autoresets) without making one generator per plant.
        """
        return True

    def task(self, options: dict[str, Any]) -> np.ndarray:
        """Return the task vector (reference or target) of one plant, shape (nk,)."""
        return np.zeros(0)

    def transition(self, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Return the states one period later, shape (B, nx)."""
        raise NotImplementedError

    def output(self, x: np.ndarray) -> np.ndarray:
        """Return the measured outputs, shape (B, ny)."""
        raise NotImplementedError

    def reward(self, x: np.ndarray, u: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Return the reward of each plant for reaching ``x`` under ``u``, shape (B,)."""
        raise NotImplementedError

    def extra_info(self, t: np.ndarray, x: np.ndarray) -> dict[str, np.ndarray]:
        """Return plant-specific info entries, each of shape (B, ...)."""
        return {}

    def render_frame(self, x: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Draw one plant's state ``x`` (nx,) as an RGB image (H, W, 3) of uint8."""
        raise NotImplementedError(f"{type(self).__name__} has no rendering")


def can_render(plant: Plant) -> bool:
    """Whether ``plant`` overrides :meth:`Plant.render_frame`."""
    return type(plant).render_frame is not Plant.render_frame


def params_with_overrides(cls: type, params: Any, overrides: dict[str, Any]) -> Any:
    """Return ``params`` (or ``cls()``) with fields replaced by ``overrides``.

    Lets ``gymnasium.make(id, m=0.5)`` set one physical constant. Unknown names raise.
    """
    base = cls() if params is None else params
    if not isinstance(base, cls):
        raise TypeError(f"params must be a {cls.__name__}, got {type(params).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(
            f"unknown argument(s) {unknown}; physical parameters of {cls.__name__} are "
            f"{sorted(names)}"
        )
    return dataclasses.replace(base, **overrides)


def check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number > 0 (or >= 0)."""
    ok = isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")


class _PlantStepper:
    """State, validation and stepping shared by the single and the vector environment."""

    def __init__(
        self,
        plant: Plant,
        observe: str,
        noise_std: float | np.ndarray,
        normalize_actions: bool,
    ) -> None:
        if observe not in OBSERVE_MODES:
            raise ValueError(f"observe must be one of {OBSERVE_MODES}, got {observe!r}")
        self.plant = plant
        self.observe = observe
        n_obs = len(plant.output_names if observe == "output" else plant.state_names)
        noise = np.broadcast_to(np.asarray(noise_std, dtype=np.float64), (n_obs,)).copy()
        if not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(f"noise_std must be finite and >= 0, got {noise_std!r}")
        self.noise_std = noise
        self.noisy = bool(np.any(noise > 0))
        self.normalize_actions = bool(normalize_actions)
        if self.normalize_actions:
            n_act = len(plant.action_names)
            self.action_space = spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
        else:
            self.action_space = spaces.Box(
                plant.action_low.astype(np.float64),
                plant.action_high.astype(np.float64),
                dtype=np.float64,
            )
        if observe == "output":
            centre, bound = plant.output_centre, plant.output_bound
        else:
            centre, bound = np.zeros(n_obs), plant.state_bound
        bound = np.asarray(bound, dtype=np.float64) + 10.0 * noise
        self.observation_space = spaces.Box(centre - bound, centre + bound, dtype=np.float64)

    def physical_action(self, action: Any, batch: int | None) -> np.ndarray:
        """Validate ``action`` and map it to clipped physical units, shape (B, nu)."""
        shape = self.action_space.shape
        expect = shape if batch is None else (batch, *shape)
        # a float64 array needs no conversion (the per-step path: 6.4 -> 2 us a step)
        fast = type(action) is np.ndarray and action.dtype == np.float64
        a = action if fast else real_array(action)
        if a is None:
            raise ValueError(f"action must be real numbers of shape {expect}, got {action!r}")
        if batch is None and a.ndim == 0 and shape == (1,):
            a = a.reshape(1)
        if a.shape != expect:
            raise ValueError(f"action must have shape {expect}, got shape {a.shape}: {action!r}")
        a = a.reshape(-1, shape[0])
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {action!r}")
        low, high = self.plant.action_low, self.plant.action_high
        if self.normalize_actions:
            # u = low + (a + 1) / 2 (high - low), a clipped to [-1, 1]
            a = low + 0.5 * (np.minimum(np.maximum(a, -1.0), 1.0) + 1.0) * (high - low)
        # np.clip's own result, at a third of its cost on small arrays
        return np.minimum(np.maximum(a, low), high)

    def observation(self, x: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        """Return the (noisy) observations of the batch ``x``, shape (B, n_obs)."""
        y = self.plant.output(x) if self.observe == "output" else x.copy()
        if self.noisy:
            noise = np.stack([rng.normal(0.0, 1.0, size=y.shape[1]) for rng in rngs])
            y = y + noise * self.noise_std
        return np.asarray(y, dtype=np.float64)

    def info(self, t: np.ndarray, x: np.ndarray) -> dict[str, np.ndarray]:
        """Return the info arrays of the batch: true state, time and plant entries."""
        return {"state": x.copy(), "time": t.copy(), **self.plant.extra_info(t, x)}

    def check_options(self, options: Any) -> tuple[np.ndarray | None, np.ndarray]:
        """Validate reset ``options`` (no random draw): the given state or None, the task.

        A state must lie inside the declared envelope (``state_bound``, and its outputs
        inside the observation space's); every bad option is named with the type it needs.
        """
        allowed = ("state", *self.plant.option_keys)
        if options is None:
            options = {}
        if not isinstance(options, dict):
            raise ValueError(
                f"reset options must be a dict with keys among {list(allowed)}, "
                f"got {type(options).__name__} {options!r}"
            )
        unknown = sorted(set(options) - set(allowed), key=str)
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(allowed)}")
        for key in self.plant.option_keys:
            if key in options and real_array(options[key]) is None:
                raise ValueError(
                    f"options[{key!r}] must be a number or numbers, got {options[key]!r}"
                )
        try:
            task = np.asarray(self.plant.task(options), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"a reset option is invalid: {exc}") from exc
        x0 = None
        if "state" in options:
            nx = len(self.plant.state_names)
            need = f"options['state'] must be {nx} finite numbers"
            x0 = real_array(options["state"])
            if x0 is None:
                raise ValueError(f"{need}, got {options['state']!r}")
            if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
                raise ValueError(f"{need}, got {options['state']!r}")
            bound = np.asarray(self.plant.state_bound, dtype=np.float64)
            y0 = self.plant.output(x0[None])[0]
            centre, y_bound = self.plant.output_centre, self.plant.output_bound
            if np.any(np.abs(x0) > bound) or np.any(np.abs(y0 - centre) > y_bound):
                raise ValueError(
                    f"options['state'] {options['state']!r} lies outside the plant's envelope "
                    f"(|state| <= {bound.tolist()})"
                )
        return x0, task

    def start(self, rng: np.random.Generator, checked: tuple) -> tuple[np.ndarray, np.ndarray]:
        """The initial state (nx,) and task (nk,) of one plant.

        ``checked`` is :meth:`check_options`'s result: the given state, or None to draw
        one from ``rng``.
        """
        x0, task = checked
        if x0 is None:
            x0 = np.asarray(self.plant.initial_state(rng), dtype=np.float64)
        return x0, task


def real_array(value: Any) -> np.ndarray | None:
    """``value`` as a float64 array if it is real numbers (nested or not), else None.

    Strings, complex numbers, objects and ragged lists are None, even when numpy could
    parse or cast them.
    """
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):  # ragged
        return None
    return a.astype(np.float64, copy=False) if a.dtype.kind in "biuf" else None


class PlantEnv(gym.Env):
    """A Gymnasium environment stepping one :class:`Plant`.

    Parameters
    ----------
    plant_factory : callable
        Makes the :class:`Plant` from ``plant_kwargs`` (its physical constants, period,
        integrator, task), usually a Plant subclass.
    render_mode : {None, "rgb_array", "human"}
        Rendering; only plants with ``render_frame`` support it.
    observe : {"output", "state"}
        Observe the measured outputs (default) or the full state.
    noise_std : float or array
        Standard deviation of Gaussian measurement noise added to each observation, drawn
        from ``self.np_random``. The true state stays in ``info["state"]``.
    normalize_actions : bool
        If True the action space is ``Box(-1, 1)`` of float32 (what Stable-Baselines3
        advises), mapped linearly onto the physical limits.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(
        self,
        plant_factory: Callable[..., Plant],
        render_mode: str | None = None,
        observe: str = "output",
        noise_std: float | np.ndarray = 0.0,
        normalize_actions: bool = False,
        **plant_kwargs: Any,
    ) -> None:
        plant = plant_factory(**plant_kwargs)
        modes = self.metadata["render_modes"] if can_render(plant) else []
        self.metadata = {"render_modes": modes, "render_fps": max(1, round(1.0 / plant.dt))}
        if render_mode is not None and render_mode not in modes:
            raise ValueError(f"render_mode must be None or one of {modes}, got {render_mode!r}")
        self._stepper = _PlantStepper(plant, observe, noise_std, normalize_actions)
        self.plant = plant
        self.render_mode = render_mode
        self.action_space = self._stepper.action_space
        self.observation_space = self._stepper.observation_space
        self._x: np.ndarray | None = None
        self._t = np.zeros(1)
        self._task = np.zeros((1, 0))
        self._window: Any = None

    @property
    def state(self) -> np.ndarray:
        """The true state of the plant, shape (nx,) (a copy)."""
        if self._x is None:
            raise RuntimeError("call reset() before reading the state")
        return self._x[0].copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; ``options`` may set ``"state"`` and the plant's task keys.

        Options are checked before anything changes: a rejected reset leaves the
        environment (and its random generator) as it was.
        """
        checked = self._stepper.check_options(options)
        super().reset(seed=seed)
        x0, task = self._stepper.start(self.np_random, checked)
        self._x, self._task, self._t = x0[None, :], task[None, :], np.zeros(1)
        obs = self._stepper.observation(self._x, [self.np_random])[0]
        if self.render_mode == "human":
            self.render()
        return obs, self._info()

    def step(self, action: Any):
        """Apply ``action`` for one period; return (obs, reward, terminated, truncated, info)."""
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        u = self._stepper.physical_action(action, batch=None)
        x_next = self.plant.transition(self._t, self._x, u)
        reward = float(self.plant.reward(x_next, u, self._task)[0])
        self._x, self._t = x_next, self._t + self.plant.dt
        obs = self._stepper.observation(self._x, [self.np_random])[0]
        if self.render_mode == "human":
            self.render()
        return obs, reward, False, False, self._info()

    def _info(self) -> dict[str, Any]:
        info = self._stepper.info(self._t, self._x)
        return {k: (float(v[0]) if v.ndim == 1 else v[0]) for k, v in info.items()}

    @property
    def angle_observations(self) -> tuple[int, ...]:
        """The observation entries that are angles (named in rad): a learner's cos and sin."""
        plant = self.plant
        names = plant.state_names if self._stepper.observe == "state" else plant.output_names
        return tuple(i for i, name in enumerate(names) if name.endswith("(rad)"))

    @property
    def task(self) -> np.ndarray:
        """The episode's task vector (reference or target), a copy."""
        return self._task[0].copy()

    def reward_from_observation(self, obs: np.ndarray, action: Any, task: np.ndarray) -> float:
        """The reward this plant gives for reaching ``obs`` under ``action``.

        For a model of the plant (an environment stepping a learned unit): it needs the
        observation to determine the reward, so ``observe="state"``, or a plant whose
        reward depends on its outputs only (the linear plants and the impedance).
        """
        u = self._stepper.physical_action(action, batch=None)
        obs = np.asarray(obs, dtype=np.float64).reshape(1, -1)
        return float(self._observed_reward()(obs, u, task[None, :])[0])

    def rewards_from_observations(
        self, obs: np.ndarray, actions: Any, tasks: np.ndarray
    ) -> np.ndarray:
        """:meth:`reward_from_observation` of a batch, in one vectorized call.

        ``obs`` (B, n_obs), ``actions`` (B, ...), ``tasks`` (B, n_task): a batched model
        environment's.
        """
        obs = np.asarray(obs, dtype=np.float64)
        u = self._stepper.physical_action(actions, batch=obs.shape[0])
        return np.asarray(self._observed_reward()(obs, u, np.asarray(tasks)), dtype=np.float64)

    def _observed_reward(self) -> Callable[..., np.ndarray]:
        """The plant's reward as a function of what this environment observes."""
        if self._stepper.observe == "state":
            return self.plant.reward
        output_reward = getattr(self.plant, "output_reward", None)
        if output_reward is None:
            raise ValueError(
                f"{type(self.plant).__name__}'s reward needs its full state: make the plant "
                "with observe='state', or pass a reward function"
            )
        return output_reward

    def render(self) -> np.ndarray | None:
        """Return an RGB frame (``"rgb_array"``) or show it in a window (``"human"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        if self._x is None:
            raise RuntimeError("call reset() before render()")
        frame = self.plant.render_frame(self._x[0], self._task[0])
        if self.render_mode == "rgb_array":
            return frame
        from honu_gym.rendering import show_frame

        self._window = show_frame(self._window, frame, self.metadata["render_fps"])
        return None

    def close(self) -> None:
        """Close the render window, if any."""
        if self._window is not None:
            from honu_gym.rendering import close_window

            close_window()
            self._window = None


class PlantVectorEnv(VectorEnv):
    """N plants of one type stepped in one numpy call (``vector_entry_point``).

    Sub-environment i is seeded with ``seed + i`` and draws from its own generator, so the
    results equal N :class:`PlantEnv` seeded alike (as ``SyncVectorEnv`` seeds them). A
    generator is made when first needed (a random start, measurement noise): a plant
    with a fixed start (:attr:`Plant.random_start` False) resets and autoresets as one
    broadcast, 65,536 plants in about 4 ms.
    Episodes end by ``max_episode_steps``; autoreset is ``NEXT_STEP``.

    Parameters
    ----------
    plant : Plant
        The plant every sub-environment steps.
    num_envs : int
        Sub-environments.
    max_episode_steps : int or None
        Truncation (None: never).
    render_mode : {None, "rgb_array"}
        One frame per plant.
    observe, noise_std, normalize_actions
        As :class:`PlantEnv`.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        plant: Plant,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        observe: str = "output",
        noise_std: float | np.ndarray = 0.0,
        normalize_actions: bool = False,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        modes = ["rgb_array"] if can_render(plant) else []
        self.metadata = {**self.metadata, "render_modes": modes}
        if render_mode is not None and render_mode not in modes:
            raise ValueError(f"render_mode must be None or one of {modes}, got {render_mode!r}")
        self._stepper = _PlantStepper(plant, observe, noise_std, normalize_actions)
        self.plant = plant
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_action_space = self._stepper.action_space
        self.single_observation_space = self._stepper.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        # made when first needed (a random start, noise): 8.5 us each, 0.56 s for 65,536
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs  # for the generators to come
        self._x: np.ndarray | None = None
        self._t = np.zeros(self.num_envs)
        self._task = np.zeros((self.num_envs, 0))
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._done = np.zeros(self.num_envs, dtype=bool)
        self._default_start = self._stepper.check_options(None)  # an autoreset's

    def _rng(self, i: int) -> np.random.Generator:
        """Sub-environment i's generator, made from its seed when first needed."""
        rng = self._rngs[i]
        if rng is None:
            rng = self._rngs[i] = np.random.default_rng(self._seeds[i])
        return rng

    def _noise_rngs(self) -> list[np.random.Generator]:
        return [self._rng(i) for i in range(self.num_envs)] if self._stepper.noisy else []

    def _start(self, idx: np.ndarray, checked: tuple) -> None:
        """Start the plants ``idx``: one draw each for a random start, else one broadcast."""
        if self.plant.random_start and checked[0] is None:
            starts = [self._stepper.start(self._rng(i), checked) for i in idx]
            self._x[idx] = np.stack([x0 for x0, _ in starts])
            self._task[idx] = np.stack([task for _, task in starts])
        else:
            x0, task = self._stepper.start(None, checked)
            self._x[idx], self._task[idx] = x0, task
        self._t[idx], self._steps[idx] = 0.0, 0

    def reset(self, *, seed: int | list[int | None] | None = None, options=None):
        """Reset every plant; an int ``seed`` seeds plant i with ``seed + i``.

        A rejected reset (bad seed or options) changes nothing.
        """
        checked = self._stepper.check_options(options)  # once, for every plant
        ok_seed = seed is None or (
            isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
        )
        if not ok_seed and not (
            isinstance(seed, (list, tuple))
            and all(
                s is None or (isinstance(s, (int, np.integer)) and not isinstance(s, bool))
                for s in seed
            )
        ):
            raise ValueError(
                f"seed must be an int, None or a list of {self.num_envs} ints or None, got {seed!r}"
            )
        if isinstance(seed, (int, np.integer)):
            seeds: list[int | None] = list(range(int(seed), int(seed) + self.num_envs))
        elif seed is None:
            seeds = [None] * self.num_envs
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed list must have {self.num_envs} entries, got {len(seeds)}")
        if isinstance(seed, (int, np.integer)) or self._x is None:  # every generator anew
            self._rngs, self._seeds = [None] * self.num_envs, seeds
        else:
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i], self._seeds[i] = None, s
        if self._x is None:
            self._x = np.empty((self.num_envs, len(self.plant.state_names)))
            self._task = np.empty((self.num_envs, checked[1].size))
        self._start(np.arange(self.num_envs), checked)
        self._done[:] = False
        obs = self._stepper.observation(self._x, self._noise_rngs())
        return obs, self._info()

    def step(self, actions: Any):
        """Step all plants; plants that ended on the previous step are reset instead."""
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        u = self._stepper.physical_action(actions, batch=self.num_envs)
        x_next = self.plant.transition(self._t, self._x, u)
        reward = self.plant.reward(x_next, u, self._task).astype(np.float64)
        self._x, self._t = x_next, self._t + self.plant.dt
        self._steps += 1
        if self._done.any():
            self._start(np.flatnonzero(self._done), self._default_start)
        reward[self._done] = 0.0
        terminated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, dtype=bool)
        else:
            truncated = self._steps >= self.max_episode_steps
        truncated[self._done] = False
        self._done = truncated.copy()
        obs = self._stepper.observation(self._x, self._noise_rngs())
        return obs, reward, terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = self._stepper.info(self._t, self._x)
        for key in list(info):
            info["_" + key] = np.ones(self.num_envs, dtype=bool)
        return info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Return one RGB frame per plant (``render_mode="rgb_array"``)."""
        if self.render_mode is None or self._x is None:
            return None
        pairs = zip(self._x, self._task, strict=True)
        return tuple(self.plant.render_frame(x, task) for x, task in pairs)


def vector_entry_point(plant_factory: Callable[..., Plant]) -> Callable[..., PlantVectorEnv]:
    """Build a ``vector_entry_point`` that makes N plants of ``plant_factory``'s type.

    The returned callable accepts the environment options of :class:`PlantVectorEnv` and
    hands every other keyword to ``plant_factory``, as the single environment does.
    """

    def make(
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        observe: str = "output",
        noise_std: float | np.ndarray = 0.0,
        normalize_actions: bool = False,
        **plant_kwargs: Any,
    ) -> PlantVectorEnv:
        return PlantVectorEnv(
            plant_factory(**plant_kwargs),
            num_envs=num_envs,
            max_episode_steps=max_episode_steps,
            render_mode=render_mode,
            observe=observe,
            noise_std=noise_std,
            normalize_actions=normalize_actions,
        )

    make.__name__ = f"make_{plant_factory.__name__}_vector"
    make.__doc__ = f"Make a vector of {plant_factory.__name__} plants (see PlantVectorEnv)."
    return make
