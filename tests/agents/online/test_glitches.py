"""One bad sample never stops an online identifier: the mechanism's innovation gate."""

import gymnasium
import numpy as np
import pytest

import honu_gym
from agents import RLS, HonuIdentifier, MechanismHONU


class Glitch(gymnasium.ObservationWrapper):
    """Adds ``size`` to every ``every``-th observation (a sensor glitch)."""

    def __init__(self, env, size, every=500):
        super().__init__(env)
        self.k, self.size, self.every = 0, size, every

    def observation(self, obs):
        self.k += 1
        return obs + self.size if self.k % self.every == 0 else obs


@pytest.fixture(scope="module")
def pendulum_model(tmp_path_factory):
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "steps", 2000, seed=0, amplitude=2 / 3)
    model = MechanismHONU(0.05)
    model.fit(rec.u, rec.y)
    return model.save(tmp_path_factory.mktemp("glitch") / "pendulum.honu")


@pytest.mark.parametrize("size", [1e3, 1e6, 1e300])
def test_glitches_are_refused_counted_and_learning_goes_on(pendulum_model, size):
    model = MechanismHONU.load(pendulum_model)
    plant = gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=None)
    env = HonuIdentifier(Glitch(plant, size), model, RLS(lam=0.999, delta=100))
    env.reset(seed=1)
    u = np.repeat(np.random.default_rng(0).uniform(-2, 2, 100), 20)
    errors, flagged = [], 0
    for k in range(2000):
        info = env.step(np.array([u[k]]))[4]["identifier"]
        if info.get("outlier"):
            flagged += 1
        elif info.get("error") is not None:
            errors.append(float(np.max(np.abs(info["error"]))))
    assert flagged == 4 and info["outliers"] == 4  # the 4 glitches, and nothing else
    assert np.all(np.isfinite(errors)) and max(errors[-500:]) < 0.05
    assert info["n_updates"] > 500  # the learner kept adapting after every glitch


def test_start_refuses_values_whose_squares_overflow(pendulum_model):
    model = MechanismHONU.load(pendulum_model)
    with pytest.raises(ValueError, match="squares overflow"):
        model.start(np.zeros((3, 1)), np.full((2, 1), 1e300))
    state = model.start(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="squares do not overflow"):
        model.step(state, [1e200])
