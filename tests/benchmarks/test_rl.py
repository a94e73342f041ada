"""The rl suite's evaluation and its choice on the model, without training an agent."""

import numpy as np
import pytest

from benchmarks import rl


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


def test_the_acceleration_error_of_the_identified_pendulum_is_small_and_sees_a_wrong_model():
    unit, _ = rl.identify(600, seed=2)
    assert rl.acceleration_error(unit) < 1e-3  # measured 4e-5 from 1,000 steps
    theta = unit.theta.copy()
    theta[unit.terms.slices["gain"]] *= 1.01  # a 1 % wrong motor gain: 0.15 rad/s^2 at full torque
    unit.set_theta(theta)
    assert rl.acceleration_error(unit) > 0.1
    assert rl.acceleration_error(unit, plant="motor") is None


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
