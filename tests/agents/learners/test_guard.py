"""The online learners' guard: explosions refused, failed fits named, RLS without wind-up."""

import warnings

import numpy as np
import pytest

from agents import CNU, GD, LNU, NGD, RLS, Adam
from tests.agents.plants_for_tests import simulate_eq49, steps


@pytest.fixture(scope="module")
def pendulum_x10():
    import gymnasium

    import honu_gym  # noqa: F401

    u = steps(np.random.default_rng(0), 1500, -2, 2, (20, 60))
    env = gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=None)
    y = [env.reset(seed=0)[0][0]] + [env.step([u[k]])[0][0] for k in range(len(u) - 1)]
    return 10 * u, 10 * np.array(y)


@pytest.mark.parametrize(
    "learner, setting",
    [(NGD(mu=10), "mu"), (GD(mu=1), "mu"), (GD(mu=10), "mu"), (Adam(alpha=10), "alpha")],
)
def test_a_learner_set_too_hard_fails_loudly_and_keeps_sane_weights(pendulum_x10, learner, setting):
    unit = CNU(6, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow warning escapes
        result = unit.fit(*pendulum_x10, learner=learner)
    assert result.status in ("diverged", "stalled")
    assert f"{setting} (now" in result.message
    assert np.all(np.isfinite(unit.weights)) and np.max(np.abs(unit.weights)) < 1e6


def test_sound_learners_still_complete(pendulum_x10):
    u, y = (a / 10 for a in pendulum_x10)  # the pendulum as measured
    for learner in (NGD(), RLS(lam=0.999)):
        result = CNU(6, 4).fit(u, y, learner=learner)
        assert result.status == "completed" and result.n_refused == 0


def test_rls_forgetting_through_a_quiet_stretch_keeps_a_bounded_covariance_and_learns():
    u = steps(np.random.default_rng(0), 3000)
    y = simulate_eq49(u)
    unit, learner = LNU(2, 2), RLS(lam=0.99)
    unit.fit(np.zeros(30000), np.zeros(30000), learner=learner)  # no excitation at all
    trace = np.trace(learner.covariance()[0])
    assert np.isfinite(trace) and trace <= 1.0001 * 5 / learner.delta  # the prior's trace
    result = unit.fit(u, y, learner=learner)
    assert result.status == "completed" and result.n_refused == 0
    e = (unit.predict(u, y) - y)[-1000:]
    assert np.sqrt(np.mean(e**2)) / np.std(y) < 1e-8  # learning resumed
