import gymnasium
import numpy as np
import pytest

import honu_gym  # noqa: F401
from agents import CNU, NGD, RLS

sb3 = pytest.importorskip("stable_baselines3")


def test_callback_identifies_from_sb3_rollouts_and_logs(tmp_path):
    import csv

    from stable_baselines3.common.logger import configure

    from agents.online.sb3 import IdentifierCallback

    env = gymnasium.make("honu_gym/TorsionalPendulum-v0", normalize_actions=True)
    unit = CNU(ny=2, nu=2)
    callback = IdentifierCallback(unit, RLS(delta=1e-6))
    model = sb3.PPO("MlpPolicy", env, n_steps=256, batch_size=64, n_epochs=1, seed=0, verbose=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(total_timesteps=1024, callback=callback)
    with open(tmp_path / "progress.csv") as f:
        logged = [float(row["identifier/abs_error"]) for row in csv.DictReader(f)]
    assert len(logged) >= 3 and logged[-1] < logged[0]  # the error SB3 logged falls
    errors = np.array(callback.errors)
    assert len(errors) > 900
    assert np.mean(errors[-200:]) < 0.2 * np.mean(errors[:100])
    assert unit.learner.n_updates > 900


def test_callback_uses_the_terminal_observation():
    from agents.online.sb3 import IdentifierCallback

    env = gymnasium.make("honu_gym/SecondOrder-v0", max_episode_steps=50)
    unit = CNU(ny=2, nu=2)
    callback = IdentifierCallback(unit, NGD(mu=0.5))
    model = sb3.PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, verbose=0)
    model.learn(total_timesteps=256, callback=callback)
    # 256 steps in episodes of 50: every episode yields 49 updates (the first step has no
    # history), including its last transition into the terminal observation
    assert unit.learner.n_updates == 256 - 6
