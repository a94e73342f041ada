import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from benchmarks import datasets
from benchmarks.download import download

DATA = Path("../shared/data")
needs_data = pytest.mark.skipif(
    not DATA.is_dir(), reason="measured data not present at ../shared/data"
)


@needs_data
@pytest.mark.parametrize(
    "name, n_train, n_test, n_init, unit",
    [
        ("emps", 1, 1, 20, "m"),
        ("cascaded_tanks", 1, 1, 5, "V"),
        ("silverbox", 1, 3, 50, "mV"),
        ("coupled_drives", 2, 2, 4, "ticks/s"),
    ],
)
def test_loaders_give_the_official_splits(name, n_train, n_test, n_init, unit):
    bench = datasets.load(name, DATA)
    assert len(bench.train) == n_train and len(bench.test) == n_test
    assert bench.n_init == n_init and bench.unit == unit
    for u, y in bench.train + bench.test:
        assert (
            u.shape == y.shape and u.ndim == 1 and np.all(np.isfinite(u)) and np.all(np.isfinite(y))
        )


@needs_data
def test_split_sizes_match_the_readme():
    assert datasets.load("cascaded_tanks", DATA).train[0][0].size == 1024
    silver = datasets.load("silverbox", DATA)
    assert silver.test[1][0].size == 40575 - 100 and silver.test[0][0].size == 32000
    drives = datasets.load("coupled_drives", DATA)
    assert drives.train[0][0].size == 400 and drives.test[0][0].size == 100
    emps = datasets.load("emps", DATA)
    assert emps.train[0][0].size == 24841


def test_missing_directory_and_unknown_dataset_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no measured data at .*--download"):
        datasets.load("emps", tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="benchmark emps missing .*DATA_EMPS.mat"):
        datasets.load("emps", tmp_path)
    with pytest.raises(ValueError, match="dataset must be one of"):
        datasets.load("mnist", tmp_path)


def _official_loader_files(csv_root, root):
    """The .mat files of the official loader package, in its shapes, from the .csv copies."""
    import scipy.io

    for folder in ("EMPS", "CascadedTanks"):
        shutil.copytree(csv_root / folder, root / folder)
    silver = np.genfromtxt(csv_root / "Silverbox" / "SNLS80mV.csv", delimiter=",", names=True)
    (root / "Silverbox").mkdir()
    rows = {k: np.asarray(silver[k])[None, :] for k in ("V1", "V2")}  # (1, N) as shipped
    scipy.io.savemat(root / "Silverbox" / "SNLS80mV.mat", rows)
    drives = np.genfromtxt(
        csv_root / "CoupledElectricDrives" / "DATAUNIF.csv", delimiter=",", names=True
    )
    (root / "CoupledElectricDrives").mkdir()
    cols = {k: np.asarray(drives[k])[:, None] for k in ("u11", "u12", "z11", "z12")}
    scipy.io.savemat(root / "CoupledElectricDrives" / "DATAUNIF.MAT", cols)


@needs_data
def test_the_official_loaders_mat_files_give_the_same_records_as_the_csv(tmp_path):
    _official_loader_files(DATA, tmp_path)
    for name in datasets.DATASETS:
        a, b = datasets.load(name, DATA), datasets.load(name, tmp_path)
        for (ua, ya), (ub, yb) in zip(a.train + a.test, b.train + b.test, strict=True):
            np.testing.assert_array_equal(ua, ub)
            np.testing.assert_array_equal(ya, yb)


@needs_data
def test_download_lays_out_what_the_loader_package_fetches(tmp_path, monkeypatch):
    # the package's functions, offline: each returns the paths of its downloaded files
    fetched = tmp_path / "fetched"
    fetched.mkdir()
    _official_loader_files(DATA, fetched)
    calls = []

    def loader(*paths):
        def locate(data_file_locations, dir_placement):
            assert data_file_locations and Path(dir_placement) == tmp_path / "out" / "downloads"
            calls.append(paths)
            found = [str(fetched / p) for p in paths]
            return found[0] if len(found) == 1 else found

        return locate

    package = types.SimpleNamespace(
        EMPS=loader("EMPS/DATA_EMPS.mat", "EMPS/DATA_EMPS_PULSES.mat"),
        Cascaded_Tanks=loader("CascadedTanks/dataBenchmark.mat"),
        Silverbox=loader("Silverbox/SNLS80mV.mat"),
        CED=loader("CoupledElectricDrives/DATAUNIF.MAT"),
    )
    monkeypatch.setitem(sys.modules, "nonlinear_benchmarks", package)
    lines = []
    root = download(tmp_path / "out", say=lines.append)
    assert datasets.present(root) == list(datasets.DATASETS) and len(calls) == 4
    tanks = datasets.load("cascaded_tanks", root)
    assert tanks.train[0][0].size == 1024
    download(tmp_path / "out", say=lines.append)  # present: nothing fetched again
    assert len(calls) == 4 and sum("already in" in line for line in lines) == 4
    # a truncated copy is damaged, not present: named on load, replaced by the download
    tanks_file = root / "CascadedTanks" / "dataBenchmark.mat"
    tanks_file.write_bytes(tanks_file.read_bytes()[:300])
    assert "cascaded_tanks" not in datasets.present(root)
    with pytest.raises(ValueError, match="dataBenchmark.mat' is damaged .*download it again"):
        datasets.load("cascaded_tanks", root)
    download(tmp_path / "out", say=lines.append)
    assert len(calls) == 5 and any("is damaged" in line for line in lines)
    assert datasets.load("cascaded_tanks", root).train[0][0].size == 1024


def test_download_without_the_loader_package_says_how_to_get_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "nonlinear_benchmarks", None)
    with pytest.raises(ImportError, match=r"honu-gym\[data\]"):
        download(tmp_path)
    with pytest.raises(ValueError, match="benchmarks must be among"):
        download(tmp_path, names=("mnist",))


@needs_data
def test_the_increment_form_carries_the_emps_position_that_an_arx_loses():
    # EMPS integrates force into position: an ARX re-fitting the level from its lags drifts
    # in free run, the increment form passes the level through and fits the increments
    arx = datasets.score_on("emps", "ARX (LNU, static)", str(DATA))["scores"][0]
    inc = datasets.score_on("emps", "increment-form LNU(3,3) static", str(DATA))["scores"][0]
    assert inc["r2"] > 0.98  # measured 0.9899 on the test record
    assert arx["r2"] is None or arx["r2"] < inc["r2"]
    assert inc["rmse"] < 0.01 and inc["unit"] == "m"


@needs_data
def test_the_tank_cascade_fits_the_cascaded_tanks_test_below_the_published_black_boxes():
    # one start of the five (the one the full fit keeps) to stay quick; published black-box
    # models reach 0.33-0.34 V on this test (shared/data/README.md)
    run = datasets.score_on(
        "cascaded_tanks", "tank-cascade LNU (2 tanks, overflow)", str(DATA), starts=(0.7,)
    )
    score = run["scores"][0]
    assert score["unit"] == "V" and score["rmse"] < 0.30  # measured 0.235 V


@needs_data
def test_a_data_run_draws_every_test_free_run(tmp_path):
    pytest.importorskip("matplotlib")
    run = datasets.score_on("coupled_drives", "ARX (LNU, static)", str(DATA), figures=tmp_path)
    assert len(run["scores"]) == 2
    (png,) = tmp_path.glob("data_coupled_drives_*.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@needs_data
def test_the_sysidentpy_peer_runs_on_the_official_split():
    pytest.importorskip("sysidentpy")
    run = datasets.score_on("cascaded_tanks", "SysIdentPy FROLS poly-2 (2 lags)", str(DATA))
    (score,) = run["scores"]
    assert score["unit"] == "V" and 0.0 < score["rmse"] < 5.0  # measured 0.82 V
