"""The batched model environment against N single model environments, step by step."""

import warnings

import gymnasium
import numpy as np
import pytest

import honu_gym
from agents import LNU, MechanismHONU
from agents.online.model_env import ModelEnv
from agents.online.model_vector_env import ModelVectorEnv

PLANT = "honu_gym/TorsionalPendulum-v0"
KWARGS = {"observe": "state", "normalize_actions": True, "initial_spread": 2.0}


@pytest.fixture(scope="module")
def pendulum_mechanism():
    """The pendulum's mechanism model (state observed), from 800 random-step samples."""
    env = gymnasium.make(PLANT, max_episode_steps=None, **KWARGS)
    a = honu_gym.random_steps(np.random.default_rng(0), 800, -1.0, 1.0, 10, 30)
    obs, _ = env.reset(seed=0)
    xs = [obs]
    for k in range(len(a) - 1):
        xs.append(env.step(a[k : k + 1])[0])
    unit = MechanismHONU(
        env.unwrapped.plant.dt,
        mass_degree=0,
        gravity_degree=1,
        velocity_trig_degree=0,
        stencil=7,
        outputs="state",
    )
    unit.fit(a[:, None], np.array(xs))
    return unit


def run_both(vec, sync, actions, seed):
    """Step both vector environments with ``actions`` (T, N, m); every output side by side."""
    obs_v, _ = vec.reset(seed=seed)
    obs_s, _ = sync.reset(seed=seed)
    np.testing.assert_array_equal(obs_v, obs_s)
    for a in actions:
        got = vec.step(a)
        want = sync.step(a)
        np.testing.assert_allclose(got[0], want[0], rtol=1e-12, atol=1e-12)  # observations
        np.testing.assert_allclose(got[1], want[1], rtol=1e-12, atol=1e-12)  # rewards
        np.testing.assert_array_equal(got[2], want[2])  # terminated
        np.testing.assert_array_equal(got[3], want[3])  # truncated
        # a sub-environment reset on this step has its reset's info (no model_diverged)
        stepped = want[4].get("_model_diverged", np.zeros(len(a), dtype=bool))
        diverged = want[4].get("model_diverged", np.zeros(len(a), dtype=bool))
        np.testing.assert_array_equal(got[4]["model_diverged"], diverged & stepped)


def test_batched_mechanism_model_equals_single_model_envs_with_autoresets(pendulum_mechanism):
    n, steps = 5, 130  # episodes of 50 steps: two autoresets in every sub-environment
    kw = {"unit": pendulum_mechanism, "plant": PLANT, "plant_kwargs": KWARGS}
    vec = gymnasium.make_vec(
        "agents/HonuModel-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=50,
        **kw,
    )
    assert isinstance(vec.unwrapped, ModelVectorEnv)
    sync = gymnasium.vector.SyncVectorEnv(
        [lambda: ModelEnv(max_episode_steps=50, **kw) for _ in range(n)]
    )
    actions = np.random.default_rng(1).uniform(-1.5, 1.5, (steps, n, 1))  # clipped too
    run_both(vec, sync, actions, seed=7)
    assert vec.unwrapped.envs[0].plant_env.unwrapped.plant.initial_spread == 2.0


def test_batched_env_without_row_steps_and_with_divergence_equals_single_envs():
    """An LNU steps its states in turn; one that diverges truncates, warns once, restarts."""
    unit = LNU(ny=1, nu=1, n_inputs=1, n_outputs=1)
    unit.weights = [[0.5, 1.02, 0.3]]  # y(k+1) = 0.5 + 1.02 y(k) + 0.3 u(k): slowly out
    kw = {"unit": unit, "plant": "honu_gym/SecondOrder-v0", "max_episode_steps": 300}
    vec = ModelVectorEnv(num_envs=3, **kw)
    sync = gymnasium.vector.SyncVectorEnv([lambda: ModelEnv(**kw) for _ in range(3)])
    actions = np.random.default_rng(2).uniform(-3, 3, (700, 3, 1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_both(vec, sync, actions, seed=0)
    ours = [w for w in caught if "a model run left the observation space" in str(w.message)]
    assert len(ours) == 1
    assert vec.n_diverged >= 3  # every run diverged at least once and was reset


def test_batched_env_refuses_bad_input(pendulum_mechanism):
    kw = {"unit": pendulum_mechanism, "plant": PLANT, "plant_kwargs": KWARGS}
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        ModelVectorEnv(num_envs=0, **kw)
    for bad in (-3, 0):  # round 4: -3 truncated every episode after one step
        with pytest.raises(ValueError, match="max_episode_steps"):
            ModelVectorEnv(num_envs=2, max_episode_steps=bad, **kw)
    vec = ModelVectorEnv(num_envs=2, **kw)
    with pytest.raises(RuntimeError, match="call reset"):
        vec.step(np.zeros((2, 1)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="seed must be"):
        vec.reset(seed=[1])


def test_sb3_sees_the_same_step_batched_env_as_its_own_vector_of_model_envs(pendulum_mechanism):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.online.sb3 import SB3VectorEnv

    kw = {"unit": pendulum_mechanism, "plant": PLANT, "plant_kwargs": KWARGS}
    ours = SB3VectorEnv(
        ModelVectorEnv(num_envs=3, max_episode_steps=40, autoreset_mode="same_step", **kw)
    )
    theirs = DummyVecEnv([lambda: ModelEnv(max_episode_steps=40, **kw) for _ in range(3)])
    ours.seed(11)
    theirs.seed(11)
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    actions = np.random.default_rng(3).uniform(-1, 1, (100, 3, 1))
    ended = 0
    for a in actions:
        obs, rew, done, infos = ours.step(a)
        obs2, rew2, done2, infos2 = theirs.step(a)
        np.testing.assert_allclose(obs, obs2, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rew, rew2, rtol=1e-6)
        np.testing.assert_array_equal(done, done2)
        for i in np.flatnonzero(done):
            ended += 1
            np.testing.assert_allclose(
                infos[i]["terminal_observation"], infos2[i]["terminal_observation"], atol=1e-12
            )
            assert infos[i]["TimeLimit.truncated"] == infos2[i]["TimeLimit.truncated"]
    assert ended == 6  # two episode ends in each of the three
    with pytest.raises(ValueError, match="autoreset_mode='same_step'"):
        SB3VectorEnv(ModelVectorEnv(num_envs=2, **kw))
    agent = sb3.PPO("MlpPolicy", ours, n_steps=32, batch_size=48, n_epochs=1, seed=0, verbose=0)
    agent.learn(total_timesteps=96)
    assert agent.num_timesteps >= 96


def test_a_start_row_is_the_row_of_the_start(pendulum_mechanism):
    unit = pendulum_mechanism
    head = np.array([[0.3, -1.0], [0.35, -0.8], [0.4, -0.5]])
    u_head = np.array([[0.2], [0.1]])
    want = unit.state_row(unit.start(head, u_head))
    np.testing.assert_array_equal(unit.start_row(head, u_head), want)
    with pytest.raises(ValueError):  # the start's own checks name a bad head
        unit.start_row(np.array([[np.nan, 0.0], [0.1, 0.0]]), u_head[:1])


def test_outside_clip_keeps_a_run_in_the_box_and_restarts_its_model_there(pendulum_mechanism):
    """A velocity bound is a saturation: clipped, not an early end (an agent would seek it)."""
    box = gymnasium.spaces.Box(np.array([-np.inf, -2.0]), np.array([np.inf, 2.0]), dtype=np.float64)
    plant = gymnasium.wrappers.TransformObservation(
        gymnasium.make(PLANT, **KWARGS), lambda o: np.clip(o, box.low, box.high), box
    )
    kept = ModelVectorEnv(
        pendulum_mechanism, plant, num_envs=2, max_episode_steps=100, outside="clip"
    )
    cut = ModelVectorEnv(pendulum_mechanism, plant, num_envs=2, max_episode_steps=100)
    kept.reset(seed=0), cut.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fastest = 0.0
        for _ in range(60):  # full torque: the velocity passes 2 rad/s
            obs, _, _, truncated, info = kept.step(np.ones((2, 1)))
            assert not truncated.any() and not info["model_diverged"].any()
            assert np.all(np.abs(obs[:, 1]) <= 2.0)
            fastest = max(fastest, np.abs(obs[:, 1]).max())
            # every run's model goes on from the observation (restarted where clipped)
            np.testing.assert_allclose(kept._rows[:, :2], obs)
            cut.step(np.ones((2, 1)))
    assert cut.n_diverged > 0 and kept.n_diverged == 0
    assert fastest == 2.0  # held at the bound
    with pytest.raises(ValueError, match="outside must be 'truncate' or 'clip'"):
        ModelVectorEnv(pendulum_mechanism, plant, num_envs=1, outside="wrap")
