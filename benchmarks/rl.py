"""The ``rl`` suite: an agent trained on a learned model against one trained on the plant.

Identify the torsional pendulum (its state observed, actions normalized) from a budget of
real steps, train an SB3 agent on the learned model (``agents/HonuModel-v0``), evaluate
it on the real plant; compare with the same agent trained on the plant, evaluated as it
learns (return against real steps used). Needs the ``rl`` extra.
"""

from __future__ import annotations

import copy
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

import honu_gym
from agents import MechanismHONU, SinusoidalHONU

PLANT = "honu_gym/TorsionalPendulum-v0"
PLANT_KWARGS = {"observe": "state", "normalize_actions": True}


def evaluate(policy, n_episodes: int = 5, seed: int = 100, env: Any = None) -> float:
    """Mean return of a deterministic ``policy`` on the real plant (or on ``env``)."""
    env = gymnasium.make(PLANT, **PLANT_KWARGS) if env is None else env
    returns = []
    for ep in range(n_episodes):
        obs, _ = env.reset(seed=seed + ep)
        total, done = 0.0, False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


# the models the suite can learn, each with the random-step holds of its excitation (samples)
MODELS = {
    # the pendulum's inverse dynamics, its state observed: J q'' + fd q' + m g l sin q = B a
    "MECH": (
        lambda dt: MechanismHONU(
            dt,
            mass_degree=0,
            gravity_degree=1,
            velocity_trig_degree=0,
            stencil=7,
            outputs="state",
        ),
        (10, 30),
    ),
    # a sinusoidal state model x(k+1) = W col^2([1, x(k), a(k), sin theta(k), cos theta(k)])
    "SIN-QNU": (lambda dt: SinusoidalHONU(order=2, ny=1, nu=1, sin_entries=[1]), (1, 10)),
}


def identify(real_steps: int, seed: int, model: str = "MECH") -> tuple[Any, float]:
    """Fit a state model of the pendulum from ``real_steps`` random-step transitions."""
    if model not in MODELS:
        raise ValueError(f"model must be one of {sorted(MODELS)}, got {model!r}")
    make, hold = MODELS[model]
    env = gymnasium.make(PLANT, max_episode_steps=None, initial_spread=np.pi, **PLANT_KWARGS)
    a = honu_gym.random_steps(np.random.default_rng(seed), real_steps, -1.0, 1.0, *hold)
    obs, _ = env.reset(seed=seed)
    xs = [obs]
    for k in range(real_steps - 1):
        xs.append(env.step(a[k : k + 1])[0])
    unit = make(env.unwrapped.plant.dt)
    start = time.perf_counter()
    unit.fit(a[:, None], np.array(xs))
    return unit, time.perf_counter() - start


def model_vs_plant(
    real_steps: int = 2000,
    agent_steps: int = 15000,
    checkpoints: int = 5,
    seed: int = 0,
    algo: str = "SAC",
    model: str = "MECH",
    model_steps: int | None = None,
    model_checkpoints: int = 1,
) -> dict[str, Any]:
    """Real-plant return of an agent trained on the model vs one trained on the plant.

    The plant-trained agent takes ``agent_steps`` real steps (evaluated after each of
    ``checkpoints`` chunks); the model-trained one ``model_steps`` steps of the model
    (default ``agent_steps``: model steps cost no real step) after ``real_steps`` real
    steps identified it. Both agents have the same hyperparameters and seed. With
    ``model_checkpoints`` > 1 the model-trained agent is scored on the model after each
    chunk (10 episodes of other seeds than the real test's: no real step) and the best
    checkpoint is the one tested on the plant. ``model``: a key of :data:`MODELS`
    (default the mechanism unit, its state observed).
    """
    import stable_baselines3 as sb3
    import torch

    model_steps = agent_steps if model_steps is None else model_steps
    # a small MLP trains faster on one thread (measured: SAC 47 steps/s on one, 30-52 on
    # two shared cores), and runs on both cores then do not fight over them
    torch.set_num_threads(1)
    agent_cls = {"SAC": sb3.SAC, "PPO": sb3.PPO}[algo]
    on_model = train_on_model(agent_cls, real_steps, model_steps, model_checkpoints, seed, model)
    on_plant = agent_cls("MlpPolicy", gymnasium.make(PLANT, **PLANT_KWARGS), seed=seed, verbose=0)
    curve = []
    chunk = agent_steps // checkpoints
    start = time.perf_counter()
    for i in range(checkpoints):
        on_plant.learn(total_timesteps=chunk, reset_num_timesteps=False)
        curve.append({"real_steps": (i + 1) * chunk, "return": evaluate(on_plant)})
    plant_train_seconds = time.perf_counter() - start
    return {
        "algo": algo,
        "model": model,
        "seed": seed,
        "on_model": on_model,
        "on_plant": {"curve": curve, "train_seconds": plant_train_seconds},
        "random_policy_return": evaluate(_RandomPolicy(seed)),
    }


def train_on_model(
    agent_cls: Any, real_steps: int, model_steps: int, model_checkpoints: int, seed: int, model: str
) -> dict[str, Any]:
    """Identify the plant, train an agent on the model, test it on the plant."""
    unit, fit_seconds = identify(real_steps, seed, model)
    with tempfile.TemporaryDirectory() as tmp:
        path = unit.save(Path(tmp) / "pendulum.honu")
        model_env = gymnasium.make(
            "agents/HonuModel-v0", unit=str(path), plant=PLANT, plant_kwargs=PLANT_KWARGS
        )
        start = time.perf_counter()
        agent = agent_cls("MlpPolicy", model_env, seed=seed, verbose=0)
        chunk, scores, best = model_steps // model_checkpoints, [], None
        for _ in range(model_checkpoints):
            agent.learn(total_timesteps=chunk, reset_num_timesteps=False)
            if model_checkpoints > 1:  # scored on the model: seeds apart from the test's
                scores.append(evaluate(agent, n_episodes=10, seed=1000, env=model_env))
                if scores[-1] == max(scores):
                    best = copy.deepcopy(agent.policy.state_dict())
        if best is not None:
            agent.policy.load_state_dict(best)
        train_seconds = time.perf_counter() - start
    return {
        "real_steps": real_steps,
        "return": evaluate(agent),
        "agent_steps": model_steps,
        "checkpoint_returns_on_model": scores,
        "chosen_checkpoint_steps": chunk * (1 + int(np.argmax(scores))) if scores else model_steps,
        "identify_seconds": fit_seconds,
        "train_seconds": train_seconds,
    }


class _RandomPolicy:
    """Uniform random actions in [-1, 1]: the floor of the return scale."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, deterministic: bool = True):
        return self.rng.uniform(-1, 1, 1), None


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
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, run in enumerate(runs):
        color, seed = f"C{i}", run.get("seed", i)
        curve = run["on_plant"]["curve"]
        ax.plot(
            [c["real_steps"] for c in curve],
            [c["return"] for c in curve],
            "o-",
            color=color,
            label=f"trained on the plant (seed {seed})",
        )
        model = run["on_model"]
        ax.plot(
            [model["real_steps"]],
            [model["return"]],
            "*",
            color=color,
            ms=16,
            mec="k",
            label=f"trained on the {run.get('model', 'HONU')} model, "
            f"{model['agent_steps']} model steps (seed {seed})",
        )
    ax.axhline(
        float(np.mean([r["random_policy_return"] for r in runs])),
        color="grey",
        ls=":",
        label="random policy",
    )
    ax.set_xlabel("real plant steps used")
    ax.set_ylabel("mean return on the real plant (5 episodes)")
    ax.set_title(f"{runs[0]['algo']} on the torsional pendulum: model-trained vs plant-trained")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
