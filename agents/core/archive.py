"""One-file save format without pickle: JSON metadata plus numpy arrays in an npz archive.

The archive holds ``__meta__`` (the JSON text as uint8 bytes) and the named arrays. It is
written to a temporary file and renamed, so a crash never leaves a half-written file.
Temporary files are named ``.<target name>.<pid>.<random>.honu-tmp``: one left by a
process that died is recognizable (:func:`stale_temporaries`) and removed by the next save
into that directory (a recorder finishes complete episodes instead).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "honu-gym-unit"
FORMAT_VERSION = 1


TEMP_SUFFIX = ".honu-tmp"
# the most an archive may inflate to (bytes); HONU_MAX_ARCHIVE_BYTES changes it
MAX_ARCHIVE_BYTES = 2**30


def stale_temporaries(directory: str | os.PathLike, name: str = "*") -> list[Path]:
    """Temporary files in ``directory`` (for target ``name``) whose writing process is dead."""
    out = []
    for tmp in Path(directory).glob(f".{name}.*{TEMP_SUFFIX}"):
        parts = tmp.name[: -len(TEMP_SUFFIX)].split(".")
        try:
            pid = int(parts[-2])
        except (IndexError, ValueError):
            continue
        if pid != os.getpid() and not _alive(pid):
            out.append(tmp)
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def usual_permissions(path: str | os.PathLike) -> None:
    """Give a file made by ``mkstemp`` (0600) the mode ``open`` gives: 0666 & ~umask."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def save_archive(
    path: str | os.PathLike,
    meta: dict[str, Any],
    arrays: dict[str, np.ndarray],
    kind: str = FORMAT,
    exclusive: bool = False,
):
    """Write ``meta`` and ``arrays`` to ``path`` atomically; return the Path.

    ``kind`` names the content (``honu-gym-unit``, ``honu-gym-episode``); readers check it.
    ``exclusive``: never replace an existing file (``FileExistsError`` instead): the
    finished file is hard-linked into place, which fails if the name is taken.
    """
    path = Path(path)
    if "__meta__" in arrays:
        raise ValueError("the array name '__meta__' is reserved")
    header = {"format": kind, "format_version": FORMAT_VERSION, **meta}
    blob = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    directory = path.parent if str(path.parent) else Path(".")
    for stale in stale_temporaries(directory, path.name):  # a crashed save of this file
        stale.unlink(missing_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=directory, prefix=f".{path.name}.{os.getpid()}.", suffix=TEMP_SUFFIX
    )
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, __meta__=blob, **arrays)
            f.flush()
            os.fsync(f.fileno())
        usual_permissions(tmp)
        if exclusive:
            os.link(tmp, path)  # atomic, and refuses an existing name
            os.unlink(tmp)
        else:
            os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def archive_limit() -> int:
    """``HONU_MAX_ARCHIVE_BYTES`` (a positive number of bytes, ``1e9`` too) or the default."""
    text = os.environ.get("HONU_MAX_ARCHIVE_BYTES", "").strip()
    if not text:
        return MAX_ARCHIVE_BYTES
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value >= 1 and value < 2**63):  # NaN fails too
        raise ValueError(
            f"HONU_MAX_ARCHIVE_BYTES must be a positive number of bytes (e.g. 2e9), got {text!r}"
        )
    return int(value)


def check_members(path: Path, kind: str) -> None:
    """Refuse an archive bomb before anything is inflated: ``ValueError`` naming the path.

    Each member's declared size (the zip directory) adds up to at most
    ``HONU_MAX_ARCHIVE_BYTES`` (default 1 GiB), and each npy header's shape must fit in the
    bytes its member holds (a 428-byte member declaring shape (10**12,) is a lie told to
    make numpy allocate). Only the headers are read.
    """
    limit = archive_limit()
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
            total = sum(info.file_size for info in members)
            if total > limit:
                raise ValueError(
                    f"it would inflate to {total} bytes, over the limit of {limit} "
                    "(set HONU_MAX_ARCHIVE_BYTES to read larger files you trust)"
                )
            for info in members:
                with archive.open(info) as member:
                    version = np.lib.format.read_magic(member)
                    read = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _, dtype = read(member)
                    declared = math.prod(shape) * dtype.itemsize
                    if declared > info.file_size:
                        raise ValueError(
                            f"member {info.filename!r} declares shape {shape} "
                            f"({declared} bytes) but holds {info.file_size} bytes"
                        )
    except ValueError as exc:
        raise ValueError(f"{str(path)!r} is not a readable {kind} file: {exc}") from exc
    except MemoryError:
        raise
    except Exception as exc:  # noqa: BLE001 - zip, zlib, npy header: all one answer
        raise ValueError(
            f"{str(path)!r} is not a readable {kind} file: {type(exc).__name__}: {exc}"
        ) from exc


def load_archive(
    path: str | os.PathLike, kind: str = FORMAT, of_class: str | None = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read an archive of ``kind`` written by :func:`save_archive`; else ``ValueError``.

    ``of_class``: the class name its metadata must hold (a unit of another class raises).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {kind} file at {str(path)!r}")
    with open(path, "rb") as handle:
        magic = handle.read(4)
    if magic == b"\x93NUM":  # never read: its header may declare any size (a 192-byte 7 TiB)
        raise ValueError(
            f"{str(path)!r} is not a readable {kind} file: it is a single numpy array, not an npz "
            "archive (a .npy file: never read); save units with their save() method"
        )
    if magic[:2] != b"PK":  # numpy would take it for pickled data
        raise ValueError(
            f"{str(path)!r} is not a {kind} file: it is not a zip archive (starts with "
            f"{magic!r}); save units with their save() method"
        )
    if magic[:2] == b"PK":
        check_members(path, kind)
    try:
        with open(path, "rb") as handle:  # our handle: closed on every path
            data = np.load(handle, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise ValueError("it is a single numpy array, not an npz archive")
            with data:
                if "__meta__" not in data.files:
                    raise ValueError("it has no '__meta__' entry")
                meta = json.loads(data["__meta__"].tobytes().decode())
                arrays = {k: data[k] for k in data.files if k != "__meta__"}
    except MemoryError:
        raise
    except Exception as exc:  # noqa: BLE001 - zlib, zip, npy header, JSON: all one answer
        raise ValueError(
            f"{str(path)!r} is not a readable {kind} file: {type(exc).__name__}: {exc}"
        ) from exc
    found = meta.get("format") if isinstance(meta, dict) else None
    if found != kind:
        raise ValueError(f"{str(path)!r} is not a {kind} file (format={found!r})")
    version = meta.get("format_version", 0)
    if not isinstance(version, int) or isinstance(version, bool) or version < 0:
        raise ValueError(f"{str(path)!r} has a damaged format_version {version!r}")
    if version > FORMAT_VERSION:
        raise ValueError(
            f"{str(path)!r} has format version {version}; this version of "
            f"honu-gym reads up to {FORMAT_VERSION}"
        )
    if of_class is not None and meta.get("class") != of_class:
        raise ValueError(f"{str(path)!r} holds a {meta.get('class')!r}, not a {of_class}")
    return meta, arrays


# -- the models that can be loaded: each registers itself ---------------------------------
SAVED_MODELS: dict[str, type] = {}


def saved_model(cls: type) -> type:
    """Class decorator: files whose metadata names ``cls`` load through ``cls.from_archive``.

    ``from_archive(meta, arrays)`` builds the model from what the file holds and raises
    ``KeyError``, ``TypeError`` or ``ValueError`` on anything damaged. A subclass of a
    registered class (a HONU's CNU) is registered by its base's ``__init_subclass__``.
    """
    SAVED_MODELS[cls.__name__] = cls
    return cls


def load_saved(path: str | os.PathLike, of_class: type | None = None) -> Any:
    """The model saved at ``path`` (one read of the file); a foreign or damaged one raises.

    ``of_class``: the model must be one (a subclass counts); None: any registered model.
    """
    meta, arrays = load_archive(path)
    name = meta.get("class")
    cls = SAVED_MODELS.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError(f"{str(path)!r} holds a {name!r}, not a model of {sorted(SAVED_MODELS)}")
    if of_class is not None and not issubclass(cls, of_class):
        raise ValueError(f"{str(path)!r} holds a {name!r}, not a {of_class.__name__}")
    try:
        return cls.from_archive(meta, arrays)
    except KeyError as exc:  # a bare key name says nothing of what is missing
        raise ValueError(
            f"{str(path)!r} is a damaged unit file: it lacks the entry {exc.args[0]!r}"
        ) from exc
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{str(path)!r} is a damaged unit file: {exc}") from exc
