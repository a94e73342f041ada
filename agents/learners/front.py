"""The one front door of the batch learners: validate, then run them in order."""

from __future__ import annotations

import time

import numpy as np

from agents.core.results import FitResult
from agents.core.threads import SMALL_PROBLEM, one_blas_thread
from agents.learners.batch import ConjugateGradient, LevenbergMarquardt, Problem
from agents.learners.sparse import ForwardSelection, SequentialThreshold
from agents.learners.varpro import VariableProjection

BATCH_LEARNERS = {
    cls.__name__: cls
    for cls in (
        LevenbergMarquardt,
        ConjugateGradient,
        SequentialThreshold,
        ForwardSelection,
        VariableProjection,
    )
}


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
                f"batch learners must be {', '.join(BATCH_LEARNERS)}, got {type(learner).__name__}"
            )
    start = time.perf_counter()
    loss0 = problem.loss(theta0)
    result = FitResult(theta=theta0.copy(), loss=[2.0 * loss0 / problem.n_residuals])
    result.thetas.append(theta0.copy())
    # a small problem on one BLAS thread: shared cores make threads cost (agents.core.threads)
    small = problem.n_residuals * theta0.size < SMALL_PROBLEM
    with one_blas_thread(small):
        for learner in learners:
            learner.run(problem, result.theta, result)
    if not np.isfinite(result.loss[-1]):
        result.status, result.message = "diverged", "the loss is not finite"
    result.seconds = time.perf_counter() - start
    return result
