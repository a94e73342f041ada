"""One-file save format without pickle: JSON metadata plus numpy arrays in an npz archive.

The archive holds ``__meta__`` (the JSON text as uint8 bytes) and the named arrays. It is
written to a temporary file and renamed, so a crash never leaves a half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "honu-gym-unit"
FORMAT_VERSION = 1


def save_archive(
    path: str | os.PathLike,
    meta: dict[str, Any],
    arrays: dict[str, np.ndarray],
    kind: str = FORMAT,
):
    """Write ``meta`` and ``arrays`` to ``path`` atomically; return the Path.

    ``kind`` names the content (``honu-gym-unit``, ``honu-gym-episode``); readers check it.
    """
    path = Path(path)
    if "__meta__" in arrays:
        raise ValueError("the array name '__meta__' is reserved")
    header = {"format": kind, "format_version": FORMAT_VERSION, **meta}
    blob = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, __meta__=blob, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load_archive(
    path: str | os.PathLike, kind: str = FORMAT, of_class: str | None = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read an archive of ``kind`` written by :func:`save_archive`; else ``ValueError``.

    ``of_class``: the class name its metadata must hold (a unit of another class raises).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {kind} file at {str(path)!r}")
    try:
        with np.load(path, allow_pickle=False) as data:
            if "__meta__" not in data.files:
                raise ValueError("it has no '__meta__' entry")
            meta = json.loads(data["__meta__"].tobytes().decode())
            arrays = {k: data[k] for k in data.files if k != "__meta__"}
    except (
        zipfile.BadZipFile,
        OSError,
        EOFError,
        json.JSONDecodeError,
        UnicodeDecodeError,
        KeyError,
        ValueError,
    ) as exc:
        raise ValueError(f"{str(path)!r} is not a readable {kind} file: {exc}") from exc
    found = meta.get("format") if isinstance(meta, dict) else None
    if found != kind:
        raise ValueError(f"{str(path)!r} is not a {kind} file (format={found!r})")
    if meta.get("format_version", 0) > FORMAT_VERSION:
        raise ValueError(
            f"{str(path)!r} has format version {meta['format_version']}; this version of "
            f"honu-gym reads up to {FORMAT_VERSION}"
        )
    if of_class is not None and meta.get("class") != of_class:
        raise ValueError(f"{str(path)!r} holds a {meta.get('class')!r}, not a {of_class}")
    return meta, arrays
