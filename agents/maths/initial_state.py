"""The start of a free run fitted to a measured head: one Gauss-Newton for every model.

Given a batched run ``run(theta) -> trajectories`` (the model's free run over a head from
start parameters ``theta``), :func:`fit_starts` minimizes ``sum |run(theta_b) - y_b|^2``
over each head's start ``theta_b`` (B heads at once): Gauss-Newton with a forward-
difference Jacobian, every head and perturbation run in one batch, each step solved by
least squares (an SVD of each head's Jacobian, so a nearly collinear start -- a HONU's
lagged outputs -- stays well posed). A head whose step does not lower its cost keeps its
best start and stops. Used by HONU (its ``max_lag`` initial outputs) and by the mechanism
(its initial angles and velocities).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np


def fit_starts(
    run: Callable[[np.ndarray], Any],
    theta: np.ndarray,
    y: np.ndarray,
    iterations: int = 4,
    rel_step: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray, Any]:
    """The starts ``theta`` (B, p) whose runs best fit the heads ``y`` (B, h, n_out).

    ``run`` maps starts (K, p) to ``(trajectories (K, h, n_out), extra)`` for any K (the
    heads' rows repeated: row ``k`` of a call belongs to head ``k // (K // B)``);
    ``extra`` (K, ...) is anything else the run gives (the end state), or None. Returns
    the best starts, their trajectories and extras; a run that diverges is never better
    (NaN cost).
    """
    n_b, p = theta.shape
    best = theta.copy()
    best_traj, best_extra = run(best)
    cost = np.sum((best_traj - y) ** 2, axis=(1, 2))
    active = np.isfinite(cost)
    eye = np.eye(p)
    for _ in range(iterations):
        if not active.any():
            break
        step = rel_step * np.maximum(1.0, np.abs(best))  # (B, p)
        nudged = (best[:, None, :] + step[:, :, None] * eye).reshape(n_b * p, p)
        moved = run(nudged)[0].reshape(n_b, p, -1)
        jac = (moved - best_traj.reshape(n_b, 1, -1)) / step[:, :, None]  # (B, p, h n)
        r = (best_traj - y).reshape(n_b, -1)
        ok = active & np.all(np.isfinite(jac), axis=(1, 2)) & np.all(np.isfinite(r), axis=1)
        if not ok.any():
            break
        jt = np.where(ok[:, None, None], jac, 0.0).transpose(0, 2, 1)  # (B, h n, p)
        delta = np.einsum("bph,bh->bp", np.linalg.pinv(jt), np.where(ok[:, None], r, 0.0))
        trial = best - delta
        trial_traj, trial_extra = run(trial)
        new = np.sum((trial_traj - y) ** 2, axis=(1, 2))
        better = ok & (new < cost)  # NaN (a divergence) is never better
        best = np.where(better[:, None], trial, best)
        best_traj = np.where(better[:, None, None], trial_traj, best_traj)
        if best_extra is not None:
            keep = better.reshape((-1,) + (1,) * (np.ndim(best_extra) - 1))
            best_extra = np.where(keep, trial_extra, best_extra)
        cost = np.where(better, new, cost)
        active = better
    return best, best_traj, best_extra
