"""Experiments on the plants: excite an environment, record its outputs."""

from __future__ import annotations

from typing import Any

import numpy as np

import honu_gym
from honu_gym.recording import excitation_signal


def record(env_id: str, u: np.ndarray, seed: int = 0, **env_kwargs: Any) -> np.ndarray:
    """The outputs of a fresh plant under ``u`` (N,) or (N, m) (:func:`honu_gym.record`).

    ``y[0]`` is the observation after reset and ``y[k+1]`` follows the action ``u[k]``
    (the HONU regressor convention). No time limit; one output comes back 1-D.
    """
    y = honu_gym.record(env_id, u, seed=seed, **env_kwargs).y
    return y[:, 0] if y.shape[1] == 1 else y


def steps(seed: int, n: int, low: float, high: float, hold: tuple[int, int]) -> np.ndarray:
    """The thesis's training signal: random steps (:func:`honu_gym.random_steps`)."""
    return honu_gym.random_steps(np.random.default_rng(seed), n, low, high, *hold)


def smooth(seed: int, n: int, dt: float, f_max: float, low: float, high: float) -> np.ndarray:
    """A band-limited multisine up to ``f_max`` Hz in [low, high] (one channel, (n,)).

    :func:`honu_gym.recording.excitation_signal`: RMS a third of the half-range, clipped.
    """
    bounds = np.array([low]), np.array([high])
    return excitation_signal("multisine", n, *bounds, dt, seed, f_max)[:, 0]
