"""Online identification figures: the wrapper's cost and learning-entropy detection."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

import honu_gym
from agents import (
    CNU,
    NGD,
    RLS,
    HonuIdentifier,
    LearningEntropy,
    MechanismHONU,
    VectorHonuIdentifier,
)
from benchmarks.plant_speed import seconds_per_step


def wrapper_cost(n_steps: int = 3000, num_envs: int = 256, seed: int = 0) -> dict[str, Any]:
    """Per-step cost of HonuIdentifier (CNU ny=6, nu=4: 286 weights) against the bare step."""
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-2, 2, (n_steps, 1))
    make = lambda: gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=None)  # noqa: E731
    bare = min(seconds_per_step(make(), actions) for _ in range(2))
    out: dict[str, Any] = {"bare_us": bare * 1e6}
    for name, learner in (("NGD", NGD), ("RLS", RLS)):
        wrapped = min(
            seconds_per_step(HonuIdentifier(make(), CNU(6, 4), learner()), actions)
            for _ in range(2)
        )
        out[f"{name}_us"] = wrapped * 1e6
        out[f"{name}_ratio"] = wrapped / bare
    vec_actions = rng.uniform(-2, 2, (200, num_envs, 1))
    vec = gymnasium.make_vec(
        "honu_gym/TorsionalPendulum-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        max_episode_steps=None,
    )
    out["vector_bare_us_per_env"] = seconds_per_step(vec, vec_actions) / num_envs * 1e6
    for shared in (True, False):
        vwrap = VectorHonuIdentifier(
            gymnasium.make_vec(
                "honu_gym/TorsionalPendulum-v0",
                num_envs=num_envs,
                vectorization_mode="vector_entry_point",
                max_episode_steps=None,
            ),
            CNU(6, 4),
            NGD(),
            shared=shared,
        )
        key = "vector_shared_us_per_env" if shared else "vector_per_env_units_us_per_env"
        out[key] = seconds_per_step(vwrap, vec_actions[:50]) / num_envs * 1e6
    return out


def payload_novelty(
    seed: int = 0,
    switch_time: float = 20.0,
    mass_after: float = 1.0,
    n_steps: int = 4000,
    window: int = 1000,
    threshold: float = 0.5,
    alphas: tuple[float, ...] = (5.0, 10.0, 20.0, 40.0),
    model: str = "CNU",
) -> dict[str, Any]:
    """Learning entropy on the manipulator's tool switch (payload 0 -> ``mass_after`` kg).

    The model, first fitted on another record of the unloaded arm, adapts online while
    joint 1 is driven by random steps; its parameter updates feed a LearningEntropy
    detector. ``model="CNU"``: a CNU (ny = 2 lags of both joints, nu = 2 of tau1), L-M,
    then NGD (mu = 0.1). ``model="MECH"``: the mechanism unit (inverse dynamics), least
    squares, then RLS (lam = 0.999) on the inverse-dynamics rows of the delayed
    Savitzky-Golay derivatives (inside held torques). ``model="LAG"``: the consistent
    mechanism (weak form, sparse), then RLS (lam = 0.999, delta = 100: R_0 = 0.01 I, a prior
    that trusts the fit) on its momentum balance over each sample from the filter's states
    (any input). Reports the first alarm after the
    switch (delay) and the alarm rate before it, counted once the detector has its full
    window.
    """
    from benchmarks.plants import record

    env_id = "honu_gym/PlanarManipulator-v0"
    u_pre = honu_gym.random_steps(np.random.default_rng(seed + 100), 3000, -3.0, 3.0, 20, 60)
    payload = honu_gym.PayloadSchedule(mass=0.0, mass_after=mass_after, switch_time=switch_time)
    plant = gymnasium.make(env_id, drive="joint1", payload=payload, max_episode_steps=None)
    if model == "CNU":
        unit, learner = CNU(ny=2, nu=2), NGD(mu=0.1)
    elif model == "MECH":
        unit, learner = MechanismHONU(plant.unwrapped.plant.dt, structure="free"), RLS(lam=0.999)
    elif model == "LAG":
        # RLS started confident in the fit (R_0 = 0.01 I): with the uninformed default
        # (R_0 = 1000 I) its first steps wander along directions the data barely excite,
        # and learning entropy fires before the switch (14 false alarms in seed 2, 11 in 3)
        unit = MechanismHONU(plant.unwrapped.plant.dt)
        learner = RLS(lam=0.999, delta=100.0)
    else:
        raise ValueError(f"model must be 'CNU', 'MECH' or 'LAG', got {model!r}")
    options = {"sparsity": 0.01} if model == "LAG" else {}
    unit.fit(u_pre, record(env_id, u_pre, drive="joint1"), **options)
    detector = LearningEntropy(window=window, threshold=threshold, alphas=alphas)
    env = HonuIdentifier(plant, unit, learner, novelty=detector)
    u = honu_gym.random_steps(np.random.default_rng(seed), n_steps, -3.0, 3.0, 20, 60)
    env.reset(seed=seed)
    times, alarms, scores = [], [], []
    for k in range(n_steps):
        _, _, _, _, info = env.step([u[k]])
        times.append(info["time"])
        alarms.append(info["identifier"]["novel"])
        scores.append(info["identifier"]["novelty"])
    times, alarms, scores = np.array(times), np.array(alarms), np.array(scores)
    dt = plant.unwrapped.plant.dt
    armed = times > (window + 3) * dt  # the detector has a full window of habit
    before = alarms[armed & (times < switch_time)]
    after = np.flatnonzero(alarms & (times >= switch_time))
    delay = float(times[after[0]] - switch_time) if after.size else None
    return {
        "switch_time_s": switch_time,
        "false_alarm_rate": float(np.mean(before)) if before.size else None,
        "false_alarms": int(np.sum(before)),
        "armed_samples_before_switch": int(before.size),
        "detection_delay_s": delay,
        "detection_delay_samples": None if delay is None else int(round(delay / dt)),
        "peak_novelty_before": float(np.max(scores[armed & (times < switch_time)])),
        "peak_novelty_after": float(np.max(scores[times >= switch_time])),
        "detector": {"window": window, "threshold": threshold, "alphas": list(alphas)},
        "model": model,
        "n_updates": int(info["identifier"]["n_updates"]),
    }
