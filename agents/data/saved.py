"""Load any saved model: the class named in the file picks the loader (one read).

Every model class registers itself (:func:`agents.core.archive.saved_model`); importing
the model modules here makes sure each has.
"""

from __future__ import annotations

import os
from typing import Any

# the model modules: importing them registers their classes
import agents.models.mechanism  # noqa: F401
import agents.models.tanks  # noqa: F401
import agents.units.complex  # noqa: F401
import agents.units.sinusoidal  # noqa: F401
from agents.core.archive import SAVED_MODELS, load_saved


def loaders() -> dict[str, type]:
    """Class name -> the registered class whose ``from_archive`` reads its files."""
    return dict(SAVED_MODELS)


def load_model(path: str | os.PathLike) -> Any:
    """The model saved at ``path`` by any model's ``save``; a foreign file: ``ValueError``."""
    return load_saved(path)
