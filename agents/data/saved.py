"""Load any saved model: the class named in the file picks the loader."""

from __future__ import annotations

import os
from typing import Any

import agents.units.complex  # noqa: F401  (its units are HONU subclasses the file may name)
import agents.units.sinusoidal  # noqa: F401
from agents.core.archive import load_archive
from agents.models.lagrangian import LagrangianHONU
from agents.models.mechanism import MechanismHONU
from agents.models.tanks import TankCascadeHONU
from agents.units.honu import HONU, unit_classes


def loaders() -> dict[str, Any]:
    """Class name -> the class whose ``load`` reads it (HONU reads all its subclasses)."""
    # built per call: a subclass of HONU defined after this import is found too
    return {
        **{c.__name__: HONU for c in unit_classes()},
        MechanismHONU.__name__: MechanismHONU,
        LagrangianHONU.__name__: LagrangianHONU,
        TankCascadeHONU.__name__: TankCascadeHONU,
    }


def load_model(path: str | os.PathLike) -> Any:
    """The model saved at ``path`` by any model's ``save``; a foreign file: ``ValueError``."""
    meta, _ = load_archive(path)
    name, known = meta.get("class"), loaders()
    if name not in known:
        raise ValueError(f"{str(path)!r} holds a {name!r}, not a model of {sorted(known)}")
    return known[name].load(path)
