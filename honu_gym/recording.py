"""The data recipe: excite any registered plant and record what identification needs.

:func:`record` returns the inputs, the measured outputs and the true state of one run,
with the episode limit lifted, so that ``unit.fit(rec.u, rec.y)`` works on any plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np

from honu_gym.core import real_array
from honu_gym.excitation import aprbs, chirp, multisine, random_steps

EXCITATIONS = ("steps", "aprbs", "multisine", "chirp")


@dataclass
class Recording:
    """One run of a plant: ``u`` (N, m) applied, ``y`` (N, p) measured, ``state`` (N, nx).

    ``y[0]`` is the observation after reset and ``y[k+1]`` follows ``u[k]`` (the units'
    convention: ``u[-1]`` is never applied). ``dt`` is the sampling period (s).
    """

    u: np.ndarray
    y: np.ndarray
    state: np.ndarray
    dt: float


def excitation_signal(
    kind: str,
    n: int,
    low: np.ndarray,
    high: np.ndarray,
    dt: float,
    seed: int,
    f_max: float | None = None,
) -> np.ndarray:
    """An (n, m) input signal of ``kind`` inside [low, high] per channel, seeded.

    ``"steps"``: random steps held 20-60 samples (the thesis's); ``"aprbs"``: the same
    with a real step at every hold; ``"multisine"``: random-phase multisine up to
    ``f_max`` Hz, RMS a third of the half-range, clipped; ``"chirp"``: a sweep from 0 to
    ``f_max`` over the record. ``f_max`` None: a tenth of the sampling rate.
    """
    if kind not in EXCITATIONS:
        raise ValueError(f"excitation must be an array or one of {EXCITATIONS}, got {kind!r}")
    rng = np.random.default_rng(seed)
    f_max = 0.1 / dt if f_max is None else f_max
    centre, half = (low + high) / 2, (high - low) / 2
    columns = []
    for c, h in zip(centre, half, strict=True):
        if kind == "steps":
            x = random_steps(rng, n, c - h, c + h, 20, 60)
        elif kind == "aprbs":
            x = aprbs(rng, n, c - h, c + h, 20, 60)
        elif kind == "multisine":
            x = np.clip(c + multisine(rng, n, dt, f_max, amplitude=h / 3), c - h, c + h)
        else:
            x = c + chirp(n, dt, 0.0, f_max, amplitude=h)
        columns.append(x)
    return np.column_stack(columns)


def record(
    env_id: str,
    excitation: Any = "steps",
    n_samples: int = 2000,
    seed: int = 0,
    noise_std: float = 0.0,
    amplitude: float = 1.0,
    **env_kwargs: Any,
) -> Recording:
    """Excite plant ``env_id`` and record ``n_samples`` samples (no episode limit).

    Parameters
    ----------
    env_id : str
        A registered id, e.g. ``"honu_gym/TorsionalPendulum-v0"``.
    excitation : {"steps", "aprbs", "multisine", "chirp"} or array (N,) or (N, m)
        A named signal spanning ``amplitude`` times the action space (seeded by
        ``seed``), or the inputs themselves (then ``n_samples`` is their length).
    n_samples : int
        Samples to record.
    seed : int
        Seeds the excitation and the plant's reset (initial state, noise).
    noise_std : float
        Measurement noise of the outputs (the plant's ``noise_std``).
    amplitude : float
        Fraction of the action range a named excitation spans, in (0, 1].
    **env_kwargs
        Passed to :func:`gymnasium.make` (physical constants, ``observe``, ...).

    Examples
    --------
    >>> import honu_gym
    >>> rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "multisine", 500, seed=1)
    >>> rec.u.shape, rec.y.shape, rec.state.shape
    ((500, 1), (500, 1), (500, 2))
    """
    if env_kwargs.get("normalize_actions"):
        raise ValueError("record() applies physical inputs: leave normalize_actions off")
    env = gymnasium.make(env_id, max_episode_steps=None, noise_std=noise_std, **env_kwargs)
    low = np.asarray(env.unwrapped.plant.action_low, dtype=float)
    high = np.asarray(env.unwrapped.plant.action_high, dtype=float)
    dt = float(env.unwrapped.plant.dt)
    if isinstance(excitation, str):
        if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)):
            raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
        if not 0 < amplitude <= 1:
            raise ValueError(f"amplitude must be in (0, 1], got {amplitude!r}")
        centre, half = (low + high) / 2, (high - low) / 2 * amplitude
        u = excitation_signal(excitation, int(n_samples), centre - half, centre + half, dt, seed)
    else:
        u = real_array(excitation)
        if u is None:
            raise ValueError(
                "excitation must be real numbers (an array (N,) or (N, m)) or one of "
                f"'steps', 'aprbs', 'multisine', 'chirp'; got {type(excitation).__name__} "
                f"of {np.asarray(excitation).dtype}"
            )
        u = u[:, None] if u.ndim == 1 else u
        if u.ndim != 2 or u.shape[1] != low.size:
            raise ValueError(f"excitation must have shape (N, {low.size}), got {u.shape}")
        if u.shape[0] < 1:
            raise ValueError("excitation is empty: give at least one input sample")
        if not np.all(np.isfinite(u)):
            raise ValueError("excitation must be finite (it holds NaN or inf)")
    obs, info = env.reset(seed=seed)
    y = np.empty((u.shape[0], obs.shape[0]))
    state = np.empty((u.shape[0], info["state"].shape[0]))
    y[0], state[0] = obs, info["state"]
    for k in range(u.shape[0] - 1):
        obs, _, _, _, info = env.step(u[k])
        y[k + 1], state[k + 1] = obs, info["state"]
    env.close()
    return Recording(u=u, y=y, state=state, dt=dt)
