"""The training loops behind ``HONU.fit``: online passes and the dynamic batch problem.

Everything here works in the unit's internal (normalized) signals.
"""

from __future__ import annotations

import time

import numpy as np

from agents.features import col, col_one
from agents.online import OnlineLearner
from agents.recurrent import fill_regressor, free_run, sensitivity_step
from agents.regressors import Lags
from agents.results import FitResult

JACOBIANS = ("exact", "static")


class DynamicProblem:
    """Least squares on the free-run (simulation) error of a dynamic unit.

    The loss sums over recordings, each simulated from its own first ``max_lag``
    measured samples; the Jacobian is the exact recurrent one
    (:func:`agents.recurrent.free_run`). A run that diverges has infinite loss, so
    L-M rejects the step that caused it.
    """

    linear = False

    def __init__(self, order: int, lags: Lags, recordings, divergence_factor: float = 1e3):
        self.order, self.lags = order, lags
        self.recordings = recordings
        m = lags.max_lag
        self.n_residuals = sum((y.shape[0] - m) * y.shape[1] for _, y in recordings)
        scale = max(float(np.max(np.abs(y))) for _, y in recordings)
        self.limit = divergence_factor * (1.0 + scale)
        self.n_out = recordings[0][1].shape[1]

    def _w(self, theta: np.ndarray) -> np.ndarray:
        return theta.reshape(self.n_out, -1)

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared free-run errors; ``inf`` if a run diverges."""
        total = 0.0
        m = self.lags.max_lag
        for u, y in self.recordings:
            run = free_run(self._w(theta), self.order, self.lags, u, y, limit=self.limit)
            if run.diverged_at is not None:
                return np.inf
            total += 0.5 * float(np.sum(np.abs(y[m:] - run.y[m:]) ** 2))
        return total

    def normal_equations(self, theta: np.ndarray):
        """``(loss, J^H J, J^H e)`` with the recurrent Jacobian J."""
        m = self.lags.max_lag
        w = self._w(theta)
        a = np.zeros((theta.size, theta.size), dtype=theta.dtype)
        b = np.zeros(theta.size, dtype=theta.dtype)
        total = 0.0
        for u, y in self.recordings:
            run = free_run(w, self.order, self.lags, u, y, jacobian=True, limit=self.limit)
            if run.diverged_at is not None:
                raise FloatingPointError(
                    f"the free run diverged at sample {run.diverged_at} at the current weights"
                )
            e = (y[m:] - run.y[m:]).reshape(-1)
            jac = run.jacobian[m:].reshape(-1, theta.size)
            a += jac.conj().T @ jac
            b += jac.conj().T @ e
            total += 0.5 * float(np.sum(np.abs(e) ** 2))
        return total, a, b


def fit_online(
    W: np.ndarray,  # noqa: N803
    order: int,
    lags: Lags,
    recordings,
    learner: OnlineLearner,
    mode: str,
    epochs: int,
    jacobian: str = "exact",
) -> FitResult:
    """Adapt ``W`` sample by sample over ``epochs`` passes through ``recordings``.

    Static mode: the regressors are measured, ``C = col^r(x_k)`` for every output.
    Dynamic mode: the unit runs free from each recording's initial samples and adapts on
    its simulation error; ``jacobian="exact"`` uses the real-time recurrent sensitivity
    of each output to its own weights (exact for one output), ``"static"`` the
    thesis's ``col^r(xhat_k)``.

    Returns a :class:`FitResult` (weights per pass, the mean squared a-priori error of
    each pass, the errors of the last pass, refusals).
    """
    if jacobian not in JACOBIANS:
        raise ValueError(f"jacobian must be one of {JACOBIANS}, got {jacobian!r}")
    start = time.perf_counter()
    n_out, n_w = W.shape
    refused_before = learner.n_refused
    result = FitResult(theta=W.ravel().copy(), mode=mode)
    result.thetas.append(W.ravel().copy())
    m = lags.max_lag
    if mode == "static":
        prepared = []
        for u, y in recordings:
            x, targets = lags.matrix(u, y)
            prepared.append((np.ascontiguousarray(col(x, order)), targets))  # row access
    errors: list[np.ndarray] = []
    for _ in range(epochs):
        errors = []
        if mode == "static":
            for phi, targets in prepared:
                for c, target in zip(phi, targets, strict=True):
                    e = target - W @ c
                    W, _ = learner.update(W, np.broadcast_to(c, (n_out, n_w)), e)
                    errors.append(e)
        else:
            for u, y in recordings:
                yhat = np.array(y, dtype=np.result_type(W, y))
                yhat[m:] = np.nan
                x = np.empty(lags.n, dtype=yhat.dtype)
                jac = np.zeros((len(y), n_out, n_out * n_w), dtype=yhat.dtype)
                for k in range(m - 1, len(y) - 1):
                    fill_regressor(x, lags, yhat, u, k)
                    c = col_one(x, order)
                    yhat[k + 1] = W @ c
                    e = y[k + 1] - yhat[k + 1]
                    if jacobian == "exact":
                        sensitivity_step(jac, k, c, x, W, order, lags)
                        C = np.stack(  # noqa: N806
                            [jac[k + 1, o, o * n_w : (o + 1) * n_w] for o in range(n_out)]
                        )
                    else:
                        C = np.broadcast_to(c, (n_out, n_w))  # noqa: N806
                    W, _ = learner.update(W, C, e)
                    errors.append(e)
        result.thetas.append(W.ravel().copy())
        err = np.array(errors)
        result.loss.append(float(np.mean(np.abs(err) ** 2)) if err.size else np.nan)
    result.theta = W.ravel().copy()
    result.n_epochs = epochs
    result.errors = np.array(errors).reshape(-1, n_out)
    result.n_refused = learner.n_refused - refused_before
    result.status = "completed"
    result.message = f"{epochs} online pass(es); {result.n_refused} update(s) refused"
    result.learners.append(f"{type(learner).__name__}({epochs} passes)")
    result.seconds = time.perf_counter() - start
    return result
