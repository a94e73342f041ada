"""The rl suite's evaluation and its choice on the model, without training an agent."""

import tempfile
from pathlib import Path

import gymnasium
import numpy as np
import pytest

from benchmarks import rl
from honu_gym.pendulum import TorsionalPendulumEnv


class Constant:
    """A policy of one constant action (normalized), ``predict`` as SB3's."""

    def __init__(self, a: float) -> None:
        self.a = np.array([a], dtype=np.float32)

    def predict(self, obs, deterministic=True):
        return self.a, None


class Damping:
    """Torque against the velocity: a different policy from the same start states."""

    def predict(self, obs, deterministic=True):
        return np.clip([-0.5 * obs[1]], -1, 1).astype(np.float32), None


def test_random_start_evaluation_gives_every_policy_the_same_start_states():
    first = rl.evaluate(Constant(0.5), n_episodes=4)
    second = rl.evaluate(Damping(), n_episodes=4)
    assert first["starts"] == second["starts"]  # the same episodes for both agents
    starts = np.array(first["starts"])
    assert len({tuple(s) for s in first["starts"]}) == 4  # four starts, not one repeated
    assert np.all(np.abs(starts) <= rl.START_SPREAD) and np.abs(starts).max() > 0.5
    assert first["returns"] != second["returns"]
    assert np.isclose(first["return"], np.mean(first["returns"]))


def test_the_choice_on_the_model_uses_no_real_step(monkeypatch):
    unit, _ = rl.identify(400, seed=3)
    with tempfile.TemporaryDirectory() as tmp:
        path = unit.save(Path(tmp) / "pendulum.honu")
        model_env = gymnasium.make(
            "agents/HonuModel-v0", unit=str(path), plant=rl.PLANT, plant_kwargs=rl.PLANT_KWARGS
        )
        steps = []
        original = TorsionalPendulumEnv.step

        def counted(self, action):
            steps.append(1)
            return original(self, action)

        monkeypatch.setattr(TorsionalPendulumEnv, "step", counted)
        policies = [Constant(-1.0), Constant(0.0), Damping(), Constant(1.0)]
        choice = rl.choose_on_model(policies, model_env, n_episodes=3)
        assert steps == []  # the model's scores cost no plant step
        # the choice is the best of each policy's own return on the model
        own = [rl.evaluate(p, 3, rl.MODEL_SCORE_SEED, model_env)["return"] for p in policies]
        np.testing.assert_allclose(choice["scores"], own)
        assert choice["index"] == int(np.argmax(own))
        # a choice no better than a floor policy is said, not returned silently
        with pytest.warns(RuntimeWarning, match="no better than the floor policy"):
            rl.choose_on_model(policies[:1], model_env, n_episodes=2, floor=policies[0])
        # the same policies on the plant do take steps: the counter counts
        rl.evaluate(policies[0], n_episodes=1)
        assert len(steps) == 200


def test_a_frozen_checkpoint_predicts_as_the_agent_did_and_stays():
    sb3 = pytest.importorskip("stable_baselines3")
    env = gymnasium.make(rl.PLANT, **rl.PLANT_KWARGS)
    obs = np.random.default_rng(0).uniform(-3, 3, (20, 2)).astype(np.float32)
    for cls in (sb3.SAC, sb3.PPO):
        agent = cls("MlpPolicy", env, seed=0, verbose=0)
        frozen = rl.frozen_policy(agent)
        before = agent.policy.predict(obs, deterministic=True)[0]
        np.testing.assert_array_equal(frozen.predict(obs, deterministic=True)[0], before)
        for p in agent.policy.parameters():  # the agent trains on: the checkpoint stays
            p.data.add_(1.0)
        np.testing.assert_array_equal(frozen.predict(obs, deterministic=True)[0], before)


def test_the_acceleration_error_of_the_identified_pendulum_is_small_and_sees_a_wrong_model():
    unit, _ = rl.identify(600, seed=2)
    assert rl.acceleration_error(unit) < 1e-3  # measured 4e-5 from 1,000 steps
    theta = unit.theta.copy()
    theta[unit.terms.slices["gain"]] *= 1.01  # a 1 % wrong motor gain: 0.15 rad/s^2 at full torque
    unit.set_theta(theta)
    assert rl.acceleration_error(unit) > 0.1
    assert rl.acceleration_error(unit, plant="motor") is None


def test_angle_features_give_one_input_per_arm_position():
    theta = np.array([0.3, -2.0, np.pi])
    a = rl.angle_features(np.stack([theta, np.ones(3)], axis=1))
    b = rl.angle_features(np.stack([theta + 2 * np.pi, np.ones(3)], axis=1))
    np.testing.assert_allclose(a, b, atol=1e-12)  # a turn more: the same input
    np.testing.assert_allclose(
        rl.angle_features(np.array([np.pi, 0.5])),
        rl.angle_features(np.array([-np.pi, 0.5])),
        atol=1e-12,
    )  # the top is one input, not two
    env = rl.with_angle_features(rl.make_plant("motor"))
    obs, _ = env.reset(seed=3)
    raw, _ = rl.make_plant("motor").reset(seed=3)
    assert env.observation_space.shape == (3,) and env.observation_space.contains(obs)
    np.testing.assert_allclose(obs, [np.cos(raw[0]), np.sin(raw[0]), raw[1]])

    class Echo:  # a policy that returns what it was asked with
        def predict(self, obs, deterministic=True):
            return obs, None

    asked, _ = rl.OnFeatures(Echo(), rl.angle_features).predict(raw)
    np.testing.assert_allclose(asked, obs)


def test_a_model_that_diverges_on_its_training_steps_is_said(monkeypatch):
    class Diverging:  # a fit that reports its free run diverged on the training record
        def __init__(self, dt):
            self.dt = dt

        def fit(self, u, y):
            import types

            return types.SimpleNamespace(status="diverged")

    monkeypatch.setitem(rl.MODELS, "MECH", (Diverging, (10, 30)))
    with pytest.warns(RuntimeWarning, match="diverges on its own 50 training steps"):
        rl.identify(50, seed=0)
