"""A mechanism's output-error refinement: free runs of windows, fitted by L-M (both structures).

The weak form's equation error is biased when the angles are noisy (the smoothed
velocities carry errors into the nonlinear terms); the simulation error is not. Each
record is cut into windows of ``horizon`` samples, each run from the model's smoothed
state at its start (multiple shooting: every start is a parameter too), and
:class:`agents.learners.batch.LevenbergMarquardt` fits the parameters on the windows'
errors. The parameters are the identifiable ones of the weak fit
(``terms.reduce``, the fixed ones and a sparse fit's zeros held), and a trial is accepted
only where the model stays admissible (consistent: its mass matrix has a positive
definite certificate P and every friction is >= 0; else its loss is infinite, which L-M
answers with a shorter step), so the constraints hold throughout.
The Jacobian is by forward differences of compiled runs: one run per parameter, and one
per state coordinate for all windows' starts at once (a start moves only its window).
"""

from __future__ import annotations

import numpy as np

import agents.models.mechanism.observer as observer
from agents.core.results import FitResult
from agents.learners.batch import BatchedDifferences, LevenbergMarquardt
from agents.learners.front import fit_batch
from agents.models.mechanism.weak import period_means

# windows a refinement fits at most, spread evenly over the records: a longer record adds
# cost (every window's start is a parameter), not information the few parameters lack
MAX_WINDOWS = 60


class WindowedRuns(BatchedDifferences):
    """Least squares on windowed free runs of a :class:`agents.MechanismHONU` (for L-M).

    ``phi = [free reduced parameters (p), log Coulomb scale, log lag, window starts (W, ns)]``
    (the logs where the unit fits them: ``coulomb=True``, ``actuator_lag="fit"``).
    """

    diverged_message = "the free run of a window diverges at the current parameters"

    def __init__(self, unit, starts, inputs, targets, free) -> None:
        self.unit, self.terms = unit, unit.terms
        self.inputs, self.targets = inputs, targets  # (W, H, m), (W, H, n_meas)
        self.n_windows, self.ns = starts.shape
        self.reduced0 = self.terms.reduce(unit.theta)
        self.free = free  # indices into the reduced layout
        self.starts0 = starts.ravel()
        self.n_residuals = targets.size
        self.target_energy = 0.5 * float(np.sum(targets**2))
        self.limit = observer.limit_of(targets)
        self.nonneg = np.zeros(self.reduced0.size, dtype=bool)
        for i in np.flatnonzero(self.terms.nonnegative()):
            self.nonneg[self.terms.reduced_index(i)] = True
        self.shape0 = []  # the fitted shape parameters: log Coulomb scale, log lag
        self.fits_scale = unit.coulomb is True and bool(unit.coulomb_scale)
        self.fits_lag = unit.actuator_lag == "fit" and bool(unit.lag)
        if self.fits_scale:
            self.shape0.append(np.log(unit.coulomb_scale))
        if self.fits_lag:
            self.shape0.append(np.log(unit.lag))
        self.n_free = self.free.size + len(self.shape0)
        # the start's steps per sample, held: a loss whose integrator changed between two
        # trials would jump under L-M (and a stiff trial would cost thousands of steps)
        self.steps = unit.steps

    def split(self, phi: np.ndarray):
        """theta, ``(scale, lag)`` and the window starts (W, ns) of a parameter vector."""
        reduced = self.reduced0.copy()
        reduced[self.free] = phi[: self.free.size]
        shape = iter(np.exp(phi[self.free.size : self.n_free]))
        scale = next(shape) if self.fits_scale else self.unit.coulomb_scale
        lag = next(shape) if self.fits_lag else self.unit.lag
        starts = phi[self.n_free :].reshape(self.n_windows, self.ns)
        return self.terms.full(reduced), (scale, lag), starts

    def start_vector(self) -> np.ndarray:
        """The refinement's start: the unit's parameters and the smoothed window starts."""
        return np.concatenate([self.reduced0[self.free], self.shape0, self.starts0])

    def _run(self, theta: np.ndarray, shape: tuple, starts: np.ndarray) -> np.ndarray:
        scale, lag = shape
        model = self.unit.kernel_model(theta, scale, lag)
        runs = observer.runs_from(self.unit, starts, self.inputs, self.limit, model, self.steps)
        return runs[..., : self.targets.shape[2]]

    def consistent(self, theta: np.ndarray) -> bool:
        """Whether theta is admissible: frictions >= 0 and (consistent) a certified P."""
        if np.any(self.terms.reduce(theta)[self.nonneg] < 0):
            return False
        return self.terms.certified(theta)

    def normal_equations_at(self, phi: np.ndarray):
        """``(loss, J^T J, J^T e)`` at ``phi``, or None where M is not positive definite."""
        theta, shape, starts = self.split(phi)
        if not self.consistent(theta):
            return np.inf, None, None
        base = self._run(theta, shape, starts)
        e = (self.targets - base).ravel()
        if not np.all(np.isfinite(e)):
            return np.inf, None, None
        p, n_win, ns = self.n_free, self.n_windows, self.ns
        per_window = base[0].size
        jac_w = np.empty((p, e.size))
        for j in range(p):
            h = 1e-6 * max(1.0, abs(phi[j]))
            moved = phi.copy()
            moved[j] += h
            jac_w[j] = ((self._run(*self.split(moved)) - base) / h).ravel()
        jac_s = np.zeros((n_win * ns, e.size))
        for c in range(ns):  # one coordinate of every window's start at once
            h = 1e-6 * np.maximum(1.0, np.abs(starts[:, c]))
            moved = starts.copy()
            moved[:, c] += h
            d = (self._run(theta, shape, moved) - base).reshape(n_win, per_window) / h[:, None]
            for w in range(n_win):
                jac_s[w * ns + c, w * per_window : (w + 1) * per_window] = d[w]
        jac = np.vstack([jac_w, jac_s])
        if not np.all(np.isfinite(jac)):
            return np.inf, None, None
        return 0.5 * float(e @ e), jac @ jac.T, jac @ e

    def loss(self, phi: np.ndarray) -> float:
        """Half the sum of squared errors (inf if inconsistent or not finite): no Jacobian."""
        if self._last is not None and np.array_equal(self._last[0], phi):
            return self._last[1][0]
        theta, shape, starts = self.split(phi)
        if not self.consistent(theta):
            return np.inf
        e = (self.targets - self._run(theta, shape, starts)).ravel()
        return 0.5 * float(e @ e) if np.all(np.isfinite(e)) else np.inf


def window_problem(unit, recs: list, horizon: int) -> WindowedRuns:
    """Every record cut into windows of ``horizon`` samples, started from the smoothed state.

    At most :data:`MAX_WINDOWS` of them, evenly spread.
    """
    starts, inputs, targets = [], [], []
    for ui, yi in recs:
        xs = observer.smooth_record(unit, ui, yi)
        if xs is None:  # the model's own filter stops: the model-free smoother starts them
            q, v, _ = observer.kinematic(yi, unit.dt, unit.outputs)
            lag = period_means(ui, unit.lag, unit.dt)[1] if unit.lag else ui[:, :0]
            xs = np.concatenate([q, v, lag], axis=1)
        for k in range(0, yi.shape[0] - horizon - 1, horizon):
            starts.append(xs[k])
            inputs.append(ui[k : k + horizon])
            targets.append(yi[k + 1 : k + horizon + 1])
    if not starts:
        raise ValueError(f"no record holds a window of {horizon} samples: use a shorter horizon")
    if len(starts) > MAX_WINDOWS:
        keep = np.unique(np.linspace(0, len(starts) - 1, MAX_WINDOWS).round().astype(int))
        starts, inputs, targets = ([a[i] for i in keep] for a in (starts, inputs, targets))
    terms = unit.terms
    free = np.flatnonzero(terms.reduce(unit.theta) != 0)
    free = np.setdiff1d(free, [terms.reduced_index(int(i)) for i in unit.fixed])
    return WindowedRuns(unit, np.array(starts), np.array(inputs), np.array(targets), free)


def refine(unit, recs: list, horizon: int, learner: LevenbergMarquardt) -> FitResult:
    """Fit the unit's parameters on the free-run error of windows; the unit keeps the result.

    A start whose windows already diverge returns ``status="diverged"`` with the weights
    unchanged.
    """
    problem = window_problem(unit, recs, horizon)
    start = problem.start_vector()
    try:
        result = fit_batch(problem, start, [learner])
    except FloatingPointError:
        result = FitResult(theta=start, status="diverged", loss=[np.inf])
        result.message = (
            f"the free run of the current weights diverges on a window of {horizon} samples: "
            "weights unchanged (try a shorter horizon)"
        )
    theta, (unit.coulomb_scale, unit.lag), _ = problem.split(result.theta)
    unit.set_theta(theta)
    result.theta = unit.theta.copy()
    result.thetas = [problem.split(t)[0] for t in result.thetas]
    result.mode = "dynamic"
    result.learners.append(f"L-M on the free-run error, {problem.n_windows} windows of {horizon}")
    return result
