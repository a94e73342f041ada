"""The result object every learner returns."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(repr=False)
class FitResult:
    """Outcome of a fit, batch or online.

    Attributes
    ----------
    theta : ndarray, shape (P,)
        Final flattened weights (``W.ravel()``, output by output).
    loss : list of float
        Batch: mean squared error of the fitted objective before the first epoch and
        after each epoch. Online: the mean squared a-priori error of each pass.
    thetas : list of ndarray
        Weights before the first epoch and after each epoch.
    status : str
        ``"converged"``, ``"max_epochs"``, ``"completed"`` (online passes done) or
        ``"diverged"``.
    message : str
        Why it stopped.
    n_epochs : int
        Epochs (batch iterations or online passes).
    seconds : float
        Wall time.
    learners : list of str
        The learners that ran, in order, with their epoch counts.
    errors : ndarray or None
        Online only: the a-priori error of every update of the last pass, (M, n_out).
    n_refused : int
        Online only: updates refused by the divergence guard.
    mode : str
        ``"static"`` or ``"dynamic"``.
    support : ndarray of bool or None
        Sparse fits: which of ``theta`` are kept (the others are zero).
    """

    theta: np.ndarray
    loss: list[float] = field(default_factory=list)
    thetas: list[np.ndarray] = field(default_factory=list)
    status: str = "max_epochs"
    message: str = ""
    n_epochs: int = 0
    seconds: float = 0.0
    learners: list[str] = field(default_factory=list)
    errors: np.ndarray | None = None
    n_refused: int = 0
    mode: str = "static"
    support: np.ndarray | None = None

    def but(self, **changes: Any) -> FitResult:
        """A copy with ``changes`` (a finished result is not patched on its way up)."""
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        """One line: status, epochs, last loss, seconds, size (the arrays stay attributes)."""
        loss = f"{self.loss[-1]:.4g}" if self.loss else "none"
        return (
            f"FitResult(status={self.status!r}, mode={self.mode!r}, n_epochs={self.n_epochs}, "
            f"loss={loss}, seconds={self.seconds:.3g}, n_weights={np.size(self.theta)})"
        )

    def weights_history(self, n_out: int) -> np.ndarray:
        """Weights per epoch, shape (n_epochs + 1, n_out, l): the thesis's weight plots."""
        return np.stack(self.thetas).reshape(len(self.thetas), n_out, -1)
