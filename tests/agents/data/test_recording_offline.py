import signal
import subprocess
import sys
import textwrap
import warnings

import gymnasium
import numpy as np
import pytest

import honu_gym  # noqa: F401 - registers the plants
from agents import LNU, NGD, LevenbergMarquardt
from agents.data.offline import episode_signals, fit_episodes
from agents.data.recording import RolloutRecorder, read_episode, read_episodes


def record_episodes(directory, n_episodes, steps=60, env_id="honu_gym/SecondOrder-v0"):
    env = RolloutRecorder(gymnasium.make(env_id, max_episode_steps=steps), directory)
    rng = np.random.default_rng(0)
    for ep in range(n_episodes):
        env.reset(seed=ep)
        truncated = False
        while not truncated:
            _, _, _, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
    env.close()


def test_recorder_writes_one_file_per_episode_and_reads_back(tmp_path):
    record_episodes(tmp_path, 3, steps=40)
    files = sorted(tmp_path.glob("episode_*.npz"))
    assert [f.name for f in files] == [
        "episode_000000.npz",
        "episode_000001.npz",
        "episode_000002.npz",
    ]
    episodes = read_episodes(tmp_path)
    ep = episodes[1]
    assert (
        ep.observations.shape == (41, 1)
        and ep.actions.shape == (40, 1)
        and ep.rewards.shape == (40,)
    )
    assert ep.truncated[-1] and not ep.truncated[:-1].any() and ep.complete
    assert ep.env_id == "honu_gym/SecondOrder-v0" and set(ep.infos) == {"state", "time"}
    # the recorded transition obeys eq 49
    y, u = ep.observations[:, 0], ep.actions[:, 0]
    k = 10
    assert y[k + 1] == pytest.approx(
        1.305 * y[k] - 0.6049 * y[k - 1] + 0.1628 * u[k] + 0.1374 * u[k - 1]
    )


def test_cut_episode_is_written_as_incomplete(tmp_path):
    env = RolloutRecorder(gymnasium.make("honu_gym/FirstOrder-v0"), tmp_path)
    env.reset(seed=0)
    for _ in range(5):
        env.step([0.5])
    env.reset(seed=1)  # cuts the first
    env.step([0.1])
    env.close()
    first, second = read_episodes(tmp_path)
    assert not first.complete and first.actions.shape == (5, 1) and second.actions.shape == (1, 1)


def test_sigkill_mid_episode_leaves_every_finished_episode_readable(tmp_path):
    script = textwrap.dedent(f"""
        import os, signal, gymnasium, numpy as np
        import honu_gym
        from agents.data.recording import RolloutRecorder
        plant = gymnasium.make("honu_gym/SecondOrder-v0", max_episode_steps=50)
        env = RolloutRecorder(plant, {str(tmp_path)!r})
        for ep in range(3):
            env.reset(seed=ep)
            for k in range(50):
                env.step([0.1 * k])
        env.reset(seed=9)
        for k in range(20):
            env.step([1.0])
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    episodes = read_episodes(tmp_path)
    assert len(episodes) == 3 and all(e.complete and e.actions.shape == (50, 1) for e in episodes)
    leftovers = [
        p for p in tmp_path.iterdir() if p.suffix == ".npz" and p not in [e.path for e in episodes]
    ]
    assert leftovers == []


def test_reader_rejects_foreign_and_truncated_files(tmp_path):
    record_episodes(tmp_path, 1, steps=30)
    path = tmp_path / "episode_000000.npz"
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) // 3])
    with pytest.raises(ValueError, match="is not a readable honu-gym-episode file"):
        read_episode(path)
    np.savez(tmp_path / "episode_000001.npz", observations=np.zeros(3))
    with pytest.raises(ValueError, match="no '__meta__' entry"):
        read_episode(tmp_path / "episode_000001.npz")
    unit = LNU(ny=1, nu=1)
    unit.fit(np.ones(10), np.ones(10))
    unit.save(tmp_path / "unit.honu")
    with pytest.raises(
        ValueError, match="is not a honu-gym-episode file \\(format='honu-gym-unit'\\)"
    ):
        read_episode(tmp_path / "unit.honu")
    with pytest.raises(FileNotFoundError, match="no episode directory"):
        read_episodes(tmp_path / "nowhere")


def test_offline_fit_on_recorded_episodes_recovers_eq49(tmp_path):
    record_episodes(tmp_path, 5, steps=80)
    unit = LNU(ny=2, nu=2)
    result = fit_episodes(unit, tmp_path, progress=False)
    np.testing.assert_allclose(unit.weights[0], [0, 1.305, -0.6049, 0.1628, 0.1374], atol=1e-8)
    assert len(result.validation_episodes) == 1 and len(result.train_episodes) == 4
    assert result.validation_nrmse[result.best_epoch] < 1e-8


def test_offline_online_training_stops_early_and_keeps_the_best(tmp_path, capsys):
    record_episodes(tmp_path, 6, steps=100)
    unit = LNU(ny=2, nu=2)
    result = fit_episodes(
        unit, tmp_path, learner=NGD(mu=0.5), max_epochs=40, patience=3, progress=True
    )
    scores = result.validation_nrmse
    assert scores[result.best_epoch] == min(scores)
    epochs_run = len(scores) - 1
    if result.stopped.startswith("no validation improvement"):
        assert epochs_run == result.best_epoch + 3  # stopped `patience` epochs after the best
    else:
        assert result.stopped == "reached max_epochs=40" and epochs_run == 40
    err = capsys.readouterr().err  # a tqdm bar (it redraws at most ten times a second)
    assert "fit_episodes" in err and "validation NRMSE" in err
    # the unit holds the best epoch's weights: their validation score is the best one
    from agents.data.offline import _validation_nrmse

    episodes = read_episodes(tmp_path)
    val = [episode_signals(episodes[i]) for i in result.validation_episodes]
    assert _validation_nrmse(unit, val) == pytest.approx(scores[result.best_epoch])


def test_offline_dynamic_lm(tmp_path):
    record_episodes(tmp_path, 4, steps=80)
    unit = LNU(ny=2, nu=2)
    result = fit_episodes(
        unit, tmp_path, learner=LevenbergMarquardt(), mode="dynamic", progress=False
    )
    assert result.validation_nrmse[result.best_epoch] < 1e-8


def test_offline_errors_are_named(tmp_path):
    with pytest.raises(ValueError, match="no episodes to train on"):
        fit_episodes(LNU(1, 1), [], progress=False)
    record_episodes(tmp_path, 2, steps=20)
    with pytest.raises(ValueError, match="validation_fraction must be in"):
        fit_episodes(LNU(1, 1), tmp_path, validation_fraction=1.0, progress=False)
    with pytest.raises(TypeError, match="learner must be an online learner or LevenbergMarquardt"):
        fit_episodes(LNU(1, 1), tmp_path, learner="fast", progress=False)


def test_export_to_minari(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    pytest.importorskip("h5py")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    record_episodes(tmp_path / "eps", 3, steps=25)
    from agents.data.recording import export_minari

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dataset = export_minari(tmp_path / "eps", "honu/second-order-random-v0")
    assert dataset.total_episodes == 3 and dataset.total_steps == 75
    loaded = minari.load_dataset("honu/second-order-random-v0")
    first = next(loaded.iterate_episodes())
    original = read_episodes(tmp_path / "eps")[0]
    np.testing.assert_allclose(first.observations, original.observations)
    np.testing.assert_allclose(first.actions, original.actions)


def test_two_recorders_on_one_directory_never_overwrite_each_other(tmp_path):
    envs = [
        RolloutRecorder(gymnasium.make("honu_gym/SecondOrder-v0", max_episode_steps=5), tmp_path)
        for _ in range(2)
    ]
    for round_ in range(2):
        for env in envs:
            env.reset(seed=round_)
            for _ in range(5):
                env.step(env.action_space.sample())
    assert len(list(tmp_path.glob("episode_*.npz"))) == 4
    assert len(read_episodes(tmp_path)) == 4


def test_a_crashed_recorder_s_episodes_are_finished_or_dropped_and_damage_is_named(tmp_path):
    record_episodes(tmp_path, 2, steps=10)
    done = tmp_path / "episode_000001.npz"
    # a complete episode whose rename a SIGKILL stopped, and a half-written one
    (tmp_path / ".episode_000002.npz.999999999.x.honu-tmp").write_bytes(done.read_bytes())
    (tmp_path / ".episode_000003.npz.999999999.y.honu-tmp").write_bytes(b"half")
    RolloutRecorder(gymnasium.make("honu_gym/SecondOrder-v0"), tmp_path).close()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["episode_000000.npz", "episode_000001.npz", "episode_000002.npz"]
    (tmp_path / "episode_000001.npz").write_bytes(b"damaged")
    with pytest.raises(ValueError, match="episode_000001.npz"):
        read_episodes(tmp_path)
    with pytest.warns(UserWarning, match="skipped 1 damaged episode file.*episode_000001"):
        assert len(read_episodes(tmp_path, skip_damaged=True)) == 2


def test_fit_episodes_warns_when_every_validation_run_diverges(tmp_path):
    record_episodes(tmp_path, 4, steps=60)

    class Exploding(LNU):
        def simulate(self, u, y_head):  # a model whose free run always diverges
            return np.full((len(u), 1), np.inf)

    with pytest.warns(RuntimeWarning, match="diverged .* on the validation episodes after every"):
        result = fit_episodes(Exploding(ny=2, nu=2), tmp_path, max_epochs=3, progress=False)
    assert result.best_epoch == 0
