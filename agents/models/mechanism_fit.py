"""The mechanism unit's static fit: its inverse dynamics by one least-squares solve."""

from __future__ import annotations

import time

import numpy as np

from agents.core.results import FitResult
from agents.learners.sparse import thresholded_least_squares
from agents.models.mechanism_structure import Mechanism
from agents.models.mechanism_windows import held_inputs


def inverse_dynamics_least_squares(unit: Mechanism, recs: list) -> FitResult:
    """One least-squares solve per joint of ``unit.design . w = -q''``; the unit keeps ``w``.

    Velocities and accelerations by the unit's Savitzky-Golay stencil; only samples
    whose stencil lies inside one held input (the acceleration jumps where the input
    steps). Each design column is scaled to unit RMS before the solve.
    """
    start = time.perf_counter()
    half = unit.stencil // 2
    rows_q, rows_v, rows_a, rows_u = [], [], [], []
    for ui, yi in recs:
        if yi.shape[0] < unit.stencil:
            raise ValueError(
                f"a recording needs at least {unit.stencil} samples, got {yi.shape[0]}"
            )
        v, a = unit.smooth(yi, 1), unit.smooth(yi, 2)
        k = np.flatnonzero(held_inputs(ui, half))
        rows_q.append(yi[k])
        rows_v.append(v[k])
        rows_a.append(a[k])
        rows_u.append(unit.torques(ui)[k])
    q, v, a, uu = (np.vstack(r) for r in (rows_q, rows_v, rows_a, rows_u))
    n, n_in = q.shape[1], uu.shape[1]
    l_m, l_h, n_w = unit.sizes(n, n_in)
    if q.shape[0] < 2 * n_w:
        raise ValueError(
            f"only {q.shape[0]} samples lie inside held inputs for {n_w} weights per "
            "joint: record longer, hold the inputs for more samples, or pass "
            "estimator='weak', which fits any input signal"
        )
    design = unit.design(q, v, a, uu)
    weights, squared = solve_joints(design, -a)
    unit.set_weights(weights)
    unit.support = None
    used = q.shape[0]
    total = sum(r[1].shape[0] for r in recs)
    return FitResult(
        theta=weights.ravel(),
        loss=[float(np.mean(squared))],
        status="converged",
        message=f"least squares on {used} of {total} samples (inputs held over the stencil)",
        n_epochs=1,
        seconds=time.perf_counter() - start,
        learners=["least squares (inverse dynamics)"],
    )


def solve_joints(design: np.ndarray, targets: np.ndarray, sparsity: float = 0.0):
    """Least squares per joint of ``design[:, i] . w_i = targets[:, i]``: weights (n, p), MSEs.

    Each design column is scaled to unit RMS before the solve; a column that is zero on
    the data stays at weight 0. ``sparsity > 0``: sequentially thresholded least squares
    (SINDy's STLSQ) -- drop every term whose contribution ``|w_j| rms(column_j)`` is below
    ``sparsity * rms(target)``, solve again on the terms kept, until the support settles
    (:func:`agents.learners.sparse.thresholded_least_squares`).
    """
    n, n_w = design.shape[1], design.shape[2]
    weights, squared = np.zeros((n, n_w)), np.zeros(n)
    for i in range(n):
        bound = sparsity * np.sqrt(np.mean(targets[:, i] ** 2))
        weights[i] = thresholded_least_squares(design[:, i], targets[:, i], bound, n_w + 1)[0]
        squared[i] = np.mean((design[:, i] @ weights[i] - targets[:, i]) ** 2)
    return weights, squared
