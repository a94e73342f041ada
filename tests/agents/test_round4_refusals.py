"""Hardening round 4: refusals that name the cause, before anything is built or allocated."""

import struct

import numpy as np
import pytest

from agents import MechanismHONU, load_model, select


def test_a_raw_npy_file_is_refused_without_reading_its_declared_size(tmp_path):
    path = tmp_path / "huge.npy"  # 128 bytes whose header declares 7.3 TiB
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000,), }".ljust(117)
    path.write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", 118) + header.encode() + b"\n")
    with pytest.raises(ValueError, match="single numpy array, not an npz archive"):
        load_model(path)


def test_empty_and_constant_records_are_refused_by_name():
    with pytest.raises(ValueError, match="a recording is empty"):
        MechanismHONU(0.05).fit(np.zeros((0, 1)), np.zeros((0, 1)))
    u = np.repeat(np.random.default_rng(0).uniform(-1, 1, 50), 20)[:, None]
    with pytest.raises(ValueError, match="the output never changes"):
        MechanismHONU(0.05).fit(u, np.ones((1000, 1)))


def test_a_fit_on_pure_noise_says_it_explains_little():
    rng = np.random.default_rng(0)
    u = np.repeat(rng.uniform(-1, 1, 100), 20)[:, None]
    model = MechanismHONU(0.05)
    with pytest.warns(UserWarning, match="mostly noise"):
        result = model.fit(u, rng.normal(size=(2000, 1)))
    assert "explains little" in result.message


def test_select_refuses_an_empty_candidate_list():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="candidates is empty"):
        select(rng.normal(size=(300, 1)), rng.normal(size=(300, 1)), 0.05, candidates=[])


def test_the_archive_limit_variable_takes_numbers_and_names_itself(tmp_path, monkeypatch):
    from agents.core.archive import archive_limit

    monkeypatch.setenv("HONU_MAX_ARCHIVE_BYTES", "1e9")
    assert archive_limit() == 10**9
    monkeypatch.setenv("HONU_MAX_ARCHIVE_BYTES", "")
    assert archive_limit() > 0  # empty: the default
    for bad in ("abc", "-5", "nan"):
        monkeypatch.setenv("HONU_MAX_ARCHIVE_BYTES", bad)
        with pytest.raises(ValueError, match="HONU_MAX_ARCHIVE_BYTES must be"):
            archive_limit()


@pytest.fixture(scope="module")
def pendulum_fit():
    """A consistent pendulum model of 600 held-step samples, and its record."""
    import gymnasium

    import honu_gym

    env = gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=None)
    u = honu_gym.random_steps(np.random.default_rng(0), 600, -1, 1, 10, 30)
    obs, _ = env.reset(seed=0)
    ys = [obs]
    for k in range(599):
        ys.append(env.step(u[k : k + 1])[0])
    model = MechanismHONU(env.unwrapped.plant.dt)
    model.fit(u[:, None], np.array(ys))
    return model, u[:, None], np.array(ys)


def test_a_head_of_lost_samples_only_is_no_start(pendulum_fit):
    model, u, y = pendulum_fit
    lost = np.full((50, 1), np.nan)
    with pytest.raises(ValueError, match="simulate: output 0 has no finite sample"):
        model.simulate(u[:50], lost[:1])
    with pytest.raises(ValueError, match="predict: output 0 has no finite sample"):
        model.predict(u[:50], lost, steps_ahead=5)
    partly = y[:50].copy()
    partly[10] = np.nan  # one lost sample is predicted over, as before
    assert np.isfinite(model.predict(u[:50], partly, steps_ahead=5)).all()


def test_a_file_without_one_of_its_arrays_names_it(pendulum_fit, tmp_path):
    from agents.core.archive import load_archive, save_archive

    model, _, _ = pendulum_fit
    model.save(tmp_path / "p.honu")
    meta, arrays = load_archive(tmp_path / "p.honu")
    del arrays["noise_std"]
    save_archive(tmp_path / "q.honu", meta, arrays)
    with pytest.raises(ValueError, match="damaged unit file: it lacks the entry 'noise_std'"):
        load_model(tmp_path / "q.honu")


def test_sb3_vector_env_step_wait_before_step_async_says_so(pendulum_fit):
    pytest.importorskip("stable_baselines3")
    import gymnasium

    from agents.online.model_vector_env import ModelVectorEnv
    from agents.online.sb3 import SB3VectorEnv

    state = MechanismHONU(0.05, outputs="state")
    rec_u = pendulum_fit[1]
    plant = gymnasium.make("honu_gym/TorsionalPendulum-v0", observe="state")
    obs, _ = plant.reset(seed=0)
    ys = [obs]
    for k in range(599):
        ys.append(plant.step(rec_u[k])[0])
    state.fit(rec_u, np.array(ys))
    venv = SB3VectorEnv(ModelVectorEnv(state, plant, num_envs=2, autoreset_mode="same_step"))
    venv.reset()
    with pytest.raises(RuntimeError, match=r"call step_async\(actions\) before step_wait"):
        venv.step_wait()
    venv.step_async(np.zeros((2, 1)))
    venv.step_wait()
    with pytest.raises(RuntimeError, match="before step_wait"):  # each action used once
        venv.step_wait()


def test_warmup_without_a_cache_says_nothing_was_kept(monkeypatch, capsys):
    from agents import warmup
    from agents.core import jit

    monkeypatch.setattr(warmup, "steps", lambda: [])
    monkeypatch.setattr(jit, "cache_refused", lambda: True)
    assert warmup.main() == 1
    assert "nothing was kept" in capsys.readouterr().out
    monkeypatch.setattr(jit, "cache_refused", lambda: False)
    assert warmup.main() == 0
