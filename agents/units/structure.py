"""What a HONU is without its weights: the regressor layout, the output map, the scaling.

:class:`HonuStructure` is stateless and public: the unit, its fit and the vector
identifier's batched engine all read it, so none needs the unit's private members.
Scaling: ``z = (v - mean) / std`` inward, ``v = z std + mean`` outward (:func:`inward`,
:func:`outward`), per channel, fitted by :func:`fit_scaling` on the training data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.maths.regressors import Lags


def inward(v: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """``(v - mean) / std``: physical values to the unit's normalized coordinates."""
    return (v - mean) / std


def outward(z: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """``z std + mean``: normalized values back to physical units."""
    return z * std + mean


def scaled_inputs(scaling: dict | None, u: np.ndarray) -> np.ndarray:
    """Inputs in a unit's coordinates: ``(u - u_mean) / u_std`` (None: unchanged)."""
    return u if scaling is None else inward(u, scaling["u_mean"], scaling["u_std"])


def scaled_outputs(scaling: dict | None, y: np.ndarray) -> np.ndarray:
    """Outputs in a unit's coordinates: ``(y - y_mean) / y_std`` (None: unchanged)."""
    return y if scaling is None else inward(y, scaling["y_mean"], scaling["y_std"])


def physical_outputs(scaling: dict | None, z: np.ndarray) -> np.ndarray:
    """Outputs back in physical units: ``z y_std + y_mean`` (None: unchanged)."""
    return z if scaling is None else outward(z, scaling["y_mean"], scaling["y_std"])


def fit_scaling(recs: list) -> dict[str, np.ndarray]:
    """The mean and standard deviation of every input and output channel of ``recs``.

    A channel's std is taken of the values divided by their peak (so huge values do not
    square to inf); a constant channel gets std 1.
    """

    def stats(a: np.ndarray):
        peak = np.max(np.abs(a), axis=0)
        peak = np.where(peak > 0, peak, 1.0)
        std = np.std(a / peak, axis=0) * peak
        return np.mean(a, axis=0), np.where(std > 0, std, 1.0)

    (u_mean, u_std) = stats(np.vstack([u for u, _ in recs]))
    (y_mean, y_std) = stats(np.vstack([y for _, y in recs]))
    return {"u_mean": u_mean, "u_std": u_std, "y_mean": y_mean, "y_std": y_std}


@dataclass(frozen=True)
class HonuStructure:
    """A HONU's structure: ``y(k+1) = outward(W basis(x_k))`` with ``x_k`` laid out by ``lags``.

    Attributes
    ----------
    lags : Lags
        The regressor layout ``x_k = [1, y(k..k-ny+1), u(k..k-nu+1)]``.
    basis : output map
        ``features(X)`` (N, l) and ``step``; ``linear`` when the output is ``W . phi``.
    scaling : dict or None
        ``u_mean, u_std, y_mean, y_std`` (None: no normalization).
    dtype : numpy dtype
        The weights' type (real or complex).
    """

    lags: Lags
    basis: Any
    scaling: dict[str, np.ndarray] | None
    dtype: Any

    def inward_u(self, u: np.ndarray) -> np.ndarray:
        """Inputs in the unit's coordinates (:func:`scaled_inputs`)."""
        return scaled_inputs(self.scaling, u)

    def inward_y(self, y: np.ndarray) -> np.ndarray:
        """Outputs in the unit's coordinates (:func:`scaled_outputs`)."""
        return scaled_outputs(self.scaling, y)

    def outward(self, z: np.ndarray) -> np.ndarray:
        """Outputs back in physical units (:func:`physical_outputs`)."""
        return physical_outputs(self.scaling, z)
