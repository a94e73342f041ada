"""Batch learners: Levenberg-Marquardt and conjugate gradient (docs/equations.md section 3).

One front door, :func:`agents.learners.front.fit_batch`, validates the problem and runs
the learners in order (the thesis runs L-M for some epochs, then CG); every learner returns the same
:class:`agents.core.results.FitResult` (weights, loss and weights per epoch, status, message).

A problem supplies, for flattened weights ``theta`` (P,):
``loss(theta)`` (half the sum of squared errors, ``inf`` after a divergence) and
``normal_equations(theta) -> (loss, A, b)`` with ``A = J^H J`` and ``b = J^H e``, J the
Jacobian of the predictions and e the errors. :class:`StaticProblem` has a constant J
(``col^r`` of the measured regressors), factored once, and solves the damped step itself
(``damped_step``); the dynamic problem in :mod:`agents.units.fitting` recomputes J by the
recurrent recursion each epoch.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from agents.core.checks import check_int, check_positive
from agents.core.progress import Progress
from agents.core.results import FitResult
from agents.core.threads import SMALL_PROBLEM, one_blas_thread


class Problem:
    """Everything a batch learner reads of a least-squares problem (the base of every one).

    Every problem gives ``n_residuals``, :meth:`loss` and :meth:`normal_equations`. The
    rest has defaults here, so that a learner reads it and never probes for it:

    - ``target_energy``: ``1/2 sum |y|^2``; a loss below 1e-24 of it is exact to rounding.
    - ``linear``, ``phi``, ``targets``: a problem ``phi W^T = targets`` linear in its
      weights (the sparse learners and conjugate gradient need it).
    - ``solves_steps``: the problem solves its own damped step (:meth:`damped_step`,
      :meth:`max_curvature`; the static problem's factored design).
    - :meth:`separable`: the parts of a problem linear in some of its parameters (the
      ECV-HONU's, for variable projection), else None.
    """

    n_residuals: int
    target_energy: float = 0.0
    linear: bool = False
    phi: np.ndarray | None = None
    targets: np.ndarray | None = None
    solves_steps: bool = False

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared errors at ``theta``."""
        raise NotImplementedError

    def normal_equations(self, theta: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """``(loss, J^H J, J^H e)`` at ``theta``."""
        raise NotImplementedError

    def damped_step(self, theta: np.ndarray, damping: float, ridge: float = 0.0) -> np.ndarray:
        """The L-M step ``(J^H J + (ridge + damping) I)^-1 (J^H e - ridge theta)``."""
        raise NotImplementedError

    def max_curvature(self) -> float:
        """The largest diagonal entry of ``J^H J`` (solves_steps)."""
        raise NotImplementedError

    def separable(self) -> tuple | None:
        """``(phi, targets, shift, n_poly)`` of a separable problem (variable projection)."""
        return None


class BatchedDifferences(Problem):
    """Base of problems whose loss run also carries its forward-difference Jacobian.

    A subclass defines ``normal_equations_at(theta)``: ``(loss, J^H J, J^H e)``, or
    ``(inf, None, None)`` when the run is not finite. A batched simulation costs per step,
    not per parameter set, so :meth:`loss` computes the normal equations too and keeps
    them: an accepted L-M trial needs no second run.
    """

    _last: tuple | None = None
    diverged_message = "the free run is not finite at the current parameters"

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared errors; inf if the run is not finite."""
        return self._evaluate(theta)[0]

    def normal_equations(self, theta: np.ndarray):
        """``(loss, J^H J, J^H e)``; FloatingPointError if the run is not finite."""
        loss, a, b = self._evaluate(theta)
        if a is None:
            raise FloatingPointError(self.diverged_message)
        return loss, a, b

    def forget(self) -> None:
        """Drop the kept evaluation (after a change the parameter vector does not show)."""
        self._last = None

    def _evaluate(self, theta: np.ndarray):
        if self._last is not None and np.array_equal(self._last[0], theta):
            return self._last[1]
        out = self.normal_equations_at(theta)
        self._last = (theta.copy(), out)
        return out


def _solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``a x = b`` for Hermitian positive (semi)definite ``a``: Cholesky, else lstsq."""
    try:
        return scipy.linalg.cho_solve(scipy.linalg.cho_factor(a, check_finite=False), b)
    except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
        return np.linalg.lstsq(a, b, rcond=None)[0]


class LevenbergMarquardt:
    """Levenberg-Marquardt, thesis eq 52-54: ``dw = (J^H J + I / mu)^{-1} J^H e``.

    mu grows by ``mu_grow`` after a step that lowers the loss (towards Gauss-Newton) and
    shrinks by ``mu_shrink`` after one that does not (towards short gradient steps); a
    step that raises the loss is never accepted. The damped system is solved by
    Cholesky, never by inversion; for a unit linear in its weights (static mode) J is
    constant, so ``J^H J`` is factored once (eigendecomposition) and every epoch costs
    O(P^2).

    Parameters
    ----------
    max_epochs : int
        Accepted steps at most.
    mu : float or None
        Initial mu. None (default): ``1e3 / max(diag(J^H J))``, i.e. damping of 1e-3 of
        the largest curvature (Marquardt's scale). One step with a large mu on a static
        unit is the least-squares solution.
    mu_grow, mu_shrink : float
        Factors applied to mu after success and failure.
    max_tries : int
        Rejected trial steps per epoch before it stops (no step lowers the loss).
    tol : float
        Stop when an epoch lowers the loss by less than ``tol`` times the loss.
    ridge : float
        Tikhonov term ``ridge * ||theta||^2 / 2`` added to the loss (0: none).
    progress : bool
        Show a bar of the epochs (tqdm) once a fit has run for 2 s; False: never.
    """

    def __init__(
        self,
        max_epochs: int = 100,
        mu: float | None = None,
        mu_grow: float = 10.0,
        mu_shrink: float = 0.1,
        max_tries: int = 12,
        tol: float = 1e-10,
        ridge: float = 0.0,
        progress: bool = True,
    ) -> None:
        self.max_epochs = check_int("max_epochs", max_epochs)
        self.mu = None if mu is None else check_positive("mu", mu)
        self.mu_grow = check_positive("mu_grow", mu_grow)
        self.mu_shrink = check_positive("mu_shrink", mu_shrink)
        if self.mu_grow < 1 or self.mu_shrink >= 1:
            raise ValueError(f"need mu_grow >= 1 and mu_shrink < 1, got {mu_grow}, {mu_shrink}")
        self.max_tries = check_int("max_tries", max_tries)
        self.progress = bool(progress)  # a bar once a fit has run 2 s (tqdm)
        self.tol = float(tol)
        if not (isinstance(ridge, (int, float)) and np.isfinite(ridge) and ridge >= 0):
            raise ValueError(f"ridge must be a finite number >= 0, got {ridge!r}")
        self.ridge = float(ridge)
        self.last_mu: float | None = None

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments."""
        keys = ("max_epochs", "mu", "mu_grow", "mu_shrink", "max_tries", "tol", "ridge", "progress")
        return {k: getattr(self, k) for k in keys}

    def _objective(self, problem: Problem, theta: np.ndarray):
        """``(loss, A, b)`` of the objective, ridge included (None, None for a linear problem)."""
        if problem.solves_steps:
            return self._trial_loss(problem, theta), None, None
        loss, a, b = problem.normal_equations(theta)
        if self.ridge:
            loss += 0.5 * self.ridge * float(np.sum(np.abs(theta) ** 2))
            b = b - self.ridge * theta
        return loss, a, b

    def _trial_loss(self, problem: Problem, theta: np.ndarray) -> float:
        if not np.all(np.isfinite(theta)):
            return np.inf
        return problem.loss(theta) + 0.5 * self.ridge * float(np.sum(np.abs(theta) ** 2))

    def _step(self, problem: Problem, theta, a, b, damping: float) -> np.ndarray:
        """Solve ``(A + (ridge + damping) I) dw = b`` (the problem's own solver if it has one)."""
        if problem.solves_steps:
            return problem.damped_step(theta, damping, self.ridge)
        return _solve_spd(a + (self.ridge + damping) * np.eye(b.size), b)

    def run(self, problem: Problem, theta: np.ndarray, result: FitResult) -> None:
        """Run epochs from ``theta``, appending to ``result``."""
        loss, a, b = self._objective(problem, theta)
        if self.mu is not None:
            mu = self.mu
        else:
            curvature = (
                problem.max_curvature()
                if problem.solves_steps
                else float(np.max(np.abs(np.diag(a))))
            )
            mu = 1e3 / max(curvature, 1e-300)
        epochs = 0
        result.status = "max_epochs"
        result.message = f"L-M: reached max_epochs={self.max_epochs}"
        bar = Progress(self.max_epochs, self.progress, desc="L-M epochs", delay=2.0)
        while epochs < self.max_epochs:
            for _ in range(self.max_tries):
                # dw = (J^H J + I / mu)^{-1} J^H e
                trial = theta + self._step(problem, theta, a, b, 1.0 / mu)
                new_loss = self._trial_loss(problem, trial)
                if new_loss < loss:
                    break
                mu *= self.mu_shrink
            else:
                result.status = "converged"
                result.message = f"L-M: no step lowers the loss after {self.max_tries} tries"
                break
            mu *= self.mu_grow
            improvement = loss - new_loss
            theta = trial
            epochs += 1
            result.thetas.append(theta.copy())
            result.loss.append(2.0 * new_loss / problem.n_residuals)
            bar.step(f"loss {result.loss[-1]:.3g}")
            if improvement <= self.tol * new_loss:
                result.status = "converged"
                result.message = f"L-M: relative improvement below tol={self.tol}"
                break
            if new_loss <= 1e-24 * problem.target_energy:
                result.status = "converged"
                result.message = "L-M: the fit is exact to rounding"
                break
            loss, a, b = self._objective(problem, theta)
        bar.close()
        result.theta = theta
        result.n_epochs += epochs
        result.learners.append(f"LevenbergMarquardt({epochs} epochs)")
        self.last_mu = mu  # where the damping ended: a later run may continue from it


class ConjugateGradient:
    """Conjugate gradient on the normal equations ``A w = b`` (thesis eq 55-58).

    ``A = colX^H colX``, ``b = colX^H y`` (erratum, docs/equations.md: eq 58 drops y). One epoch is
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
        self.max_epochs = check_int("max_epochs", max_epochs)
        self.tol = check_positive("tol", tol)

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments."""
        return {"max_epochs": self.max_epochs, "tol": self.tol}

    def run(self, problem: Problem, theta: np.ndarray, result: FitResult) -> None:
        """Run CG iterations from ``theta``, appending to ``result``."""
        if not problem.linear:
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


class StaticProblem(Problem):
    """One-step (series-parallel) least squares of a unit linear in its weights.

    ``yhat = Phi W^T`` with ``Phi = col^r(X)`` (M, l) and ``W`` (n_out, l). The Jacobian
    is the constant block Phi (the same for every output), so it is factored once: a
    Householder QR of ``[Phi | Y]`` gives ``R``, ``Q^H Y`` and the unreachable residual,
    and an SVD of the small ``R = U S V^H`` finishes it. In the rotated weights
    ``z = V^H w`` the loss is ``1/2 (||y_perp||^2 + ||beta - S z||^2)`` with
    ``beta = U^H Q^H y``, and the damped L-M step is diagonal,
    ``dz = S (beta - S z) / (S^2 + damping)``, so each epoch costs O(l^2 n_out). Working on
    Phi rather than ``Phi^H Phi`` keeps the precision of ``lstsq`` (the Gram matrix squares
    the condition number). Singular values below ``eps max(M, l) S_max`` count as zero,
    as in ``numpy.linalg.lstsq``.
    """

    linear = True
    solves_steps = True

    def __init__(self, phi: np.ndarray, targets: np.ndarray) -> None:
        self.phi = phi
        self.targets = targets  # (M, n_out)
        self.n_out, self.n_w = targets.shape[1], phi.shape[1]
        self.n_residuals = targets.size
        self.target_energy = 0.5 * float(np.sum(np.abs(targets) ** 2))
        augmented = np.empty(
            (phi.shape[0], self.n_w + self.n_out), dtype=np.result_type(phi, targets), order="F"
        )
        augmented[:, : self.n_w], augmented[:, self.n_w :] = phi, targets
        # scipy's LAPACK for both factorizations, a small one on one BLAS thread: threads
        # on a shared machine cost it 2-40x (agents.core.threads)
        with one_blas_thread(augmented.size < SMALL_PROBLEM):
            (r_full,) = scipy.linalg.qr(augmented, mode="r", overwrite_a=True, check_finite=False)
            r_full = np.triu(r_full[: self.n_w + self.n_out])
            u_r, sv, vh = scipy.linalg.svd(r_full[: self.n_w, : self.n_w], check_finite=False)
        cutoff = np.finfo(float).eps * max(phi.shape) * (sv[0] if sv.size else 0.0)
        self.sv = np.where(sv > cutoff, sv, 0.0)
        self.v = vh.conj().T  # (l, l)
        self.beta = u_r.conj().T @ r_full[: self.n_w, self.n_w :]  # U^H Q^H y, (l, n_out)
        # ||y - Q Q^H y||^2: the triangle of R below the weights, no cancellation
        self.loss_floor = 0.5 * float(np.sum(np.abs(r_full[self.n_w :, self.n_w :]) ** 2))
        self._a: np.ndarray | None = None

    @property
    def rhs(self) -> np.ndarray:
        """``b = colX^H y`` per output, flattened like ``theta = W.ravel()`` (for CG)."""
        return (self.phi.conj().T @ self.targets).T.ravel()

    def max_curvature(self) -> float:
        """Largest eigenvalue of ``J^H J``: ``S_max^2``."""
        return float(self.sv[0] ** 2) if self.sv.size else 1.0

    def _rotated(self, theta: np.ndarray) -> np.ndarray:
        """``z = V^H w`` per output, shape (l, n_out)."""
        return self.v.conj().T @ theta.reshape(self.n_out, self.n_w).T

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared one-step errors."""
        resid = self.beta - self.sv[:, None] * self._rotated(theta)
        return self.loss_floor + 0.5 * float(np.sum(np.abs(resid) ** 2))

    def damped_step(self, theta: np.ndarray, damping: float, ridge: float = 0.0) -> np.ndarray:
        """``(J^H J + (ridge + damping) I)^{-1} (J^H e - ridge theta)`` in O(l^2)."""
        z = self._rotated(theta)
        s = self.sv[:, None]
        dz = (s * (self.beta - s * z) - ridge * z) / (s**2 + ridge + damping)
        return (self.v @ dz).T.ravel()

    def normal_equations(self, theta: np.ndarray):
        """``(loss, Phi^H Phi (block), Phi^H e)``; the Gram matrix is built on first use."""
        if self._a is None:
            gram = self.phi.conj().T @ self.phi
            self._a = np.kron(np.eye(self.n_out), gram) if self.n_out > 1 else gram
        e = self.targets - self.phi @ theta.reshape(self.n_out, self.n_w).T
        b = (self.phi.conj().T @ e).T.ravel()
        return self.loss(theta), self._a, b
