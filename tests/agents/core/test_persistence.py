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
    with pytest.raises(ValueError, match="holds a 'LNU', not a QNU"):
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
    with pytest.raises(ValueError, match="is not a honu-gym-unit file: it is not a zip") as err:
        HONU.load(text)
    assert "allow_pickle" not in str(err.value)  # not numpy's advice to unpickle it
    plain = tmp_path / "plain.npz"
    np.savez(plain, weights=np.zeros(3))
    with pytest.raises(ValueError, match="no '__meta__' entry"):
        HONU.load(plain)
    other = save_archive(tmp_path / "other.honu", {"class": "Pendulum"}, {"weights": np.zeros(2)})
    with pytest.raises(ValueError, match="holds a 'Pendulum', not a model of"):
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
        ValueError, match=r"is a damaged unit file: weights must have shape \(1, 3\), got \(1, 7\)"
    ):
        HONU.load(path)
    save_archive(path, unit._meta(), {"weights": np.array([[0.1, np.nan, 0.2]])})
    with pytest.raises(ValueError, match=r"weights must be finite: 1 of its 3 entries are not"):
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


@pytest.fixture(scope="module")
def saved_blob(tmp_path_factory):
    u = steps(np.random.default_rng(0), 200)
    unit = CNU(ny=2, nu=2, normalize=True)
    unit.fit(u, simulate_eq49(u), learner=RLS())
    return unit.save(tmp_path_factory.mktemp("blob") / "unit.honu").read_bytes()


def _load_bytes(tmp_path, blob):
    import warnings

    path = tmp_path / "flipped.honu"
    path.write_bytes(blob)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a leaked file handle is a ResourceWarning
        try:
            HONU.load(path)
        except ValueError as exc:
            assert str(path) in str(exc)


def test_every_damaged_file_raises_the_one_value_error(tmp_path, saved_blob):
    rng = np.random.default_rng(1)
    for _ in range(150):  # single-byte flips anywhere
        blob = bytearray(saved_blob)
        blob[int(rng.integers(len(blob)))] ^= int(rng.integers(1, 256))
        _load_bytes(tmp_path, bytes(blob))
    for cut in (10, len(saved_blob) // 3, len(saved_blob) - 5):  # truncations
        _load_bytes(tmp_path, saved_blob[:cut])


def test_fuzzed_bytes_never_escape_as_another_error(tmp_path_factory, saved_blob):
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies
    directory = tmp_path_factory.mktemp("fuzz")

    @hypothesis.settings(max_examples=60, deadline=None)
    @hypothesis.given(st.integers(0, len(saved_blob) - 1), st.binary(min_size=1, max_size=8))
    def check(at, chunk):
        _load_bytes(directory, saved_blob[:at] + chunk + saved_blob[at + len(chunk) :])

    check()


def test_a_plain_npy_and_a_damaged_version_are_value_errors(tmp_path):
    npy = tmp_path / "plain.npy"
    np.save(npy, np.zeros(3))
    with pytest.raises(ValueError, match="single numpy array, not an npz archive"):
        HONU.load(npy)
    odd = save_archive(tmp_path / "v.honu", {"class": "LNU"}, {"weights": np.zeros(2)})
    import json

    with np.load(odd) as f:
        meta = json.loads(f["__meta__"].tobytes())
    meta["format_version"] = "2"
    blob = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(tmp_path / "v2.npz", __meta__=blob, weights=np.zeros(2))
    with pytest.raises(ValueError, match="damaged format_version '2'"):
        HONU.load(tmp_path / "v2.npz")


def test_a_crashed_save_leaves_a_recognizable_temporary_that_the_next_save_removes(tmp_path, data):
    u, y = data
    unit = LNU(ny=1, nu=1)
    unit.fit(u, y)
    stale = tmp_path / ".unit.honu.999999999.abcd.honu-tmp"  # no such process
    stale.write_bytes(b"half a file")
    unit.save(tmp_path / "unit.honu")
    assert not stale.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["unit.honu"]


COV = "learner_unscaled_covariance"
CRAFTED = {  # what a crafted file changes: (metadata, arrays; None removes an array)
    "scaling of the wrong shape": ({}, {"scaling_u_mean": np.zeros(3)}),
    "zero std": ({}, {"scaling_y_std": np.zeros(1)}),
    "NaN in the learner state": ({}, {COV: "nan"}),
    "a wrong-shaped R": ({}, {COV: np.zeros((1, 3, 3))}),
    "a missing R": ({}, {COV: None}),
    "a non-positive scale": ({}, {"learner_scale": np.zeros(1)}),
    "ny = 10**6": ({"ny": 10**6}, {}),
    "a negative count": ({"nu": -1}, {}),
}


@pytest.mark.parametrize("case", list(CRAFTED))
def test_crafted_archives_are_refused_at_load(tmp_path, data, case):
    u, y = data
    unit = CNU(ny=2, nu=2, normalize=True)
    unit.fit(u, y, learner=RLS(lam=0.99))
    from agents.core.archive import load_archive

    meta, arrays = load_archive(unit.save(tmp_path / "good.honu"))
    meta = {k: v for k, v in meta.items() if k not in ("format", "format_version")}
    meta_change, array_change = CRAFTED[case]
    crafted = {**arrays, **array_change}
    if isinstance(crafted.get(COV), str):
        crafted[COV] = np.full_like(arrays[COV], np.nan)
    crafted = {k: v for k, v in crafted.items() if v is not None}
    path = save_archive(tmp_path / "crafted.honu", {**meta, **meta_change}, crafted)
    with pytest.raises(ValueError, match="is a damaged unit file"):
        HONU.load(path)


def test_saved_files_get_the_usual_permissions(tmp_path, data):
    import os

    u, y = data
    unit = LNU(ny=1, nu=1)
    unit.fit(u, y)
    mask = os.umask(0)
    os.umask(mask)
    path = unit.save(tmp_path / "unit.honu")
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def _npy_header(shape, dtype="<f8") -> bytes:
    """An npy member whose header declares ``shape``, followed by 8 bytes of data only."""
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": dtype, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue() + b"\0" * 8


def test_an_archive_bomb_is_refused_before_anything_is_allocated(tmp_path, data, monkeypatch):
    from agents.data.saved import load_model

    u, y = data
    good = LNU(ny=1, nu=1)
    good.fit(u, y)
    path = good.save(tmp_path / "good.honu")
    # a member header declaring 10**12 weights (8 TB) in a few hundred bytes
    lying = tmp_path / "lying.honu"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(lying, "w") as dst:
        for info in src.infolist():
            body = _npy_header((10**12,)) if info.filename == "weights.npy" else src.read(info)
            dst.writestr(info.filename, body)
    with pytest.raises(ValueError, match=r"declares shape \(1000000000000,\)"):
        load_model(lying)
    # a member that inflates past the limit (here lowered, so the test stays small)
    big = tmp_path / "big.honu"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(big, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
        zeros = np.zeros(2_000_000)
        import io

        buf = io.BytesIO()
        np.save(buf, zeros)
        dst.writestr("padding.npy", buf.getvalue())  # 16 MB of zeros, ~16 kB compressed
    monkeypatch.setenv("HONU_MAX_ARCHIVE_BYTES", str(4_000_000))
    with pytest.raises(ValueError, match="would inflate to .* over the limit of 4000000"):
        load_model(big)
    assert type(load_model(path)) is LNU  # a sound file stays under the limit
