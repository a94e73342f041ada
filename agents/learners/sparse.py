"""Sparse static learners: thresholded least squares (STLSQ) and forward selection.

Both fit a static (one-step) problem linear in its weights and keep a support (the terms
kept); a later dynamic fit of the unit keeps its zeros.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.core.checks import check_int, check_positive
from agents.core.results import FitResult
from agents.learners.batch import Problem


def _linear_data(problem: Problem, learner: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Y)`` of a static problem linear in its weights, for the sparse learners."""
    if not problem.linear or problem.phi is None:
        raise ValueError(
            f"{type(learner).__name__} needs a unit linear in its weights, static mode"
        )
    return problem.phi, problem.targets


def thresholded_least_squares(
    phi: np.ndarray, target: np.ndarray, bound: float, max_iter: int = 20
) -> tuple[np.ndarray, np.ndarray, int]:
    """Sequentially thresholded least squares (SINDy's STLSQ) of one output.

    Solve ``phi w = target`` by least squares on the kept columns, drop every column
    whose contribution ``|w_j| rms(phi_j)`` is below ``bound``, and solve again, until
    the support settles or ``max_iter`` rounds. A column that is zero on the data stays
    at weight 0; the last terms are never all dropped (the previous support stays).
    ``bound`` 0 is plain least squares. Returns ``(w, support, rounds)``.
    """
    rms = np.sqrt(np.mean(np.abs(phi) ** 2, axis=0))
    keep = rms > 0
    scaled = phi / np.where(keep, rms, 1.0)
    z = np.zeros(phi.shape[1], dtype=np.result_type(phi, target))
    rounds = 0
    while True:
        rounds += 1
        z[:] = 0.0
        if keep.any():
            z[keep] = np.linalg.lstsq(scaled[:, keep], target, rcond=None)[0]
        small = keep & (np.abs(z) < bound)
        if rounds >= max_iter or not small.any() or small.sum() == keep.sum():
            break
        keep = keep & ~small
    return z / np.where(rms > 0, rms, 1.0), keep, rounds


class SequentialThreshold:
    """Sequentially thresholded least squares (STLSQ, as SINDy's), for sparse units.

    Solve least squares, drop every term whose contribution ``|w_j| rms(phi_j)`` is below
    ``threshold * std(y)``, solve again on the terms kept, until the support stops
    changing. Scale-free (contributions, not raw weights). Static units linear in their
    weights only. The support is kept in ``result.support``; ``HONU.fit`` then trains only
    those weights in a later dynamic fit (``unit.trainable``).

    Parameters
    ----------
    threshold : float
        Relative contribution below which a term is dropped.
    max_iter : int
        Solve-and-threshold rounds at most.
    """

    requires_linear = True

    def __init__(self, threshold: float = 1e-3, max_iter: int = 20) -> None:
        self.threshold = check_positive("threshold", threshold)
        self.max_iter = check_int("max_iter", max_iter)

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments."""
        return {"threshold": self.threshold, "max_iter": self.max_iter}

    def run(self, problem: Problem, theta: np.ndarray, result: FitResult) -> None:
        """Fit the sparse least-squares weights; appends one epoch per round."""
        phi, targets = _linear_data(problem, self)
        w = np.zeros((targets.shape[1], phi.shape[1]), dtype=np.result_type(phi, targets))
        support = np.zeros(w.shape, dtype=bool)
        scale = np.std(targets, axis=0)
        rounds = 0
        for o in range(targets.shape[1]):  # each output its own support
            bound = self.threshold * (scale[o] if scale[o] > 0 else 1.0)
            w[o], support[o], used = thresholded_least_squares(
                phi, targets[:, o], bound, self.max_iter
            )
            rounds = max(rounds, used)
        result.thetas.append(w.ravel().copy())
        result.loss.append(2.0 * problem.loss(w.ravel()) / problem.n_residuals)
        result.theta = w.ravel().copy()
        result.support = support.ravel().copy()
        result.n_epochs += rounds
        result.status, result.message = "converged", f"STLSQ: {int(support.sum())} terms kept"
        result.learners.append(f"SequentialThreshold({rounds} rounds)")


class ForwardSelection:
    """Forward selection of terms (orthogonal least squares, as FROLS), for sparse units.

    Per output, start with no term; at each step add the term that lowers the residual
    the most, measured on its part orthogonal to the terms already chosen (modified
    Gram-Schmidt: ``gain_j = (p_j . r)^2 / (p_j . p_j)``), and stop at ``max_terms`` or
    when the information criterion ``N ln(RSS / N) + c k`` stops falling (Schwarz's
    BIC, ``c = ln N``: consistent, it finds a true sparse support as N grows; Akaike's
    AIC, ``c = 2``: keeps more small terms). The chosen terms'
    weights are then solved by least squares. Static units linear in their weights only;
    the support is kept in ``result.support``, as :class:`SequentialThreshold` does.

    Parameters
    ----------
    max_terms : int, optional
        Terms per output at most (default: all).
    criterion : {"bic", "aic", None}
        Stop when a term no longer pays for itself by this criterion; None adds terms
        until ``max_terms``.
    """

    requires_linear = True

    def __init__(self, max_terms: int | None = None, criterion: str | None = "bic") -> None:
        self.max_terms = None if max_terms is None else check_int("max_terms", max_terms)
        if criterion not in ("bic", "aic", None):
            raise ValueError(f"criterion must be 'bic', 'aic' or None, got {criterion!r}")
        self.criterion = criterion

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments."""
        return {"max_terms": self.max_terms, "criterion": self.criterion}

    def _select(self, phi: np.ndarray, y: np.ndarray) -> list[int]:
        """The chosen columns of ``phi`` for target ``y``, in the order chosen."""
        n, n_terms = phi.shape
        p = phi.astype(np.result_type(phi, y), copy=True)  # columns made orthogonal as we go
        norms0 = np.sum(np.abs(p) ** 2, axis=0)
        r = y.copy()
        chosen: list[int] = []
        limit = min(self.max_terms or n_terms, n_terms, n - 1)
        penalty = np.log(n) if self.criterion == "bic" else 2.0
        score = n * np.log(max(float(np.vdot(r, r).real), 1e-300) / n)
        while len(chosen) < limit:
            norms = np.sum(np.abs(p) ** 2, axis=0)
            usable = norms > 1e-12 * np.maximum(norms0, 1e-300)  # not in the span already
            usable[chosen] = False
            if not usable.any():
                break
            gains = np.where(usable, np.abs(p.conj().T @ r) ** 2 / np.where(usable, norms, 1), -1)
            j = int(np.argmax(gains))
            q = p[:, j] / np.sqrt(norms[j])
            new_r = r - q * np.vdot(q, r)
            rss = float(np.vdot(new_r, new_r).real)
            new_score = n * np.log(max(rss, 1e-300) / n) + penalty * (len(chosen) + 1)
            if self.criterion is not None and new_score >= score:
                break
            chosen.append(j)
            r, score = new_r, new_score
            p -= np.outer(q, q.conj() @ p)  # the other columns, orthogonal to q
        return chosen

    def run(self, problem: Problem, theta: np.ndarray, result: FitResult) -> None:
        """Select terms and solve their weights; one epoch per output."""
        phi, targets = _linear_data(problem, self)
        w = np.zeros((targets.shape[1], phi.shape[1]), dtype=np.result_type(phi, targets))
        support = np.zeros(w.shape, dtype=bool)
        for o in range(targets.shape[1]):
            cols = self._select(phi, targets[:, o])
            if cols:
                w[o, cols] = np.linalg.lstsq(phi[:, cols], targets[:, o], rcond=None)[0]
            support[o, cols] = True
            result.thetas.append(w.ravel().copy())
            result.loss.append(2.0 * problem.loss(w.ravel()) / problem.n_residuals)
        result.theta = w.ravel().copy()
        result.support = support.ravel().copy()
        result.n_epochs += targets.shape[1]
        result.status = "converged"
        result.message = f"forward selection: {int(support.sum())} of {support.size} terms"
        result.learners.append(f"ForwardSelection({self.criterion or 'max_terms'})")
