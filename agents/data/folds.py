"""Blocked time-series folds and the yardsticks a selection is judged by.

:func:`blocked_folds` cuts every recording into ``k`` contiguous blocks; fold ``i``
validates on block ``i`` of every recording long enough and trains on the rest, the
blocks before and after it kept as separate recordings, so no training record and no
validation record ever runs across a recording's boundary or across the held-out block.
:func:`noise_floor_nrmse` and :func:`persistence_nrmse` are the two references a model's
validation error is compared with.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from agents.estimation.kalman import noise_floor


class Fold(NamedTuple):
    """One fold: training parts, validation blocks, and each record's held-out samples.

    ``train``: ``(u, y, record, first sample)``; ``valid``: ``(u, y)``; ``holdout``: per
    record ``(start, stop)`` or None.
    """

    train: list
    valid: list
    holdout: list


def blocked_folds(recs: list, k: int, min_block: int) -> list[Fold]:
    """``k`` folds cut from the ``(u, y)`` records ``recs``.

    Each recording of at least ``k * min_block`` samples is cut into ``k`` blocks of
    nearly equal length; a shorter one trains in every fold and is never validated on.
    Training parts shorter than ``min_block`` are dropped. ``train`` entries carry their
    record and first sample so callers can cut precomputed per-record arrays alike.
    """
    if k < 2:
        raise ValueError(f"folds must be at least 2, got {k}")
    cuts = []
    for ui, _ in recs:
        n = len(ui)
        cuts.append(np.linspace(0, n, k + 1).round().astype(int) if n >= k * min_block else None)
    if all(c is None for c in cuts):
        longest = max(len(ui) for ui, _ in recs)
        raise ValueError(
            f"no recording is long enough for {k} validation blocks of {min_block} samples "
            f"(the longest has {longest}): record longer or use fewer folds"
        )
    folds = []
    for i in range(k):
        train, valid, holdout = [], [], []
        for r, ((ui, yi), c) in enumerate(zip(recs, cuts, strict=True)):
            if c is None:
                train.append((ui, yi, r, 0))
                holdout.append(None)
                continue
            valid.append((ui[c[i] : c[i + 1]], yi[c[i] : c[i + 1]]))
            holdout.append((int(c[i]), int(c[i + 1])))
            for a, b in ((0, c[i]), (c[i + 1], len(ui))):
                if b - a >= min_block:
                    train.append((ui[a:b], yi[a:b], r, int(a)))
        folds.append(Fold(train, valid, holdout))
    return folds


def noise_floor_nrmse(recs: list) -> float:
    """The worst channel's measurement noise relative to its spread (MAD of 4th differences).

    What no model can beat on these records: a model whose validation NRMSE is many times
    this explains less than the data allow.
    """
    ys = [np.asarray(yi, float).reshape(len(yi), -1) for _, yi in recs]
    floor = np.max([noise_floor(yi) for yi in ys], axis=0)
    spread = np.std(np.vstack(ys), axis=0)
    return float(np.max(floor / np.where(spread > 0, spread, 1.0)))


def persistence_nrmse(valid: list, head: int) -> float:
    """The worst channel's NRMSE of ``y(k) = y(k-1)`` on the validation records after ``head``."""
    worst = 0.0
    for _, yi in valid:
        yi = np.asarray(yi, float).reshape(len(yi), -1)
        ref = yi[head:]
        err = yi[head:] - yi[head - 1 : -1]
        scale = np.std(ref, axis=0)
        score = np.sqrt(np.mean(err**2, axis=0)) / np.where(scale > 0, scale, 1.0)
        worst = max(worst, float(np.max(score)))
    return worst
