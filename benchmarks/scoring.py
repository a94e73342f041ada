"""Score one unit type, learner and mode on one plant: the ``units`` suite's run.

The plants are excited by the thesis's random steps (training amplitude below the
test's, so the test probes larger inputs), every signal seeded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import gymnasium
import numpy as np

from agents import (
    CNU,
    CVHONU,
    ECVHONU,
    LNU,
    NGD,
    QNU,
    RLS,
    Adam,
    ForwardSelection,
    MechanismHONU,
    SequentialThreshold,
    SinusoidalHONU,
    as_complex,
)
from agents import LevenbergMarquardt as LM
from agents.core.checks import check_choice, check_count
from benchmarks.metrics import free_run_score, nrmse
from benchmarks.plants import record, smooth, steps

# env id, kwargs, train range, test range, hold range, ny, nu, complex output
PLANTS: dict[str, dict[str, Any]] = {
    "pendulum": dict(
        env="honu_gym/TorsionalPendulum-v0",
        kwargs={},
        train=(-2.0, 2.0),
        test=(-2.5, 2.5),
        hold=(20, 60),
        ny=6,
        nu=4,
        f_max=0.5,
    ),
    "p_pendulum": dict(
        env="honu_gym/PControlledPendulum-v0",
        kwargs={},
        train=(-1.0, 1.0),
        test=(-1.2, 1.2),
        hold=(20, 60),
        ny=6,
        nu=4,
        f_max=0.5,
    ),
    "second_order": dict(
        env="honu_gym/SecondOrder-v0",
        kwargs={},
        train=(-1.0, 1.0),
        test=(-1.0, 1.0),
        hold=(10, 40),
        ny=6,
        nu=6,
        f_max=1.0,
    ),
    "first_order": dict(
        env="honu_gym/FirstOrder-v0",
        kwargs={},
        train=(-1.0, 1.0),
        test=(-1.5, 1.5),
        hold=(10, 40),
        ny=2,
        nu=2,
        f_max=1.0,
    ),
    "manipulator": dict(
        env="honu_gym/PlanarManipulator-v0",
        kwargs={"drive": "joint1"},
        train=(-3.0, 3.0),
        test=(-4.0, 4.0),
        hold=(20, 60),
        ny=3,
        nu=3,
        f_max=1.0,
    ),
    "impedance": dict(
        env="honu_gym/Impedance-v0",
        kwargs={},
        train=(0.0, 100.0),
        test=(0.0, 100.0),
        hold=(200, 600),
        ny=2,
        nu=2,
        complex=True,
        f_max=0.01,
    ),
}


@dataclass(frozen=True)
class Plant:
    """What a unit factory may read of the plant: lags and the sampling period."""

    ny: int
    nu: int
    dt: float


# every factory builds a model of the protocol from the plant (and a recipe's options)
UNITS: dict[str, Callable[..., Any]] = {
    "LNU": lambda p: LNU(p.ny, p.nu, normalize=True),
    "QNU": lambda p: QNU(p.ny, p.nu, normalize=True),
    "CNU": lambda p: CNU(p.ny, p.nu, normalize=True),
    "CV-LNU": lambda p: CVHONU(1, p.ny, p.nu, normalize=True),
    "ECV-LNU": lambda p: ECVHONU(1, p.ny, p.nu, normalize=True),
    # sinusoids of the raw output lags (angles in radians): no normalization
    "SIN-LNU": lambda p: SinusoidalHONU(1, p.ny, p.nu),
    "SIN-LNU(2,2)": lambda p: SinusoidalHONU(1, 2, 2),
    "SIN-LNU(3,3)": lambda p: SinusoidalHONU(1, 3, 3),
    "SIN-LNU(6,4)": lambda p: SinusoidalHONU(1, 6, 4),
    # periodic in the angles: increments, sin and cos of the latest output, inputs
    "ANG-CNU(3,3)": lambda p: SinusoidalHONU(3, 3, 3, angle_outputs=True),
    "ANG-CNU(3,3) torque-linear": lambda p: SinusoidalHONU(
        3, 3, 3, angle_outputs=True, input_degree=1, increment_degree=2
    ),
    # inverse dynamics of a torque-driven mechanism, from the plant's sampling period
    "MECH": lambda p, **kw: MechanismHONU(p.dt, structure="free", **kw),
    # one joint of constant inertia: h = [1, sin, cos] and [q', q'^2] terms, 6 weights
    "MECH minimal": lambda p, **kw: MechanismHONU(
        p.dt, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0, **kw
    ),
}


@dataclass(frozen=True)
class Recipe:
    """How a learner name fits: the learner, the model options and fit options it needs."""

    learner: Callable[[], Any] = lambda: None
    model_options: dict[str, Any] = field(default_factory=dict)
    fit_options: dict[str, Any] = field(default_factory=dict)


# "LS+OE": least squares on smoothed differences, then the output-error refinement (the
# mechanism's dynamic fit); "LS+OE, 1 RK4 step": the same with one RK4 step per sample
# instead of the plants' four (4x fewer steps; the integration error stays below the goal)
SMOOTHED = {"stencil": 21, "stencil_order": 6}
REFINE_HORIZON = 1000
REFINED = {"LS+OE": SMOOTHED, "LS+OE, 1 RK4 step": {**SMOOTHED, "substeps": 1}}
CLOSED_FORM = ("LS", *REFINED)  # the mechanism units' learners

LEARNERS: dict[str, Recipe] = {
    # the mechanism units' closed form ("LS"), alone or refined on the free run
    "LS": Recipe(),
    **{
        name: Recipe(model_options=options, fit_options={"horizon": REFINE_HORIZON})
        for name, options in REFINED.items()
    },
    "LM": Recipe(lambda: LM(max_epochs=30)),
    # sparse static fits: thresholded least squares, forward selection by BIC
    "STLSQ": Recipe(lambda: SequentialThreshold(threshold=1e-3)),
    "FS": Recipe(lambda: ForwardSelection()),
    "NGD": Recipe(lambda: NGD()),
    "RLS": Recipe(lambda: RLS()),
    "Adam": Recipe(lambda: Adam()),
}


def plant_dt(plant: str) -> float:
    """The sampling period of ``plant`` (s)."""
    spec = PLANTS[plant]
    env = gymnasium.make(spec["env"], **spec["kwargs"])
    dt = float(env.unwrapped.plant.dt)
    env.close()
    return dt


def plant_data(plant: str, seed: int, n_train: int, n_test: int, excitation: str = "steps"):
    """Training and test records of ``plant``: ((u, y), (u_test, y_test)); seeded.

    ``excitation``: ``"steps"``, the thesis's random held steps; ``"multisine"``, a
    random-phase multisine up to ``f_max`` Hz (smooth: no held input anywhere), of RMS a
    third of the amplitude range, clipped to it.
    """
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {sorted(PLANTS)}, got {plant!r}")
    check_choice("excitation", excitation, ("steps", "multisine"))
    spec = PLANTS[plant]
    if excitation == "steps":
        u = steps(seed, n_train, *spec["train"], spec["hold"])
        u_test = steps(seed + 1000, n_test, *spec["test"], spec["hold"])
    else:
        u, u_test = (
            smooth(seed + offset, n, plant_dt(plant), spec["f_max"], *spec[part])
            for offset, n, part in ((0, n_train, "train"), (1000, n_test, "test"))
        )
    y = record(spec["env"], u, **spec["kwargs"])
    y_test = record(spec["env"], u_test, **spec["kwargs"])
    if spec.get("complex"):
        y, y_test = as_complex(y), as_complex(y_test)
    return (u, y), (u_test, y_test)


def score_unit(
    unit: str,
    learner: str,
    mode: str,
    plant: str,
    seed: int = 0,
    n_train: int = 3000,
    n_test: int = 1500,
    horizons: tuple[int, ...] = (20, 100),
    noise: float = 0.0,
    horizon: int | None = None,
    noise_seed: int = 0,
    head: int | None = None,
    excitation: str = "steps",
    fit_options: dict[str, Any] | None = None,
    model_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Fit ``unit`` with ``learner`` in ``mode`` on ``plant``; score it on the test record.

    ``noise`` adds Gaussian noise of ``noise * std(y)`` to the measured outputs, training
    and test alike (realization ``noise_seed``); the model sees the noisy test record and
    is scored against the clean one. The free run starts from the first ``head`` test
    samples (default ``max(max_lag, ny)`` of the plant's lags), which the model may use
    to estimate its initial state, and is scored after them. ``horizon`` trains a
    dynamic fit on windows of that many samples (multiple shooting). ``excitation``
    ``"steps"`` (the thesis's held steps) or ``"multisine"`` (band-limited, smooth; see
    :func:`plant_data`). Returns one-step, free-run (or the divergence sample) and
    H-step NRMSE, fit seconds and microseconds per training sample.
    """
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {sorted(UNITS)}, got {unit!r}")
    if learner not in LEARNERS:
        raise ValueError(f"learner must be one of {sorted(LEARNERS)}, got {learner!r}")
    spec, recipe = PLANTS[plant], LEARNERS[learner]
    (u, y), (u_test, y_test) = plant_data(plant, seed, n_train, n_test, excitation)
    seen = y_test
    if noise:
        rng = np.random.default_rng(seed + 7 + 1000 * noise_seed)
        y = y + noise * np.std(y, axis=0) * rng.normal(size=np.shape(y))
        seen = y_test + noise * np.std(y_test, axis=0) * rng.normal(size=np.shape(y_test))
    model_kw = {**recipe.model_options, **(model_options or {})}
    try:
        model = UNITS[unit](Plant(spec["ny"], spec["nu"], plant_dt(plant)), **model_kw)
    except TypeError as exc:
        raise ValueError(f"the learner {learner!r} does not go with the unit {unit!r}") from exc
    options = {**recipe.fit_options, **({} if horizon is None else {"horizon": horizon})}
    options.update(fit_options or {})
    start = time.perf_counter()
    result = model.fit(u, y, learner=recipe.learner(), mode=mode, **options)
    n_weights = model.n_parameters
    fit_seconds = time.perf_counter() - start
    m = model.max_lag
    head = max(m, spec["ny"]) if head is None else check_count("head", head)
    real = not spec.get("complex")

    def part(a):
        return np.real(a) if real else a

    with np.errstate(all="ignore"):  # a diverging free run is scored, not warned about
        free = free_run_score(part(model.simulate(u_test, seen[:head])), y_test, head)
    out = {
        "one_step_nrmse": [float(v) for v in nrmse(part(model.predict(u_test, seen)), y_test, m)],
        "free_run_nrmse": free.nrmse,
        "diverged_at": free.diverged_at,
        "fit_seconds": fit_seconds,
        "us_per_sample": fit_seconds / n_train * 1e6,
        "fit_status": result.status,
        "n_weights": n_weights,
    }
    for h in horizons:
        with np.errstate(all="ignore"):
            pred = part(model.predict(u_test, seen, steps_ahead=h))
        ok = np.all(np.isfinite(pred))
        out[f"h{h}_nrmse"] = [float(v) for v in nrmse(pred, y_test, m)] if ok else None
    return out
