"""Load any saved model: the class named in the file picks the loader."""

from __future__ import annotations

import os
from typing import Any

from agents.core.archive import load_archive
from agents.models.mechanism import MechanismHONU
from agents.models.tanks import TankCascadeHONU
from agents.units.honu import HONU, unit_classes

LOADERS: dict[str, Any] = {
    **{c.__name__: HONU for c in unit_classes()},
    MechanismHONU.__name__: MechanismHONU,
    TankCascadeHONU.__name__: TankCascadeHONU,
}


def load_model(path: str | os.PathLike) -> Any:
    """The model saved at ``path`` by any model's ``save``; a foreign file: ``ValueError``."""
    meta, _ = load_archive(path)
    name = meta.get("class")
    if name not in LOADERS:
        raise ValueError(f"{str(path)!r} holds a {name!r}, not a model of {sorted(LOADERS)}")
    return LOADERS[name].load(path)
