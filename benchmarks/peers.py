"""Other identification libraries on the same data and splits (the ``peers`` extra).

Each function fits one peer on a plant's training record and scores its free run on the
test record, as :func:`benchmarks.scoring.score_unit` does for the HONUs. A missing
package raises ``ImportError`` (the run is recorded as an error naming it).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from benchmarks.metrics import free_run_score, nrmse
from benchmarks.scoring import PLANTS, plant_data


def _scores(sim: np.ndarray, y_test: np.ndarray, start: int, seconds: float, n: int):
    free = free_run_score(sim, y_test, start)
    return {
        "free_run_nrmse": free.nrmse,
        "diverged_at": free.diverged_at,
        "fit_seconds": seconds,
        "us_per_sample": seconds / n * 1e6,
    }


def sysidentpy_frols(
    plant: str,
    seed: int = 0,
    basis: str = "polynomial",
    degree: int = 2,
    n_terms: int = 20,
    n_train: int = 3000,
    n_test: int = 1500,
) -> dict[str, Any]:
    """SysIdentPy FROLS with a polynomial or Fourier basis (ny, nu of the plant spec)."""
    from sysidentpy.basis_function import Fourier, Polynomial
    from sysidentpy.model_structure_selection import FROLS

    spec = PLANTS[plant]
    (u, y), (u_test, y_test) = plant_data(plant, seed, n_train, n_test)
    y2, yt2 = np.atleast_2d(y.T).T, np.atleast_2d(y_test.T).T
    if y2.shape[1] != 1:
        raise ValueError("SysIdentPy FROLS is run on single-output plants here")
    bf = Polynomial(degree=degree) if basis == "polynomial" else Fourier(degree=degree)
    model = FROLS(
        order_selection=False, n_terms=n_terms, ylag=spec["ny"], xlag=spec["nu"], basis_function=bf
    )
    start = time.perf_counter()
    # SysIdentPy's y(k) from y(k-1).., x(k-1).. is our y[k+1] from y[k].., u[k]..
    model.fit(X=u[:, None], y=y2)
    seconds = time.perf_counter() - start
    with np.errstate(all="ignore"):
        sim = model.predict(X=u_test[:, None], y=yt2[: model.max_lag], steps_ahead=None)
    sim = np.asarray(sim, dtype=float).reshape(-1)[: len(y_test)]
    return _scores(sim, y_test, model.max_lag, seconds, n_train)


def pysindy_discrete(
    plant: str,
    seed: int = 0,
    n_train: int = 3000,
    n_test: int = 1500,
    threshold: float = 1e-3,
    fourier: bool = True,
) -> dict[str, Any]:
    """PySINDy discrete-time model, degree-2 polynomial (+ Fourier) library, STLSQ.

    The state is the lag vector ``[y_k, ..., y_{k-ny+1}]`` of every output (lag-major);
    the free run feeds back the predicted newest outputs.
    """
    import pysindy as ps

    (u, y), (u_test, y_test) = plant_data(plant, seed, n_train, n_test)
    spec = PLANTS[plant]
    y2, yt2 = np.atleast_2d(y.T).T, np.atleast_2d(y_test.T).T
    n_out = y2.shape[1]
    ny, nu = spec["ny"], spec["nu"]
    m = max(ny, nu)

    def lag_matrix(a, lags):  # row k: a_k, a_{k-1}, ... (every channel), from k = m - 1
        return np.column_stack([np.roll(a, j, axis=0) for j in range(lags)])[m - 1 :]

    library = ps.PolynomialLibrary(degree=2)
    if fourier:
        library = library + ps.FourierLibrary(n_frequencies=1)
    model = ps.DiscreteSINDy(feature_library=library, optimizer=ps.STLSQ(threshold=threshold))
    start = time.perf_counter()
    model.fit(lag_matrix(y2, ny), u=lag_matrix(u[:, None], nu), t=1)
    seconds = time.perf_counter() - start
    state = np.concatenate([yt2[m - 1 - j] for j in range(ny)])
    sim = list(yt2[:m])
    with np.errstate(all="ignore"):
        for k in range(m - 1, len(y_test) - 1):
            ctrl = np.array([u_test[k - j] for j in range(nu)])
            nxt = model.predict(state[None], u=ctrl[None])[0][:n_out]
            state = np.r_[nxt, state[:-n_out]]
            sim.append(nxt)
            if not np.all(np.isfinite(nxt)) or np.max(np.abs(nxt)) > 1e6:
                sim.extend([np.full(n_out, np.nan)] * (len(y_test) - len(sim)))
                break
    sim = np.array(sim)
    return _scores(sim[:, 0] if np.ndim(y_test) == 1 else sim, y_test, m, seconds, n_train)


def padasip_nlms(
    plant: str,
    seed: int = 0,
    order: int = 3,
    n_train: int = 3000,
    n_test: int = 1500,
    mu: float = 0.5,
) -> dict[str, Any]:
    """Padasip's NLMS adapting a HONU's features online (static), then a free run."""
    import padasip

    from agents import HONU

    (u, y), (u_test, y_test) = plant_data(plant, seed, n_train, n_test)
    spec = PLANTS[plant]
    unit = HONU(order, spec["ny"], spec["nu"], n_inputs=1, n_outputs=1)
    x, targets = unit.lags.matrix(u[:, None], np.atleast_2d(y.T).T)
    phi = np.ascontiguousarray(unit.features(x))
    filt = padasip.filters.FilterNLMS(phi.shape[1], mu=mu)
    start = time.perf_counter()
    for c, t in zip(phi, targets[:, 0], strict=True):
        filt.adapt(t, c)
    seconds = time.perf_counter() - start
    unit.weights = filt.w
    sim = unit.simulate(u_test, y_test[: unit.max_lag])
    out = _scores(sim, y_test, unit.max_lag, seconds, n_train)
    out["one_step_nrmse"] = [
        float(v) for v in nrmse(unit.predict(u_test, y_test), y_test, unit.max_lag)
    ]
    return out


def frols_on_records(
    train_u: list[np.ndarray],
    train_y: list[np.ndarray],
    degree: int = 2,
    lags: int = 2,
    n_info_values: int = 15,
):
    """SysIdentPy FROLS on measured records; returns its free-run function.

    Polynomial basis of ``degree`` over ``lags`` lags of y and u, terms chosen by AIC
    (at most ``n_info_values``), weights by least squares. SysIdentPy takes one record,
    so several training records are concatenated (``lags`` rows per seam mix records).
    The returned ``simulate(u, y_head)`` runs free from the first ``lags`` samples.
    """
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    model = FROLS(
        order_selection=True,
        info_criteria="aic",
        n_info_values=n_info_values,
        ylag=lags,
        xlag=lags,
        estimator=LeastSquares(),
        basis_function=Polynomial(degree=degree),
    )
    model.fit(X=np.concatenate(train_u)[:, None], y=np.concatenate(train_y)[:, None])

    def simulate(u: np.ndarray, y_head: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            sim = model.predict(
                X=u[:, None], y=np.asarray(y_head)[: model.max_lag, None], steps_ahead=None
            )
        return np.asarray(sim, dtype=float).reshape(-1)[: u.size]

    return simulate
