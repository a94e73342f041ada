"""Batch learners: Levenberg-Marquardt and conjugate gradient (SPEC section 3).

One front door, :func:`fit_batch`, validates the problem and runs the learners in order
(the thesis runs L-M for some epochs, then CG); every learner returns the same
:class:`agents.results.FitResult` (weights, loss and weights per epoch, status, message).

A problem supplies, for flattened weights ``theta`` (P,):
``loss(theta)`` (half the sum of squared errors, ``inf`` after a divergence) and
``normal_equations(theta) -> (loss, A, b)`` with ``A = J^H J`` and ``b = J^H e``, J the
Jacobian of the predictions and e the errors. :class:`StaticProblem` has a constant J
(``col^r`` of the measured regressors), so A is computed once; the dynamic problem in
:mod:`agents.units` recomputes J by the recurrent recursion.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

import numpy as np
import scipy.linalg

from agents.results import FitResult


class Problem(Protocol):
    """What a batch learner needs of a least-squares problem."""

    n_residuals: int

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared errors at ``theta``."""

    def normal_equations(self, theta: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """``(loss, J^H J, J^H e)`` at ``theta``."""


def _solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``a x = b`` for Hermitian positive (semi)definite ``a``: Cholesky, else lstsq."""
    try:
        return scipy.linalg.cho_solve(scipy.linalg.cho_factor(a, check_finite=False), b)
    except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
        return np.linalg.lstsq(a, b, rcond=None)[0]


def _check_int(name: str, value: Any, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _check_positive(name: str, value: Any) -> float:
    if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


class LevenbergMarquardt:
    """Levenberg-Marquardt, thesis eq 52-54: ``dw = (J^H J + I / mu)^{-1} J^H e``.

    mu grows by ``mu_grow`` after a step that lowers the loss (towards Gauss-Newton) and
    shrinks by ``mu_shrink`` after one that does not (towards short gradient steps); a
    step that raises the loss is never accepted. The linear system is solved by Cholesky.

    Parameters
    ----------
    max_epochs : int
        Accepted steps at most.
    mu : float
        Initial mu (large: Gauss-Newton; one step with large mu on a static unit is the
        least-squares solution).
    mu_grow, mu_shrink : float
        Factors applied to mu after success and failure.
    max_tries : int
        Rejected trial steps per epoch before it stops (no step lowers the loss).
    tol : float
        Stop when an epoch lowers the loss by less than ``tol`` times the loss.
    ridge : float
        Tikhonov term ``ridge * ||theta||^2 / 2`` added to the loss (0: none).
    """

    def __init__(
        self,
        max_epochs: int = 100,
        mu: float = 1.0,
        mu_grow: float = 10.0,
        mu_shrink: float = 0.1,
        max_tries: int = 12,
        tol: float = 1e-10,
        ridge: float = 0.0,
    ) -> None:
        self.max_epochs = _check_int("max_epochs", max_epochs)
        self.mu = _check_positive("mu", mu)
        self.mu_grow = _check_positive("mu_grow", mu_grow)
        self.mu_shrink = _check_positive("mu_shrink", mu_shrink)
        if self.mu_grow < 1 or self.mu_shrink >= 1:
            raise ValueError(f"need mu_grow >= 1 and mu_shrink < 1, got {mu_grow}, {mu_shrink}")
        self.max_tries = _check_int("max_tries", max_tries)
        self.tol = float(tol)
        if ridge < 0 or not np.isfinite(ridge):
            raise ValueError(f"ridge must be a finite number >= 0, got {ridge!r}")
        self.ridge = float(ridge)

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments."""
        keys = ("max_epochs", "mu", "mu_grow", "mu_shrink", "max_tries", "tol", "ridge")
        return {k: getattr(self, k) for k in keys}

    def _loss(self, problem: Problem, theta: np.ndarray) -> float:
        return problem.loss(theta) + 0.5 * self.ridge * float(np.sum(np.abs(theta) ** 2))

    def run(self, problem: Problem, theta: np.ndarray, result: FitResult) -> None:
        """Run epochs from ``theta``, appending to ``result``."""
        mu = self.mu
        epochs = 0
        loss, a, b = problem.normal_equations(theta)
        eye = np.eye(theta.size)
        if self.ridge:
            loss += 0.5 * self.ridge * float(np.sum(np.abs(theta) ** 2))
        while epochs < self.max_epochs:
            if self.ridge:
                a_r, b_r = a + self.ridge * eye, b - self.ridge * theta
            else:
                a_r, b_r = a, b
            for _ in range(self.max_tries):
                # dw = (J^H J + I / mu)^{-1} J^H e
                step = _solve_spd(a_r + eye / mu, b_r)
                trial = theta + step
                new_loss = self._loss(problem, trial) if np.all(np.isfinite(trial)) else np.inf
                if new_loss < loss:
                    break
                mu *= self.mu_shrink
            else:
                result.status = "converged"
                result.message = f"L-M: no step lowers the loss after {self.max_tries} tries"
                break
            mu *= self.mu_grow
            theta, improvement = trial, loss - new_loss
            epochs += 1
            result.thetas.append(theta.copy())
            result.loss.append(2.0 * new_loss / problem.n_residuals)
            if improvement <= self.tol * new_loss:
                loss = new_loss
                result.status = "converged"
                result.message = f"L-M: relative improvement below tol={self.tol}"
                break
            loss, a, b = problem.normal_equations(theta)
            if self.ridge:
                loss += 0.5 * self.ridge * float(np.sum(np.abs(theta) ** 2))
        else:
            result.status = "max_epochs"
            result.message = f"L-M: reached max_epochs={self.max_epochs}"
        result.theta = theta
        result.n_epochs += epochs
        result.learners.append(f"LevenbergMarquardt({epochs} epochs)")


class ConjugateGradient:
    """Conjugate gradient on the normal equations ``A w = b`` (thesis eq 55-58).

    ``A = colX^H colX``, ``b = colX^H y`` (SPEC erratum: eq 58 drops y). One epoch is
    one CG iteration: ``alpha = r.r / p.Ap``, ``w += alpha p``, ``r -= alpha A p``,
    ``beta = r'.r' / r.r``, ``p = r' + beta p``. Only for units linear in their weights
    fitted on one-step errors (static mode).

    Parameters
    ----------
    max_epochs : int
        Iterations at most (exact arithmetic converges in P).
    tol : float
        Stop when ``||r|| <= tol ||b||``.
    """

    requires_linear = True

    def __init__(self, max_epochs: int = 100, tol: float = 1e-10) -> None:
        self.max_epochs = _check_int("max_epochs", max_epochs)
        self.tol = _check_positive("tol", tol)

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments."""
        return {"max_epochs": self.max_epochs, "tol": self.tol}

    def run(self, problem: Problem, theta: np.ndarray, result: FitResult) -> None:
        """Run CG iterations from ``theta``, appending to ``result``."""
        if not getattr(problem, "linear", False):
            raise ValueError(
                "ConjugateGradient solves the normal equations of a unit linear in its "
                "weights on one-step errors; use mode='static' or LevenbergMarquardt"
            )
        _, a, _ = problem.normal_equations(theta)
        b = problem.rhs
        r = b - a @ theta
        p = r.copy()
        rr = np.vdot(r, r).real
        b_norm = np.sqrt(np.vdot(b, b).real)
        epochs = 0
        result.status, result.message = "max_epochs", f"CG: reached max_epochs={self.max_epochs}"
        for _ in range(self.max_epochs):
            if np.sqrt(rr) <= self.tol * b_norm:
                result.status, result.message = "converged", f"CG: ||r|| <= {self.tol} ||b||"
                break
            ap = a @ p
            alpha = rr / np.vdot(p, ap).real
            theta = theta + alpha * p
            r = r - alpha * ap
            rr_new = np.vdot(r, r).real
            p = r + (rr_new / rr) * p
            rr = rr_new
            epochs += 1
            result.thetas.append(theta.copy())
            result.loss.append(2.0 * problem.loss(theta) / problem.n_residuals)
        result.theta = theta
        result.n_epochs += epochs
        result.learners.append(f"ConjugateGradient({epochs} epochs)")


BATCH_LEARNERS = {cls.__name__: cls for cls in (LevenbergMarquardt, ConjugateGradient)}


def fit_batch(problem: Problem, theta0: np.ndarray, learners: list) -> FitResult:
    """Run batch ``learners`` in order from ``theta0`` on ``problem``.

    Validates the start and the problem's shapes first; returns one :class:`FitResult`
    whose history spans all learners.
    """
    theta0 = np.asarray(theta0)
    if theta0.ndim != 1 or not np.all(np.isfinite(theta0)):
        raise ValueError(f"theta0 must be a finite vector, got shape {theta0.shape}")
    for learner in learners:
        if not isinstance(learner, tuple(BATCH_LEARNERS.values())):
            raise TypeError(
                f"batch learners must be LevenbergMarquardt or ConjugateGradient, "
                f"got {type(learner).__name__}"
            )
    start = time.perf_counter()
    loss0 = problem.loss(theta0)
    result = FitResult(theta=theta0.copy(), loss=[2.0 * loss0 / problem.n_residuals])
    result.thetas.append(theta0.copy())
    for learner in learners:
        learner.run(problem, result.theta, result)
    if not np.isfinite(result.loss[-1]):
        result.status, result.message = "diverged", "the loss is not finite"
    result.seconds = time.perf_counter() - start
    return result


class StaticProblem:
    """One-step (series-parallel) least squares of a unit linear in its weights.

    ``yhat = Phi W^T`` with ``Phi = col^r(X)`` (M, l) and ``W`` (n_out, l); the Jacobian
    is block-diagonal with the constant block Phi, so ``A = I_{n_out} (x) Phi^H Phi`` is
    computed once.
    """

    linear = True

    def __init__(self, phi: np.ndarray, targets: np.ndarray) -> None:
        self.phi = phi
        self.targets = targets  # (M, n_out)
        self.n_out, self.n_w = targets.shape[1], phi.shape[1]
        self.n_residuals = targets.size
        gram = phi.conj().T @ phi
        self._a = np.kron(np.eye(self.n_out), gram) if self.n_out > 1 else gram
        # b = colX^H y, per output, flattened like theta = W.ravel()
        self.rhs = (phi.conj().T @ targets).T.ravel()

    def _errors(self, theta: np.ndarray) -> np.ndarray:
        return self.targets - self.phi @ theta.reshape(self.n_out, self.n_w).T

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared one-step errors."""
        return 0.5 * float(np.sum(np.abs(self._errors(theta)) ** 2))

    def normal_equations(self, theta: np.ndarray):
        """``(loss, Phi^H Phi (block), Phi^H e)``."""
        e = self._errors(theta)
        b = (self.phi.conj().T @ e).T.ravel()
        return 0.5 * float(np.sum(np.abs(e) ** 2)), self._a, b
