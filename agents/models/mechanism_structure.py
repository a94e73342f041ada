"""What the mechanism's fit, weak-form and stream modules read of a mechanism model.

:class:`Mechanism` is the structural part of :class:`agents.MechanismHONU` (its sampling,
its feature maps and names, its parameter layout and smoothing), declared here so that
the helper modules take it explicitly and never import the class (no import circle).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from agents.maths.polynomial import col


def angle_base(q: np.ndarray) -> np.ndarray:
    """``[1, sin q, cos q]`` of angles (B, n): the input of every trigonometric HONU."""
    return np.concatenate([np.ones(q.shape[:-1] + (1,)), np.sin(q), np.cos(q)], axis=-1)


def trig_col(base: np.ndarray, degree: int) -> np.ndarray:
    """``col^r`` of ``base = [1, ...]``; degree 0: the constant alone.

    ``col^1(x) = x`` is returned as it is: no call and no copy on the hot path.
    """
    if degree > 1:
        return col(base, degree)
    return base if degree == 1 else base[..., :1]


class Mechanism(Protocol):
    """The members of a mechanism model its fitting helpers use."""

    dt: float
    mass_degree: int
    stencil: int
    coulomb: Any
    coulomb_scale: float | None
    actuator_lag: Any
    lag: float | None
    support: Any
    # the stream and the runs (agents.models.mechanism_stream)
    outputs: str
    stencil_order: int
    mass: np.ndarray | None
    gain: np.ndarray | None
    parameters: np.ndarray
    advance: Any  # (q, v, u) -> the state one sample later, batched
    free_run: Any  # (q0, v0, u, limit) -> the compiled free run of the angles
    shoot_velocity: Any  # (q0, q1, u) -> the velocity that joins two angle samples
    angles_of: Any  # the angles of output samples
    observe: Any  # the protocol's observe

    def bias_features(self, base: np.ndarray, v: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The gravity, spring and friction features of a state."""
        ...

    def term_name_lists(self, n: int) -> tuple[list[str], list[str]]:
        """The mass and bias feature names for ``n`` joints."""
        ...

    def sizes(self, n: int, n_in: int) -> tuple[int, int, int]:
        """Mass features, bias features, parameters for ``n`` joints and ``n_in`` inputs."""
        ...

    def smooth(self, y: np.ndarray, deriv: int) -> np.ndarray:
        """The angles (deriv 0), velocities (1) or accelerations (2) by the stencil."""
        ...

    def torques(self, u: np.ndarray) -> np.ndarray:
        """The torques the inputs apply (after the actuator lag)."""
        ...

    def design(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The inverse-dynamics design rows of a record."""
        ...

    def set_weights(self, weights: np.ndarray) -> None:
        """Set the weights ``(n, p)`` of a fit."""
        ...
