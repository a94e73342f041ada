"""The ``speed`` suite: the micro-benchmarks against their anchors, and how cost grows.

Each function returns a metrics dict; the scaling ones also return the fitted log-log
exponent ``b`` of ``cost = a n^b``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents import HONU, NGD, QNU, RLS, col, n_features
from benchmarks.unit_speed import best_of


def loglog_exponent(x: list[float], cost: list[float]) -> float:
    """Slope of ``log cost`` against ``log x`` (least squares)."""
    return float(np.polyfit(np.log(x), np.log(cost), 1)[0])


def anchors(seed: int = 0) -> dict[str, Any]:
    """The figures of benchmarks.unit_speed and benchmarks.plant_speed, side by side."""
    from benchmarks import plant_speed, unit_speed

    rows: list = []
    for bench in (
        unit_speed.bench_features,
        unit_speed.bench_online,
        unit_speed.bench_static_fit,
        unit_speed.bench_free_run,
    ):
        bench(rows)
    plants = plant_speed.main(["--num-envs", "1024", "--steps", "1000"])
    return {"units": [list(r) for r in rows], "plant_steps_per_second": plants}


def fit_time_vs_samples(
    sizes: tuple[int, ...] = (1_000, 10_000, 100_000, 1_000_000), seed: int = 0
):
    """Static QNU (ny = nu = 2, 15 weights) L-M fit time against the number of samples."""
    rng = np.random.default_rng(seed)
    seconds = []
    for n in sizes:
        u = rng.uniform(-1, 1, n)
        y = np.zeros(n)
        y[1:] = 0.5 * u[:-1] + 0.1 * u[:-1] ** 2
        seconds.append(best_of(lambda u=u, y=y: QNU(2, 2).fit(u, y), repeat=1 if n > 1e5 else 3))
    return {
        "n_samples": list(sizes),
        "seconds": seconds,
        "exponent": loglog_exponent(sizes, seconds),
    }


def fit_time_vs_order(orders: tuple[int, ...] = (1, 2, 3, 4, 5), n: int = 4000, seed: int = 0):
    """Static HONU (ny = nu = 2) L-M fit time against the order r on 4000 samples."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1, 1, n)
    y = np.zeros(n)
    y[1:] = 0.5 * u[:-1] + 0.1 * u[:-1] ** 2
    seconds = [best_of(lambda r=r: HONU(r, 2, 2).fit(u, y)) for r in orders]
    weights = [n_features(5, r) for r in orders]
    return {
        "orders": list(orders),
        "n_weights": weights,
        "seconds": seconds,
        "exponent_in_weights": loglog_exponent(weights, seconds),
    }


def update_cost_vs_weights(lengths: tuple[int, ...] = (10, 35, 120, 286, 680), seed: int = 0):
    """Per-sample NGD and RLS update cost (microseconds) against the number of weights."""
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"n_weights": list(lengths)}
    for name, make in (("NGD", NGD), ("RLS", lambda: RLS(lam=0.999))):
        costs = []
        for n_w in lengths:
            learner = make()
            learner.reset((1, n_w))
            c = rng.normal(size=(200, 1, n_w))
            w = np.zeros((1, n_w))

            def run(learner=learner, c=c, w=w):
                for ck in c:
                    learner.update(w, ck, np.array([0.01]))

            costs.append(best_of(run) / 200 * 1e6)
        out[f"{name}_us"] = costs
        out[f"{name}_exponent"] = loglog_exponent(lengths, costs)
    return out


def free_run_vs_horizon(horizons: tuple[int, ...] = (1_000, 4_000, 16_000, 64_000), seed: int = 0):
    """Free-run cost of a dynamic CNU (ny = 6, nu = 4) against the horizon."""
    rng = np.random.default_rng(seed)
    unit = HONU(3, 6, 4, n_inputs=1, n_outputs=1)
    w = np.zeros(unit.weights.shape)
    w[0, 1] = 0.9
    w[0, 7] = 0.1
    unit.weights = 0.001 * rng.normal(size=w.shape) + w
    seconds = []
    for n in horizons:
        u = rng.uniform(-1, 1, n)
        seconds.append(best_of(lambda u=u: unit.simulate(u, np.zeros(6)), repeat=1))
    return {
        "horizons": list(horizons),
        "seconds": seconds,
        "us_per_step": [s / n * 1e6 for s, n in zip(seconds, horizons, strict=True)],
        "exponent": loglog_exponent(horizons, seconds),
    }


def features_vs_samples(sizes: tuple[int, ...] = (1_000, 10_000, 100_000), seed: int = 0):
    """``col^3`` cost for 11 regressors against the number of samples."""
    rng = np.random.default_rng(seed)
    seconds = []
    for n in sizes:
        x = rng.normal(size=(n, 11))
        x[:, 0] = 1
        seconds.append(best_of(lambda x=x: col(x, 3)))
    return {
        "n_samples": list(sizes),
        "seconds": seconds,
        "exponent": loglog_exponent(sizes, seconds),
    }
