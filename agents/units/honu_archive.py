"""What a HONU file holds: its settings, weights, scaling and online learner's state.

Written by :meth:`agents.HONU.save` through the one archive (:mod:`agents.core.archive`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.core.version import __version__
from agents.learners.online import ONLINE_LEARNERS


def unit_meta(unit: Any) -> dict[str, Any]:
    """The JSON metadata of a unit: class, version, structure, its learner's settings."""
    meta: dict[str, Any] = {
        "class": type(unit).__name__,
        "package_version": __version__,
        "order": unit.order,
        "ny": unit.ny,
        "nu": unit.nu,
        "n_inputs": unit.lags.n_in,
        "n_outputs": unit.lags.n_out,
        "normalize": unit.normalize,
    }
    if unit.learner is not None:
        meta["learner"] = {
            "class": type(unit.learner).__name__,
            "hyperparameters": unit.learner.hyperparameters(),
            "n_updates": unit.learner.n_updates,
            "n_refused": unit.learner.n_refused,
        }
    return meta


def unit_arrays(unit: Any) -> dict[str, np.ndarray]:
    """The arrays of a unit: weights, scaling statistics, its learner's state."""
    arrays = {"weights": unit.weights}
    if unit.scaling is not None:
        arrays.update({f"scaling_{k}": v for k, v in unit.scaling.items()})
    if unit.learner is not None:
        arrays.update({f"learner_{k}": v for k, v in unit.learner.state.items()})
    return arrays


def restore_arrays(unit: Any, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Give a unit built from ``meta`` its saved weights, scaling and learner."""
    unit.weights = arrays["weights"]
    if any(k.startswith("scaling_") for k in arrays):
        unit.scaling = {k[8:]: arrays[k] for k in arrays if k.startswith("scaling_")}
    if "learner" in meta:
        spec = meta["learner"]
        learner = ONLINE_LEARNERS[spec["class"]](**spec["hyperparameters"])
        learner.state = {k[8:]: arrays[k] for k in arrays if k.startswith("learner_")}
        learner.n_updates, learner.n_refused = spec["n_updates"], spec["n_refused"]
        learner.shape = unit.weights.shape
        unit.learner = learner
