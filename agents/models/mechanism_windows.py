"""The mechanism unit's output-error refinement: free runs of windows, fitted by L-M.

The records are cut into windows; every window is simulated from its own fitted start
(multiple shooting: the smoothed angle and velocity are only the first guess), with its
exact Jacobian (:mod:`agents.models.mechanism_tangent`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.core.results import FitResult
from agents.learners.batch import BatchedDifferences, LevenbergMarquardt
from agents.learners.front import fit_batch
from agents.models import mechanism_tangent as tangent


def held_inputs(u: np.ndarray, half: int) -> np.ndarray:
    """Samples k (N,) whose inputs ``u[k-half .. k+half-1]`` are one held value."""
    steps = np.any(np.diff(u, axis=0) != 0, axis=1).astype(int)
    changes = np.concatenate([[0], np.cumsum(steps)])  # segment index of every sample
    k = np.arange(u.shape[0])
    ok = (k >= half) & (k < u.shape[0] - half)
    lo, hi = np.clip(k - half, 0, None), np.clip(k + half - 1, 0, u.shape[0] - 1)
    return ok & (changes[lo] == changes[hi])


class WindowedFreeRun(BatchedDifferences):
    """Least squares on windowed free runs of a :class:`MechanismHONU` (for L-M).

    The parameters are the unit's weights and every window's starting angle and velocity
    (multiple shooting: a noisy measured start would otherwise bias the weights);
    ``theta = [weights (p), starts (W, 2n)]``.
    """

    diverged_message = "the free run diverges at the current weights"

    def __init__(self, unit, q0, v0, inputs, targets) -> None:
        self.unit = unit
        self.inputs, self.targets = inputs, targets  # (W, H, n_in), (W, H, n)
        self.n_windows, self.n = q0.shape
        self.starts0 = np.concatenate([q0, v0], axis=1).ravel()
        self.n_residuals = targets.size
        self.target_energy = 0.5 * float(np.sum(targets**2))
        self.limit = 1e3 * (1.0 + float(np.max(np.abs(targets))))
        self.tables, self.options = unit.kernel_settings(self.n)
        self.cols = tangent.column_map(unit.free_masks())

    def split(self, theta: np.ndarray):
        """Weights (p,) and window starts (W, 2n) of a parameter vector."""
        n_s = self.starts0.size
        return theta[:-n_s], theta[-n_s:].reshape(self.n_windows, 2 * self.n)

    def _runs(self, weights: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """Free runs (P, W, H, n) of the windows for weight vectors (P, p), starts (P, W, 2n)."""
        n_sets, n_win = weights.shape[0], self.n_windows
        unpacked = tuple(np.repeat(a, n_win, axis=0) for a in self.unit.unpack_weights(weights))
        q = starts[..., : self.n].reshape(-1, self.n)
        v = starts[..., self.n :].reshape(-1, self.n)
        out = np.empty((n_sets * n_win, *self.targets.shape[1:]))
        inputs = np.tile(self.inputs, (n_sets, 1, 1))  # (P * W, H, n_in), set-major like q
        with np.errstate(all="ignore"):
            for s in range(self.targets.shape[1]):
                u = inputs[:, s]
                try:
                    q, v = self.unit.advance(q, v, u, unpacked)
                except np.linalg.LinAlgError:  # a singular mass matrix somewhere
                    out[:] = np.nan
                    break
                q = np.where(np.abs(q) < self.limit, q, np.nan)
                out[:, s] = q
        return out.reshape(n_sets, n_win, *self.targets.shape[1:])

    def run(self, theta: np.ndarray, jacobian: bool):
        """The windows' angles (W, H, n) and, with ``jacobian``, their derivatives.

        The derivatives (W, H, n, p + 2n): in the weights and in each window's start
        (compiled, exact to rounding: :mod:`agents.models.mechanism_tangent`).
        """
        weights, starts = self.split(theta)
        mass, bias, gain = (a[0] for a in self.unit.unpack_weights(weights[None]))
        trajectory = np.empty(self.targets.shape)
        shape = (*self.targets.shape, self.cols.shape[1] + 2 * self.n) if jacobian else (0,) * 4
        sensitivity = np.empty(shape)
        tangent.run(
            np.ascontiguousarray(starts[:, : self.n]),
            np.ascontiguousarray(starts[:, self.n :]),
            np.ascontiguousarray(self.inputs, dtype=float),
            np.ascontiguousarray(mass),
            np.ascontiguousarray(bias),
            np.ascontiguousarray(gain),
            self.tables,
            self.options,
            self.cols,
            self.unit.dt / self.unit.substeps,
            self.unit.substeps,
            self.limit,
            trajectory,
            sensitivity,
            np.empty((self.n_windows, self.n)),
            np.empty((self.n_windows, self.n)),
        )
        return trajectory, sensitivity

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared errors (inf if a run is not finite): one run, no Jacobian.

        An L-M trial needs the loss alone; the Jacobian is computed where one is accepted.
        """
        if self._last is not None and np.array_equal(self._last[0], theta):
            return self._last[1][0]
        e = (self.targets - self.run(theta, jacobian=False)[0]).ravel()
        return 0.5 * float(e @ e) if np.all(np.isfinite(e)) else np.inf

    def normal_equations_at(self, theta: np.ndarray):
        """``(loss, J^T J, J^T e)`` at ``theta`` (or ``(inf, None, None)``).

        ``J`` from the runs' tangent (:mod:`agents.models.mechanism_tangent`): a start
        coordinate moves only its own window.
        """
        trajectory, sensitivity = self.run(theta, jacobian=True)
        e = (self.targets - trajectory).ravel()
        if not np.all(np.isfinite(e)):
            return np.inf, None, None
        n_win, n_c, p = self.n_windows, 2 * self.n, self.cols.shape[1]
        per_window = trajectory[0].size
        jac_w = sensitivity[..., :p].reshape(-1, p).T  # (p, n_res)
        jac_s = np.zeros((n_win * n_c, n_win * per_window))
        for w in range(n_win):
            block = sensitivity[w, ..., p:].reshape(per_window, n_c).T
            jac_s[w * n_c : (w + 1) * n_c, w * per_window : (w + 1) * per_window] = block
        jac = np.vstack([jac_w, jac_s])
        return 0.5 * float(e @ e), jac @ jac.T, jac @ e

    def finite_difference_normal_equations(self, theta: np.ndarray):
        """``(loss, J^T J, J^T e)`` with J by forward differences of numpy runs.

        The reference the tests check the tangent against (p + 1 + 2n runs).
        """
        weights, starts = self.split(theta)
        p, n_win, n_c = weights.size, self.n_windows, 2 * self.n
        h_w = 1e-6 * np.maximum(1.0, np.abs(weights))
        h_s = 1e-6 * np.maximum(1.0, np.abs(starts))  # (W, 2n)
        w_sets = np.vstack([weights, weights + np.diag(h_w), np.tile(weights, (n_c, 1))])
        s_sets = np.repeat(starts[None], 1 + p + n_c, axis=0)
        for c in range(n_c):
            s_sets[1 + p + c, :, c] += h_s[:, c]
        runs = self._runs(w_sets, s_sets)  # (P, W, H, n)
        e = (self.targets - runs[0]).ravel()
        base = runs[0].reshape(1, -1)
        jac_w = (runs[1 : 1 + p].reshape(p, -1) - base) / h_w[:, None]  # (p, n_res)
        per_window = runs[0].reshape(n_win, -1).shape[1]
        jac_s = np.zeros((n_win * n_c, n_win * per_window))
        for c in range(n_c):
            d = (runs[1 + p + c] - runs[0]).reshape(n_win, per_window) / h_s[:, [c]]
            for w in range(n_win):
                jac_s[w * n_c + c, w * per_window : (w + 1) * per_window] = d[w]
        jac = np.vstack([jac_w, jac_s])
        return 0.5 * float(e @ e), jac @ jac.T, jac @ e


def window_problem(unit: Any, recordings: list, horizon: int) -> WindowedFreeRun:
    """The refinement's problem: every recording cut into windows of ``horizon`` samples.

    ``recordings``: (u (N, m), q (N, n)) pairs; each window starts at the smoothed angle
    and velocity (the unit's Savitzky-Golay stencil), the first one stencil // 2 in.
    """
    starts_q, starts_v, inputs, targets = [], [], [], []
    for ui, yi in recordings:
        if yi.shape[0] < unit.stencil:
            continue  # too short to smooth a starting state
        q, v, torques = unit.smooth(yi, 0), unit.smooth(yi, 1), unit.torques(ui)
        for k in range(unit.stencil // 2, yi.shape[0] - horizon, horizon):
            starts_q.append(q[k])
            starts_v.append(v[k])
            inputs.append(torques[k : k + horizon])
            targets.append(yi[k + 1 : k + horizon + 1])
    if not starts_q:
        raise ValueError(f"no recording holds a window of {horizon} samples: use a shorter horizon")
    return WindowedFreeRun(
        unit, np.array(starts_q), np.array(starts_v), np.array(inputs), np.array(targets)
    )


def refine_on_windows(
    unit: Any, recordings: list, horizon: int, learner: LevenbergMarquardt
) -> FitResult:
    """Fit ``unit``'s weights on the free-run error of windows of ``horizon`` samples.

    ``recordings``: (u (N, m), q (N, n)) pairs. The unit keeps the fitted weights (its
    own if the first run already diverges: status ``"diverged"``).
    """
    problem = window_problem(unit, recordings, horizon)
    start = np.concatenate([unit.pack_weights(), problem.starts0])
    try:
        result = fit_batch(problem, start, [learner])
    except FloatingPointError:  # the starting weights already diverge on a window
        result = FitResult(theta=start, status="diverged", loss=[np.inf])
        result.message = (
            f"the free run of the current weights diverges on a window of {horizon} "
            "samples: weights unchanged (try a shorter horizon first)"
        )
    result.theta = problem.split(result.theta)[0]  # the window starts are not kept
    result.thetas = [problem.split(t)[0] for t in result.thetas]
    unit.mass, unit.bias, unit.gain = (a[0] for a in unit.unpack_weights(result.theta[None]))
    result.mode = "dynamic"
    result.learners = [f"L-M on the free-run error, windows of {horizon}"]
    return result
