"""One call from a budget of real steps to a tested policy: identify, train on the model, test.

:func:`learn_on_model` (needs the ``rl`` extra):

1. **record** ``real_steps`` transitions of the environment under held random actions
   (each action uniform in the action box, held a random number of steps: the
   excitation a mechanism's fit needs), one record per episode;
2. **identify** a state model of them (default: :class:`agents.MechanismHONU` of the
   consistent structure with Coulomb friction, the observation ``[q, q']``);
3. **train** PPO on ``n_envs`` runs of that model stepped in one call
   (:class:`agents.online.model_vector_env.ModelVectorEnv` through
   :class:`agents.online.sb3.SB3VectorEnv`), rewarded by the environment's
   ``reward_from_observation`` or by the user's ``reward_fn``; observations that are
   angles reach the agent as ``cos, sin`` (:func:`angle_features`);
4. **choose** the checkpoint that scores best on the model (no real step);
5. **test** it on the real environment and report the returns, the goal-holding
   fraction, the real steps used and the model's k-step prediction error on the test
   episodes' real steps (data the fit never saw).
"""

from __future__ import annotations

import copy
import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize

from agents.core.checks import check_int
from agents.online.model_env import sampling_period_of
from agents.online.model_vector_env import ModelVectorEnv
from agents.online.sb3 import SB3VectorEnv

Goal = Callable[[np.ndarray], bool]
# a worst test episode's k-step NRMSE above this is warned of (measured: 0.0001-0.09 on the
# pendulum clean and noisy, 0.11-0.28 on the motor rig and Pendulum-v1, whose policies held)
POOR_MODEL = 0.5


class _Random:
    """Uniform random actions in the action box, a batch at a time: the floor on the model."""

    def __init__(self, space: gym.spaces.Box, seed: int) -> None:
        self.space, self.rng = space, np.random.default_rng(seed)

    def predict(self, obs, deterministic: bool = True):
        """Random actions, one row per observation."""
        shape = (len(obs), *self.space.shape)
        return self.rng.uniform(self.space.low, self.space.high, shape), None


def angle_features(obs: np.ndarray, angles: Sequence[int]) -> np.ndarray:
    """Each angle entry of ``obs`` (last axis) replaced by its cosine and sine, in place order.

    ``[q, q'] -> [cos q, sin q, q']`` for ``angles=[0]``: one input per arm position (a raw
    angle gives one position as many inputs, q, q + 2 pi, ...; the motor rig's agents held
    the top in 0 of 10 episodes from the raw angle, 9 of 10 from these).
    """
    obs = np.asarray(obs, dtype=np.float64)
    if not len(angles):
        return obs
    parts = []
    for i in range(obs.shape[-1]):
        x = obs[..., i : i + 1]
        parts += [np.cos(x), np.sin(x)] if i in angles else [x]
    return np.concatenate(parts, axis=-1)


class AngleFeatures(VecEnvWrapper):
    """An SB3 vector environment observed through :func:`angle_features`.

    An SB3 wrapper, not a gymnasium one: gymnasium's vector observation wrappers refuse
    the same-step autoreset SB3 needs; the terminal observations are mapped too.
    """

    def __init__(self, venv: VecEnv, angles: Sequence[int]) -> None:
        self.angles = tuple(int(i) for i in angles)
        space = venv.observation_space
        is_angle = np.isin(np.arange(space.shape[0]), self.angles)
        low = angle_features(np.where(is_angle, -1.0, space.low), self.angles)
        high = angle_features(np.where(is_angle, 1.0, space.high), self.angles)
        trig = angle_features(is_angle.astype(float), self.angles) != 0  # cos and sin slots
        low[trig], high[trig] = -1.0, 1.0
        box = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        super().__init__(venv, observation_space=box)

    def reset(self) -> np.ndarray:
        """The features of the reset observations."""
        return angle_features(self.venv.reset(), self.angles).astype(np.float32)

    def step_wait(self):
        """The features of the observations and of each terminal observation."""
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = angle_features(
                    info["terminal_observation"], self.angles
                ).astype(np.float32)
        return angle_features(obs, self.angles).astype(np.float32), rewards, dones, infos


class FeaturePolicy:
    """A policy trained on :func:`angle_features`, asked with the environment's observations."""

    def __init__(self, policy: Any, angles: Sequence[int]) -> None:
        self.policy, self.angles = policy, tuple(angles)

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ):
        """The policy's action for the features of ``obs`` (SB3's ``predict`` signature)."""
        features = angle_features(obs, self.angles).astype(np.float32)
        return self.policy.predict(features, state, episode_start, deterministic=deterministic)


@dataclass
class ModelPolicy:
    """What :func:`learn_on_model` returns: the policy, the model it trained on, the report.

    ``policy.predict(obs)`` takes the environment's own observations. ``report``: the
    model's ``equation``, ``model_error`` (NRMSE of the model's ``error_steps``-ahead
    predictions over every test episode, its filter on the real measurements, driven by
    the policy's actions: ``worst`` and ``per_episode``; a free run over a whole swing-up
    measures the chaos of the top more than the model), ``returns`` and ``return`` (the
    mean) of the test
    episodes, ``held`` (the fraction of test episodes whose last ``hold_steps``
    observations all satisfy ``goal``; None without a goal), ``real_steps`` (recorded for
    the fit) and ``test_steps`` (spent testing), ``model_steps``, ``checkpoint_scores``
    (each checkpoint's mean return on the model), ``random_score_on_model`` (random actions'
    return there: a chosen checkpoint no better is warned of), ``chosen`` and the seconds of
    each phase; a model whose worst test error exceeds :data:`POOR_MODEL` is warned of;
    with an ensemble, ``ensemble_spread`` (:func:`ensemble_spread` on the test episodes).
    ``members``: the ensemble's models (``model`` is the first, fitted on the record itself).
    """

    policy: Any
    model: Any
    report: dict[str, Any] = field(default_factory=dict)
    members: list[Any] = field(default_factory=list)

    def predict(self, obs: Any, deterministic: bool = True):
        """The policy's action for the environment's observation ``obs``."""
        return self.policy.predict(obs, deterministic=deterministic)


def sampling_period(env: gym.Env) -> float:
    """The environment's step in seconds (:func:`.model_env.sampling_period_of`), or a refusal."""
    dt = sampling_period_of(env)
    if dt is None:
        raise ValueError(
            "the environment's sampling period is unknown (no dt, no plant.dt, no render_fps): "
            "pass dt= in seconds"
        )
    return dt


def explore(
    env: gym.Env, n: int, seed: int, hold: tuple[int, int], angles: Sequence[int] = ()
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` real transitions under held random actions: one ``(u, y)`` record per episode.

    ``y[k]`` is the observation the action ``u[k]`` is applied in (``u`` and ``y`` of one
    length; the last action of a record is never seen to act). Angle entries are unwrapped
    (a wrapped angle jumps by 2 pi where the plant moved a little). Records shorter than 2
    samples are dropped.
    """
    space = env.action_space
    rng = np.random.default_rng(seed)
    records, ys, us = [], [], []
    obs, _ = env.reset(seed=seed)
    episode = 0
    action, left = None, 0
    for _ in range(n):
        if left == 0:
            action = rng.uniform(space.low, space.high).astype(space.dtype)
            left = int(rng.integers(hold[0], hold[1] + 1))
        ys.append(np.asarray(obs, dtype=float).ravel())
        us.append(np.asarray(action, dtype=float).ravel())
        obs, _, terminated, truncated, _ = env.step(action)
        left -= 1
        if terminated or truncated:
            records.append((np.array(us), np.array(ys)))
            ys, us, episode = [], [], episode + 1
            obs, _ = env.reset(seed=seed + episode)
            left = 0
    if ys:
        records.append((np.array(us), np.array(ys)))
    records = [(u, y) for u, y in records if len(y) >= 2]
    for _, y in records:
        for i in angles:
            y[:, i] = np.unwrap(y[:, i])
    return records


def default_model(dt: float, n_obs: int) -> Any:
    """The consistent mechanism with Coulomb friction, the observation ``[q, q']``."""
    from agents.models.mechanism import MechanismHONU

    if n_obs % 2:
        raise ValueError(
            f"the default model observes a mechanism's state [q, q'] (an even number of "
            f"entries); this environment observes {n_obs}: pass model= (any unfitted model "
            "with fit(u, y) of the state)"
        )
    return MechanismHONU(dt, outputs="state", coulomb=True)


def fit_ensemble(model: Any, records: list, size: int, seed: int) -> tuple[list[Any], Any]:
    """``size`` fits of ``model``: on the record, then on noise draws of it (a bootstrap).

    Member 0 is fitted on the records themselves; member k on the records with white
    noise of each observation's own noise level added (:func:`noise_floor`, estimated from
    the records: a parametric bootstrap). On exact records of a model in the class the
    draws add nothing and every member is the same model; with noise the members differ as
    the fit's uncertainty does. Returns the members and the first fit's status.
    """
    from agents.estimation.kalman import noise_floor

    size = check_int("ensemble", size, 1)
    us, ys = [u for u, _ in records], [y for _, y in records]
    sigma = np.median(np.array([noise_floor(y) for y in ys if len(y) >= 10]), axis=0)
    rng = np.random.default_rng(seed + 77)
    members, status = [], None
    for k in range(size):
        member = copy.deepcopy(model)
        drawn = ys if k == 0 else [y + sigma * rng.normal(size=y.shape) for y in ys]
        result = member.fit(us, drawn)
        status = getattr(result, "status", None) if k == 0 else status
        members.append(member)
    return members, status


def ensemble_spread(members: list, episodes: list, k: int) -> float:
    """The members' disagreement: the std across members of their ``k``-step predictions.

    Over real ``episodes`` ``[(u, y), ...]``, relative to the observations' spread (RMS over
    samples and channels). 0 for identical members.
    """
    preds, truth = [], None
    for member in members:
        runs = [_ahead(member, u, y, k) for u, y in episodes]
        preds.append(np.concatenate([p for p, _ in runs]))
        truth = np.concatenate([t for _, t in runs]) if truth is None else truth
    spread = np.maximum(truth.std(axis=0), 1e-12)
    with np.errstate(all="ignore"):
        value = float(np.sqrt(np.mean((np.std(np.array(preds), axis=0) / spread) ** 2)))
    return value if math.isfinite(value) else float("inf")


class EnsembleVecEnv(VecEnv):
    """Several SB3 vector environments as one: the sub-environments of every member in turn.

    PPO then trains one policy across the ensemble's models (the PETS / MBPO idea: a
    policy that exploits one model's error meets the others').
    """

    def __init__(self, parts: list[VecEnv]) -> None:
        self.parts = parts
        first = parts[0]
        super().__init__(
            sum(p.num_envs for p in parts), first.observation_space, first.action_space
        )
        self._bounds = np.cumsum([0] + [p.num_envs for p in parts])

    def reset(self) -> np.ndarray:
        """Reset every member's runs."""
        return np.concatenate([p.reset() for p in self.parts])

    def step_async(self, actions: np.ndarray) -> None:
        """Hand each member its runs' actions."""
        for p, lo, hi in zip(self.parts, self._bounds[:-1], self._bounds[1:], strict=True):
            p.step_async(actions[lo:hi])

    def step_wait(self):
        """Every member's step, concatenated."""
        out = [p.step_wait() for p in self.parts]
        obs, rewards, dones = (np.concatenate([o[i] for o in out]) for i in range(3))
        return obs, rewards, dones, [info for o in out for info in o[3]]

    def close(self) -> None:
        """Close every member."""
        for p in self.parts:
            p.close()

    def seed(self, seed: int | None = None) -> list:
        """Seed member j's runs from ``seed + j * 100_000``."""
        return [
            p.seed(None if seed is None else seed + 100_000 * j) for j, p in enumerate(self.parts)
        ]

    def get_attr(self, attr_name: str, indices=None) -> list:
        """The first member's attribute, once per index."""
        return [getattr(self.parts[0], attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        """Set the attribute on every member."""
        for p in self.parts:
            p.set_attr(attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        """The first member's method, once per index."""
        return self.parts[0].env_method(method_name, *args, indices=indices, **kwargs)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """No sub-environment is wrapped."""
        return [False] * len(self._get_indices(indices))


def _widened(env: gym.Env, angles: Sequence[int]) -> gym.Env:
    """``env`` with its angle entries unbounded: a model's angle runs on past +-pi."""
    if not len(angles):
        return env
    space = env.observation_space
    low, high = space.low.astype(np.float64).copy(), space.high.astype(np.float64).copy()
    low[list(angles)], high[list(angles)] = -np.inf, np.inf
    box = gym.spaces.Box(low, high, dtype=np.float64)
    return gym.wrappers.TransformObservation(env, lambda o: np.asarray(o, dtype=np.float64), box)


def learn_on_model(
    env: gym.Env | str,
    reward_fn: Callable[..., float] | None = None,
    real_steps: int = 1000,
    *,
    model: Any = None,
    angles: Sequence[int] | None = None,
    goal: Goal | None = None,
    hold_steps: int = 80,
    seed: int = 0,
    n_envs: int = 256,
    model_steps: int = 1_500_000,
    checkpoints: int = 6,
    score_episodes: int = 64,
    test_episodes: int = 10,
    episode_steps: int | None = None,
    hold: tuple[int, int] = (10, 30),
    error_steps: int = 10,
    ensemble: int = 1,
    algo: str = "PPO",
    dt: float | None = None,
    agent_kwargs: dict[str, Any] | None = None,
    say: Callable[[str], None] | None = None,
) -> ModelPolicy:
    """Identify ``env`` from ``real_steps`` real steps, train PPO on the model, test on ``env``.

    Parameters
    ----------
    env : gymnasium.Env or str
        The real environment (an id is made); a Box action space (continuous actions).
    reward_fn : callable, optional
        ``reward_fn(obs, action, next_obs, task) -> float`` of a model transition; default
        the environment's ``reward_from_observation`` (the ``honu_gym`` plants).
    real_steps : int
        Real transitions recorded for the fit (the test episodes are counted apart).
    model : unfitted model, optional
        Any model of the protocol with ``fit(u, y)`` predicting the whole observation
        (default :func:`default_model`).
    angles : list of int, optional
        Observation entries that are angles (unwrapped for the fit, seen as cos and sin by
        the agent, unbounded in the model); default the environment's
        ``angle_observations`` if it declares them, else none.
    goal : callable, optional
        ``goal(obs) -> bool``: the region to reach and hold; the report's ``held``.
    n_envs, model_steps, checkpoints, score_episodes
        PPO over ``n_envs`` model runs for ``model_steps`` model steps in ``checkpoints``
        chunks, each scored on the model over ``score_episodes`` starts (its own seeds).
    seed : int
        Seeds the exploration, the agent and the model's and the test's starts.
    test_episodes : int
        Real episodes the chosen policy is tested on (seeds ``seed + 20000`` on).
    episode_steps : int, optional
        Model episode length (default the environment's ``max_episode_steps``).
    hold_steps : int
        The goal must hold over the last this many steps of a test episode.
    hold : (int, int)
        The exploration's hold range in steps.
    error_steps : int
        The report's model error: predictions this many steps ahead.
    ensemble : int
        Models fitted (:func:`fit_ensemble`: the record, then noise draws of it); PPO
        trains across all of them and scores a checkpoint by its mean over them.
    algo : {"PPO", "SAC"}
        PPO over ``n_envs`` runs (default), or SAC collecting ``n_envs`` transitions per
        gradient step (measured slower for the same result: see the README).
    dt : float, optional
        The sampling period (default :func:`sampling_period`).
    agent_kwargs : dict, optional
        Overrides of PPO's settings.
    say : callable, optional
        Hears a line after each phase (e.g. ``print``).

    Returns
    -------
    ModelPolicy
    """
    import torch
    from stable_baselines3 import SAC

    real_env = gym.make(env) if isinstance(env, str) else env
    if not isinstance(real_env.action_space, gym.spaces.Box):
        raise ValueError(
            "learn_on_model trains on continuous actions: the action space must be a Box, got "
            f"{type(real_env.action_space).__name__}"
        )
    space = real_env.observation_space
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise ValueError(f"the observation space must be a 1-D Box, got {space}")
    if not (
        np.isfinite(real_env.action_space.low).all()
        and np.isfinite(real_env.action_space.high).all()
    ):
        raise ValueError("the action space must be bounded: exploration draws actions in it")
    real_steps = check_int("real_steps", real_steps, 2)
    if algo not in ("PPO", "SAC"):
        raise ValueError(f"algo must be 'PPO' or 'SAC', got {algo!r}")
    n_envs = check_int("n_envs", n_envs, 1)
    ensemble = check_int("ensemble", ensemble, 1, n_envs)  # every member runs somewhere
    checkpoints = check_int("checkpoints", checkpoints, 1)
    model_steps = check_int("model_steps", model_steps, n_envs * checkpoints)
    if angles is None:
        angles = getattr(real_env.unwrapped, "angle_observations", ())
    angles = tuple(int(i) for i in angles)
    if any(not 0 <= i < space.shape[0] for i in angles):
        raise ValueError(
            f"angles must index the {space.shape[0]} observation entries, got {angles}"
        )
    if reward_fn is None and not hasattr(real_env.unwrapped, "reward_from_observation"):
        raise ValueError(
            "this environment has no reward_from_observation: pass reward_fn(obs, action, "
            "next_obs, task) (the model's transitions have no real reward)"
        )
    dt = sampling_period(real_env) if dt is None else float(dt)
    tell = say or (lambda line: None)
    times: dict[str, float] = {}
    torch.set_num_threads(1)  # a small MLP: one thread is as fast, and leaves a core free

    start = time.perf_counter()
    records = explore(real_env, real_steps, seed, hold, angles)
    times["record_seconds"] = time.perf_counter() - start
    unit = default_model(dt, space.shape[0]) if model is None else model
    start = time.perf_counter()
    members, status = fit_ensemble(unit, records, ensemble, seed)
    unit = members[0]
    times["fit_seconds"] = time.perf_counter() - start
    if status == "diverged":  # agents trained on it would learn a simulator's failure
        warnings.warn(
            f"the model diverges on its own {real_steps} training steps: a policy trained on "
            "it is not to be trusted (more real steps, or another model=)",
            RuntimeWarning,
            stacklevel=2,
        )
    tell(
        f"identified from {real_steps} real steps in {times['fit_seconds']:.1f} s ({status}"
        + (f"; an ensemble of {ensemble}" if ensemble > 1 else "")
        + ")"
    )

    plant = _widened(copy.deepcopy(real_env), angles)

    def model_env(member: Any, n: int) -> ModelVectorEnv:
        return ModelVectorEnv(
            member,
            plant,
            reward_fn=reward_fn,
            max_episode_steps=episode_steps,
            num_envs=n,
            autoreset_mode="same_step",
            outside="clip",
        )

    shares = [len(part) for part in np.array_split(np.arange(n_envs), len(members))]
    train_env: VecEnv = EnsembleVecEnv(
        [SB3VectorEnv(model_env(m, k)) for m, k in zip(members, shares, strict=True)]
    )
    train_env = AngleFeatures(train_env, angles) if angles else train_env
    chunk = model_steps // checkpoints
    if algo == "SAC":  # off-policy: one gradient step per vector step of n_envs transitions
        settings = {"learning_starts": min(1000, chunk), "seed": seed, "verbose": 0}
        settings.update(agent_kwargs or {})
        agent = SAC("MlpPolicy", train_env, **settings)
    else:
        agent = _ppo(train_env, chunk, n_envs, seed, agent_kwargs)
    score_envs = [model_env(m, score_episodes) for m in members]
    start = time.perf_counter()
    policies, scores = [], []
    for c in range(checkpoints):
        agent.learn(total_timesteps=chunk, reset_num_timesteps=False)
        policy = FeaturePolicy(_frozen(agent), angles)
        policies.append(policy)
        # the mean over the members: a policy that exploits one model's error scores less
        scores.append(
            float(np.mean([_score_on_model(policy, e, seed + 10_000) for e in score_envs]))
        )
        tell(
            f"{algo} on {n_envs} model runs: {chunk * (c + 1)} model steps, "
            f"model return {scores[-1]:.4g}"
        )
    times["train_seconds"] = time.perf_counter() - start
    best = int(np.argmax(scores))
    # the floor: random actions on the same model starts (a chosen policy no better than
    # it has learned nothing, and must not be returned in silence)
    floor = float(
        np.mean(
            [
                _score_on_model(_Random(real_env.action_space, seed), e, seed + 10_000)
                for e in score_envs
            ]
        )
    )
    if scores[best] <= floor:
        warnings.warn(
            f"the best checkpoint scores {scores[best]:.4g} on the model, no better than random "
            f"actions ({floor:.4g}): train longer (model_steps) or check the reward",
            RuntimeWarning,
            stacklevel=2,
        )
    start = time.perf_counter()
    test = _test(
        policies[best],
        real_env,
        members,
        test_episodes,
        seed + 20_000,
        angles,
        goal,
        hold_steps,
        error_steps,
    )
    times["test_seconds"] = time.perf_counter() - start
    tell(f"tested on the real environment: return {test['return']:.4g}, held {test['held']}")
    worst = test["model_error"]["worst"]
    if worst is not None and not worst < POOR_MODEL:
        warnings.warn(
            f"the model predicts the real test episodes poorly ({error_steps}-step NRMSE "
            f"{worst:.3g} in the worst): the policy's return on the model is no promise of "
            "its real return (more real steps, or another model=)",
            RuntimeWarning,
            stacklevel=2,
        )
    report = {
        "equation": unit.equation() if hasattr(unit, "equation") else repr(unit),
        "fit_status": status,
        "ensemble": len(members),
        "real_steps": real_steps,
        "model_steps": chunk * checkpoints,
        "checkpoint_scores": scores,
        "random_score_on_model": floor,
        "chosen": best,
        **test,
        **times,
    }
    return ModelPolicy(policies[best], unit, report, members)


def _ppo(train_env: VecEnv, chunk: int, n_envs: int, seed: int, overrides: dict | None) -> Any:
    """PPO over the batched model runs (returns normalized: their scale differs by task)."""
    from stable_baselines3 import PPO

    # PPO collects whole rollouts of n_steps x n_envs: a short run gets short rollouts
    n_steps = max(2, min(64, chunk // n_envs))
    settings = {
        "n_steps": n_steps,
        "batch_size": min(2048, n_steps * n_envs),
        "n_epochs": 5,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "learning_rate": 1e-3,
        "ent_coef": 0.0,
        "clip_range": 0.2,
        "seed": seed,
        "verbose": 0,
        "policy_kwargs": {"net_arch": [64, 64]},
    }
    settings.update(overrides or {})
    normalized = VecNormalize(train_env, norm_obs=False, norm_reward=True, gamma=0.99)
    return PPO("MlpPolicy", normalized, **settings)


def _frozen(agent: Any) -> Any:
    """A copy of ``agent``'s policy now (its weights loaded; not deepcopy: torch refuses)."""
    policy = type(agent.policy)(
        agent.observation_space, agent.action_space, agent.lr_schedule, **agent.policy_kwargs
    )
    policy.load_state_dict(copy.deepcopy(agent.policy.state_dict()))
    policy.set_training_mode(False)
    return policy


def _score_on_model(policy: FeaturePolicy, env: ModelVectorEnv, seed: int) -> float:
    """The mean return of one model episode from each of the environment's starts."""
    obs, _ = env.reset(seed=seed)
    total = np.zeros(env.num_envs)
    alive = np.ones(env.num_envs, dtype=bool)
    while alive.any():
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += np.where(alive, reward, 0.0)
        alive &= ~(terminated | truncated)
    return float(total.mean())


def _test(
    policy: Any,
    env: gym.Env,
    members: list,
    episodes: int,
    seed: int,
    angles: Sequence[int],
    goal: Goal | None,
    hold_steps: int,
    error_steps: int,
) -> dict[str, Any]:
    """The policy's real episodes: returns, goal held, the model's prediction error on them."""
    unit = members[0]
    episodes_seen = []
    returns, held, runs, steps = [], [], [], 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        ys, us, total, done = [np.asarray(obs, float).ravel()], [], 0.0, False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            us.append(np.asarray(action, float).ravel())
            ys.append(np.asarray(obs, float).ravel())
            total += float(reward)
            done = terminated or truncated
        steps += len(us)
        returns.append(total)
        y = np.array(ys)
        if goal is not None:
            held.append(bool(all(goal(o) for o in y[-hold_steps:])))
        for i in angles:
            y[:, i] = np.unwrap(y[:, i])
        runs.append(_ahead(unit, np.array(us), y, error_steps))
        episodes_seen.append((np.array(us), y))
    # normalized by the spread of every test episode's observations: one episode held at
    # the goal barely moves, and its own spread would magnify any error
    spread = np.maximum(np.concatenate([truth for _, truth in runs]).std(axis=0), 1e-12)
    with np.errstate(all="ignore"):
        errors = [float(np.sqrt(np.mean(((p - t) / spread) ** 2))) for p, t in runs]
    errors = [e if math.isfinite(e) else float("inf") for e in errors]
    return {
        "return": float(np.mean(returns)),
        "returns": returns,
        "held": float(np.mean(held)) if goal is not None else None,
        "test_steps": steps,
        "model_error": {
            "worst": float(np.nanmax(errors)) if errors else None,
            "per_episode": errors,
        },
        "ensemble_spread": (
            ensemble_spread(members, episodes_seen, error_steps) if len(members) > 1 else None
        ),
    }


def _ahead(unit: Any, u: np.ndarray, y: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The model's ``k``-step-ahead predictions over a real episode, and what they predict.

    Its filter runs on the measurements up to ``k`` samples back.
    """
    m = int(getattr(unit, "max_lag", 1))
    n = len(u)
    if n < m + k:
        return np.zeros((0, y.shape[1])), np.zeros((0, y.shape[1]))
    with np.errstate(all="ignore"):
        pred = np.asarray(unit.predict(u, y[:n], steps_ahead=k), dtype=float).reshape(n, -1)
    return pred[m + k - 1 :], y[m + k - 1 : n]
