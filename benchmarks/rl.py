"""The ``rl`` suite: an agent trained on a learned model against one trained on the plant.

Identify the torsional pendulum (its state observed, actions normalized) from a budget of
real steps, train an SB3 agent on the learned model (``agents/HonuModel-v0``), evaluate
it on the real plant; compare with the same agent trained on the plant, evaluated as it
learns (return against real steps used). :func:`motor_swing_up`: the same on the motor
rig (a voltage-driven DC motor turning an off-centre mass, angle and velocity observed),
scored by how often the agent swings up and holds the top. Needs the ``rl`` extra.
"""

from __future__ import annotations

import copy
import tempfile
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


def angle_features(obs: np.ndarray) -> np.ndarray:
    """``[theta, omega] -> [cos theta, sin theta, omega]``: one input per arm position.

    A raw angle gives the same arm position as many inputs (theta, theta + 2 pi, ...) and
    the top as two (+-pi): on the motor rig, SAC trained on the plant itself held the top
    in 0 of 10 test episodes after 10,000 steps from the raw angle and in 9 of 10 from
    these features (seed 0, the same starts).
    """
    obs = np.asarray(obs, dtype=np.float64)
    return np.concatenate([np.cos(obs[..., :1]), np.sin(obs[..., :1]), obs[..., 1:]], axis=-1)


def with_angle_features(env: gymnasium.Env) -> gymnasium.Env:
    """``env`` observed through :func:`angle_features` (what the motor task's agents see)."""
    high = np.array([1.0, 1.0, *env.observation_space.high[1:]])
    box = gymnasium.spaces.Box(-high, high, dtype=np.float64)
    return gymnasium.wrappers.TransformObservation(env, angle_features, box)


class OnFeatures:
    """A policy of feature observations, asked with the environment's own observations."""

    def __init__(self, policy: Any, features: Callable[[np.ndarray], np.ndarray]) -> None:
        self.policy, self.features = policy, features

    def predict(self, obs, deterministic: bool = True):
        """The policy's action for the features of ``obs``."""
        return self.policy.predict(self.features(obs), deterministic=deterministic)


# what each task's agents observe: the pendulum's raw state (its results were measured so),
# the motor rig's angle as cos and sin
FEATURES: dict[str, Callable[[np.ndarray], np.ndarray] | None] = {
    "pendulum": None,
    "motor": angle_features,
}


def make_plant(plant: str = "pendulum", **options: Any) -> gymnasium.Env:
    """The real plant of a task: ``"pendulum"`` or ``"motor"`` (random starts)."""
    if plant == "pendulum":
        return gymnasium.make(PLANT, **PLANT_KWARGS, **options)
    if plant == "motor":
        return angle_and_velocity(gymnasium.make(MOTOR, **PLANT_KWARGS, **options))
    raise ValueError(f"plant must be 'pendulum' or 'motor', got {plant!r}")


def evaluate(
    policy, n_episodes: int = 10, seed: int = TEST_SEED, env: Any = None, plant: str = "pendulum"
) -> dict:
    """A deterministic ``policy``'s returns on the real plant (or on ``env``).

    Episode ``i`` starts from the reset of seed ``seed + i``: every policy evaluated
    with the same ``seed`` meets the same start states. Returns ``return`` (the mean),
    ``returns``, ``starts`` (the reset observations) and ``held`` (the fraction of
    episodes whose last :data:`HOLD_STEPS` angles are all within :data:`HOLD_ANGLE` of
    the top: swung up and held).
    """
    env = make_plant(plant) if env is None else env
    returns, starts, held = [], [], []
    for ep in range(n_episodes):
        obs, _ = env.reset(seed=seed + ep)
        starts.append(np.asarray(obs, dtype=float).tolist())
        total, done, angles = 0.0, False, []
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            angles.append(float(obs[0]))
            done = terminated or truncated
        returns.append(float(total))
        tail = np.asarray(angles[-HOLD_STEPS:])
        off = np.abs(angle_normalize(tail - np.pi))  # from the top, wrapped
        held.append(bool(off.max() < HOLD_ANGLE))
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


def model_vs_plant(
    real_steps: int = 1000,
    agent_steps: int = 15000,
    checkpoints: int = 5,
    seed: int = 0,
    algo: str = "SAC",
    model: str = "MECH",
    model_steps: int | None = None,
    model_checkpoints: int = 1,
    candidates: int = 1,
    n_episodes: int = 10,
    say: Callable[[str], None] | None = None,
    score_episodes: int | None = None,
) -> dict[str, Any]:
    """Real-plant return of an agent trained on the model vs one trained on the plant.

    The plant-trained agent takes ``agent_steps`` real steps (evaluated after each of
    ``checkpoints`` chunks). The model-trained one: the plant identified from
    ``real_steps`` real steps, then ``candidates`` agents (seeds ``seed + 1000 j``)
    trained ``model_steps`` model steps each (default ``agent_steps``: model steps cost
    no real step), each scored on the model after each of ``model_checkpoints`` chunks
    (``score_episodes`` random starts, default ``n_episodes``, of other seeds than the
    test's); the best of those on the model is the one tested on the plant
    (:func:`choose_on_model`). Every agent is tested from the same ``n_episodes`` random
    starts. ``model``: a key of
    :data:`MODELS` (default the mechanism unit, its state observed).

    Returns the plant agent's curve, the model agent's return, ``gap`` (the model
    agent's shortfall as a fraction of the plant agent's final return, > 0: worse) and,
    as diagnostics the choice never sees, every model candidate's plant return. ``say``
    (e.g. ``print``) hears a line after each phase: the minutes are not silent.
    """
    import stable_baselines3 as sb3
    import torch

    model_steps = agent_steps if model_steps is None else model_steps
    # a small MLP trains faster on one thread (measured: SAC 47 steps/s on one, 30-52 on
    # two shared cores), and runs on both cores then do not fight over them
    torch.set_num_threads(1)
    agent_cls = {"SAC": sb3.SAC, "PPO": sb3.PPO}[algo]
    on_model = train_on_model(
        agent_cls,
        real_steps,
        model_steps,
        model_checkpoints,
        seed,
        model,
        candidates,
        n_episodes,
        say=say,
        score_episodes=score_episodes,
    )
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
    plant_train_seconds = time.perf_counter() - start
    final = curve[-1]["return"]
    return {
        "algo": algo,
        "model": model,
        "seed": seed,
        "on_model": on_model,
        "on_plant": {
            "curve": curve,
            "returns": test["returns"],
            "starts": test["starts"],
            "train_seconds": plant_train_seconds,
        },
        "gap": (final - on_model["return"]) / abs(final),
        "random_policy_return": evaluate(_RandomPolicy(seed), n_episodes)["return"],
    }


def choose_on_model(
    policies: list[Any], model_env: Any, n_episodes: int = 10, floor: Any = None
) -> dict:
    """The policy that scores best on the model: ``n_episodes`` starts of seed 1000 on.

    Uses no real step (the model environment only resets its plant for the starts).
    Returns ``index``, ``scores`` (each policy's mean return on the model) and, with a
    ``floor`` policy (the random one), ``floor_score``: a RuntimeWarning says when the
    best scores no better than it (a poor choice is not returned silently).
    """
    scores = [evaluate(p, n_episodes, MODEL_SCORE_SEED, model_env)["return"] for p in policies]
    out = {"index": int(np.argmax(scores)), "scores": scores}
    if floor is not None:
        out["floor_score"] = evaluate(floor, n_episodes, MODEL_SCORE_SEED, model_env)["return"]
        if max(scores) <= out["floor_score"]:
            warnings.warn(
                f"the best of {len(policies)} policies scores {max(scores):.4g} on the model, "
                f"no better than the floor policy's {out['floor_score']:.4g}: train longer or "
                "on more agents",
                RuntimeWarning,
                stacklevel=2,
            )
    return out


def frozen_policy(agent: Any) -> Any:
    """A copy of ``agent``'s policy at this checkpoint (a new policy, its weights loaded).

    Not ``deepcopy``: a PPO policy holds tensors torch refuses to deep-copy.
    """
    policy = type(agent.policy)(
        agent.observation_space, agent.action_space, agent.lr_schedule, **agent.policy_kwargs
    )
    policy.load_state_dict(copy.deepcopy(agent.policy.state_dict()))
    policy.set_training_mode(False)
    return policy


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


def train_on_model(
    agent_cls: Any,
    real_steps: int,
    model_steps: int,
    model_checkpoints: int,
    seed: int,
    model: str,
    candidates: int = 1,
    n_episodes: int = 10,
    plant: str = "pendulum",
    say: Callable[[str], None] | None = None,
    score_episodes: int | None = None,
) -> dict[str, Any]:
    """Identify the plant, train agents on the model, test the model's choice on the plant.

    Each checkpoint is scored on the model over ``score_episodes`` starts (default
    ``n_episodes``; model episodes cost no real step).
    """
    unit, fit_seconds = identify(real_steps, seed, model, plant)
    _tell(say, f"identified from {real_steps} real steps in {fit_seconds:.1f} s")
    with tempfile.TemporaryDirectory() as tmp:
        path = unit.save(Path(tmp) / f"{plant}.honu")
        model_env = gymnasium.make("agents/HonuModel-v0", unit=str(path), plant=make_plant(plant))
        features = FEATURES[plant]
        train_env = model_env if features is None else with_angle_features(model_env)
        start = time.perf_counter()
        chunk = model_steps // model_checkpoints
        policies, labels = [], []
        for j in range(candidates):
            agent = agent_cls("MlpPolicy", train_env, seed=seed + 1000 * j, verbose=0)
            for c in range(model_checkpoints):
                agent.learn(total_timesteps=chunk, reset_num_timesteps=False)
                frozen = frozen_policy(agent)
                policies.append(frozen if features is None else OnFeatures(frozen, features))
                labels.append({"candidate": j, "model_steps": chunk * (c + 1)})
                _tell(say, f"agent {j + 1} of {candidates} on the model: {chunk * (c + 1)} steps")
        choice = choose_on_model(
            policies, model_env, score_episodes or n_episodes, floor=_RandomPolicy(seed)
        )
        train_seconds = time.perf_counter() - start
        _tell(say, f"chosen on the model: {labels[choice['index']]}; testing on the plant")
        # every checkpoint on the plant: for the note, never for the choice
        diagnostics = [evaluate(p, n_episodes, plant=plant) for p in policies]
        test = evaluate(policies[choice["index"]], n_episodes, plant=plant)
    return {
        "real_steps": real_steps,
        "return": test["return"],
        "returns": test["returns"],
        "starts": test["starts"],
        "held": test["held"],
        "agent_steps": model_steps,
        "candidates": candidates,
        "checkpoints": labels,
        "checkpoint_returns_on_model": choice["scores"],
        "random_policy_return_on_model": choice["floor_score"],
        "checkpoint_returns_on_plant": [d["return"] for d in diagnostics],
        "checkpoint_held_on_plant": [d["held"] for d in diagnostics],
        "chosen": labels[choice["index"]],
        "identify_seconds": fit_seconds,
        "train_seconds": train_seconds,
        "model_status": getattr(getattr(unit, "result", None), "status", None),
        "model_equation": unit.equation(),
        "model_acceleration_error": acceleration_error(unit, plant),
    }


def motor_swing_up(
    real_steps: int = 1000,
    model_steps: int = 20000,
    model_checkpoints: int = 2,
    candidates: int = 2,
    seed: int = 0,
    algo: str = "SAC",
    n_episodes: int = 10,
) -> dict[str, Any]:
    """Swing up the motor rig with an agent trained on its model only.

    The rig (voltage-driven DC motor, off-centre mass, Coulomb friction, offset torque;
    the stall torque below ``m g r``: swinging up takes pumping) is identified from
    ``real_steps`` random voltage steps by the mechanism unit with Coulomb friction;
    ``candidates`` agents train on the model, observing :func:`angle_features`; the best
    on the model is tested on the rig from ``n_episodes`` random starts. ``held``: the
    fraction of those episodes that end at the top and stay there (the goal: 90 %).
    """
    import stable_baselines3 as sb3
    import torch

    torch.set_num_threads(1)
    agent_cls = {"SAC": sb3.SAC, "PPO": sb3.PPO}[algo]
    on_model = train_on_model(
        agent_cls,
        real_steps,
        model_steps,
        model_checkpoints,
        seed,
        "MECH-COULOMB",
        candidates,
        n_episodes,
        plant="motor",
    )
    random = evaluate(_RandomPolicy(seed), n_episodes, plant="motor")
    return {
        "algo": algo,
        "model": "MECH-COULOMB",
        "plant": "motor",
        "seed": seed,
        "on_model": on_model,
        "random_policy_return": random["return"],
        "random_policy_held": random["held"],
    }


def _tell(say: Callable[[str], None] | None, line: str) -> None:
    if say is not None:
        say(line)


class _RandomPolicy:
    """Uniform random actions in [-1, 1]: the floor of the return scale."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, deterministic: bool = True):
        return self.rng.uniform(-1, 1, 1), None


def table(runs: list[dict[str, Any]]) -> list[str]:
    """Markdown rows of the pendulum runs and of the motor swing-ups.

    Pendulum, per seed: the two agents' returns on the same random starts and the gap;
    the summary line gives the mean and the worst seed's gap (the goal: within 10 %).
    Motor: the fraction of test episodes swung up and held (the goal: 90 %).
    """
    lines: list[str] = []
    pendulum = [r for r in runs if "on_plant" in r]
    if pendulum:
        lines += [
            "| seed | trained on the plant | real steps | trained on the model | real steps "
            "| gap | chosen on the model | random policy |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in pendulum:
            plant, model = r["on_plant"], r["on_model"]
            chosen = model.get("chosen", {})
            lines.append(
                f"| {r['seed']} | {plant['curve'][-1]['return']:.0f} | "
                f"{plant['curve'][-1]['real_steps']} | {model['return']:.0f} | "
                f"{model['real_steps']} | {100 * r['gap']:+.1f} % | agent "
                f"{chosen.get('candidate', 0)} after "
                f"{chosen.get('model_steps', model['agent_steps'])} model steps | "
                f"{r['random_policy_return']:.0f} |"
            )
        gaps = [r["gap"] for r in pendulum]
        worst = pendulum[int(np.argmax(gaps))]["seed"]
        lines += [
            "",
            "Gap (shortfall of the model-trained agent, % of the plant-trained return; > 0 "
            f"worse): mean {100 * np.mean(gaps):+.1f} %, worst {100 * max(gaps):+.1f} % (seed "
            f"{worst}); within 10 % on {sum(g <= 0.1 for g in gaps)} of {len(gaps)} seeds.",
            "",
        ]
    motor = [r for r in runs if r.get("plant") == "motor"]
    if motor:
        lines += [
            "| motor seed | held at the top (model-trained) | return | real steps "
            "| random policy held |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['seed']} | {100 * r['on_model']['held']:.0f} % | "
            f"{r['on_model']['return']:.0f} | {r['on_model']['real_steps']} | "
            f"{100 * r['random_policy_held']:.0f} % |"
            for r in motor
        ]
        held = [r["on_model"]["held"] for r in motor]
        lines += [
            "",
            f"Held at the top in >= 90 % of the test episodes on {sum(h >= 0.9 for h in held)} "
            f"of {len(held)} seeds; worst {100 * min(held):.0f} %.",
        ]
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
    first = runs[0]["on_model"]
    ax.set_title(
        f"{runs[0]['algo']} on the torsional pendulum. Stars: trained on the "
        f"{runs[0].get('model', 'HONU')} model only (the best on it of "
        f"{first.get('candidates', 1)} agents x {first['agent_steps']} model steps)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    # beside the axes: inside, the legend covered the stars (the model-trained agents)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
