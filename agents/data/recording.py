"""Record rollouts episode by episode, crash-safe, and read them back.

:class:`RolloutRecorder` writes each finished episode to its own compressed npz file
(observations, actions, rewards, terminated/truncated flags, chosen ``info`` fields, the
env id and kwargs), first to a temporary file, then renamed: a crash loses at most the
episode in progress and never leaves a half-written ``.npz``. :func:`read_episodes`
loads a directory of them.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import gymnasium as gym
import numpy as np

from agents.core.archive import load_archive, save_archive, stale_temporaries

EPISODE_FORMAT = "honu-gym-episode"


@dataclass
class Episode:
    """One recorded episode.

    Attributes
    ----------
    observations : ndarray, shape (T + 1, n_obs)
        From the reset observation to the last.
    actions : ndarray, shape (T, n_act)
        ``actions[k]`` led from ``observations[k]`` to ``observations[k + 1]``.
    rewards, terminated, truncated : ndarray, shape (T,)
    infos : dict of ndarray
        The recorded info fields, shape (T + 1, ...) (reset info first).
    env_id : str or None
    env_kwargs : dict
    complete : bool
        False for an episode cut by ``reset`` or ``close`` before it ended.
    path : Path or None
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    infos: dict[str, np.ndarray] = field(default_factory=dict)
    env_id: str | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    complete: bool = True
    path: Path | None = None


class RolloutRecorder(gym.Wrapper):
    """Write every episode of ``env`` to ``directory`` as ``episode_000000.npz`` files.

    Parameters
    ----------
    env : gymnasium.Env
    directory : path
        Created if missing; numbering continues after the files already there.
    info_keys : sequence of str
        Numeric info fields to keep (for example the plant's ``state`` and ``time``).
    env_kwargs : dict, optional
        Stored with each episode (JSON-serializable values); by default the spec's kwargs.
    """

    def __init__(
        self,
        env: gym.Env,
        directory: str | os.PathLike,
        info_keys: Sequence[str] = ("state", "time"),
        env_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(env)
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.info_keys = tuple(info_keys)
        spec = env.spec
        self.env_id = spec.id if spec is not None else None
        kwargs = (
            dict(spec.kwargs)
            if (env_kwargs is None and spec is not None)
            else dict(env_kwargs or {})
        )
        self.env_kwargs = {
            k: v
            for k, v in kwargs.items()
            if isinstance(v, (int, float, str, bool, type(None), list))
        }
        existing = sorted(self.directory.glob("episode_*.npz"))
        self.next_index = int(existing[-1].stem.split("_")[1]) + 1 if existing else 0
        self._buffer: dict[str, list] | None = None
        self._recover()

    def _recover(self) -> None:
        """Finish the episodes a crashed recorder wrote but did not rename; drop the rest."""
        for tmp in stale_temporaries(self.directory, "episode_*"):
            try:
                meta, arrays = load_archive(tmp, kind=EPISODE_FORMAT)
            except ValueError:  # cut off while being written
                tmp.unlink(missing_ok=True)
                continue
            meta = {k: v for k, v in meta.items() if k not in ("format", "format_version")}
            self._write(meta, arrays)
            tmp.unlink(missing_ok=True)

    def _write(self, meta: dict, arrays: dict) -> Path:
        """Write an episode under the next free name; a name another recorder took is skipped."""
        while True:
            path = self.directory / f"episode_{self.next_index:06d}.npz"
            self.next_index += 1
            try:
                return save_archive(path, meta, arrays, kind=EPISODE_FORMAT, exclusive=True)
            except FileExistsError:
                continue

    def _start(self, obs, info) -> None:
        self._buffer = {
            "obs": [obs],
            "act": [],
            "rew": [],
            "term": [],
            "trunc": [],
            "info": {k: [info[k]] for k in self.info_keys if k in info},
        }

    def reset(self, *, seed=None, options=None):
        """Write a cut episode in progress, then start a new one."""
        self._flush(complete=False)
        obs, info = self.env.reset(seed=seed, options=options)
        self._start(obs, info)
        return obs, info

    def step(self, action):
        """Step and buffer; write the episode when it terminates or is truncated."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._buffer is not None:
            b = self._buffer
            b["obs"].append(obs)
            b["act"].append(np.asarray(action))
            b["rew"].append(float(reward))
            b["term"].append(bool(terminated))
            b["trunc"].append(bool(truncated))
            for k in b["info"]:
                b["info"][k].append(info.get(k, np.nan))
            if terminated or truncated:
                self._flush(complete=True)
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        """Write a cut episode in progress and close."""
        self._flush(complete=False)
        super().close()

    def _flush(self, complete: bool) -> None:
        b, self._buffer = self._buffer, None
        if b is None or not b["act"]:
            return
        arrays = {
            "observations": np.asarray(b["obs"]),
            "actions": np.asarray(b["act"]).reshape(len(b["act"]), -1),
            "rewards": np.asarray(b["rew"]),
            "terminated": np.asarray(b["term"]),
            "truncated": np.asarray(b["trunc"]),
        }
        arrays.update({f"info_{k}": np.asarray(v) for k, v in b["info"].items()})
        meta = {
            "env_id": self.env_id,
            "env_kwargs": self.env_kwargs,
            "complete": complete,
            "info_keys": list(b["info"]),
        }
        self._write(meta, arrays)


def read_episode(path: str | os.PathLike) -> Episode:
    """Read one episode file; a foreign or truncated file raises ``ValueError``."""
    meta, arrays = load_archive(path, kind=EPISODE_FORMAT)
    try:
        episode = Episode(
            observations=arrays["observations"],
            actions=arrays["actions"],
            rewards=arrays["rewards"],
            terminated=arrays["terminated"],
            truncated=arrays["truncated"],
            infos={k: arrays[f"info_{k}"] for k in meta.get("info_keys", [])},
            env_id=meta.get("env_id"),
            env_kwargs=meta.get("env_kwargs", {}),
            complete=bool(meta.get("complete", True)),
            path=Path(path),
        )
    except KeyError as exc:
        raise ValueError(f"{str(path)!r} is a damaged episode file: missing {exc}") from exc
    n = episode.actions.shape[0]
    if episode.observations.shape[0] != n + 1 or episode.rewards.shape[0] != n:
        raise ValueError(f"{str(path)!r} is a damaged episode file: inconsistent lengths")
    return episode


def read_episodes(directory: str | os.PathLike, skip_damaged: bool = False) -> list[Episode]:
    """Read every ``episode_*.npz`` of ``directory`` in order (temporary files are skipped).

    A damaged file raises ``ValueError`` naming it; with ``skip_damaged=True`` it is
    left out with a warning that names every one skipped, and the rest are read.
    """
    root = Path(directory)
    if not root.is_dir():
        raise FileNotFoundError(f"no episode directory at {str(root)!r}")
    episodes, damaged = [], []
    for p in sorted(root.glob("episode_*.npz")):
        try:
            episodes.append(read_episode(p))
        except ValueError as exc:
            if not skip_damaged:
                raise
            damaged.append(f"{p.name} ({exc})")
    if damaged:
        warnings.warn(
            f"skipped {len(damaged)} damaged episode file(s): " + "; ".join(damaged),
            stacklevel=2,
        )
    return episodes


def export_minari(
    episodes: str | os.PathLike | list[Episode],
    dataset_id: str,
    env: gym.Env | str | None = None,
    description: str = "Episodes recorded by honu-gym's RolloutRecorder.",
    algorithm_name: str = "unknown",
):
    """Write recorded episodes as a Minari dataset (the ``minari`` extra); return it.

    ``dataset_id`` follows Minari's ``namespace/name-vN``; ``env`` (an id or env, by
    default the episodes' env id) gives the dataset its spaces. The dataset is stored
    under Minari's data path (``MINARI_DATASETS_PATH``).
    """
    import minari
    from minari.data_collector import EpisodeBuffer

    eps = read_episodes(episodes) if not isinstance(episodes, list) else episodes
    if not eps:
        raise ValueError("no episodes to export")
    if env is None:
        if eps[0].env_id is None:
            raise ValueError("the episodes carry no env id: pass env")
        env = gym.make(eps[0].env_id, **eps[0].env_kwargs)
    buffers = [
        EpisodeBuffer(
            id=i,
            observations=e.observations,
            actions=e.actions,
            rewards=list(e.rewards),
            terminations=list(e.terminated),
            truncations=list(e.truncated),
        )
        for i, e in enumerate(eps)
    ]
    return minari.create_dataset_from_buffers(
        dataset_id,
        buffers,
        env=env,
        algorithm_name=algorithm_name,
        description=description,
        author="honu-gym",
        author_email="honu-gym@localhost",
        code_permalink="honu-gym",
    )
