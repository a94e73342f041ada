"""The ``rl`` suite: the one call (:func:`agents.online.rl.learn_on_model`) on three plants.

:func:`model_vs_plant`: the torsional pendulum (its state observed, actions normalized)
learned by the one call from 1,000 real steps against SAC trained on the plant, tested
from the same random starts (return against real steps used). :func:`one_call`: the one
call alone on the pendulum, on the motor rig (a voltage-driven DC motor turning an
off-centre mass, angle and velocity observed) and on gymnasium's ``Pendulum-v1`` (a
third-party environment, its own cost as the reward function), clean or with noisy
observations, scored by its return and by how often it swings up and holds the top.
Needs the ``rl`` extra.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any, Callable

import gymnasium
import numpy as np

import honu_gym
from agents import MechanismHONU, SinusoidalHONU
from honu_gym.pendulum import angle_normalize

PLANT = "honu_gym/TorsionalPendulum-v0"
# random starts, angle and velocity uniform in +-pi: training and evaluation from
# anywhere, not one episode repeated
START_SPREAD = float(np.pi)
PLANT_KWARGS = {"observe": "state", "normalize_actions": True, "initial_spread": START_SPREAD}
MOTOR = "honu_gym/MotorPendulum-v0"
TEST_SEED = 100  # the plant evaluation's start states: the same for every agent
MODEL_SCORE_SEED = 1000  # the model's own scoring: other start states than the test's
HOLD_STEPS, HOLD_ANGLE = 80, 0.5  # "at the top": the last 80 steps within 0.5 rad of it


def angle_and_velocity(env: gymnasium.Env) -> gymnasium.Env:
    """The motor rig observed as a rig is (encoder angle and its velocity): no current.

    The plant's reward reads the angle and the velocity only, so a model predicting
    these two gives it.
    """
    space = env.observation_space
    low, high = space.low[:2], space.high[:2]
    box = gymnasium.spaces.Box(low, high, dtype=space.dtype)
    return gymnasium.wrappers.TransformObservation(env, lambda obs: obs[:2], box)


def make_plant(plant: str = "pendulum", **options: Any) -> gymnasium.Env:
    """The real plant of a task: ``"pendulum"`` or ``"motor"`` (random starts)."""
    if plant == "pendulum":
        return gymnasium.make(PLANT, **PLANT_KWARGS, **options)
    if plant == "motor":
        return angle_and_velocity(gymnasium.make(MOTOR, **PLANT_KWARGS, **options))
    raise ValueError(f"plant must be 'pendulum' or 'motor', got {plant!r}")


def evaluate(
    policy,
    n_episodes: int = 10,
    seed: int = TEST_SEED,
    env: Any = None,
    plant: str = "pendulum",
    goal: Callable[[np.ndarray], bool] | None = None,
) -> dict:
    """A deterministic ``policy``'s returns on the real plant (or on ``env``).

    Episode ``i`` starts from the reset of seed ``seed + i``: every policy evaluated
    with the same ``seed`` meets the same start states. Returns ``return`` (the mean),
    ``returns``, ``starts`` (the reset observations) and ``held`` (the fraction of
    episodes whose last :data:`HOLD_STEPS` observations are all in ``goal``, default
    :func:`at_top`: swung up and held).
    """
    goal = at_top if goal is None else goal
    env = make_plant(plant) if env is None else env
    returns, starts, held = [], [], []
    for ep in range(n_episodes):
        obs, _ = env.reset(seed=seed + ep)
        starts.append(np.asarray(obs, dtype=float).tolist())
        total, done, seen = 0.0, False, []
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            seen.append(obs)
            done = terminated or truncated
        returns.append(float(total))
        held.append(all(goal(o) for o in seen[-HOLD_STEPS:]))
    return {
        "return": float(np.mean(returns)),
        "returns": returns,
        "starts": starts,
        "held": float(np.mean(held)),
    }


def mechanism_state_model(dt: float, **options: Any) -> MechanismHONU:
    """The pendulum-like rigs' inverse dynamics, the state observed: J q'' + h(q, q') = B a."""
    return MechanismHONU(
        dt,
        structure="free",
        mass_degree=0,
        gravity_degree=1,
        velocity_trig_degree=0,
        stencil=7,
        outputs="state",
        **options,
    )


# the models the suite can learn, each with the random-step holds of its excitation (samples)
MODELS = {
    # the pendulum: J q'' + fd q' + m g l sin q = B a
    "MECH": (mechanism_state_model, (10, 30)),
    # the motor rig: the same with Coulomb friction (its offset torque is the constant)
    "MECH-COULOMB": (lambda dt: mechanism_state_model(dt, coulomb=True), (10, 30)),
    # a sinusoidal state model x(k+1) = W col^2([1, x(k), a(k), sin theta(k), cos theta(k)])
    "SIN-QNU": (lambda dt: SinusoidalHONU(order=2, ny=1, nu=1, sin_entries=[1]), (1, 10)),
}


def identify(
    real_steps: int, seed: int, model: str = "MECH", plant: str = "pendulum"
) -> tuple[Any, float]:
    """Fit a state model of the plant from ``real_steps`` random-step transitions."""
    if model not in MODELS:
        raise ValueError(f"model must be one of {sorted(MODELS)}, got {model!r}")
    make, hold = MODELS[model]
    env = make_plant(plant, max_episode_steps=None)
    a = honu_gym.random_steps(np.random.default_rng(seed), real_steps, -1.0, 1.0, *hold)
    obs, _ = env.reset(seed=seed)
    xs = [obs]
    for k in range(real_steps - 1):
        xs.append(env.step(a[k : k + 1])[0])
    unit = make(env.unwrapped.plant.dt)
    start = time.perf_counter()
    result = unit.fit(a[:, None], np.array(xs))
    status = getattr(result, "status", "converged")
    if status == "diverged":  # agents trained on it would learn a simulator's failure
        warnings.warn(
            f"the {model} model of the {plant} diverges on its own {real_steps} training "
            "steps: agents trained on it are not to be trusted",
            RuntimeWarning,
            stacklevel=2,
        )
    return unit, time.perf_counter() - start


def at_top(obs: np.ndarray) -> bool:
    """The pendulum-like rigs' goal region: within :data:`HOLD_ANGLE` of the top."""
    return bool(abs(angle_normalize(float(obs[0]) - np.pi)) < HOLD_ANGLE)


def noise_std(plant: str, fraction: float, seed: int) -> np.ndarray:
    """``fraction`` of each observation's std over a clean random-step record (1 %: 0.01)."""
    from agents.online.rl import explore

    records = explore(make_plant(plant), 1000, seed, (10, 30), angles=(0,))
    return fraction * np.concatenate([y for _, y in records]).std(axis=0)


def one_call(
    plant: str = "pendulum",
    seed: int = 0,
    real_steps: int = 1000,
    noise: float = 0.0,
    n_episodes: int = 10,
    say: Callable[[str], None] | None = None,
    **options: Any,
) -> dict[str, Any]:
    """:func:`agents.online.rl.learn_on_model` on one plant, tested on the benchmark's starts.

    ``plant``: ``"pendulum"``, ``"motor"`` or ``"Pendulum-v1"`` (gymnasium's classic-control
    pendulum, observed as its angle and velocity, rewarded by its own cost as a user's
    ``reward_fn``: a third-party environment). ``noise``: observation noise as a fraction
    of each observation's std (the fit and the agent see it). ``options`` go to
    ``learn_on_model``. Returns the one call's report, its wall time, and the policy's
    return and goal-holding fraction on ``n_episodes`` real starts of seed
    :data:`TEST_SEED` on (the same starts the plant-trained agents meet).
    """
    from agents.online.rl import learn_on_model

    start = time.perf_counter()
    if plant == "Pendulum-v1":
        env, reward_fn, goal = gym_pendulum(), gym_pendulum_reward, gym_pendulum_goal
    else:
        std = noise_std(plant, noise, seed) if noise else None
        # the motor's third observation (its current) is dropped by the rig's wrapper
        std = np.append(std, 0.0) if std is not None and plant == "motor" else std
        kwargs = {} if std is None else {"noise_std": std}
        env, reward_fn, goal = make_plant(plant, **kwargs), None, at_top
    result = learn_on_model(
        env, reward_fn, real_steps, angles=[0], goal=goal, seed=seed, say=say, **options
    )
    seconds = time.perf_counter() - start
    test = evaluate(result.policy, n_episodes, env=env, goal=goal)
    report = {k: v for k, v in result.report.items() if k != "returns"}
    return {
        "plant": plant,
        "seed": seed,
        "noise": noise,
        "seconds": seconds,
        "return": test["return"],
        "returns": test["returns"],
        "starts": test["starts"],
        "held": test["held"],
        "report": report,
        "random_policy_return": evaluate(
            _RandomPolicy(seed, env.action_space), n_episodes, env=env, goal=goal
        )["return"],
    }


def gym_pendulum() -> gymnasium.Env:
    """Gymnasium's ``Pendulum-v1`` observed as ``[theta, theta']`` (its own ``[cos, sin, w]``)."""
    env = gymnasium.make("Pendulum-v1")
    box = gymnasium.spaces.Box(np.array([-np.pi, -8.0]), np.array([np.pi, 8.0]), dtype=np.float64)
    return gymnasium.wrappers.TransformObservation(
        env, lambda o: np.array([np.arctan2(o[1], o[0]), o[2]]), box
    )


def gym_pendulum_reward(obs, action, next_obs, task) -> float:
    """``Pendulum-v1``'s own reward of the step from ``obs`` under ``action``."""
    u = float(np.clip(action[0], -2.0, 2.0))
    return -(angle_normalize(float(obs[0])) ** 2 + 0.1 * float(obs[1]) ** 2 + 0.001 * u**2)


def gym_pendulum_goal(obs) -> bool:
    """``Pendulum-v1``'s top is angle 0."""
    return bool(abs(angle_normalize(float(obs[0]))) < HOLD_ANGLE)


def model_vs_plant(
    real_steps: int = 1000,
    agent_steps: int = 15000,
    checkpoints: int = 5,
    seed: int = 0,
    algo: str = "SAC",
    n_episodes: int = 10,
    say: Callable[[str], None] | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Real-plant return of the one call (:func:`one_call`) vs an agent trained on the plant.

    The plant-trained agent takes ``agent_steps`` real steps (evaluated after each of
    ``checkpoints`` chunks). Both are tested from the same ``n_episodes`` random starts.
    ``options`` go to :func:`agents.online.rl.learn_on_model`. Returns the plant agent's
    curve, the one call's metrics (``on_model``) and ``gap`` (the model agent's shortfall as
    a fraction of the plant agent's final return, > 0: worse). ``say`` (e.g. ``print``)
    hears a line after each phase: the minutes are not silent.
    """
    import stable_baselines3 as sb3
    import torch

    on_model = one_call("pendulum", seed, real_steps, n_episodes=n_episodes, say=say, **options)
    on_model["real_steps"] = real_steps
    # a small MLP trains faster on one thread (measured: SAC 47 steps/s on one, 30-52 on
    # two shared cores), and runs on both cores then do not fight over them
    torch.set_num_threads(1)
    agent_cls = {"SAC": sb3.SAC, "PPO": sb3.PPO}[algo]
    on_plant = agent_cls("MlpPolicy", make_plant(), seed=seed, verbose=0)
    curve = []
    chunk = agent_steps // checkpoints
    start = time.perf_counter()
    for i in range(checkpoints):
        on_plant.learn(total_timesteps=chunk, reset_num_timesteps=False)
        test = evaluate(on_plant, n_episodes)
        step = {"real_steps": (i + 1) * chunk, "return": test["return"], "held": test["held"]}
        curve.append(step)
        _tell(
            say, f"agent on the plant: {step['real_steps']} real steps, return {test['return']:.0f}"
        )
    final = curve[-1]["return"]
    return {
        "algo": algo,
        "model": "learn_on_model",
        "seed": seed,
        "on_model": on_model,
        "on_plant": {
            "curve": curve,
            "returns": test["returns"],
            "starts": test["starts"],
            "train_seconds": time.perf_counter() - start,
        },
        "gap": (final - on_model["return"]) / abs(final),
        "random_policy_return": on_model["random_policy_return"],
    }


def acceleration_error(unit: Any, plant: str = "pendulum", n: int = 4000) -> float | None:
    """The model's largest acceleration error against the pendulum's equations (rad/s^2).

    Over ``n`` random states (angle in +-pi, velocity in +-10 rad/s) and actions: a
    diagnostic of the identified model (None for other plants).
    """
    if plant != "pendulum":
        return None
    from honu_gym.pendulum import pendulum_acceleration

    env = make_plant()
    rng = np.random.default_rng(0)
    q, v = rng.uniform(-np.pi, np.pi, (n, 1)), rng.uniform(-10, 10, (n, 1))
    a = rng.uniform(-1, 1, (n, 1))
    torque = env.unwrapped.plant.action_high[0] * a[:, 0]  # normalized actions
    true = pendulum_acceleration(q[:, 0], v[:, 0], torque, env.unwrapped.plant.params, np.sin)
    return float(np.max(np.abs(unit.accelerations(q, v, a)[:, 0] - true)))


def _tell(say: Callable[[str], None] | None, line: str) -> None:
    if say is not None:
        say(line)


class _RandomPolicy:
    """Uniform random actions in the action box (default [-1, 1]): the return scale's floor."""

    def __init__(self, seed: int, space: Any = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.low, self.high = (-1.0, 1.0) if space is None else (space.low, space.high)

    def predict(self, obs, deterministic: bool = True):
        return self.rng.uniform(self.low, self.high, np.shape(self.low) or 1), None


def table(runs: list[dict[str, Any]]) -> list[str]:
    """Markdown rows: the one call against the plant-trained agent, and every one call.

    Pendulum, per seed: the plant-trained agent's return and the one call's on the same
    random starts and the gap; the summary line gives the worst seed's gap (the goal:
    within 10 %). Every one call (pendulum, motor rig, Pendulum-v1, with or without
    noise): its return, the test episodes held at the top (the goal: 90 %), its wall time.
    """
    lines: list[str] = []
    pendulum = [r for r in runs if "on_plant" in r]
    if pendulum:
        lines += [
            "| seed | trained on the plant | real steps | one call on the model | real steps "
            "| gap | random policy |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in pendulum:
            plant, model = r["on_plant"], r["on_model"]
            lines.append(
                f"| {r['seed']} | {plant['curve'][-1]['return']:.0f} | "
                f"{plant['curve'][-1]['real_steps']} | {model['return']:.0f} | "
                f"{model['real_steps']} | {100 * r['gap']:+.1f} % | "
                f"{r['random_policy_return']:.0f} |"
            )
        gaps = [r["gap"] for r in pendulum]
        worst = pendulum[int(np.argmax(gaps))]["seed"]
        lines += [
            "",
            "Gap (shortfall of the model-trained agent, % of the plant-trained return; > 0 "
            f"worse): worst {100 * max(gaps):+.1f} % (seed {worst}); within 10 % on "
            f"{sum(g <= 0.1 for g in gaps)} of {len(gaps)} seeds.",
            "",
        ]
    calls = [r.get("on_model", r) for r in runs]
    calls = [c for c in calls if "report" in c]
    if calls:
        lines += [
            "| plant | noise | models | seed | return | held at the top | random policy "
            "| real steps | model 10-step NRMSE (worst test episode) | ensemble spread "
            "| wall time |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in calls:
            rep = c["report"]
            spread = rep.get("ensemble_spread")
            lines.append(
                f"| {c['plant']} | {100 * c['noise']:.0f} % | {rep.get('ensemble', 1)} | "
                f"{c['seed']} | {c['return']:.0f} | "
                f"{100 * c['held']:.0f} % | {c['random_policy_return']:.0f} | "
                f"{rep['real_steps']} | {rep['model_error']['worst']:.3g} | "
                f"{'-' if spread is None else f'{spread:.2g}'} | {c['seconds']:.0f} s |"
            )
        groups = dict.fromkeys(
            (c["plant"], c["noise"], c["report"].get("ensemble", 1)) for c in calls
        )
        for plant, noise, members in groups:
            group = [
                c
                for c in calls
                if (c["plant"], c["noise"], c["report"].get("ensemble", 1))
                == (plant, noise, members)
            ]
            held = [c["held"] for c in group]
            across = f", {members} models" if members > 1 else ""
            lines.append(
                f"\n{plant}, {100 * noise:.0f} % noise{across}: held at the top in >= 90 % of "
                f"the test episodes on {sum(h >= 0.9 for h in held)} of {len(held)} seeds "
                f"(worst {100 * min(held):.0f} %); slowest call "
                f"{max(c['seconds'] for c in group):.0f} s."
            )
    return lines


def figure(metrics: dict[str, Any] | list[dict[str, Any]], path: Path) -> Path | None:
    """Return on the real plant against real steps used, for one run or one per seed.

    Each seed's plant-trained agent is a curve (its return after each chunk of real
    steps), its model-trained agent a star at the real steps the model was identified
    from; the random policy's return is the floor.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    runs = [metrics] if isinstance(metrics, dict) else list(metrics)
    fig, ax = plt.subplots(figsize=(9.5, 5))
    for i, run in enumerate(runs):
        color, seed = f"C{i}", run.get("seed", i)
        curve = run["on_plant"]["curve"]
        ax.plot(
            [c["real_steps"] for c in curve],
            [c["return"] for c in curve],
            "o-",
            color=color,
            label=f"seed {seed}: trained on the plant",
        )
        model = run["on_model"]
        spread = 0.06 * model["real_steps"] * (i - (len(runs) - 1) / 2)  # stars side by side
        ax.plot(
            [model["real_steps"] + spread],
            [model["return"]],
            "*",
            color=color,
            ms=16,
            mec="k",
            label=f"seed {seed}: trained on the model",
        )
    ax.axhline(
        float(np.mean([r["random_policy_return"] for r in runs])),
        color="grey",
        ls=":",
        label="random policy",
    )
    ax.set_xlabel("real plant steps used")
    n_episodes = len(runs[0]["on_plant"].get("returns", [])) or 5
    ax.set_ylabel(f"mean return on the real plant ({n_episodes} random starts)")
    first = runs[0]["on_model"]["report"]
    ax.set_title(
        f"{runs[0]['algo']} on the torsional pendulum. Stars: learn_on_model (PPO on the "
        f"identified model only, {first['model_steps']} model steps)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    # beside the axes: inside, the legend covered the stars (the model-trained agents)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
