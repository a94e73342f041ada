"""Loaders for measured benchmarks (nonlinearbenchmark.org) and the ``data`` suite.

The data are third-party and not shipped: ``honu-bench data --download`` fetches them
through the benchmarks' official loader (:mod:`benchmarks.download`) into
:data:`DEFAULT_DIR`; a directory the user names (``--data-dir`` or ``HONU_DATA``) overrides
it, for offline machines and CI. The splits are the official ones (the loader package's);
the initialization windows are the benchmark papers' (Cascaded Tanks 5 samples, CED 4),
shorter than the loader package allows (50 and 10): a stricter test. The score is the
free-run RMSE on the test record after the initialization samples, in the output's unit.

Cite: Janot, Gautier, Brunot (2019) EMPS; Schoukens, Mattsson, Wigren, Noel (2016)
Cascaded Tanks; Wigren, Schoukens (2013) Silverbox; Wigren, Schoukens (2017) Coupled
Electric Drives.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import HONU, LevenbergMarquardt, MechanismHONU, SinusoidalHONU, TankCascadeHONU
from benchmarks.figures import draw, ylim_of

DATASETS = ("emps", "cascaded_tanks", "silverbox", "coupled_drives")


@dataclass
class Benchmark:
    """A measured benchmark: training and test records, and how to score.

    Attributes
    ----------
    name : str
    train : list of (u, y)
        Training records, each (N,) arrays.
    test : list of (u, y)
        Test records, scored separately.
    n_init : int
        Test samples that may initialize the model's state (excluded from the score).
    unit : str
        Unit of the score (``V``, ``m``, ``mV``...); ``scale`` converts y to it.
    scale : float
    ts : float
        Sampling period (s).
    capacity : float or None
        Where the output saturates (a tank overflowing), in y's units; None: nowhere.
    """

    name: str
    train: list[tuple[np.ndarray, np.ndarray]]
    test: list[tuple[np.ndarray, np.ndarray]]
    n_init: int
    unit: str
    scale: float
    ts: float
    capacity: float | None = None


# where ``honu-bench data --download`` puts the data (the user's cache, XDG's rule)
DEFAULT_DIR = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "honu-gym" / "data"

HOW_TO_GET = (
    "download them with `honu-bench data --download` (needs internet and the data extra: "
    "pip install 'honu-gym[data]'), or pass --data-dir DIR (or set HONU_DATA) to a copy"
)

# the files each benchmark is read from: the first present of each alternative (the
# official loader's .mat files, or the .csv copies the benchmarks also publish)
FILES = {
    "emps": [("EMPS/DATA_EMPS.mat",), ("EMPS/DATA_EMPS_PULSES.mat",)],
    "cascaded_tanks": [("CascadedTanks/dataBenchmark.mat",)],
    "silverbox": [("Silverbox/SNLS80mV.csv", "Silverbox/SNLS80mV.mat")],
    "coupled_drives": [
        ("CoupledElectricDrives/DATAUNIF.csv", "CoupledElectricDrives/DATAUNIF.MAT")
    ],
}


def data_dir(path: str | os.PathLike | None = None) -> Path:
    """The data directory: ``path``, else ``$HONU_DATA``, else :data:`DEFAULT_DIR`."""
    candidate = Path(path or os.environ.get("HONU_DATA") or DEFAULT_DIR)
    if not candidate.is_dir():
        raise FileNotFoundError(f"no measured data at {str(candidate)!r}: {HOW_TO_GET}")
    return candidate


def files_of(name: str, root: Path) -> list[Path] | None:
    """The files benchmark ``name`` is read from under ``root``; None if one is missing."""
    found = []
    for alternatives in FILES[name]:
        present = [root / f for f in alternatives if (root / f).is_file()]
        if not present:
            return None
        found.append(present[0])
    return found


def present(root: Path) -> list[str]:
    """The benchmarks of :data:`DATASETS` whose files are all under ``root``, and intact."""
    return [
        name for name in DATASETS if files_of(name, root) is not None and not damaged(name, root)
    ]


def damaged(name: str, root: Path) -> str | None:
    """Why benchmark ``name``'s files under ``root`` do not read (None: they do)."""
    try:
        load(name, root)
    except Exception as exc:  # noqa: BLE001 - a parser's error of any kind is damage
        return f"{type(exc).__name__}: {exc}"
    return None


def _files(name: str, root: Path) -> list[Path]:
    found = files_of(name, root)
    if found is None:
        wanted = " and ".join(" or ".join(alt) for alt in FILES[name])
        raise FileNotFoundError(f"benchmark {name} missing under {str(root)!r}: {wanted}")
    return found


def _columns(path: Path, names: list[str]) -> list[np.ndarray]:
    """Columns ``names`` of a benchmark's .csv or .mat file, as float vectors.

    A file that does not parse, lacks a column or holds no sample is refused by name
    (a truncated copy: download it again).
    """
    try:
        table = _mat(path) if path.suffix.lower() == ".mat" else _csv(path)
        columns = [np.atleast_1d(np.asarray(table[n], dtype=float)).ravel() for n in names]
    except Exception as exc:  # noqa: BLE001 - the parsers raise many kinds
        raise ValueError(
            f"{str(path)!r} is damaged ({type(exc).__name__}: {exc}): download it again "
            "(`honu-bench data --download` replaces damaged files)"
        ) from exc
    if (
        not columns
        or min(c.size for c in columns) < 10
        or not all(np.isfinite(c).all() for c in columns)
    ):
        raise ValueError(
            f"{str(path)!r} is damaged (a column holds fewer than 10 samples or a non-number): "
            "download it again (`honu-bench data --download` replaces damaged files)"
        )
    return columns


def _mat(path: Path) -> dict[str, np.ndarray]:
    import scipy.io

    return scipy.io.loadmat(path)


def _csv(path: Path) -> np.ndarray:
    # rows end with a comma: genfromtxt makes an empty last column, dropped here
    table = np.genfromtxt(path, delimiter=",", names=True)
    return table


def load(name: str, directory: str | os.PathLike | None = None) -> Benchmark:
    """Load benchmark ``name`` (one of :data:`DATASETS`) with its official split."""
    if name not in DATASETS:
        raise ValueError(f"dataset must be one of {DATASETS}, got {name!r}")
    files = _files(name, data_dir(directory))
    if name == "emps":
        est, val = (_columns(f, ["vir", "qm"]) for f in files)
        return Benchmark("emps", [tuple(est)], [tuple(val)], 20, "m", 1.0, 1e-3)
    if name == "cascaded_tanks":
        u_est, y_est, u_val, y_val = _columns(files[0], ["uEst", "yEst", "uVal", "yVal"])
        return Benchmark(
            "cascaded_tanks",
            [(u_est, y_est)],
            [(u_val, y_val)],
            5,
            "V",
            1.0,
            4.0,
            capacity=10.0,
        )
    if name == "silverbox":
        u, y = _columns(files[0], ["V1", "V2"])
        multi_u, multi_y = u[40650:127400], y[40650:127400]
        cut = int(0.75 * multi_u.size)
        arrow = (u[100:40575], y[100:40575])
        arrow_no_extrapolation = (u[100:32100], y[100:32100])
        return Benchmark(
            "silverbox",
            [(multi_u[:cut], multi_y[:cut])],
            [arrow_no_extrapolation, arrow, (multi_u[cut:], multi_y[cut:])],
            50,
            "mV",
            1e3,
            1 / 610.35,
        )
    if name == "coupled_drives":
        u11, u12, z11, z12 = _columns(files[0], ["u11", "u12", "z11", "z12"])
        recs = [(u11, z11), (u12, z12)]
        return Benchmark(
            "coupled_drives",
            [(u[:400], y[:400]) for u, y in recs],
            [(u[400:], y[400:]) for u, y in recs],
            4,
            "ticks/s",
            1.0,
            0.02,
        )
    raise AssertionError(name)  # every name of DATASETS is read above


TEST_NAMES = {
    "silverbox": ["arrow, no extrapolation", "arrow (full)", "multisine"],
    "coupled_drives": ["DATAUNIF u11", "DATAUNIF u12"],
}


def _honu(order: int, ny: int, nu: int, increments: bool = False):
    """A HONU factory: a normalized HONU, or the increment form (angle outputs)."""
    if increments:
        return lambda bench: SinusoidalHONU(order, ny, nu, angle_outputs=True)
    return lambda bench: HONU(order, ny, nu, normalize=True)


def _lm(mode: str, horizon: int | None = None):
    """Fit options: L-M (30 epochs) in ``mode``, on windows of ``horizon`` or whole records."""
    windows = {} if horizon is None else {"horizon": horizon}
    return lambda: {"mode": mode, "learner": LevenbergMarquardt(max_epochs=30), **windows}


def _tanks(bench: Benchmark, **options: Any) -> TankCascadeHONU:
    """Two draining tanks with overflow at the benchmark's saturation level."""
    if bench.capacity is None:
        raise ValueError(
            f"the tank model needs a benchmark whose output saturates; {bench.name} does not"
        )
    return TankCascadeHONU(bench.ts, capacity=bench.capacity, n_tanks=2, order=1, **options)


# name: (the model from the benchmark, the fit's options); every model speaks the protocol
MODELS: dict[str, tuple[Any, Any]] = {
    "ARX (LNU, static)": (_honu(1, 4, 4), _lm("static")),
    "LNU dynamic": (_honu(1, 4, 4), _lm("dynamic")),
    "QNU static": (_honu(2, 3, 3), _lm("static")),
    "QNU dynamic": (_honu(2, 3, 3), _lm("dynamic")),
    "CNU static": (_honu(3, 3, 3), _lm("static")),
    "CNU(2,2) dynamic, windows of 200": (_honu(3, 2, 2), _lm("dynamic", 200)),
    # y(k+1) = y(k) + W [1, y(k)-y(k-1), u(k), u(k-1), sin y(k), cos y(k)]: an integrating
    # output (EMPS's position) is carried by the pass-through, not re-fitted from its level
    "increment-form LNU(3,3) static": (_honu(1, 3, 3, increments=True), _lm("static")),
    "increment-form LNU(2,2) dynamic": (_honu(1, 2, 2, increments=True), _lm("dynamic")),
}

# grey-box units for benchmarks whose output saturates (``Benchmark.capacity``): a cascade
# of draining tanks with overflow, every rate an LNU over [1, inflow, sqrt(level), level]
TANK_MODELS: dict[str, tuple[Any, Any]] = {
    "tank-cascade LNU (2 tanks, overflow)": (_tanks, dict),
}


def _axis(bench: Benchmark, **options: Any) -> MechanismHONU:
    """A prismatic axis (no angles): ``q'' + c0 + c1 q' + c2 tanh(q' / s) = b u``."""
    return MechanismHONU(
        bench.ts,
        structure="free",
        mass_degree=0,
        gravity_degree=0,
        velocity_degree=1,
        velocity_trig_degree=0,
        coulomb=True,
        stencil=21,
        stencil_order=3,
        **options,
    )


# the mechanism unit for a motor-driven axis with friction (EMPS): the weak form (test
# functions of 201 samples, 0.2 s), then the free-run refinement on windows of 2000
AXIS_MODELS: dict[str, tuple[Any, Any]] = {
    "mechanism (axis, Coulomb), weak form + refine": (
        _axis,
        lambda: {"mode": "dynamic", "estimator": "weak", "width": 201, "horizon": 2000},
    ),
}

# peers on the same splits (the ``peers`` extra): SysIdentPy FROLS, polynomial NARX
PEER_MODELS = {
    "SysIdentPy FROLS poly-2 (2 lags)": {"degree": 2, "lags": 2},
    "SysIdentPy FROLS poly-3 (2 lags)": {"degree": 3, "lags": 2},
}


def score_on(
    name: str,
    model: str,
    directory: str | None = None,
    max_train: int | None = None,
    starts: tuple[float, ...] | None = None,
    figures: str | None = None,
):
    """Fit ``model`` (a key of one of the model tables) on ``name``; score every test.

    The tables: :data:`MODELS`, :data:`TANK_MODELS`, :data:`AXIS_MODELS`, :data:`PEER_MODELS`.

    Returns the free-run test RMSE (and R^2) of every test record; ``starts`` overrides
    a tank model's starting fractions (fewer starts: a faster, less thorough fit).
    ``figures``: a directory for a PNG of every test's measured output, free run and
    error.
    """
    bench = load(name, directory)
    train_u = [u[:max_train] for u, _ in bench.train]
    train_y = [y[:max_train] for _, y in bench.train]
    start = time.perf_counter()
    if model in PEER_MODELS:
        from benchmarks.peers import frols_on_records

        simulate = frols_on_records(train_u, train_y, **PEER_MODELS[model])
    else:
        make, options = {**MODELS, **TANK_MODELS, **AXIS_MODELS}[model]
        unit = make(bench) if starts is None else make(bench, starts=tuple(starts))
        unit.fit(train_u, train_y, **options())
        simulate = unit.simulate
    seconds = time.perf_counter() - start
    scores, panels = [], []
    for (u, y), label in zip(
        bench.test, TEST_NAMES.get(name, ["test"] * len(bench.test)), strict=True
    ):
        with np.errstate(all="ignore"):
            sim = simulate(u, y[: bench.n_init])
        err = (sim - y)[bench.n_init :]
        if figures:
            t, scale = np.arange(y.size) * bench.ts, bench.scale
            panels.append(
                (
                    f"{name} {label}: measured and free run ({bench.unit})",
                    [(t, y * scale, "measured"), (t, sim * scale, model)],
                    {"xlabel": "time (s)", "ylim": ylim_of(y * scale)},
                )
            )
            panels.append(
                (
                    f"free-run error ({bench.unit})",
                    [(t, (sim - y) * scale, "")],
                    {"xlabel": "time (s)"},
                )
            )
        finite = bool(np.all(np.isfinite(err)))
        rmse = float(np.sqrt(np.mean(err**2)) * bench.scale) if finite else None
        r2 = float(1 - np.mean(err**2) / np.var(y[bench.n_init :])) if finite else None
        scores.append({"test": label, "rmse": rmse, "unit": bench.unit, "r2": r2})
    if figures:
        slug = "".join(c if c.isalnum() else "_" for c in f"data_{name}_{model}")
        draw(Path(figures) / f"{slug}.png", f"{model} on {name}", panels)
    return {"scores": scores, "fit_seconds": seconds, "model": model}


def tasks(size: str = "full", figures: str | None = None):
    """The data suite: every model on every benchmark present (absent data: no task).

    Each missing benchmark is named on stderr, with how to get it.
    """
    from benchmarks.runner import Task

    try:
        root = data_dir()
    except FileNotFoundError as exc:  # the other suites still run; say why this one is empty
        print(f"data suite: no tasks, {exc}", file=sys.stderr)
        return []
    wanted = DATASETS if size == "full" else ("cascaded_tanks",)
    here = present(root)
    names = [n for n in wanted if n in here]
    missing = [n for n in wanted if n not in names]
    if missing:
        print(
            f"data suite: {', '.join(missing)} not under {str(root)!r}: {HOW_TO_GET}",
            file=sys.stderr,
        )
    out = []
    models = list(MODELS) if size == "full" else ["ARX (LNU, static)"]
    pairs = [(n, m) for n in names for m in models]
    if size == "full":
        pairs += [("cascaded_tanks", m) for m in TANK_MODELS if "cascaded_tanks" in names]
        pairs += [("emps", m) for m in AXIS_MODELS if "emps" in names]
        pairs += [(n, m) for n in names for m in PEER_MODELS]
    for name, model in pairs:
        kwargs: dict[str, Any] = {
            "name": name,
            "model": model,
            "directory": str(root),
            "figures": figures,
        }
        if name in ("silverbox", "emps") and size != "full":
            kwargs["max_train"] = 5000
        out.append(Task("data", f"{model} on {name}", "benchmarks.datasets:score_on", kwargs))
    return out
