"""The training loops behind ``HONU.fit``: online passes and the dynamic batch problem.

Everything here works in the unit's internal (normalized) signals.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from agents.core.progress import Progress
from agents.core.results import FitResult
from agents.core.threads import one_blas_thread
from agents.learners.batch import LevenbergMarquardt, Problem
from agents.learners.front import fit_batch
from agents.learners.online import OnlineLearner
from agents.maths.output_maps import shared_direct
from agents.maths.recurrent import fill_regressor, free_run, free_run_batch, sensitivity_step
from agents.maths.regressors import Lags

JACOBIANS = ("exact", "static")


class DynamicProblem(Problem):
    """Least squares on the free-run (simulation) error of a dynamic unit.

    The loss sums over recordings, each simulated from its own first ``max_lag``
    measured samples; the Jacobian is the exact recurrent one
    (:func:`agents.maths.recurrent.free_run`). A run that diverges has infinite loss, so
    L-M rejects the step that caused it.
    """

    linear = False

    def __init__(
        self,
        basis,
        lags: Lags,
        recordings,
        divergence_factor: float = 1e3,
        mask: np.ndarray | None = None,
        template: np.ndarray | None = None,
    ):
        self.basis, self.lags = basis, lags
        self.recordings = recordings
        # mask: which entries of P.ravel() are fitted; the others stay as in template
        self.mask, self.template = mask, template
        m = lags.max_lag
        self.n_residuals = sum((y.shape[0] - m) * y.shape[1] for _, y in recordings)
        self.target_energy = sum(0.5 * float(np.sum(np.abs(y[m:]) ** 2)) for _, y in recordings)
        scale = max(float(np.max(np.abs(y))) for _, y in recordings)
        self.limit = divergence_factor * (1.0 + scale)
        self.n_out = recordings[0][1].shape[1]
        # equal-length recordings of a linear-in-parameters map run as one batch
        lengths = {y.shape[0] for _, y in recordings}
        self.batched = len(recordings) > 1 and len(lengths) == 1 and basis.linear
        if self.batched:
            self._u = np.stack([u for u, _ in recordings])
            self._y = np.stack([y for _, y in recordings])

    def expand(self, theta: np.ndarray) -> np.ndarray:
        """Full flattened parameters from the fitted ones (all of them without a mask)."""
        if self.mask is None:
            return theta
        full = self.template.ravel().copy()
        full[self.mask] = theta
        return full

    def _w(self, theta: np.ndarray) -> np.ndarray:
        return self.expand(theta).reshape(self.n_out, -1)

    def _runs(self, theta: np.ndarray, jacobian: bool):
        """``[(y_sim, S, y), ...]`` per recording (one batch when batched); None on divergence."""
        w = self._w(theta)
        if self.batched:
            run = free_run_batch(
                self.basis, w, self.lags, self._u, self._y, jacobian=jacobian, limit=self.limit
            )
            if run.diverged_at is not None:
                return None
            jac = run.jacobian if jacobian else [None] * len(self._y)
            return list(zip(run.y, jac, self._y, strict=True))
        runs = []
        for u, y in self.recordings:
            run = free_run(self.basis, w, self.lags, u, y, jacobian=jacobian, limit=self.limit)
            if run.diverged_at is not None:
                return None
            runs.append((run.y, run.jacobian, y))
        return runs

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared free-run errors; ``inf`` if a run diverges."""
        runs = self._runs(theta, jacobian=False)
        if runs is None:
            return np.inf
        m = self.lags.max_lag
        return sum(0.5 * float(np.sum(np.abs(y[m:] - y_sim[m:]) ** 2)) for y_sim, _, y in runs)

    def normal_equations(self, theta: np.ndarray):
        """``(loss, J^H J, J^H e)`` with the recurrent Jacobian J."""
        runs = self._runs(theta, jacobian=True)
        if runs is None:
            raise FloatingPointError("the free run diverges at the current weights")
        m = self.lags.max_lag
        n_full = theta.size if self.mask is None else self.mask.size  # columns before masking
        a = np.zeros((theta.size, theta.size), dtype=theta.dtype)
        b = np.zeros(theta.size, dtype=theta.dtype)
        total = 0.0
        for y_sim, jacobian, y in runs:
            e = (y[m:] - y_sim[m:]).reshape(-1)
            jac = jacobian[m:].reshape(-1, n_full)
            if self.mask is not None:
                jac = jac[:, self.mask]
            with np.errstate(over="ignore", invalid="ignore"):
                a += jac.conj().T @ jac
                b += jac.conj().T @ e
            total += 0.5 * float(np.sum(np.abs(e) ** 2))
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise FloatingPointError("the recurrent Jacobian overflows at the current weights")
        return total, a, b


def windows(recordings, max_lag: int, horizon: int) -> list:
    """Cut recordings into windows of ``max_lag + horizon`` samples, every ``horizon``.

    Each window is a recording of its own, simulated from its first ``max_lag`` measured
    samples: the free-run error over ``horizon`` steps (multiple shooting). Windows cut
    short by a recording's end are dropped (unless no full one exists), so the rest share
    one length and run as one batch.
    """
    out = []
    length = max_lag + horizon
    for u, y in recordings:
        for start in range(0, y.shape[0] - max_lag - 1, horizon):
            stop = min(start + length, y.shape[0])
            out.append((u[start:stop], y[start:stop]))
    full = [w for w in out if w[1].shape[0] == length]
    # equal lengths run as one batch: drop the short tail windows when others exist
    return full if full else out


def fit_online(
    P: np.ndarray,  # noqa: N803
    basis,
    lags: Lags,
    recordings,
    learner: OnlineLearner,
    mode: str,
    epochs: int,
    jacobian: str = "exact",
) -> FitResult:
    """Adapt the parameters ``P`` (n_out, p) sample by sample over ``epochs`` passes.

    Static mode: the regressors are measured and ``C = df_o/dP_o`` (``col^r(x_k)`` for a
    HONU). Dynamic mode: the unit runs free from each recording's initial samples and
    adapts on its simulation error; ``jacobian="exact"`` uses the real-time recurrent
    sensitivity of each output to its own parameters (exact for one output), ``"static"``
    the thesis's direct derivative at the unit's own regressor.

    Returns a :class:`FitResult` (parameters per pass, the mean squared a-priori error of
    each pass, the errors of the last pass, refusals).
    """
    if jacobian not in JACOBIANS:
        raise ValueError(f"jacobian must be one of {JACOBIANS}, got {jacobian!r}")
    start = time.perf_counter()
    n_out, n_p = P.shape
    refused_before = learner.n_refused
    result = FitResult(theta=P.ravel().copy(), mode=mode)
    result.thetas.append(P.ravel().copy())
    m = lags.max_lag
    if mode == "static":
        prepared = [lags.matrix(u, y) for u, y in recordings]
        if basis.linear:  # the features do not depend on P: compute them once, row-major
            prepared = [(np.ascontiguousarray(basis.features(x)), t) for x, t in prepared]
    errors: list[np.ndarray] = []
    diverged: list[tuple[int, int]] = []
    passes = np.errstate(over="ignore", invalid="ignore")  # overflows are judged below
    passes.__enter__()
    threads = one_blas_thread()  # per-sample updates are small problems (agents.core.threads)
    threads.__enter__()
    per_pass = sum(max(0, len(y) - m) for _, y in recordings)
    bar = Progress(epochs * per_pass, desc=f"{type(learner).__name__} online", delay=2.0)
    try:
        for _ in range(epochs):
            errors = []
            if mode == "static":
                for xs, targets in prepared:
                    for x, target in zip(xs, targets, strict=True):
                        if basis.linear:  # x holds the features: dy_o/dP_o = phi for every output
                            y_hat, direct = P @ x, shared_direct(x, P)
                        else:
                            y_hat, direct = basis.step(x, P)
                        e = target - y_hat
                        P, _ = learner.update(P, direct, e)  # noqa: N806
                        errors.append(e)
            else:
                for i, (u, y) in enumerate(recordings):
                    yhat = np.array(y, dtype=np.result_type(P, y))
                    yhat[m:] = np.nan
                    x = np.empty(lags.n, dtype=yhat.dtype)
                    jac = np.zeros((len(y), n_out, n_out * n_p), dtype=yhat.dtype)
                    limit = 1e3 * (1.0 + float(np.max(np.abs(y))))
                    for k in range(m - 1, len(y) - 1):
                        fill_regressor(x, lags, yhat, u, k)
                        with np.errstate(over="ignore", invalid="ignore"):
                            yhat[k + 1], direct = basis.step(x, P)
                        if not (np.abs(yhat[k + 1]) < limit).all():
                            diverged.append((i, k + 1))  # the free run left the data's range
                            break
                        e = y[k + 1] - yhat[k + 1]
                        if jacobian == "exact":
                            sensitivity_step(jac, k, direct, x, P, basis, lags)
                            direct = np.stack(
                                [jac[k + 1, o, o * n_p : (o + 1) * n_p] for o in range(n_out)]
                            )
                        P, _ = learner.update(P, direct, e)  # noqa: N806
                        errors.append(e)
            bar.advance(per_pass)  # one redraw per pass: nothing added to the per-sample loop
            result.thetas.append(P.ravel().copy())
            err = np.array(errors)
            result.loss.append(float(np.mean(np.abs(err) ** 2)) if err.size else np.nan)
    finally:  # the floating-point state and the threads as they were, whatever happens
        threads.__exit__(None, None, None)
        passes.__exit__(None, None, None)
    bar.close()
    result.theta = P.ravel().copy()
    result.n_epochs = epochs
    result.errors = np.array(errors).reshape(-1, n_out)
    result.n_refused = learner.n_refused - refused_before
    result.status = "completed"
    result.message = f"{epochs} online pass(es); {result.n_refused} update(s) refused"
    power = float(np.mean([np.mean(np.abs(y) ** 2) for _, y in recordings]))
    judge_online(result, learner, epochs * per_pass, power)  # refusals count every pass
    if diverged:
        rec, sample = diverged[-1]
        result.status = "diverged"
        result.message += (
            f"; the free run diverged {len(diverged)} time(s), last in recording {rec} at "
            f"sample {sample} (adaptation on it stopped there)"
        )
    result.learners.append(f"{type(learner).__name__}({epochs} passes)")
    result.seconds = time.perf_counter() - start
    return result


def judge_online(result: FitResult, learner, n_steps: int, power: float) -> None:
    """Mark an online fit ``diverged`` (its error grows) or ``stalled`` (updates refused).

    Growth: the last tenth of the errors (or the last pass) has a mean squared error 10x
    the first tenth's (or the first pass's) and above the targets' mean square
    ``power`` (worse than predicting zero), or is not finite. Stalled: more than half
    the updates were refused. The message names the learner setting to change.
    """
    errors = np.abs(result.errors) ** 2
    tenth = max(1, len(errors) // 10)
    with np.errstate(all="ignore"):
        first, last = float(np.mean(errors[:tenth])), float(np.mean(errors[-tenth:]))
    losses = np.asarray(result.loss, dtype=float)
    grew = not np.isfinite(last) or last > max(10.0 * first, power) + 1e-300
    grew = grew or (losses.size > 1 and not losses[-1] <= max(10.0 * losses[0], power))
    refused = result.n_refused / max(1, n_steps)
    name = type(learner).__name__
    if grew:
        result.status = "diverged"
        result.message += (
            f"; the error grew ({first:.3g} -> {last:.3g}): {name}'s {learner.setting}"
        )
    elif refused > 0.5:
        result.status = "stalled"
        result.message += (
            f"; {100 * refused:.0f} % of the updates were refused: {name}'s {learner.setting}"
        )


class NonlinearStaticProblem(Problem):
    """One-step least squares of a unit not linear in its parameters (the ECV-HONU).

    The Jacobian ``df_o/dP_o`` depends on P, so it is recomputed at every epoch; each
    output's residuals depend on its own row only, so ``J^H J`` is block-diagonal.
    """

    linear = False

    def __init__(self, basis, x: np.ndarray, targets: np.ndarray) -> None:
        self.basis, self.x, self.targets = basis, x, targets
        self.phi = basis.features(x)  # the polynomial part does not change: computed once
        self.n_out = targets.shape[1]
        self.n_residuals = targets.size
        self.target_energy = 0.5 * float(np.sum(np.abs(targets) ** 2))

    def _p(self, theta: np.ndarray) -> np.ndarray:
        return theta.reshape(self.n_out, -1)

    def separable(self):
        """``(Phi, targets, shift, n_poly)`` for :class:`agents.VariableProjection`.

        ``shift(omega, o) -> (s, ds)``: output o's ``s = sum_i (exp(omega_i x_i) - 1)``
        (N,) and ``ds/domega`` (N, n - 1), for an output map linear in its first
        ``n_poly`` parameters (the ECV-HONU); None for another map.
        """
        n_poly = getattr(self.basis, "n_poly", None)
        if n_poly is None:
            return None
        xs = self.x[:, 1:]

        def shift(omega: np.ndarray, o: int):
            expo = np.exp(xs * omega)
            return np.sum(expo - 1.0, axis=1), xs * expo

        return self.phi, self.targets, shift, n_poly

    def loss(self, theta: np.ndarray) -> float:
        """Half the sum of squared one-step errors (inf on overflow)."""
        with np.errstate(over="ignore", invalid="ignore"):
            e = self.targets - self.basis.outputs(self.x, self._p(theta), self.phi)
            value = 0.5 * float(np.sum(np.abs(e) ** 2))
        return value if np.isfinite(value) else np.inf

    def normal_equations(self, theta: np.ndarray):
        """``(loss, blockdiag(J_o^H J_o), J^H e)`` at ``theta``."""
        p = self._p(theta)
        e = self.targets - self.basis.outputs(self.x, p, self.phi)
        jac = self.basis.jacobian(self.x, p, self.phi)  # (N, n_out, p)
        n_p = p.shape[1]
        a = np.zeros((theta.size, theta.size), dtype=np.result_type(jac, theta))
        b = np.zeros(theta.size, dtype=a.dtype)
        for o in range(self.n_out):
            jo = jac[:, o, :]
            block = slice(o * n_p, (o + 1) * n_p)
            a[block, block] = jo.conj().T @ jo
            b[block] = jo.conj().T @ e[:, o]
        return 0.5 * float(np.sum(np.abs(e) ** 2)), a, b


def _capped(learner, epochs: int):
    """A copy of an L-M learner with at most ``epochs`` epochs (other learners as they are)."""
    if not isinstance(learner, LevenbergMarquardt) or learner.max_epochs <= epochs:
        return learner
    capped = copy.copy(learner)
    capped.max_epochs = epochs
    return capped


def fit_dynamic(
    basis, lags: Lags, weights: np.ndarray, trainable, recs: list, learners: list
) -> FitResult:
    """L-M on the free-run error from ``weights``; from an unstable start, on growing horizons.

    ``trainable`` (bool, shape of weights, or None) restricts the fit to a sparse support.

    When the starting weights already diverge in free run on the training data (or
    their recurrent sensitivities overflow), the loss has no usable Jacobian. The fit
    then runs on windows of ``H`` samples, each simulated from its own measured
    initial values (multiple shooting), with H growing 4x per stage from 2 until a
    stage's weights run stably on the whole records, which the last stage fits.
    """
    mask = None if trainable is None else trainable.ravel()
    template = weights.copy()

    def problem(records) -> DynamicProblem:
        return DynamicProblem(basis, lags, records, mask=mask, template=template)

    theta = weights.ravel().copy() if mask is None else weights.ravel()[mask]
    full = problem(recs)
    if np.isfinite(full.loss(theta)):
        try:
            return _expanded(fit_batch(full, theta, learners), full)
        except FloatingPointError:  # sensitivities overflow: unstable, start on windows
            pass
    longest = max(u.shape[0] for u, _ in recs)
    stages, horizon, result = [], 2, None
    # the intermediate stages only need weights that run stably: 20 L-M epochs each
    staged = [_capped(item, 20) for item in learners]
    while horizon < longest:
        windowed = problem(windows(recs, lags.max_lag, horizon))
        if not np.isfinite(windowed.loss(theta)):
            break  # even this horizon diverges from the current weights
        try:
            result = fit_batch(windowed, theta, staged)
        except FloatingPointError:
            break
        theta = result.theta
        stages.append(f"H={horizon}: " + ", ".join(result.learners))
        if np.isfinite(full.loss(theta)):
            break
        horizon *= 4
    finished = False
    if np.isfinite(full.loss(theta)):
        try:
            result = fit_batch(full, theta, learners)
            stages.append("full records: " + ", ".join(result.learners))
            finished = True
        except FloatingPointError:
            pass
    if not finished:
        if result is None:
            result = FitResult(theta=theta, loss=[np.inf], thetas=[theta.copy()])
        result.status = "diverged"
        reached = horizon // 4 if stages else 0
        result.message = (
            f"the free run diverges on the whole records; fitted on windows up to "
            f"H={reached} samples. Try fit(..., mode='dynamic', horizon={max(reached, 2)}) "
            "(windows from measured starts: multiple shooting), a static fit, or a lower "
            "order or fewer lags"
        )
    return _expanded(result, full).but(learners=stages)


def _expanded(result: FitResult, problem: DynamicProblem) -> FitResult:
    """The result with a masked fit's parameters mapped back to full weights."""
    return result.but(
        theta=problem.expand(result.theta),
        thetas=[problem.expand(t) for t in result.thetas],
        mode="dynamic",
    )
