"""Screening a mechanism on held-out blocks: one set of weak rows, a solve per fold.

Each weak-form row belongs to one test function, whose support is ``width`` contiguous
samples (:func:`.weak.weak_rows`). A fold that holds a block of a
record out keeps exactly the rows whose support lies outside the block, so the rows are
built once per record (and per Coulomb scale and lag of the grids) and every fold is
one bounded least-squares solve on its own rows: a fold's model never saw its block.
Model selection (:func:`agents.data.selection.select`) screens many candidates this way.
"""

from __future__ import annotations

import copy

import numpy as np

import agents.models.mechanism.observer as observer
from agents.models.mechanism.training import prepare, weak_grid, weak_record_rows
from agents.models.mechanism.weak import test_functions

NOISE_SAMPLES = 500  # samples per training part the process-noise search filters


def fold_fits(
    unit,
    recs: list,
    smoothed: list | None,
    holdouts: list[list],
    width: int,
    sparsity: float,
) -> list:
    """One fitted copy of ``unit`` per fold, each from the weak rows outside its held-out blocks.

    ``holdouts[f][r]``: fold f's held-out ``(start, stop)`` samples of record r, or None.
    The gain to fix, the Coulomb scale and the lag are chosen per fold by its residual;
    the process noise (which only starts the validation runs) by the innovations'
    likelihood on the first samples of the first fold's training parts. A fold with
    too few rows left raises ValueError.
    """
    n = recs[0][1].shape[1] // (2 if unit.outputs == "state" else 1)
    unit.use_terms(unit.terms_for(n, recs[0][0].shape[1]))
    smoothed, accel_scale = prepare(unit, recs, smoothed)
    half = (width - 1) // 2
    starts = [test_functions(len(ui), width, unit.dt)[0] - half for ui, _ in recs]
    grid = [
        (point, weak_record_rows(unit, recs, smoothed, width, *point))
        for point in weak_grid(unit, smoothed, recs, True)
    ]
    models, sigma = [], None
    for holdout in holdouts:
        keep = [_outside(s, width, h, n) for s, h in zip(starts, holdout, strict=True)]
        best = None
        for (scale, lag), rows in grid:
            a = np.vstack([r[k] for r, k in zip(rows, keep, strict=True)])
            if a.shape[0] <= unit.terms.n_parameters:
                raise ValueError(
                    f"a fold keeps {a.shape[0]} weak rows for {unit.terms.n_parameters} "
                    "parameters: record longer or use fewer folds"
                )
            fixed, values = unit.terms.choose_fixed(a)
            theta, loss = unit.terms.solve(a, fixed, values, sparsity)
            if best is None or loss < best[0]:
                best = (loss, theta, fixed, scale, lag)
        model = copy.copy(unit)
        model.use_terms(unit.terms)
        _, theta, model.fixed, model.coulomb_scale, model.lag = best
        model.set_theta(theta)
        if sigma is None:  # searched on the first fold, kept for the rest (it only starts runs)
            train = _training_parts(recs, holdout)
            sigma, _ = observer.estimate_process_noise(model, train, accel_scale)
        model.process_noise = sigma
        models.append(model)
    return models


def _outside(starts: np.ndarray, width: int, held: tuple | None, n: int) -> np.ndarray:
    """Which of a record's rows (n per test function) have their support outside ``held``."""
    if held is None:
        ok = np.ones(starts.size, dtype=bool)
    else:
        a, b = held
        ok = (starts + width <= a) | (starts >= b)
    return np.repeat(ok, n)


def _training_parts(recs: list, holdout: list) -> list:
    """The first :data:`NOISE_SAMPLES` of each training part (before or after the block)."""
    parts = []
    for (ui, yi), held in zip(recs, holdout, strict=True):
        pieces = [(0, len(ui))] if held is None else [(0, held[0]), (held[1], len(ui))]
        for a, b in pieces:
            if b - a >= 20:
                stop = min(b, a + NOISE_SAMPLES)
                parts.append((ui[a:stop], yi[a:stop]))
    return parts
