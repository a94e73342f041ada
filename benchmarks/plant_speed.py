"""Steps per second of the plants: one env against Pendulum-v1, make_vec against SyncVectorEnv.

Run: ``python -m benchmarks.plant_speed [--num-envs 1024] [--steps 2000]``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

import honu_gym  # noqa: F401 - registers the ids


def seconds_per_step(env, actions) -> float:
    """Reset ``env``, then time one ``env.step`` per action; return seconds per step."""
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return (time.perf_counter() - start) / len(actions)


def steps_per_second(env, n_steps: int, batch: int | None = None) -> float:
    """Time ``n_steps`` calls of ``env.step`` with a fixed action; return plant steps per second."""
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    return (batch or 1) / seconds_per_step(env, [action] * n_steps)


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Measure and print the table; return the figures."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args(argv)
    n = args.num_envs
    figures = {
        "TorsionalPendulum-v0 (one env)": steps_per_second(
            gymnasium.make("honu_gym/TorsionalPendulum-v0"), args.steps
        ),
        "Pendulum-v1 (one env)": steps_per_second(gymnasium.make("Pendulum-v1"), args.steps),
    }
    vec_steps = max(10, args.steps // 10)
    for env_id in ("honu_gym/TorsionalPendulum-v0", "honu_gym/PlanarManipulator-v0"):
        vec = gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
        sync = gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="sync")
        name = env_id.split("/")[1]
        figures[f"{name} make_vec x{n}"] = steps_per_second(vec, vec_steps, n)
        figures[f"{name} SyncVectorEnv x{n}"] = steps_per_second(sync, max(3, vec_steps // 20), n)
    print(f"{'configuration':45s} {'plant steps/s':>15s}")
    for name, value in figures.items():
        print(f"{name:45s} {value:15,.0f}")
    for name in ("TorsionalPendulum-v0", "PlanarManipulator-v0"):
        ratio = figures[f"{name} make_vec x{n}"] / figures[f"{name} SyncVectorEnv x{n}"]
        print(f"{name}: make_vec is {ratio:.1f}x SyncVectorEnv (goal >= 20x)")
    return figures


if __name__ == "__main__":
    main()
