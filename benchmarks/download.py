"""Fetch the measured benchmarks with their official loader, laid out as the loaders read.

``honu-bench data --download`` calls :func:`download`. The files come from
nonlinearbenchmark.org's loader package ``nonlinear-benchmarks`` (the ``data`` extra:
``pip install 'honu-gym[data]'``), which knows each benchmark's current address; its
archives stay in ``<directory>/downloads`` (a second call downloads nothing), the files
:mod:`benchmarks.datasets` reads are copied beside them under the folder names of
:data:`benchmarks.datasets.FILES`.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

from benchmarks.datasets import DATASETS, DEFAULT_DIR, damaged, files_of, present

# benchmark: (the loader function of nonlinear_benchmarks, the folder load() reads)
SOURCES = {
    "emps": ("EMPS", "EMPS"),
    "cascaded_tanks": ("Cascaded_Tanks", "CascadedTanks"),
    "silverbox": ("Silverbox", "Silverbox"),
    "coupled_drives": ("CED", "CoupledElectricDrives"),
}


def download(
    directory: str | os.PathLike | None = None,
    names: tuple[str, ...] = DATASETS,
    say: Callable[[str], None] | None = print,
) -> Path:
    """Download benchmarks ``names`` into ``directory`` (default: the user's cache).

    Returns the directory, ready for ``--data-dir`` (the default needs none). A benchmark
    already there is not fetched again.
    """
    unknown = sorted(set(names) - set(SOURCES))
    if unknown:
        raise ValueError(f"benchmarks must be among {DATASETS}, got {unknown}")
    try:
        import nonlinear_benchmarks
    except ImportError:
        raise ImportError(
            "downloading the measured data needs the benchmarks' loader package: "
            "pip install 'honu-gym[data]' (or pip install nonlinear-benchmarks)"
        ) from None
    say = say or (lambda line: None)
    root = Path(directory or DEFAULT_DIR)
    archives = root / "downloads"
    archives.mkdir(parents=True, exist_ok=True)
    for name in names:
        function, folder = SOURCES[name]
        if files_of(name, root) is not None:
            why = damaged(name, root)
            if why is None:
                say(f"{name}: already in {root}")
                continue
            say(f"{name}: the copy in {root} is damaged ({why}); fetching it again")
            for file in files_of(name, root):
                file.unlink()
            for old in archives.glob(f"**/*{function}*"):  # its archive may be damaged too
                if old.is_file():
                    old.unlink()
        say(f"{name}: fetching with nonlinear_benchmarks.{function}")
        try:
            located = getattr(nonlinear_benchmarks, function)(
                data_file_locations=True, dir_placement=str(archives)
            )
        except Exception as exc:  # the package raises bare Exceptions for network failures
            raise RuntimeError(
                f"{name}: the download failed ({exc}); on a machine without internet, "
                "copy the files there and pass --data-dir"
            ) from exc
        files = [located] if isinstance(located, (str, os.PathLike)) else list(located)
        (root / folder).mkdir(exist_ok=True)
        for file in files:
            shutil.copy2(file, root / folder / Path(file).name)
        if name not in present(root):
            raise RuntimeError(
                f"{name}: the loader gave {[str(f) for f in files]}, not the files "
                f"benchmarks.datasets reads; the loader package may have changed"
            )
    return root
