"""The one call from real steps to a tested policy: its parts, its refusals, one real run."""

import gymnasium
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import honu_gym  # noqa: F401,E402 - registers the plants
from agents import MechanismHONU  # noqa: E402
from agents.online import rl  # noqa: E402
from agents.online.model_vector_env import ModelVectorEnv  # noqa: E402
from agents.online.sb3 import SB3VectorEnv  # noqa: E402
from honu_gym.pendulum import TorsionalPendulumEnv, angle_normalize  # noqa: E402

PLANT = "honu_gym/TorsionalPendulum-v0"
KWARGS = {"observe": "state", "normalize_actions": True, "initial_spread": np.pi}


def pendulum(**options):
    return gymnasium.make(PLANT, **KWARGS, **options)


@pytest.fixture(scope="module")
def pendulum_model():
    """The consistent mechanism of the pendulum, from the one call's own exploration."""
    records = rl.explore(pendulum(), 800, 0, (10, 30), angles=(0,))
    unit = MechanismHONU(pendulum().unwrapped.plant.dt, outputs="state")
    unit.fit([u for u, _ in records], [y for _, y in records])
    return unit


def test_an_environment_without_continuous_actions_or_reward_is_refused():
    with pytest.raises(ValueError, match="action space must be a Box, got Discrete"):
        rl.learn_on_model(gymnasium.make("CartPole-v1"), lambda *a: 0.0)
    with pytest.raises(ValueError, match="no reward_from_observation: pass reward_fn"):
        rl.learn_on_model(gymnasium.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="angles must index the 2 observation entries"):
        rl.learn_on_model(pendulum(), angles=[2])
    with pytest.raises(ValueError, match="an even number of entries"):
        rl.learn_on_model(gymnasium.make("Pendulum-v1"), lambda *a: 0.0, real_steps=50)


def test_the_sampling_period_is_read_from_the_environment_or_asked_for():
    assert rl.sampling_period(pendulum()) == pendulum().unwrapped.plant.dt
    assert rl.sampling_period(gymnasium.make("Pendulum-v1")) == 0.05  # its own dt

    class NoClock(gymnasium.Env):
        observation_space = gymnasium.spaces.Box(-1, 1, (2,))
        action_space = gymnasium.spaces.Box(-1, 1, (1,))

    with pytest.raises(ValueError, match="pass dt="):
        rl.sampling_period(NoClock())


def test_exploration_holds_its_actions_splits_at_episode_ends_and_unwraps_angles():
    env = pendulum(max_episode_steps=150)
    records = rl.explore(env, 400, seed=3, hold=(5, 5), angles=(0,))
    assert [len(y) for _, y in records] == [150, 150, 100]  # one record per episode
    for u, y in records:
        assert u.shape == (len(y), 1) and y.shape == (len(y), 2)
        assert np.all(np.abs(u) <= 1.0)
        changes = np.flatnonzero(np.diff(u[:, 0]))  # held 5 steps, a new draw after each
        assert np.all(np.diff(changes) == 5)
    # the angle of gymnasium's Pendulum-v1 (wrapped to +-pi) comes back unwrapped
    from benchmarks.rl import gym_pendulum

    (u, y), *_ = rl.explore(gym_pendulum(), 200, seed=0, hold=(10, 30), angles=(0,))
    assert np.abs(np.diff(y[:, 0])).max() < 1.0  # 8 rad/s x 0.05 s at most: no 2 pi jump


def test_angle_features_give_one_input_per_arm_position_and_map_terminal_observations(
    pendulum_model,
):
    theta = np.array([0.3, -2.0, np.pi])
    a = rl.angle_features(np.stack([theta, np.ones(3)], axis=1), [0])
    b = rl.angle_features(np.stack([theta + 2 * np.pi, np.ones(3)], axis=1), [0])
    np.testing.assert_allclose(a, b, atol=1e-12)  # a turn more: the same input
    np.testing.assert_allclose(a[2], rl.angle_features(np.array([-np.pi, 1.0]), [0]), atol=1e-12)
    np.testing.assert_array_equal(rl.angle_features(np.array([0.5, 2.0]), []), [0.5, 2.0])
    models = ModelVectorEnv(
        pendulum_model, pendulum(), num_envs=3, max_episode_steps=4, autoreset_mode="same_step"
    )
    venv = rl.AngleFeatures(SB3VectorEnv(models), [0])
    obs = venv.reset()
    assert venv.observation_space.shape == (3,) and obs.shape == (3, 3)
    assert all(venv.observation_space.contains(o) for o in obs)
    raw = models._obs.copy()
    np.testing.assert_allclose(obs, rl.angle_features(raw, [0]), rtol=1e-6)
    for _ in range(4):
        venv.step_async(np.zeros((3, 1)))
        obs, _, dones, infos = venv.step_wait()
    assert dones.all()  # the fourth step ends every run: its final observation as features
    for info in infos:
        final = info["terminal_observation"]
        assert final.shape == (3,) and np.isclose(final[0] ** 2 + final[1] ** 2, 1.0)

    class Echo:  # a policy that returns what it was asked with
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return obs, None

    asked, _ = rl.FeaturePolicy(Echo(), [0]).predict(np.array([np.pi, 0.5]))
    np.testing.assert_allclose(asked, [-1.0, 0.0, 0.5], atol=1e-6)


def test_scoring_on_the_model_takes_no_real_step(pendulum_model, monkeypatch):
    steps = []
    original = TorsionalPendulumEnv.step

    def counted(self, action):
        steps.append(1)
        return original(self, action)

    monkeypatch.setattr(TorsionalPendulumEnv, "step", counted)
    models = ModelVectorEnv(
        pendulum_model, pendulum(), num_envs=8, max_episode_steps=30, autoreset_mode="same_step"
    )

    class Push:  # full torque one way, then the other: returns differ between the two
        def __init__(self, a):
            self.a = a

        def predict(self, obs, deterministic=True):
            return np.full((len(obs), 1), self.a), None

    up, down = rl._score_on_model(Push(1.0), models, 5), rl._score_on_model(Push(-1.0), models, 5)
    assert steps == []  # the model's scores cost no plant step
    assert np.isfinite(up) and up != down
    # the score is the mean over the starts of one episode each, the model's own reward
    obs, _ = models.reset(seed=5)
    total = np.zeros(8)
    for _ in range(30):
        obs, reward, *_ = models.step(np.ones((8, 1)))
        total += reward
    assert np.isclose(up, total.mean())


def test_a_frozen_checkpoint_predicts_as_the_agent_did_and_stays():
    from stable_baselines3 import PPO

    agent = PPO("MlpPolicy", pendulum(), seed=0, verbose=0, n_steps=64, batch_size=64)
    obs = np.random.default_rng(0).uniform(-3, 3, (20, 2)).astype(np.float32)
    frozen = rl._frozen(agent)
    before = agent.policy.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(frozen.predict(obs, deterministic=True)[0], before)
    for p in agent.policy.parameters():  # the agent trains on: the checkpoint stays
        p.data.add_(1.0)
    np.testing.assert_array_equal(frozen.predict(obs, deterministic=True)[0], before)


def test_a_model_that_diverges_on_its_training_steps_is_said(monkeypatch):
    class Diverging(MechanismHONU):  # a fit that reports its free run diverged
        def fit(self, u, y, **kw):
            import types

            return types.SimpleNamespace(status="diverged")

    class Stop(Exception):
        pass

    def no_training(*args, **kwargs):  # the warning comes before any training
        raise Stop

    monkeypatch.setattr(rl, "ModelVectorEnv", no_training)
    unit = Diverging(pendulum().unwrapped.plant.dt, outputs="state")
    with pytest.raises(Stop), pytest.warns(RuntimeWarning, match="diverges on its own 60"):
        rl.learn_on_model(pendulum(), real_steps=60, model=unit, n_envs=2, model_steps=12)


@pytest.mark.slow
def test_the_one_call_swings_up_and_holds_the_pendulum_from_1000_real_steps():
    """Measured (seed 0): real return -44, 10 of 10 held, 20 s with 400,000 model steps."""
    result = rl.learn_on_model(
        pendulum(),
        real_steps=1000,
        angles=[0],
        goal=lambda o: abs(angle_normalize(o[0] - np.pi)) < 0.5,
        seed=0,
        model_steps=400_000,
        checkpoints=4,
        test_episodes=5,
    )
    report = result.report
    assert report["real_steps"] == 1000 and report["test_steps"] == 5 * 200
    assert report["return"] > -300  # random policy about -1670
    assert report["held"] >= 0.8
    assert report["model_error"]["worst"] < 0.05  # the pendulum is in the model class
    assert report["chosen"] == int(np.argmax(report["checkpoint_scores"]))
    action, _ = result.predict(pendulum().reset(seed=1)[0])
    assert action.shape == (1,) and np.all(np.abs(action) <= 1.0)


@pytest.mark.slow
def test_the_ensemble_agrees_on_exact_data_and_spreads_with_noise():
    """A parametric bootstrap: on exact data of a model in the class every member is the same."""
    spreads = []
    for noise in (0.0, 0.01, 0.05):
        env = pendulum(noise_std=[2.0 * noise, 5.0 * noise])  # about 1 % / 5 % of the spread
        records = rl.explore(env, 800, 0, (10, 30), angles=(0,))
        unit = MechanismHONU(env.unwrapped.plant.dt, outputs="state")
        members, status = rl.fit_ensemble(unit, records, 3, seed=0)
        assert len(members) == 3 and status == "converged"
        assert unit.theta is None  # the members are copies: the model given stays unfitted
        held_out = [(u, y) for u, y in rl.explore(env, 400, 9, (10, 30), angles=(0,))]
        spreads.append(rl.ensemble_spread(members, held_out, 10))
    assert spreads[0] < 1e-4  # measured 3.7e-6
    assert spreads[0] < spreads[1] < spreads[2]  # measured 1.5e-3 and 1.1e-2
    assert rl.ensemble_spread(members[:1] * 3, held_out, 10) < 1e-12  # one model thrice


def test_the_ensemble_environment_steps_each_member_on_its_own_runs(pendulum_model):
    import copy

    other = copy.deepcopy(pendulum_model)
    theta = other.theta.copy()
    theta[1] *= 1.5  # a stronger gravity: its runs fall faster
    other.set_theta(theta)

    def part(model, n):
        return SB3VectorEnv(
            ModelVectorEnv(
                model, pendulum(), num_envs=n, max_episode_steps=50, autoreset_mode="same_step"
            )
        )

    both = rl.EnsembleVecEnv([part(pendulum_model, 2), part(other, 3)])
    alone = [part(pendulum_model, 2), part(other, 3)]
    both.seed(4)
    for j, env in enumerate(alone):
        env.seed(4 + 100_000 * j)
    obs = both.reset()
    np.testing.assert_array_equal(obs, np.concatenate([env.reset() for env in alone]))
    actions = np.linspace(-1, 1, 5)[:, None]
    for _ in range(10):
        both.step_async(actions)
        obs, rewards, dones, infos = both.step_wait()
        parts = []
        for env, a in zip(alone, (actions[:2], actions[2:]), strict=True):
            env.step_async(a)
            parts.append(env.step_wait())
        np.testing.assert_array_equal(obs, np.concatenate([p[0] for p in parts]))
        np.testing.assert_array_equal(rewards, np.concatenate([p[1] for p in parts]))
    assert both.num_envs == 5 and len(infos) == 5


def test_a_policy_no_better_than_random_actions_on_the_model_is_said():
    # a reward of 0 everywhere: every checkpoint scores what random actions score
    with pytest.warns(RuntimeWarning, match="no better than random actions"):
        result = rl.learn_on_model(
            pendulum(),
            lambda obs, action, next_obs, task: 0.0,
            real_steps=600,
            n_envs=4,
            model_steps=64,
            checkpoints=1,
            score_episodes=2,
            test_episodes=1,
        )
    assert result.report["random_score_on_model"] == 0.0 == max(result.report["checkpoint_scores"])
