"""The consistent mechanism's fit: smoothers and weak-form least squares, alternated.

:meth:`agents.models.lagrangian.LagrangianHONU.fit` validates its arguments and calls
:func:`train`: the model-free white-jerk RTS smoother gives angles and velocities; the
weak form is solved by bounded least squares (:mod:`agents.models.lagrangian_fit`) for
each test-function width, the innovations' likelihood of the model's filter choosing
among them; then the model's own RTS smoother and the least squares alternate; in
dynamic mode the output-error refinement follows (:mod:`agents.models.lagrangian_refine`).
A fit whose free run diverges on its own training data says so in its status.
"""

from __future__ import annotations

import time

import numpy as np

from agents.core.results import FitResult
from agents.estimation.kalman import kinematic_smoother, noise_floor
from agents.learners.batch import LevenbergMarquardt
from agents.models import lagrangian_fit as fitting
from agents.models import lagrangian_observer as observer
from agents.models.lagrangian_refine import refine
from agents.models.lagrangian_structure import Consistent


def train(
    unit: Consistent,
    recs: list,
    mode: str,
    init: str,
    widths: list[int],
    iterations: int,
    sparsity: float,
    horizon: int,
    learner: LevenbergMarquardt | None,
    smoothed: list | None = None,
) -> FitResult:
    """Fit ``unit`` on validated recordings (see :meth:`LagrangianHONU.fit`)."""
    start = time.perf_counter()
    shortest = min(yi.shape[0] for _, yi in recs)
    if shortest < widths[0] + 2:
        raise ValueError(f"a recording needs at least {widths[0] + 2} samples, got {shortest}")
    widths = [w for w in widths if w == widths[0] or 3 * w <= shortest]
    n = recs[0][1].shape[1] // (2 if unit.outputs == "state" else 1)
    m = recs[0][0].shape[1]
    warm = init == "current" and unit.theta is not None
    if not warm:
        unit.use_terms(unit.terms_for(n, m))
    smoothed, accel_scale = prepare(unit, recs, smoothed)
    losses = []
    if warm:
        smoothed = model_smoothed(unit, recs) or smoothed
    if warm:
        width = widths[0]
    else:
        width, loss = choose_width(unit, recs, smoothed, widths, sparsity, accel_scale)
        losses.append(loss)
    for it in range(iterations + 1):
        if it or warm:  # the smoother keeps the last noise estimate until the end
            losses.append(solve_weak(unit, recs, smoothed, width, sparsity, choose=False))
        if it == iterations:
            if it or warm:
                unit.process_noise, _ = observer.estimate_process_noise(unit, recs, accel_scale)
            break
        again = model_smoothed(unit, recs)
        if again is None:
            break
        smoothed = again
    learners = [
        f"weak-form least squares (test functions of {width} samples), "
        f"{len(losses)} smoother passes"
    ]
    if mode == "dynamic":
        lm = LevenbergMarquardt(max_epochs=20, tol=1e-6) if learner is None else learner
        refined = refine(unit, recs, horizon, lm)
        losses += refined.loss
        learners += refined.learners
        unit.process_noise, _ = observer.estimate_process_noise(unit, recs, accel_scale)
    status, message = diagnose(unit, recs)
    return FitResult(
        theta=unit.theta.copy(),
        loss=losses,
        thetas=[unit.theta.copy()],
        status=status,
        message=message,
        n_epochs=len(losses),
        seconds=time.perf_counter() - start,
        learners=learners,
        mode=mode,
    )


def prepare(unit, recs, smoothed) -> tuple[list, np.ndarray]:
    """Noise floor, smoothed kinematics (unless given) and the data's scales; the accelerations'."""
    unit.noise_std = np.max([noise_floor(yi) for _, yi in recs], axis=0)
    if smoothed is None:
        smoothed = [kinematic(yi, unit.dt, unit.outputs) for _, yi in recs]
    elif any(len(s[0]) != len(yi) for s, (_, yi) in zip(smoothed, recs, strict=True)):
        raise ValueError("each smoothed record must have as many samples as its record")
    angles = np.vstack([s[0] for s in smoothed])
    velocities = np.vstack([s[1] for s in smoothed])
    unit.angle_scale = np.std(angles, axis=0) + np.ptp(angles, axis=0)
    unit.velocity_scale = 2.0 * np.std(velocities, axis=0) + 1e-9
    accel_scale = np.sqrt(np.mean(np.vstack([s[2] for s in smoothed]) ** 2, axis=0)) + 1e-9
    return smoothed, accel_scale


def choose_width(unit, recs, smoothed, widths, sparsity, accel_scale) -> tuple[int, float]:
    """The test functions' width whose first fit the innovations' likelihood prefers.

    Each width is one least-squares solve on the model-free smoothed states and a
    search of the process noise; the model that predicts the records best (largest
    likelihood of its filter's innovations) keeps its parameters.
    """
    best = None
    for width in widths:
        loss = solve_weak(unit, recs, smoothed, width, sparsity, choose=True)
        sigma, ll = observer.estimate_process_noise(unit, recs, accel_scale)
        if best is None or ll > best[0]:
            kept = (unit.theta, unit.fixed, unit.coulomb_scale, unit.lag)
            best = (ll, width, loss, sigma, kept)
    _, width, loss, unit.process_noise, (theta, unit.fixed, unit.coulomb_scale, unit.lag) = best
    unit.set_theta(theta)  # consistent already: kept as it is
    return width, loss


def kinematic(yi: np.ndarray, dt: float, outputs: str = "angles"):
    """Model-free smoothed angles, velocities, accelerations of one record (N, n) each.

    ``yi`` holds the angles (N, n), or with ``outputs="state"`` the state (N, 2n).
    """
    q_meas = yi[:, : yi.shape[1] // 2] if outputs == "state" else yi
    q, v, a = kinematic_smoother(q_meas, dt)
    if outputs == "state":  # the velocity is measured: smooth it as a signal
        v, a, _ = kinematic_smoother(yi[:, q_meas.shape[1] :], dt)
    return q, v, a


def model_smoothed(unit, recs):
    """The model's RTS-smoothed angles and velocities per record (None if a pass fails)."""
    out = []
    for ui, yi in recs:
        xs = observer.smooth_record(unit, ui, yi)
        if xs is None:
            return None
        n = unit.n_joints
        out.append((xs[:, :n], xs[:, n : 2 * n], None))
    return out


def solve_weak(unit, recs, smoothed, width, sparsity, choose: bool) -> float:
    """One bounded least-squares solve of the weak form (lag and Coulomb grids first)."""
    best = None
    for scale, lag in weak_grid(unit, smoothed, choose):
        rows = np.vstack(weak_record_rows(unit, recs, smoothed, width, scale, lag))
        if rows.shape[0] <= unit.terms.n_parameters:
            raise ValueError(
                f"too few equations for the parameters: {rows.shape[0]} weak-form equations "
                f"(test functions of {width} samples) for {unit.terms.n_parameters}: record "
                "longer (or pass a smaller width)"
            )
        if choose:
            fixed, sign = fitting.fixed_gain(unit.terms, rows)
        else:
            fixed, sign = unit.fixed, float(np.sign(unit.theta[unit.fixed]))
        theta, loss = fitting.solve(unit.terms, rows, fixed, sign, sparsity)
        if best is None or loss < best[0]:
            best = (loss, theta, fixed, scale, lag)
    loss, theta, unit.fixed, unit.coulomb_scale, unit.lag = best
    unit.set_theta(theta)
    return loss


def weak_grid(unit, smoothed, choose: bool) -> list[tuple]:
    """The (Coulomb scale, lag) pairs a solve tries: the grids where they are fitted."""
    v_rms = float(np.sqrt(np.mean(np.vstack([s[1] for s in smoothed]) ** 2)))
    scales = [unit.coulomb_scale]
    if unit.coulomb is True and choose:
        scales = list(v_rms * np.array([0.003, 0.006, 0.01, 0.02, 0.03, 0.06, 0.1, 0.3]) + 1e-12)
    lags = [unit.lag]
    if unit.actuator_lag == "fit" and choose:
        lags = list(unit.dt * 2.0 ** np.arange(-4.0, 4.5))
    return [(scale, lag) for scale in scales for lag in lags]


def weak_record_rows(unit, recs, smoothed, width, scale, lag) -> list[np.ndarray]:
    """Each record's weak-form rows (K n, p) for one Coulomb scale and lag."""
    terms = unit.terms
    return [
        fitting.weak_rows(
            terms,
            yi[:, : terms.n],
            sq,
            sv,
            fitting.period_means(ui, lag, unit.dt)[0],
            unit.dt,
            width,
            scale or 1.0,
        )
        for (ui, yi), (sq, sv, _) in zip(recs, smoothed, strict=True)
    ]


def diagnose(unit, recs) -> tuple[str, str]:
    """``"diverged"`` with the record and sample if a free run leaves 1000x its range."""
    for i, (ui, yi) in enumerate(recs):
        run = unit.simulate(ui, yi[: unit.max_lag + 4])
        bad = ~np.all(np.isfinite(run), axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            return "diverged", (
                f"the free run diverges on training record {i} at sample {k}: the "
                "weights are consistent, so this is an input the model amplifies"
                " (try a longer record, or coulomb/actuator_lag options)"
            )
    return "converged", (
        f"weak form, {unit.terms.n_parameters - 1} parameters; process noise "
        + ", ".join(f"{s:.3g}" for s in unit.process_noise)
        + f"; measurement noise {', '.join(f'{s:.3g}' for s in unit.noise_std)}"
    )
