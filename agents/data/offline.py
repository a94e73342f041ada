"""Offline training on recorded episodes, with early stopping on validation free runs."""

from __future__ import annotations

import copy
import os
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from agents.core.progress import Progress
from agents.core.protocol import Model, check_model
from agents.data.recording import Episode, read_episodes
from agents.learners.batch import LevenbergMarquardt
from agents.learners.online import OnlineLearner


@dataclass
class OfflineResult:
    """Outcome of :func:`fit_episodes`.

    Attributes
    ----------
    best_epoch : int
        The epoch whose weights the unit keeps (0: the starting weights).
    validation_nrmse : list of float
        Mean free-run NRMSE over the validation episodes after each epoch (inf when a run
        diverges), the starting weights first.
    train_episodes, validation_episodes : list of int
        Indices of the episodes in each split.
    stopped : str
        Why training ended.
    """

    best_epoch: int
    validation_nrmse: list[float] = field(default_factory=list)
    train_episodes: list[int] = field(default_factory=list)
    validation_episodes: list[int] = field(default_factory=list)
    stopped: str = ""


def episode_signals(
    episode: Episode,
    outputs: Sequence[int] | None = None,
    inputs: Sequence[int] | None = None,
    obs_inputs: Sequence[int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The unit's (u, y) of an episode, aligned: ``u[k]`` leads ``y[k]`` to ``y[k + 1]``.

    y is the chosen observation entries (all by default); u the chosen action entries (all
    by default) then the chosen observation entries. The last u repeats the one before
    (it precedes no recorded output).
    """
    obs, act = episode.observations, episode.actions
    y = obs[:, list(range(obs.shape[1])) if outputs is None else list(outputs)]
    a = act[:, list(range(act.shape[1])) if inputs is None else list(inputs)]
    parts = [a]
    if obs_inputs is not None and len(obs_inputs):
        parts.append(obs[:-1, list(obs_inputs)])
    u = np.concatenate(parts, axis=1)
    u = np.vstack([u, u[-1:]])
    return u, y


def _validation_nrmse(unit: Model, signals: list) -> float:
    scores = []
    for u, y in signals:
        with np.errstate(all="ignore"):
            sim = unit.simulate(u, y[: max(unit.max_lag, 2)])  # the head only
        err = (sim - y)[unit.max_lag :]
        if not np.all(np.isfinite(err)):
            return np.inf
        std = np.std(y[unit.max_lag :], axis=0)
        scores.append(
            np.max(np.sqrt(np.mean(np.abs(err) ** 2, axis=0)) / np.where(std > 0, std, 1.0))
        )
    return float(np.mean(scores))


def fit_episodes(
    unit: Model,
    episodes: str | os.PathLike | list[Episode],
    outputs: Sequence[int] | None = None,
    inputs: Sequence[int] | None = None,
    obs_inputs: Sequence[int] | None = None,
    learner: Any = None,
    mode: str | None = None,
    validation_fraction: float = 0.2,
    max_epochs: int = 50,
    patience: int = 5,
    seed: int = 0,
    progress: bool = True,
) -> OfflineResult:
    """Fit any model on recorded episodes; keep the parameters best on held-out episodes.

    Episodes are split into training and validation sets (by episode, seeded). Each epoch
    is one ``unit.fit`` of the training episodes: one online pass (an online learner) or
    one L-M epoch with the damping carried over, from the current parameters after the
    first (``init="current"``; the first starts as the model's own fit does). After each,
    the mean free-run NRMSE on the validation episodes is measured, and training stops
    after ``patience`` epochs without improvement. The unit ends with the best epoch's
    state (restored from a copy, so any model of the protocol works). A model with a fit
    result is scored before the first epoch and continues from its parameters; one
    without (new, or loaded from a file) starts as its own fit does.

    Parameters
    ----------
    unit : Model
        Any model of :mod:`agents.core.protocol`.
    episodes : directory or list of Episode
    outputs, inputs, obs_inputs : sequences of int, optional
        As :func:`episode_signals`.
    learner : OnlineLearner, LevenbergMarquardt or None
        None: Levenberg-Marquardt.
    mode : {"static", "dynamic"} or None
        Passed to ``unit.fit``; None: the model's default.
    validation_fraction : float
        Share of the episodes held out (at least one when there are two or more).
    """
    check_model(unit, "fit_episodes")
    eps = read_episodes(episodes) if not isinstance(episodes, list) else episodes
    if not eps:
        raise ValueError("no episodes to train on")
    if not (0 <= validation_fraction < 1):
        raise ValueError(f"validation_fraction must be in [0, 1), got {validation_fraction!r}")
    signals = [episode_signals(e, outputs, inputs, obs_inputs) for e in eps]
    order = np.random.default_rng(seed).permutation(len(eps))
    n_val = 0 if len(eps) < 2 else max(1, int(round(validation_fraction * len(eps))))
    val_idx, train_idx = sorted(order[:n_val].tolist()), sorted(order[n_val:].tolist())
    train = [signals[i] for i in train_idx]
    val = [signals[i] for i in val_idx] or train
    us, ys = [s[0] for s in train], [s[1] for s in train]
    batch = learner is None or isinstance(learner, LevenbergMarquardt)
    if not batch and not isinstance(learner, OnlineLearner):
        raise TypeError(
            f"learner must be an online learner or LevenbergMarquardt, got {type(learner).__name__}"
        )
    lm = learner if isinstance(learner, LevenbergMarquardt) else LevenbergMarquardt()
    modes = {} if mode is None else {"mode": mode}
    result = OfflineResult(best_epoch=0, train_episodes=train_idx, validation_episodes=val_idx)
    fitted = unit.result is not None
    best = _validation_nrmse(unit, val) if fitted else np.inf
    result.validation_nrmse.append(best)
    best_copy = copy.deepcopy(unit) if fitted else None
    mu, since_best = lm.mu, 0
    bar = Progress(max_epochs, progress, desc="fit_episodes", delay=0.0)
    for epoch in range(1, max_epochs + 1):
        init = "current" if fitted or epoch > 1 else "auto"
        if batch:
            step = LevenbergMarquardt(max_epochs=1, mu=mu, ridge=lm.ridge)
            fit = unit.fit(us, ys, learner=step, init=init, **modes)
            mu = step.last_mu if step.last_mu is not None else mu
        else:
            fit = unit.fit(us, ys, learner=learner, init=init, **modes)
        score = _validation_nrmse(unit, val)
        result.validation_nrmse.append(score)
        bar.step(f"epoch {epoch}: validation NRMSE {score:.3g}")
        if score < best:
            best, result.best_epoch, since_best = score, epoch, 0
            best_copy = copy.deepcopy(unit)
        else:
            since_best += 1
        if since_best >= patience:
            result.stopped = f"no validation improvement for {patience} epochs"
            break
        if batch and fit.n_epochs == 0:
            result.stopped = "L-M converged"
            break
    else:
        result.stopped = f"reached max_epochs={max_epochs}"
    bar.close()
    if not np.isfinite(result.validation_nrmse).any():
        warnings.warn(
            "fit_episodes: the free run diverged (or left the data's range) on the validation "
            "episodes after every epoch, so no epoch is better than the start (best_epoch 0): "
            "try mode='static' first, a smaller learner step, fewer lags, or longer episodes",
            RuntimeWarning,
            stacklevel=2,
        )
    if best_copy is not None:
        _restore(unit, best_copy)
    return result


def _restore(unit: Model, best: Model) -> None:
    """Give ``unit`` the fitted state of ``best`` (a copy of it), keeping its learner object."""
    keep = {k: unit.__dict__[k] for k in ("learner",) if k in unit.__dict__}
    unit.__dict__.update(best.__dict__)
    unit.__dict__.update(keep)
