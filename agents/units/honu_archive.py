"""What a HONU file holds: its settings, weights, scaling and online learner's state.

Written by :meth:`agents.HONU.save` through the one archive (:mod:`agents.core.archive`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.core.checks import check_array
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


def check_counts(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Refuse lag and channel counts the file's weights cannot hold, before allocating.

    Every unit has at least one weight per regressor entry (its linear terms), so
    ``1 + ny n_out + nu n_in`` cannot exceed the saved weights per output.
    """
    counts = {k: meta.get(k) for k in ("order", "ny", "nu", "n_inputs", "n_outputs")}
    for name, value in counts.items():
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ValueError(f"{name} must be a count, got {value!r}")
    weights = arrays.get("weights")
    if weights is None or weights.ndim != 2 or weights.shape[0] != counts["n_outputs"]:
        raise ValueError(
            f"the weights must be ({counts['n_outputs']}, l), got "
            f"{None if weights is None else weights.shape}"
        )
    entries = 1 + counts["ny"] * counts["n_outputs"] + counts["nu"] * counts["n_inputs"]
    if entries > weights.shape[1] + 2 * counts["n_outputs"]:  # angle units: sin and cos
        raise ValueError(
            f"ny={counts['ny']}, nu={counts['nu']} need {entries} regressor entries, more "
            f"than the {weights.shape[1]} saved weights per output"
        )


def restore_arrays(unit: Any, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Give a unit built from ``meta`` its saved weights, scaling and learner, all checked."""
    unit.weights = arrays["weights"]
    if any(k.startswith("scaling_") for k in arrays):
        scaling = {k[8:]: arrays[k] for k in arrays if k.startswith("scaling_")}
        widths = {"u": unit.lags.n_in, "y": unit.lags.n_out}
        for key in ("u_mean", "u_std", "y_mean", "y_std"):
            a = scaling.get(key)
            if a is None:
                raise ValueError(f"scaling {key} is missing")
            # a real unit's scaling is real: a complex one made its free run complex
            scaling[key] = a = check_array(
                f"scaling {key}", a, (widths[key[0]],), unit.weights.dtype
            )
            if key.endswith("std") and np.any(np.real(a) <= 0):
                raise ValueError(f"scaling {key} must be positive, got {a}")
        unit.scaling = scaling
    if "learner" in meta:
        spec = meta["learner"]
        learner = ONLINE_LEARNERS[spec["class"]](**spec["hyperparameters"])
        state = {k[8:]: arrays[k] for k in arrays if k.startswith("learner_")}
        learner.restore_state(state, unit.weights.shape, unit.weights.dtype)
        learner.n_updates, learner.n_refused = spec["n_updates"], spec["n_refused"]
        unit.learner = learner
