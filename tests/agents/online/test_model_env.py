import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import honu_gym
from agents import LNU, SinusoidalHONU
from agents.online.model_env import ModelEnv


def rollout(env, actions, seed=0):
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for a in actions:
        obs, r, *_ = env.step(a)
        out.append(obs)
        rewards.append(r)
    return np.array(out), np.array(rewards)


@pytest.fixture
def exact_lnu(tmp_path):
    u = honu_gym.random_steps(np.random.default_rng(0), 500, -1, 1, 5, 20)
    env = gymnasium.make("honu_gym/SecondOrder-v0", max_episode_steps=None)
    obs, _ = env.reset(seed=0)
    y = [obs[0]]
    for uk in u[:-1]:
        y.append(env.step([uk])[0][0])
    unit = LNU(ny=2, nu=2)
    unit.fit(u, np.array(y))
    return unit.save(tmp_path / "eq49.honu")


def test_model_of_the_exact_lnu_reproduces_the_plant(exact_lnu):
    model = gymnasium.make(
        "agents/HonuModel-v0", unit=str(exact_lnu), plant="honu_gym/SecondOrder-v0"
    )
    plant = gymnasium.make("honu_gym/SecondOrder-v0")
    actions = np.random.default_rng(3).uniform(-2, 2, (300, 1))
    y_model, r_model = rollout(model, actions)
    y_plant, r_plant = rollout(plant, actions)
    np.testing.assert_allclose(y_model, y_plant, atol=1e-9)
    np.testing.assert_allclose(r_model, r_plant, atol=1e-9)


def test_model_env_passes_check_env(exact_lnu):
    env = ModelEnv(
        str(exact_lnu), "honu_gym/SecondOrder-v0", plant_kwargs={"normalize_actions": False}
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # physical action units: gymnasium's normalization hint
        check_env(env)
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(env, warn=False)


def pendulum_state_model(tmp_path):
    plant = "honu_gym/TorsionalPendulum-v0"
    env = gymnasium.make(plant, observe="state", normalize_actions=True, max_episode_steps=None)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=0)
    xs, us = [obs], []
    for _ in range(1500):
        a = rng.uniform(-1, 1, 1)
        us.append(a)
        xs.append(env.step(a)[0])
    us.append(us[-1])
    unit = SinusoidalHONU(2, 1, 1, sin_entries=[1])
    unit.fit(np.array(us), np.array(xs))
    return unit, unit.save(tmp_path / "pendulum.honu")


def test_state_model_of_the_pendulum_gives_the_plant_reward(tmp_path):
    unit, path = pendulum_state_model(tmp_path)
    kwargs = {"observe": "state", "normalize_actions": True}
    model = gymnasium.make(
        "agents/HonuModel-v0",
        unit=str(path),
        plant="honu_gym/TorsionalPendulum-v0",
        plant_kwargs=kwargs,
    )
    plant = gymnasium.make("honu_gym/TorsionalPendulum-v0", **kwargs)
    actions = np.random.default_rng(5).uniform(-1, 1, (100, 1))
    y_model, r_model = rollout(model, actions)
    y_plant, r_plant = rollout(plant, actions)
    assert np.max(np.abs(y_model - y_plant)) < 0.05
    np.testing.assert_allclose(r_model, r_plant, rtol=0.05, atol=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(model.unwrapped)


def test_short_sb3_training_on_the_model(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    _, path = pendulum_state_model(tmp_path)
    env = gymnasium.make(
        "agents/HonuModel-v0",
        unit=str(path),
        plant="honu_gym/TorsionalPendulum-v0",
        plant_kwargs={"observe": "state", "normalize_actions": True},
    )
    model = sb3.PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, verbose=0)
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256


def test_model_env_errors_are_named(exact_lnu):
    with pytest.raises(
        ValueError, match="the unit predicts 1 output\\(s\\) from 1 input\\(s\\); the plant has 2"
    ):
        ModelEnv(str(exact_lnu), "honu_gym/SecondOrder-v0", plant_kwargs={"observe": "state"})
    # refused at construction (gymnasium.make), not at the first step inside a trainer
    with pytest.raises(ValueError, match="cannot reward this model.*reward needs its full state"):
        ModelEnv(str(exact_lnu), "honu_gym/TorsionalPendulum-v0")
    with pytest.raises(ValueError, match="reward needs its full state"):
        gymnasium.make(
            "agents/HonuModel-v0", unit=str(exact_lnu), plant="honu_gym/TorsionalPendulum-v0"
        )
    from tests.agents.online.test_identifier import WhiteNoiseEnv

    with pytest.raises(
        ValueError, match="this plant has no reward_from_observation: pass reward_fn"
    ):
        ModelEnv(str(exact_lnu), WhiteNoiseEnv())
    custom = ModelEnv(
        str(exact_lnu), WhiteNoiseEnv(), reward_fn=lambda o, a, n, t: -float(n[0] ** 2)
    )
    custom.reset(seed=0)
    assert custom.step([0.5])[1] <= 0


def test_a_diverging_model_ends_the_episode_with_one_warning():
    unit = LNU(ny=1, nu=1, n_inputs=1, n_outputs=1)
    unit.weights = [[0.5, 2.0, 0.0]]  # y(k+1) = 0.5 + 2 y(k): leaves any bound
    env = ModelEnv(unit, "honu_gym/SecondOrder-v0")
    bound = env.observation_space.high[0]
    with pytest.warns(RuntimeWarning, match="left the observation space"):
        env.reset(seed=0)
        steps = 0
        while True:
            obs, _, terminated, truncated, info = env.step([0.0])
            steps += 1
            if truncated:
                break
            assert abs(obs[0]) <= bound and not info["model_diverged"]
    assert info["model_diverged"] and steps < 10 and np.all(np.abs(obs) <= bound)
    assert env.n_diverged == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second divergence is counted, not warned
        env.reset(seed=1)
        while not env.step([0.0])[3]:
            pass
    assert env.n_diverged == 2


def test_a_model_sampled_at_another_period_is_refused():
    from agents import MechanismHONU

    rng = np.random.default_rng(0)
    env = gymnasium.make("honu_gym/TorsionalPendulum-v0", observe="state", max_episode_steps=None)
    x = [env.reset(seed=0)[0]]
    u = np.repeat(rng.uniform(-2, 2, 40), 20)[:, None]
    for a in u[:-1]:
        x.append(env.step(a)[0])
    unit = MechanismHONU(
        0.5, outputs="state", mass_degree=0, gravity_degree=1, velocity_trig_degree=0
    )
    unit.fit(u, np.array(x))  # fitted, at the wrong period (the plant samples at 0.05 s)
    with pytest.raises(ValueError, match="sampling period is 0.5 s, the plant's 0.05 s"):
        gymnasium.make(
            "agents/HonuModel-v0",
            unit=unit,
            plant="honu_gym/TorsionalPendulum-v0",
            plant_kwargs={"observe": "state"},
        )


def test_string_and_complex_actions_are_refused(exact_lnu):
    env = ModelEnv(str(exact_lnu), "honu_gym/SecondOrder-v0")
    env.reset(seed=0)
    for bad in (["0.5"], [0.5 + 1j]):
        with pytest.raises(ValueError, match="action must hold real numbers"):
            env.step(bad)
    env.step([0.5])  # a real action still steps
