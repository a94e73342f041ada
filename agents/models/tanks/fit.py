"""Fitting the tank cascade: L-M on the free-run error from physically consistent starts.

The parameters are the rates' weights, the spill fractions and every record's initial
levels; each start first fits Torricelli's law alone, then every weight.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

import numpy as np

from agents.core.progress import Progress
from agents.core.results import FitResult
from agents.learners.batch import BatchedDifferences, LevenbergMarquardt
from agents.learners.front import fit_batch


class TankCascade(Protocol):
    """What the fit reads and sets of a tank cascade (:class:`agents.TankCascadeHONU`).

    Declared here so that the fit takes it explicitly and never imports the class.
    """

    dt: float
    n_tanks: int
    n_inputs: int
    capacity: float
    max_epochs: int
    starts: tuple
    bounds: Any
    weights: Any
    spill: Any
    typical_levels: Any

    def run(self, u: np.ndarray, levels: np.ndarray, params: np.ndarray, full: bool = False):
        """Free runs of the levels under ``u`` from ``levels`` with ``params``."""
        ...

    def params(self) -> np.ndarray:
        """The current parameter vector (weights and spill fractions)."""
        ...

    def initial_levels(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The initial levels that best explain a record's head."""
        ...


class OutputErrorProblem(BatchedDifferences):
    """Half the squared free-run error of a :class:`TankCascadeHONU` (for L-M).

    ``theta = [weights, spill, initial levels (R, n)]``, R recordings; levels are read
    clipped into ``[0, capacity]``. The learner sees only the parameters marked free
    (the others stay at the values given to :meth:`begin`), divided by ``scale``: every
    Jacobian column starts at unit norm, so L-M's damping ``I / mu`` treats levels
    (order 1) and rate weights (order 0.01) alike. The loss run carries the Jacobian
    (:class:`agents.learners.batch.BatchedDifferences`).
    """

    def __init__(self, unit: TankCascade, recordings) -> None:
        self.unit = unit
        self.inputs = [u for u, _ in recordings]
        self.targets = [y[:, 0] for _, y in recordings]
        self.n_residuals = sum(t.size for t in self.targets)
        self.target_energy = 0.5 * float(sum(np.sum(t**2) for t in self.targets))
        self.base = self.free = None
        self.scale = 1.0

    def begin(self, theta: np.ndarray, free: np.ndarray) -> np.ndarray:
        """Fit ``theta[free]`` from ``theta``; the learner's (scaled) start."""
        self.base, self.free, self.scale = theta.copy(), free, 1.0
        self.forget()  # the same vector means other parameters now
        _, a, _ = self.normal_equations(theta[free])
        norms = np.sqrt(np.diag(a))
        self.scale = 1.0 / np.where(norms > 0, norms, 1.0)
        self.forget()
        return theta[free] / self.scale

    def full(self, z: np.ndarray) -> np.ndarray:
        """The whole parameter vector(s) of the learner's vector(s) ``z``."""
        theta = np.repeat(self.base[None], np.atleast_2d(z).shape[0], axis=0)
        theta[:, self.free] = np.atleast_2d(z) * self.scale
        return theta if np.ndim(z) == 2 else theta[0]

    def split(self, theta: np.ndarray):
        """Weights and spill ``(P, n_w + n - 1)`` and initial levels ``(P, R, n)``."""
        n_init = len(self.targets) * self.unit.n_tanks
        return theta[..., :-n_init], theta[..., -n_init:].reshape(
            *theta.shape[:-1], len(self.targets), self.unit.n_tanks
        )

    def _errors(self, z: np.ndarray) -> np.ndarray:
        """Free-run errors (P, n_residuals) of the learner's vectors (P, n_free)."""
        params, levels = self.split(self.full(z))
        errors = [
            t - self.unit.run(u, levels[:, r], params)
            for r, (u, t) in enumerate(zip(self.inputs, self.targets, strict=True))
        ]
        return np.concatenate(errors, axis=1)

    def normal_equations_at(self, theta: np.ndarray):
        """``(loss, J^T J, J^T e)`` at ``theta`` (or ``(inf, None, None)``), one batch."""
        step = 1e-6 * np.maximum(1.0, np.abs(theta * self.scale)) / self.scale  # in theta: 1e-6
        errors = self._errors(np.vstack([theta, theta + np.diag(step)]))
        e = errors[0]
        if not np.all(np.isfinite(e)):
            return np.inf, None, None
        jac = (e - errors[1:]) / step[:, None]  # d(prediction)/d(theta), (n_theta, n_res)
        jac = np.where(np.isfinite(jac), jac, 0.0)
        return 0.5 * float(e @ e), jac @ jac.T, jac @ e


def guess(unit: TankCascade, recordings: list, fraction: float) -> np.ndarray:
    """A start: weights, spill and levels of a steady state at the mean input/output.

    The time constant comes from a first-order ARX fit of the output; each tank gets
    its share, and Torricelli's law linearized at the level L gives the outflow
    coefficient ``k = 2 sqrt(L) / tau``.
    """
    u = np.vstack([r[0] for r in recordings])
    y = np.concatenate([r[1][:, 0] for r in recordings])
    regress = np.column_stack([y[:-1], np.ones(y.size - 1), *u[:-1].T])
    a = float(np.linalg.lstsq(regress, y[1:], rcond=None)[0][0])
    tau = -unit.dt / np.log(np.clip(a, 0.05, 0.999)) / unit.n_tanks
    top = unit.capacity if unit.capacity is not None else float(np.max(y))
    level_out = max(float(np.mean(y)), 1e-6)
    levels = [fraction * top] * (unit.n_tanks - 1) + [level_out]
    flow = 2.0 * levels[0] / tau  # Q through every tank at the steady state
    u_mean = np.mean(u, axis=0)
    gains = flow / (u.shape[1] * np.where(np.abs(u_mean) > 1e-12, u_mean, 1.0))
    bounds = unit.bounds
    lin = [np.zeros(b - a) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    lin[0][1 : 1 + u.shape[1]] = gains
    lin[0][1 + u.shape[1]] = -flow / np.sqrt(levels[0])
    for i in range(1, unit.n_tanks):
        lin[i][1] = flow / np.sqrt(levels[i - 1])
        lin[i][2] = -flow / np.sqrt(levels[i])
    starts = [[*levels[:-1], y_r[0, 0]] for _, y_r in recordings]
    return np.concatenate([*lin, np.full(unit.n_tanks - 1, 0.5), np.ravel(starts)])


def torricelli(unit: TankCascade, n_theta: int) -> np.ndarray:
    """Which parameters the physics stage fits (constants, linear terms stay 0).

    Those are the input and square-root weights, the spill fractions and the initial
    levels.
    """
    mask = np.ones(n_theta, dtype=bool)
    mask[: unit.bounds[-1]] = False
    m = unit.n_inputs
    mask[unit.bounds[0] + 1 : unit.bounds[0] + 2 + m] = True  # u, sqrt x_1
    for i in range(1, unit.n_tanks):
        mask[unit.bounds[i] + 1 : unit.bounds[i] + 3] = True  # sqrt x_(i-1), sqrt x_i
    return mask


def stage_learner(unit: TankCascade, template: LevenbergMarquardt | None):
    """A fresh L-M for one stage: a copy of ``template``, or ``max_epochs`` epochs."""
    if template is None:
        return LevenbergMarquardt(unit.max_epochs)
    return LevenbergMarquardt(**template.hyperparameters())


def fit_from(
    unit: TankCascade,
    problem: OutputErrorProblem,
    theta: np.ndarray,
    template: LevenbergMarquardt | None,
) -> FitResult:
    """L-M from ``theta``: Torricelli's law first, then every weight."""
    stages = [torricelli(unit, theta.size), np.ones(theta.size, dtype=bool)]
    history = None
    for free in stages:
        result = fit_batch(problem, problem.begin(theta, free), [stage_learner(unit, template)])
        theta = problem.full(result.theta)
        result.thetas = [problem.full(t) for t in result.thetas]
        if history is not None:
            result.loss = history.loss + result.loss[1:]
            result.thetas = history.thetas + result.thetas[1:]
            result.n_epochs += history.n_epochs
        history = result
    history.theta = theta
    return history


def fit_starts(
    unit: TankCascade, recs: list, template: LevenbergMarquardt | None, progress: bool
) -> FitResult:
    """Fit from every start of ``unit.starts``; the unit keeps the lowest training loss."""
    if recs[0][1].shape[1] != 1:
        raise ValueError(f"y must be one level (one channel), got {recs[0][1].shape[1]}")
    unit.n_inputs = recs[0][0].shape[1]
    n_w = unit.bounds[-1]
    if sum(r[1].shape[0] for r in recs) < 2 * (n_w + unit.n_tanks):
        raise ValueError(f"too few samples for {n_w + unit.n_tanks} parameters")
    problem = OutputErrorProblem(unit, recs)
    begin, best, finals = time.perf_counter(), None, []
    bar = Progress(len(unit.starts), enabled=progress, desc="tank fit: starts", delay=0.0)
    for fraction in unit.starts:
        try:
            result = fit_from(unit, problem, guess(unit, recs, fraction), template)
        except FloatingPointError:
            finals.append(f"{fraction:g}: diverged")
            bar.step(f"start {fraction:g}: diverged")
            continue
        rmse = float(np.sqrt(result.loss[-1]))
        finals.append(f"{fraction:g}: {rmse:.4g}")
        bar.step(f"start {fraction:g}: RMSE {rmse:.4g}")
        if best is None or result.loss[-1] < best.loss[-1]:
            best = result
    if best is None:
        raise FloatingPointError(
            "the free run is not finite from any start: check the data's units and dt"
        )
    params, levels = problem.split(best.theta)
    unit.weights, unit.spill = params[:n_w].copy(), params[n_w:].copy()
    states = [
        unit.run(ui, lv[None], params[None], full=True)[1][0]
        for (ui, _), lv in zip(recs, levels, strict=True)
    ]
    unit.typical_levels = np.mean(np.vstack(states), axis=0)
    best.theta = params.copy()
    best.mode = "dynamic"
    best.seconds = time.perf_counter() - begin
    best.message = f"{best.message}; final training RMSE per start {', '.join(finals)}"
    best.learners = [f"L-M on the free-run error, best of {len(unit.starts)} starts"]
    return best


def refit(unit: TankCascade, recs: list, template: LevenbergMarquardt | None) -> FitResult:
    """Every weight from the current ones, initial levels from each record's head."""
    begin = time.perf_counter()
    problem = OutputErrorProblem(unit, recs)
    levels = [unit.initial_levels(ui, yi[:, 0]) for ui, yi in recs]
    theta = np.concatenate([unit.params()[0], np.ravel(levels)])
    result = fit_batch(
        problem,
        problem.begin(theta, np.ones(theta.size, dtype=bool)),
        [stage_learner(unit, template)],
    )
    n_w = unit.bounds[-1]
    params, _ = problem.split(problem.full(result.theta))
    unit.weights, unit.spill = params[:n_w].copy(), params[n_w:].copy()
    result.theta = params.copy()
    result.thetas = [problem.split(problem.full(t))[0] for t in result.thetas]
    result.mode = "dynamic"
    result.seconds = time.perf_counter() - begin
    result.learners = ["L-M on the free-run error, from the current weights"]
    return result
