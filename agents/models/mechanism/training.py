"""A mechanism's fit: smoothers and least squares of the equation error, then output error.

:meth:`agents.MechanismHONU.fit` validates its arguments and calls :func:`train`: the
model-free white-jerk RTS smoother gives angles and velocities; the equation error (the
weak form, :mod:`.weak`, or central differences where the inputs are held) is solved by
the structure's least squares (consistent: bounded, on the identifiable inertia, then
projected, :mod:`.constraints`; free: per joint) for each test-function width, the
innovations' likelihood of the model's filter choosing among them; then the model's own
RTS smoother and the least squares alternate; in dynamic mode the output-error
refinement follows (:mod:`.refine`). A fit whose free run diverges on its own training
data says so in its status.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from scipy.signal import savgol_filter

import agents.models.mechanism.files as files
import agents.models.mechanism.observer as observer
from agents.core.results import FitResult
from agents.estimation.kalman import noise_floor
from agents.learners.batch import LevenbergMarquardt
from agents.models.mechanism.refine import refine
from agents.models.mechanism.weak import equation_rows, period_means, weak_rows

NOISE_ONLY = 0.5  # a noise floor this fraction of the outputs' spread: nothing to explain
CLEAN = 1e-4  # noise floor / spread below which differences are tried (clean: 1e-5 .. 4e-5)
DIFFERENCES = 0  # the "width" of the central-difference estimator among the choices


def train(
    unit,
    recs: list,
    mode: str,
    init: str,
    widths: list[int],
    iterations: int,
    sparsity: float,
    horizon: int,
    learner: LevenbergMarquardt | None,
    smoothed: list | None = None,
    estimator: str = "weak",
    process_noise: float | None = None,
) -> FitResult:
    """Fit ``unit`` on validated recordings (see :meth:`agents.MechanismHONU.fit`)."""
    start = time.perf_counter()
    n = recs[0][1].shape[1] // (2 if unit.outputs == "state" else 1)
    m = recs[0][0].shape[1]
    warm = init == "current" and unit.theta is not None
    files.check_memory(unit, n, m, sum(len(yi) for _, yi in recs))  # before anything is built
    if not warm:
        unit.use_terms(unit.terms_for(n, m))
    smoothed, accel_scale = prepare(unit, recs, smoothed)
    losses, width = [], None
    if warm and mode == "dynamic":  # the refinement alone, from the current parameters
        iterations = -1
    else:
        choices = [] if estimator == "differences" else usable_widths(unit, recs, widths)
        total = sum(len(ui) for ui, _ in recs)
        held = sum(int(held_inputs(ui, 1).sum()) for ui, _ in recs) > 0.8 * total
        spread = np.std(np.vstack([yi for _, yi in recs]), axis=0)
        clean = bool(np.all(unit.noise_std <= CLEAN * spread))  # differences amplify noise
        if estimator == "differences" or (estimator == "auto" and held and clean):
            choices.append(DIFFERENCES)
        if warm:
            width = choices[0]
            losses.append(solve(unit, recs, smoothed, width, sparsity, choose=False))
        else:
            width, loss = choose(
                unit, recs, smoothed, choices, sparsity, accel_scale, process_noise
            )
            losses.append(loss)
    for _ in range(iterations if width != DIFFERENCES else 0):
        again = model_smoothed(unit, recs)
        if again is None:
            break
        smoothed = again
        losses.append(solve(unit, recs, smoothed, width, sparsity, choose=False))
    if len(losses) > 1 or (warm and width is not None):  # the noise of the final parameters
        unit.process_noise, _ = observer.estimate_process_noise(
            unit, recs, accel_scale, process_noise
        )
    learners = [
        "the current parameters"
        if width is None
        else "least squares on central differences (inputs held over the stencil)"
        if width == DIFFERENCES
        else f"weak-form least squares (test functions of {width} samples), "
        f"{len(losses)} smoother passes"
    ]
    if mode == "dynamic":
        lm = LevenbergMarquardt(max_epochs=20, tol=1e-6) if learner is None else learner
        refined = refine(unit, recs, horizon, lm)
        losses += refined.loss
        learners += refined.learners
        unit.process_noise, _ = observer.estimate_process_noise(
            unit, recs, accel_scale, process_noise
        )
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


def usable_widths(unit, recs, widths) -> list[int]:
    """The widths whose test functions give more equations than parameters (the first kept).

    A width wider than a third of the shortest record, or leaving too few equations for
    the parameters, is skipped; with none left, the refusal names what to change.
    """
    shortest = min(yi.shape[0] for _, yi in recs)
    if shortest < widths[0] + 2:
        raise ValueError(f"a recording needs at least {widths[0] + 2} samples, got {shortest}")
    p = unit.terms.n_parameters
    ok = []
    for w in widths:
        half = (w - 1) // 2
        rows = (
            sum(len(range(half, len(ui) - half, max(1, half // 2))) for ui, _ in recs)
            * unit.terms.n
        )
        if rows > p and (w == widths[0] or 3 * w <= shortest):
            ok.append(w)
    if not ok:
        raise ValueError(
            f"too few equations for the parameters: test functions of {widths[0]} samples give "
            f"fewer weak-form equations than the {p} parameters; record longer, pass a "
            f"smaller width, or fewer parameters ({unit.size_hint()})"
        )
    return ok


def prepare(unit, recs, smoothed) -> tuple[list, np.ndarray]:
    """Noise floor, smoothed kinematics (unless given) and the data's scales; the accelerations'."""
    unit.noise_std = np.max([noise_floor(yi) for _, yi in recs], axis=0)
    if smoothed is None:
        smoothed = [observer.kinematic(yi, unit.dt, unit.outputs) for _, yi in recs]
    elif any(len(s[0]) != len(yi) for s, (_, yi) in zip(smoothed, recs, strict=True)):
        raise ValueError("each smoothed record must have as many samples as its record")
    angles = np.vstack([s[0] for s in smoothed])
    velocities = np.vstack([s[1] for s in smoothed])
    unit.angle_scale = np.std(angles, axis=0) + np.ptp(angles, axis=0)
    unit.velocity_scale = 2.0 * np.std(velocities, axis=0) + 1e-9
    pick = np.linspace(0, len(angles) - 1, 32).astype(int)  # states the records visit
    inputs = np.vstack([ui for ui, _ in recs])[pick]
    unit.probes = (np.hstack([angles, velocities])[pick], inputs)
    accel_scale = np.sqrt(np.mean(np.vstack([s[2] for s in smoothed]) ** 2, axis=0)) + 1e-9
    return smoothed, accel_scale


def choose(
    unit, recs, smoothed, choices, sparsity, accel_scale, fixed: float | None = None
) -> tuple[int, float]:
    """The weak form's width (or central differences) whose first fit predicts best.

    Each choice is one least-squares solve (on the model-free smoothed states) and a
    search of the process noise; the model whose filter's innovations are likeliest on
    the records keeps its parameters (on clean held steps the differences win, on noisy
    ones the weak form). ``fixed``: the process noise is ``fixed * accel_scale``, not
    searched (one filter pass per choice, none for a single choice).
    """
    if fixed is not None and len(choices) == 1:
        loss = solve(unit, recs, smoothed, choices[0], sparsity, choose=True)
        unit.process_noise = np.maximum(accel_scale * fixed, 1e-12)
        return choices[0], loss
    best, around = None, None
    for width in choices:
        loss = solve(unit, recs, smoothed, width, sparsity, choose=True)
        sigma, ll, exponent = observer.search_process_noise(unit, recs, accel_scale, around, fixed)
        around = exponent if around is None else around  # the first choice's: a warm start
        if best is None or ll > best[0]:
            kept = (unit.theta, unit.fixed, unit.coulomb_scale, unit.lag)
            best = (ll, width, loss, sigma, kept)
    _, width, loss, unit.process_noise, (theta, unit.fixed, unit.coulomb_scale, unit.lag) = best
    unit.set_theta(theta)  # admissible already: kept as it is
    return width, loss


def solve(unit, recs, smoothed, width, sparsity, choose: bool) -> float:
    """One least-squares solve: the weak form of ``width``, or central differences."""
    if width == DIFFERENCES:
        return solve_rows(unit, difference_rows, recs, None, sparsity, choose)
    return solve_weak(unit, recs, smoothed, width, sparsity, choose)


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
    """One least-squares solve of the weak form (lag and Coulomb grids first)."""

    def rows_of(unit, recs, scale, lag):
        return weak_record_rows(unit, recs, smoothed, width, scale, lag)

    return solve_rows(unit, rows_of, recs, smoothed, sparsity, choose)


def solve_rows(unit, rows_of, recs, smoothed, sparsity, choose: bool) -> float:
    """The structure's least squares on ``rows_of(unit, recs, scale, lag)``, best grid point."""
    best = None
    for scale, lag in weak_grid(unit, smoothed, recs, choose):
        rows = np.vstack(rows_of(unit, recs, scale, lag))
        if rows.shape[0] <= unit.terms.n_parameters:
            raise ValueError(
                f"too few equations for the parameters: {rows.shape[0]} equations for "
                f"{unit.terms.n_parameters}: record longer, or fewer parameters "
                f"({unit.size_hint()})"
            )
        if choose:
            fixed, values = unit.terms.choose_fixed(rows)
        else:
            fixed, values = unit.fixed, np.sign(unit.theta[unit.fixed])
        theta, loss = unit.terms.solve(rows, fixed, values, sparsity)
        if best is None or loss < best[0]:
            best = (loss, theta, fixed, scale, lag)
    loss, theta, unit.fixed, unit.coulomb_scale, unit.lag = best
    unit.set_theta(theta)
    return loss


def weak_grid(unit, smoothed, recs, choose: bool) -> list[tuple]:
    """The (Coulomb scale, lag) pairs a solve tries: the grids where they are fitted."""
    if smoothed is None:
        v = np.vstack([savgol_velocity(unit, yi) for _, yi in recs])
    else:
        v = np.vstack([s[1] for s in smoothed])
    v_rms = float(np.sqrt(np.mean(v**2)))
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
        weak_rows(
            terms,
            yi[:, : terms.n],
            sq,
            sv,
            period_means(ui, lag, unit.dt)[0],
            unit.dt,
            width,
            scale or 1.0,
        )
        for (ui, yi), (sq, sv, _) in zip(recs, smoothed, strict=True)
    ]


def savgol_velocity(unit, yi: np.ndarray, deriv: int = 1) -> np.ndarray:
    """The angles' velocity (or acceleration) by the unit's Savitzky-Golay stencil."""
    q = yi[:, : unit.terms.n]
    return savgol_filter(q, unit.stencil, unit.savgol_order, deriv=deriv, delta=unit.dt, axis=0)


def held_inputs(u: np.ndarray, half: int) -> np.ndarray:
    """Samples k (N,) whose inputs ``u[k-half .. k+half-1]`` are one held value."""
    steps = np.any(np.diff(u, axis=0) != 0, axis=1).astype(int)
    changes = np.concatenate([[0], np.cumsum(steps)])  # segment index of every sample
    k = np.arange(u.shape[0])
    ok = (k >= half) & (k < u.shape[0] - half)
    lo, hi = np.clip(k - half, 0, None), np.clip(k + half - 1, 0, u.shape[0] - 1)
    return ok & (changes[lo] == changes[hi])


def difference_rows(unit, recs, scale, lag) -> list[np.ndarray]:
    """Pointwise rows (K n, p) at the samples whose stencil lies inside one held input.

    Velocities and accelerations by the unit's Savitzky-Golay stencil (exact on clean
    held-step data: the acceleration jumps only where the input steps).
    """
    out, used = [], 0
    for ui, yi in recs:
        if yi.shape[0] < unit.stencil:
            raise ValueError(f"a recording needs at least {unit.stencil} samples, got {len(yi)}")
        k = np.flatnonzero(held_inputs(ui, unit.stencil // 2))
        used += k.size
        if not k.size:
            continue
        q = yi[:, : unit.terms.n]
        v, a = savgol_velocity(unit, yi), savgol_velocity(unit, yi, 2)
        torque = period_means(ui, lag, unit.dt)[1]
        rows = equation_rows(unit.terms, q[k], v[k], a[k], torque[k], scale or 1.0)
        out.append(rows.reshape(-1, unit.terms.n_parameters))
    if used * unit.terms.n <= 2 * unit.terms.n_parameters:
        raise ValueError(
            f"only {used} samples lie inside held inputs for {unit.terms.n_parameters} "
            "parameters: record longer, hold the inputs for more samples, or pass "
            "estimator='weak', which fits any input signal"
        )
    return out


def diagnose(unit, recs) -> tuple[str, str]:
    """``"diverged"`` with the record and sample if a free run leaves 1000x its range."""
    for i, (ui, yi) in enumerate(recs):
        run = unit.simulate(ui, yi[: unit.max_lag + 4])
        bad = ~np.all(np.isfinite(run), axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            return "diverged", f"the free run diverges on training record {i} at sample {k}: " + (
                unit.divergence_hint()
            )
    spread = np.std(np.vstack([yi for _, yi in recs]), axis=0)
    if np.all(unit.noise_std >= NOISE_ONLY * spread):  # the fit has nothing to explain
        text = (
            f"the outputs are mostly noise (noise floor {np.max(unit.noise_std):.3g} for a "
            f"spread of {np.max(spread):.3g}): the fit explains little of them; check the "
            "sensor channel, dt, and that the input drives the plant"
        )
        warnings.warn(text, UserWarning, stacklevel=4)
        return "converged", text
    return "converged", (
        f"{unit.structure} structure, {unit.n_parameters} parameters; process noise "
        + ", ".join(f"{s:.3g}" for s in unit.process_noise)
        + f"; measurement noise {', '.join(f'{s:.3g}' for s in unit.noise_std)}"
    )
