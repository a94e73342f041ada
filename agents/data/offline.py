"""Offline training on recorded episodes, with early stopping on validation free runs."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from agents.core.progress import Progress
from agents.data.recording import Episode, read_episodes
from agents.learners.batch import LevenbergMarquardt
from agents.learners.online import OnlineLearner
from agents.units.honu import HONU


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


def _validation_nrmse(unit: HONU, signals: list) -> float:
    scores = []
    for u, y in signals:
        with np.errstate(all="ignore"):
            sim = unit.simulate(u, y)
        err = (sim - y)[unit.max_lag :]
        if not np.all(np.isfinite(err)):
            return np.inf
        std = np.std(y[unit.max_lag :], axis=0)
        scores.append(
            np.max(np.sqrt(np.mean(np.abs(err) ** 2, axis=0)) / np.where(std > 0, std, 1.0))
        )
    return float(np.mean(scores))


def fit_episodes(
    unit: HONU,
    episodes: str | os.PathLike | list[Episode],
    outputs: Sequence[int] | None = None,
    inputs: Sequence[int] | None = None,
    obs_inputs: Sequence[int] | None = None,
    learner: Any = None,
    mode: str = "static",
    validation_fraction: float = 0.2,
    max_epochs: int = 50,
    patience: int = 5,
    seed: int = 0,
    progress: bool = True,
) -> OfflineResult:
    """Fit ``unit`` on recorded episodes; keep the weights best on held-out episodes.

    Episodes are split into training and validation sets (by episode, seeded). Each epoch
    is one online pass (for an online learner) or one L-M epoch (damping carried over);
    after each, the mean free-run NRMSE on the validation episodes is measured, and
    training stops after ``patience`` epochs without improvement. The unit ends with the
    best weights.

    Parameters
    ----------
    unit : HONU
    episodes : directory or list of Episode
    outputs, inputs, obs_inputs : sequences of int, optional
        As :func:`episode_signals`.
    learner : OnlineLearner, LevenbergMarquardt or None
        None: Levenberg-Marquardt.
    mode : {"static", "dynamic"}
    validation_fraction : float
        Share of the episodes held out (at least one when there are two or more).
    """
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
    unit._check_channels(us[0].shape[1], ys[0].shape[1])
    if unit.normalize and unit.scaling is None:
        unit._fit_scaling([(u, y) for u, y in zip(us, ys, strict=True)])
    batch = learner is None or isinstance(learner, LevenbergMarquardt)
    if not batch and not isinstance(learner, OnlineLearner):
        raise TypeError(
            f"learner must be an online learner or LevenbergMarquardt, got {type(learner).__name__}"
        )
    lm = learner if isinstance(learner, LevenbergMarquardt) else LevenbergMarquardt()
    result = OfflineResult(best_epoch=0, train_episodes=train_idx, validation_episodes=val_idx)
    best = _validation_nrmse(unit, val) if np.any(unit.weights) else np.inf
    result.validation_nrmse.append(best)
    best_weights = unit.weights.copy()
    mu, since_best = lm.mu, 0
    bar = Progress(max_epochs, progress)
    for epoch in range(1, max_epochs + 1):
        if batch:
            step = LevenbergMarquardt(max_epochs=1, mu=mu, ridge=lm.ridge)
            fit = unit.fit(
                us,
                ys,
                learner=step,
                mode=mode,
                init="static" if epoch == 1 and not np.any(unit.weights) else "current",
            )
            mu = step.last_mu
        else:
            fit = unit.fit(us, ys, learner=learner, mode=mode)
        score = _validation_nrmse(unit, val)
        result.validation_nrmse.append(score)
        bar.step(f"epoch {epoch}: validation NRMSE {score:.3g}")
        if score < best:
            best, best_weights, result.best_epoch, since_best = score, unit.weights.copy(), epoch, 0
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
    if bar.enabled and bar.done < bar.total:
        bar.stream.write("\n")
    unit.weights = best_weights
    return result
