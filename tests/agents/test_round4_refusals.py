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
