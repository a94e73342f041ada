"""Variable projection: least squares of a model linear in some of its parameters.

A separable model ``y_o = Phi w_o + s(x; omega_o)`` (the ECV-HONU: ``Phi = col^r(x)``,
``s = sum_i (exp(omega_i x_i) - 1)``) has, for fixed ``omega``, the least-squares
``w(omega) = Phi^+ (t - s(omega))``. Variable projection (Golub and Pereyra, SIAM J.
Numer. Anal. 10, 1973) minimizes what is left, the projected residual

    r(omega) = (I - Phi Phi^+) (t - s(omega))

over ``omega`` alone, with Kaufman's Jacobian (BIT 15, 1975)
``dr/domega = -(I - Phi Phi^+) ds/domega``. ``Phi = Q R`` is factored once; each epoch is
one evaluation of ``s`` and its derivative, a projection and a damped Gauss-Newton step
on the few exponents (L-M on omega), so it converges in a handful of epochs where L-M
on all weights takes hundreds (and stops far above the loss reachable). Complex
parameters follow Wirtinger calculus: ``r`` is holomorphic in ``omega``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from agents.core.checks import check_int, check_positive
from agents.core.results import FitResult


class VariableProjection:
    """Variable projection with L-M on the nonlinear parameters (see the module).

    Needs a separable static problem (the ECV-HONU's static fit); other problems are
    refused with a TypeError.

    Parameters
    ----------
    max_epochs : int
        Accepted steps at most.
    tol : float
        Stop when an epoch lowers the loss by less than ``tol`` times the loss.
    damping : float
        Initial L-M damping, relative to the largest diagonal entry of ``J^H J``.
    max_tries : int
        Rejected trial steps per epoch before it stops.
    escape_real : bool
        On real data, start real exponents with an imaginary part of a tenth of their
        magnitude (see the source: the real subspace holds a saddle).
    """

    def __init__(
        self,
        max_epochs: int = 50,
        tol: float = 1e-10,
        damping: float = 1e-3,
        max_tries: int = 12,
        escape_real: bool = True,
    ) -> None:
        self.escape_real = bool(escape_real)
        self.max_epochs = check_int("max_epochs", max_epochs)
        self.tol = float(tol)
        self.damping = check_positive("damping", damping)
        self.max_tries = check_int("max_tries", max_tries)

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments."""
        keys = ("max_epochs", "tol", "damping", "max_tries", "escape_real")
        return {k: getattr(self, k) for k in keys}

    def run(self, problem: Any, theta: np.ndarray, result: FitResult) -> None:
        """Run epochs from ``theta`` (``[W | omega]`` per output), appending to ``result``."""
        parts = problem.separable()
        if parts is None:
            raise TypeError(
                "VariableProjection needs a model linear in part of its parameters (the "
                f"ECV-HONU's static fit); {type(problem).__name__} is not separable"
            )
        phi, targets, shift, n_poly = parts
        p = theta.reshape(targets.shape[1], -1).copy()
        q, r = scipy.linalg.qr(phi, mode="economic")
        epochs_all = []
        for o in range(targets.shape[1]):
            epochs_all.append(self._fit_output(q, r, targets[:, o], shift, o, p, n_poly, result))
        result.theta = p.ravel()
        n = max(epochs_all)
        result.n_epochs += n
        result.learners.append(f"VariableProjection({n} epochs)")

    def _fit_output(self, q, r, t, shift, o, p, n_poly, result) -> int:
        """Fit output ``o``'s omega (row ``p[o]`` updated in place); return its epochs."""

        def projected(omega):  # r(omega) and ds/domega
            s, ds = shift(omega, o)
            z = t - s
            return z - q @ (q.conj().T @ z), z, ds

        omega = p[o, n_poly:].copy()
        real_data = not np.any(np.imag(t)) and not np.any(np.imag(q))
        if self.escape_real and real_data and not np.any(np.imag(omega)):
            # Gauss-Newton never leaves the real subspace on real data, and the real
            # optimum is a saddle of the complex cost (the Table 1 pendulum: MSE 7.9e-10
            # on it, 4.0e-10 off it): a small imaginary part lets the fit leave it
            omega = omega + 0.1j * np.maximum(np.abs(omega), 1e-3)
        res, z, ds = projected(omega)
        loss = float(np.vdot(res, res).real)
        lam, grow = None, 2.0
        epochs = 0
        result.status = "max_epochs"
        result.message = f"VarPro: reached max_epochs={self.max_epochs}"
        while epochs < self.max_epochs:
            jac = -(ds - q @ (q.conj().T @ ds))  # Kaufman: dr/domega
            a, b = jac.conj().T @ jac, -(jac.conj().T @ res)
            if lam is None:
                lam = self.damping * float(np.max(np.abs(np.diag(a))))
            for _ in range(self.max_tries):
                step = scipy.linalg.solve(a + lam * np.eye(a.shape[0]), b, assume_a="pos")
                trial = omega + step
                with np.errstate(over="ignore", invalid="ignore"):
                    t_res, t_z, t_ds = projected(trial)
                    t_loss = float(np.vdot(t_res, t_res).real)
                if t_loss < loss:
                    break
                lam, grow = lam * grow, 2.0 * grow  # Nielsen's damping update (refusal)
            else:
                result.status, result.message = "converged", "VarPro: no step lowers the loss"
                break
            # Nielsen: the gain ratio rho of actual to predicted decrease sets the damping
            predicted = float(np.vdot(step, lam * step + b).real)
            rho = (loss - t_loss) / predicted if predicted > 0 else 1.0
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            grow = 2.0
            improvement = loss - t_loss
            omega, res, z, ds, loss = trial, t_res, t_z, t_ds, t_loss
            epochs += 1
            p[o, :n_poly] = scipy.linalg.solve_triangular(r, q.conj().T @ z)
            p[o, n_poly:] = omega
            result.thetas.append(p.ravel().copy())
            result.loss.append(loss / t.size)  # this output's mean squared error
            if improvement <= self.tol * loss:
                result.status = "converged"
                result.message = f"VarPro: relative improvement below tol={self.tol}"
                break
        p[o, :n_poly] = scipy.linalg.solve_triangular(r, q.conj().T @ z)
        p[o, n_poly:] = omega
        return epochs
