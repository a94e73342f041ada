import zipfile

import numpy as np
import pytest

from agents import CNU, HONU, LNU, NGD, QNU, RLS, Adam
from agents.core.archive import save_archive
from tests.agents.plants_for_tests import simulate_eq49, steps


@pytest.fixture
def data():
    u = steps(np.random.default_rng(0), 400)
    return u, simulate_eq49(u)


@pytest.mark.parametrize("learner", [None, RLS(lam=0.99), Adam(), NGD()])
def test_round_trip_is_bit_exact(tmp_path, data, learner):
    u, y = data
    unit = CNU(ny=2, nu=2, normalize=True)
    unit.fit(u, y, learner=learner)
    path = unit.save(tmp_path / "unit.honu")
    loaded = HONU.load(path)
    assert type(loaded) is CNU and loaded.order == 3
    np.testing.assert_array_equal(loaded.weights, unit.weights)
    np.testing.assert_array_equal(loaded.simulate(u, y), unit.simulate(u, y))
    if learner is not None:
        assert type(loaded.learner) is type(learner)
        assert loaded.learner.hyperparameters() == learner.hyperparameters()
        for key, value in learner.state.items():
            np.testing.assert_array_equal(loaded.learner.state[key], value)
        # adaptation continues identically
        unit.fit(u, y, learner=unit.learner)
        loaded.fit(u, y, learner=loaded.learner)
        np.testing.assert_array_equal(loaded.weights, unit.weights)


def test_load_by_subclass_checks_the_class(tmp_path, data):
    u, y = data
    unit = LNU(ny=1, nu=1)
    unit.fit(u, y)
    path = unit.save(tmp_path / "lnu.honu")
    assert type(LNU.load(path)) is LNU
    with pytest.raises(ValueError, match="holds a LNU, not a QNU"):
        QNU.load(path)


def test_truncated_file_is_rejected(tmp_path, data):
    u, y = data
    unit = LNU(ny=1, nu=1)
    unit.fit(u, y)
    path = unit.save(tmp_path / "unit.honu")
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(ValueError, match="is not a readable honu-gym-unit file"):
        HONU.load(path)


def test_foreign_files_are_rejected(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(ValueError, match="is not a readable honu-gym-unit file"):
        HONU.load(text)
    plain = tmp_path / "plain.npz"
    np.savez(plain, weights=np.zeros(3))
    with pytest.raises(ValueError, match="no '__meta__' entry"):
        HONU.load(plain)
    other = save_archive(tmp_path / "other.honu", {"class": "Pendulum"}, {"weights": np.zeros(2)})
    with pytest.raises(ValueError, match="holds a 'Pendulum', not a unit"):
        HONU.load(other)
    with pytest.raises(FileNotFoundError, match="no honu-gym-unit file at"):
        HONU.load(tmp_path / "missing.honu")


def test_damaged_arrays_are_rejected(tmp_path, data):
    u, y = data
    unit = LNU(ny=1, nu=1)
    unit.fit(u, y)
    path = tmp_path / "bad.honu"
    save_archive(path, unit._meta(), {"weights": np.zeros((1, 7))})
    with pytest.raises(
        ValueError, match="is a damaged unit file: weights must be finite with shape"
    ):
        HONU.load(path)


def test_no_pickle_inside(tmp_path, data):
    u, y = data
    unit = QNU(ny=1, nu=1)
    unit.fit(u, y, learner=RLS())
    path = unit.save(tmp_path / "u.honu")
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    assert "__meta__.npy" in names and "weights.npy" in names
    with np.load(path, allow_pickle=False) as f:  # loads without pickle
        assert f["weights"].dtype == np.float64
