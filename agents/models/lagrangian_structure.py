"""What the consistent mechanism's helper modules read and set of the model.

:class:`Consistent` is the part of :class:`agents.LagrangianHONU` that its training,
screening, refinement and observer modules use, declared here so that they take it
explicitly and never import the class (no import circle).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class Consistent(Protocol):
    """The members of a consistent mechanism its helper modules use."""

    dt: float
    outputs: str
    max_lag: int
    n_joints: int
    n_inputs: int
    n_outputs: int
    n_states: int
    terms: Any  # agents.models.lagrangian_terms.LagrangianTerms
    theta: np.ndarray | None
    fixed: int
    coulomb: Any
    coulomb_scale: float | None
    actuator_lag: Any
    lag: float | None
    noise_std: np.ndarray | None
    process_noise: np.ndarray | None
    angle_scale: np.ndarray | None
    velocity_scale: np.ndarray | None
    terms_for: Any  # (n_joints, n_inputs) -> the terms of such a model
    use_terms: Any  # take terms as the model's structure
    set_theta: Any  # take parameters (and refresh what depends on them)
    simulate: Any  # the protocol's simulate
    kernel_model: Any  # the compiled kernels' view of the model
    steps_for: Any  # RK4 substeps of a sample
    steps: Any  # the compiled steps of the state
    filter_matrices: Any  # the observer's noise matrices
