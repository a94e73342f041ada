"""Speed of the HONU core against its anchors, measured side by side in one run.

Run: ``python -m benchmarks.unit_speed``. Needs the ``peers`` extra for the anchors
(scikit-learn, padasip, SysIdentPy); a missing one is reported, not faked.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from agents import CNU, NGD, RLS, LevenbergMarquardt, col


def _faster(theirs: float, ours: float) -> str:
    """``ours 2.1x faster`` or ``ours 2.1x slower``: never a factor below 1."""
    ratio = theirs / ours
    return f"ours {ratio:.2g}x faster" if ratio >= 1 else f"ours {1 / ratio:.2g}x slower"


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    """Best wall time of ``repeat`` calls (s)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def pendulum_like_data(n: int, rng: np.random.Generator):
    """Damped-pendulum-like signals for timing (values in the range the units see)."""
    u = np.repeat(rng.uniform(-2, 2, n // 20 + 1), 20)[:n]
    y = np.zeros(n)
    for k in range(1, n - 1):
        y[k + 1] = 1.9 * y[k] - 0.95 * y[k - 1] + 0.01 * u[k] - 0.02 * np.sin(y[k])
    return u, y


def bench_features(rows: list, n_samples: int = 100_000) -> None:
    """col^3 of 100k samples, 11 regressors (286 terms) vs sklearn PolynomialFeatures."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(n_samples, 11))
    x[:, 0] = 1.0
    ours = best_of(lambda: col(x, 3))
    rows.append(("col^3, 100k x 11 -> 286", f"{ours * 1e3:.1f} ms", ""))
    try:
        from sklearn.preprocessing import PolynomialFeatures
    except ImportError:
        rows.append(("  sklearn PolynomialFeatures(3)", "not installed", ""))
        return
    for order in ("C", "F"):
        poly = PolynomialFeatures(degree=3, order=order).fit(x[:10, 1:])
        theirs = best_of(lambda poly=poly: poly.transform(x[:, 1:]))
        rows.append(
            (
                f"  sklearn PolynomialFeatures(3, order={order!r})",
                f"{theirs * 1e3:.1f} ms",
                _faster(theirs, ours),
            )
        )


def bench_online(rows: list, n_samples: int = 2000) -> None:
    """Per-sample update of a CNU (286 weights) with NGD and RLS vs padasip."""
    rng = np.random.default_rng(1)
    x = np.column_stack([np.ones(n_samples), rng.normal(size=(n_samples, 10))])
    phi = np.ascontiguousarray(col(x, 3))  # rows, as the online loop reads them
    target = phi @ rng.normal(size=286) * 1e-2
    ours = {}
    for learner in (NGD(mu=0.5), RLS(lam=0.999)):
        learner.reset((1, 286))

        def run(learner=learner):
            w = np.zeros((1, 286))
            for c, t in zip(phi, target, strict=True):
                e = np.array([t - w[0] @ c])
                w, _ = learner.update(w, c[None, :], e)

        seconds = best_of(run, repeat=5)  # the machine is noisy: best of five
        ours[type(learner).__name__] = seconds / n_samples * 1e6
        rows.append(
            (
                f"{type(learner).__name__} update, CNU 286 weights",
                f"{ours[type(learner).__name__]:.1f} us/sample",
                "",
            )
        )
    try:
        import padasip
    except ImportError:
        rows.append(("  padasip", "not installed", ""))
        return
    for name, filt, key in (
        ("FilterNLMS", lambda: padasip.filters.FilterNLMS(286, mu=0.5), "NGD"),
        ("FilterRLS", lambda: padasip.filters.FilterRLS(286, mu=0.999), "RLS"),
    ):

        def run(filt=filt):
            f = filt()
            for c, t in zip(phi, target, strict=True):
                f.adapt(t, c)

        seconds = best_of(run, repeat=1) / n_samples * 1e6
        rows.append(
            (
                f"  padasip {name}",
                f"{seconds:.1f} us/sample",
                _faster(seconds, ours[key]),
            )
        )


def bench_static_fit(rows: list, n_samples: int = 4000) -> None:
    """Static CNU (ny=6, nu=4) fit on 4000 samples: L-M vs lstsq vs SysIdentPy FROLS."""
    u, y = pendulum_like_data(n_samples, np.random.default_rng(2))
    unit = CNU(ny=6, nu=4)
    lm = best_of(lambda: CNU(ny=6, nu=4).fit(u, y), repeat=3)
    unit.fit(u, y)
    x, t = unit.lags.stacked([(u[:, None], y[:, None])])

    def lstsq():
        phi = col(x, 3)
        return np.linalg.lstsq(phi, t, rcond=None)[0]

    ls = best_of(lstsq, repeat=3)
    rows.append(
        (
            "static CNU fit, 4000 samples: L-M",
            f"{lm * 1e3:.1f} ms",
            f"{lm / ls:.2f}x lstsq (goal <= 1.5x)",
        )
    )
    rows.append(("  numpy lstsq (features included)", f"{ls * 1e3:.1f} ms", ""))
    try:
        from sysidentpy.basis_function import Polynomial
        from sysidentpy.model_structure_selection import FROLS
    except ImportError:
        rows.append(("  SysIdentPy FROLS", "not installed", ""))
        return
    model = FROLS(
        order_selection=False, n_terms=40, ylag=6, xlag=4, basis_function=Polynomial(degree=3)
    )
    start = time.perf_counter()
    model.fit(X=u[:, None], y=y[:, None])
    frols = time.perf_counter() - start
    rows.append(
        (
            "  SysIdentPy FROLS, degree 3, 40 terms",
            f"{frols * 1e3:.0f} ms",
            _faster(frols, lm),
        )
    )


def bench_free_run(rows: list, n_samples: int = 4000) -> None:
    """Free-run simulation of a dynamic CNU (ny=6, nu=4), microseconds per step."""
    u, y = pendulum_like_data(n_samples, np.random.default_rng(3))
    unit = CNU(ny=6, nu=4)
    unit.fit(u, y)
    seconds = best_of(lambda: unit.simulate(u, y[:6]), repeat=3)
    rows.append(
        ("free run, dynamic CNU 286 weights", f"{seconds / n_samples * 1e6:.1f} us/step", "")
    )
    seconds = best_of(lambda: fit_batch_dynamic_epoch(unit, u, y), repeat=1)
    rows.append(
        (
            "  one L-M epoch with recurrent Jacobian",
            f"{seconds * 1e3:.0f} ms",
            f"{n_samples} samples",
        )
    )


def fit_batch_dynamic_epoch(unit, u, y) -> None:
    """One dynamic L-M epoch (free run with Jacobian, normal equations, solve)."""
    unit.fit(u, y, learner=LevenbergMarquardt(max_epochs=1), mode="dynamic", init="current")


def main() -> list:
    """Run every bench, print a table, return its rows."""
    rows: list = []
    for bench in (bench_features, bench_online, bench_static_fit, bench_free_run):
        bench(rows)
    width = max(len(r[0]) for r in rows) + 2
    for name, value, note in rows:
        print(f"{name:{width}s} {value:>18s}   {note}")
    return rows


if __name__ == "__main__":
    main()
