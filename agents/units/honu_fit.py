"""How a HONU is fitted: validation, scaling, the start, then the batch or online learner.

:meth:`agents.HONU.fit` calls :func:`fit_unit`; a subclass changes the start through the
unit's hooks ``starts_from_static`` and ``static_solution`` (the ECV-HONU does).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from agents.core.checks import check_choice, check_count
from agents.core.results import FitResult
from agents.learners.batch import LevenbergMarquardt, StaticProblem
from agents.learners.front import BATCH_LEARNERS, fit_batch
from agents.learners.online import OnlineLearner
from agents.learners.varpro import VariableProjection
from agents.maths.regressors import as_recordings
from agents.units.fitting import NonlinearStaticProblem, fit_dynamic, fit_online, windows
from agents.units.sizes import check_fit_size

MODES = ("static", "dynamic")


def fit_unit(
    unit: Any, u, y, learner, mode, epochs, jacobian, init, horizon, memory_limit=None
) -> FitResult:
    """The body of :meth:`agents.HONU.fit` (see its parameters).

    ``result.seconds`` is the wall time of the whole call (the features and their
    factorization included).
    """
    start = time.perf_counter()
    check_choice("mode", mode, MODES)
    check_choice("init", init, ("auto", "static", "current"))
    check_count("epochs", epochs)
    learners = unit.default_learners(mode) if learner is None else learners_of(learner)
    raw = as_recordings(u, y, dtype=unit.dtype)  # the sizes, before the unit allocates
    kind = "batch" if not isinstance(learners, OnlineLearner) else type(learners).__name__
    n_in, n_out = raw[0][0].shape[1], raw[0][1].shape[1]
    n_samples = sum(r[0].shape[0] for r in raw)
    check_fit_size(unit, n_in, n_out, n_samples, mode, kind, memory_limit)
    recs, _ = unit.recordings(u, y)
    for i, (ui, _) in enumerate(recs):
        if ui.shape[0] <= unit.max_lag:
            raise ValueError(
                f"recording {i} has {ui.shape[0]} samples; the unit needs more than {unit.max_lag}"
            )
    if not online_learner(learners):
        check_rows(unit, recs)
    if unit.normalize and unit.scaling is None:
        unit.fit_scaling(recs)
    recs = [unit.inward(ui, yi) for ui, yi in recs]
    check_scale(unit, recs)
    online = isinstance(learners, OnlineLearner)
    if horizon is not None:
        if mode != "dynamic" or online:
            raise ValueError("horizon applies to dynamic batch fits (mode='dynamic', L-M)")
        check_count("horizon", horizon)
    if init == "static" or (init == "auto" and unit.starts_from_static(mode, online)):
        unit.weights = unit.static_solution(recs)
    if online:
        result = fit_online_unit(unit, recs, learners, mode, epochs, jacobian)
    else:
        if horizon is not None:
            recs = windows(recs, unit.max_lag, int(horizon))
        result = fit_batch_unit(unit, recs, learners, mode)
    unit.weights = result.theta.reshape(unit.weights.shape)  # checked, copied, trained
    if result.support is not None:
        unit.trainable = result.support.reshape(unit.weights.shape)
    unit.result = result = result.but(seconds=time.perf_counter() - start)
    return result


def learners_of(learner: Any):
    """The learners of a fit: an online learner, or a list of batch learners (default L-M)."""
    if learner is None:
        return [LevenbergMarquardt()]
    if isinstance(learner, OnlineLearner):
        return learner
    seq = list(learner) if isinstance(learner, (list, tuple)) else [learner]
    allowed = tuple(BATCH_LEARNERS.values())
    for item in seq:
        if not isinstance(item, allowed):
            raise TypeError(
                "learner must be an online learner (GD, NGD, RLS, Adam), a batch learner "
                f"({', '.join(BATCH_LEARNERS)}) or a list of batch learners, "
                f"got {type(item).__name__}"
            )
    return seq


def static_problem(unit: Any, recs: list):
    """The one-step problem of ``unit`` on recordings ``recs`` (linear or not)."""
    x, targets = unit.lags.stacked(recs)
    if unit.basis.linear:
        return StaticProblem(unit.features(x), targets)
    return NonlinearStaticProblem(unit.basis, x, targets)


def static_least_squares(unit: Any, recs: list) -> np.ndarray:
    """The static least-squares weights (n_out, l) of ``unit`` on recordings ``recs``."""
    start = np.zeros(unit.weights.size, unit.dtype)
    result = fit_batch(static_problem(unit, recs), start, [LevenbergMarquardt()])
    return result.theta.reshape(unit.weights.shape)


def fit_batch_unit(unit: Any, recs: list, learners: list, mode: str) -> FitResult:
    """Batch learners on the static or dynamic (free-run) problem."""
    if mode == "static":
        problem = static_problem(unit, recs)
    else:
        if any(isinstance(item, VariableProjection) for item in learners):
            raise ValueError(
                "VariableProjection fits the static (one-step) problem; in dynamic mode "
                "use LevenbergMarquardt"
            )
        if any(getattr(item, "requires_linear", False) for item in learners):
            linear_only = [
                n for n, c in BATCH_LEARNERS.items() if getattr(c, "requires_linear", False)
            ]
            raise ValueError(
                f"{', '.join(linear_only[:-1])} and {linear_only[-1]} solve the static "
                "normal equations; in dynamic mode use LevenbergMarquardt"
            )
        return fit_dynamic(unit.basis, unit.lags, unit.weights, unit.trainable, recs, learners)
    return fit_batch(problem, unit.weights.ravel().copy(), learners).but(mode=mode)


def fit_online_unit(unit: Any, recs, learner, mode, epochs, jacobian) -> FitResult:
    """An online learner's passes; the unit keeps it (its state is saved with it)."""
    if learner.shape != unit.weights.shape:
        learner.reset(unit.weights.shape, unit.dtype)
    unit.learner = learner
    return fit_online(
        unit.weights.copy(), unit.basis, unit.lags, recs, learner, mode, epochs, jacobian
    )


def check_scale(unit: Any, recs: list) -> None:
    """Refuse data whose terms ``x^r`` (and their squares) would overflow float64."""
    peak = max(float(np.max(np.abs(a), initial=0.0)) for rec in recs for a in rec)
    if peak > 0 and unit.order * np.log10(peak) > 150:
        raise ValueError(
            f"the data's scale (max |u|, |y| = {peak:.3g}) makes the order-{unit.order} "
            "terms overflow: pass normalize=True to the unit, or rescale the signals"
        )


def online_learner(learners: Any) -> bool:
    """Whether the fit is sample by sample (an online learner) rather than batch."""
    return isinstance(learners, OnlineLearner)


def check_rows(unit: Any, recs: list) -> None:
    """Refuse a batch fit with fewer regressor rows than weights per output (under-determined)."""
    n_samples = sum(u.shape[0] for u, _ in recs)
    rows = sum(max(0, u.shape[0] - unit.max_lag) for u, _ in recs)
    n_weights = unit.weights.shape[1]
    if rows < n_weights:
        need = n_weights + unit.max_lag * len(recs)
        raise ValueError(
            f"{n_samples} samples give {rows} regressor rows for {n_weights} weights per output: "
            f"record at least {need} samples (a gymnasium episode ends at 200 steps; "
            "honu_gym.record lifts the limit), or lower the order or the lags"
        )
