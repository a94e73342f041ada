"""A mechanism's observer: an extended Kalman filter on its own step, for both structures.

The state is ``s = [q, q', x]`` (``x`` the actuator's torques with a lag); the measurement
is the angles (``outputs="angles"``) or the angles and velocities (``"state"``), with
noise ``R = diag(noise_std^2)``. The model's error is a random acceleration per joint,
``Q_j = sigma_j^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` (white noise on q'' over a sample),
``sigma`` estimated by the innovations' likelihood (:func:`estimate_process_noise`). The
filter's arithmetic is :mod:`agents.estimation.kalman`; the step and its Jacobian are
:mod:`.kernel`'s. Here: the settings, the passes over records (filter, RTS smoother), the
start of a free run fitted to its head, the free runs and k-step predictions from
filtered states, and the stream state of the step API.
"""

from __future__ import annotations

import math
from collections import deque
from functools import lru_cache

import numpy as np
from scipy.signal import savgol_coeffs

import agents.models.mechanism.kernel as kernel
import agents.models.mechanism.weak as weak
from agents.estimation.kalman import kinematic_smoother, rts_smooth, update
from agents.maths.initial_state import fit_starts

ACCURACY = 0.05  # h |lambda| of a step: accurate to about 1e-7 over thousands of samples
MAX_RK4 = 64  # RK4 steps per sample beyond which the implicit step takes over ("auto")
MAX_STEPS = 10_000  # RK4 steps per sample at most (integrator="rk4")
RK4_STABLE = 2.0  # h |lambda| below RK4's stability limit (2.8) with a margin
STIFF = 20.0  # h |lambda| from which the implicit step damps a mode rather than follows it


def step_count(unit, theta: np.ndarray, scale, lag) -> tuple[int, bool]:
    """Steps per sample and whether they are implicit (ROS2) rather than RK4.

    RK4 keeps ``h |lambda|`` at or below :data:`ACCURACY` for every eigenvalue ``lambda``
    of the rates' Jacobian ``ds'/ds`` (exact, complex step) over the training record's
    states (a loaded model: random angles and velocities of its training spread):
    gravity's and the springs' stiffness, the damping, the Coulomb slope and the Coriolis
    terms at those velocities, in the model's own inertia. RK4 is stable to ``h lambda``
    2.8 but accurate only well below (the clean pendulum's free run: NRMSE 5.6e-7 at ``h
    lambda`` 0.083, 6.1e-8 at 0.042). Where that needs more than :data:`MAX_RK4` steps
    (a tiny inertia behind a damper or a spring) and ``integrator`` allows, the implicit
    ROS2 step (:func:`.kernel.implicit_step`, L-stable) takes the fewest steps that keep
    every mode either accurate or at ``h |lambda|`` >= :data:`STIFF`, where it is damped
    as the stiff mode it is. ``unit.substeps`` given: that many steps, implicit where
    RK4's ``h |lambda|`` would pass :data:`RK4_STABLE` (``integrator="auto"``).
    """
    n, m = unit.terms.n, unit.terms.m
    if unit.probes is not None:
        states, inputs = unit.probes
    else:
        rng = np.random.default_rng(0)
        spread = 1.0 if unit.velocity_scale is None else unit.velocity_scale
        v = rng.uniform(-1.0, 1.0, (16, n)) * spread
        states, inputs = np.hstack([rng.uniform(-np.pi, np.pi, (16, n)), v]), np.zeros((16, m))
    if lag:  # the actuator at rest at its input
        states = np.hstack([states, inputs])
    a = np.empty((states.shape[0], 2 * n, 2 * n))
    model = unit.terms.kernel(theta, scale, lag, unit.reference)
    kernel.rate_matrices(np.ascontiguousarray(states), np.ascontiguousarray(inputs), model, n, a)
    finite = np.all(np.isfinite(a))
    rates = unit.dt * np.abs(np.linalg.eigvals(a)).ravel() if finite else np.array([np.inf])
    if unit.substeps is not None:  # the steps given: implicit where RK4 would not be stable
        k = unit.substeps
        stiff = unit.integrator == "auto" and np.max(rates) / k > RK4_STABLE
        return k, unit.integrator == "implicit" or bool(stiff)
    if not finite:
        return (MAX_RK4, True) if unit.integrator != "rk4" else (MAX_STEPS, False)
    least = 1
    explicit = max(least, int(np.ceil(np.max(rates) / ACCURACY)))
    if unit.integrator == "rk4" or (unit.integrator == "auto" and explicit <= MAX_RK4):
        return min(explicit, MAX_STEPS), False
    for k in range(least, MAX_RK4 + 1):
        if np.all((rates / k <= ACCURACY) | (rates / k >= STIFF)):
            return k, True
    return MAX_RK4, True


def balance(unit, s0: np.ndarray, s1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rows (n, p) of the balance between states ``s0`` and ``s1`` under ``u``.

    The consistent structure's compiled (:func:`.kernel.balance_rows`: an online step's
    hot path), the free one's in numpy (:func:`.weak.balance_rows`).
    """
    t, n = unit.terms, unit.terms.n
    if not t.has_energy:
        x0, x1 = (s0[2 * n :], s1[2 * n :]) if unit.lag else (u, u)
        return weak.balance_rows(t, unit.dt, s0, s1, x0, x1, unit.coulomb_scale or 1.0)
    return kernel.balance_rows(
        np.ascontiguousarray(s0, dtype=float),
        np.ascontiguousarray(s1, dtype=float),
        np.ascontiguousarray(u, dtype=float),
        unit.kernel_model(),
        n,
        unit.dt,
        t.pair_a,
        t.pair_b,
        t.offsets,
    )


def measurement(unit) -> np.ndarray:
    """``H`` (n_meas, ns): the measured part of the state."""
    n_meas = unit.n_outputs
    h = np.zeros((n_meas, unit.n_states))
    h[:, :n_meas] = np.eye(n_meas)
    return h


def process_covariance(unit, sigma: np.ndarray | None = None) -> np.ndarray:
    """``Q`` (ns, ns): white acceleration of deviation ``sigma`` (n,) per joint over a sample."""
    sigma = unit.process_noise if sigma is None else sigma
    n, dt = unit.n_joints, unit.dt
    q = np.zeros((unit.n_states, unit.n_states))
    for j in range(n):
        s2 = float(sigma[j]) ** 2
        q[j, j] = s2 * dt**3 / 3
        q[j, n + j] = q[n + j, j] = s2 * dt**2 / 2
        q[n + j, n + j] = s2 * dt
    for k in range(2 * n, unit.n_states):  # the actuator follows its input: a little slack
        q[k, k] = 1e-12
    return q


def initial(unit, y0: np.ndarray, u0: np.ndarray):
    """A diffuse prior at the first sample: the measured part, zero velocity, the held input."""
    s = np.zeros(unit.n_states)
    s[: unit.n_outputs] = np.where(np.isfinite(y0), y0, 0.0)
    s[2 * unit.n_joints :] = u0[: unit.n_states - 2 * unit.n_joints]
    spread = np.concatenate(
        [unit.angle_scale, unit.velocity_scale, np.full(unit.n_states - 2 * unit.n_joints, 1e-6)]
    )
    return s, np.diag(np.maximum(spread, 1e-9) ** 2)


def noise_matrix(unit) -> np.ndarray:
    """``R`` (n_meas, n_meas)."""
    return np.diag(np.maximum(unit.noise_std, 1e-12) ** 2)


def limit_of(y: np.ndarray) -> float:
    """The angle bound past which a run counts as diverged: 1000 times the record's range."""
    return 1e3 * (1.0 + float(np.max(np.abs(y[np.isfinite(y)])) if np.isfinite(y).any() else 1.0))


def filter_record(unit, u: np.ndarray, y: np.ndarray, sigma=None):
    """The filter pass over one record: posteriors, priors, Jacobians, NIS, log det S."""
    s0, p0 = initial(unit, y[0], u[0])
    return kernel.filter_pass(
        np.ascontiguousarray(y, dtype=float),
        np.ascontiguousarray(u, dtype=float),
        unit.kernel_model(),
        unit.n_joints,
        unit.dt / unit.steps,
        unit.steps,
        process_covariance(unit, sigma),
        noise_matrix(unit),
        measurement(unit),
        s0,
        p0,
        limit_of(y),
    )


def log_likelihood(passes) -> float:
    """The innovations' Gaussian log-likelihood (up to a constant); -inf if a pass stopped."""
    total = 0.0
    for _, _, _, _, _, nis, logdet in passes:
        if not np.all(np.isfinite(nis[1:])):
            return -np.inf
        total -= 0.5 * float(np.sum(nis[1:] + logdet[1:]))
    return total


def kinematic(yi: np.ndarray, dt: float, outputs: str = "angles"):
    """Model-free smoothed angles, velocities, accelerations of one record (N, n) each.

    ``yi`` holds the angles (N, n), or with ``outputs="state"`` the state (N, 2n).
    """
    q_meas = yi[:, : yi.shape[1] // 2] if outputs == "state" else yi
    q, v, a = kinematic_smoother(q_meas, dt)
    if outputs == "state":  # the velocity is measured: smooth it as a signal
        v, a, _ = kinematic_smoother(yi[:, q_meas.shape[1] :], dt)
    return q, v, a


def smooth_record(unit, u: np.ndarray, y: np.ndarray):
    """RTS-smoothed states (N, ns) of one record, or None where the filter pass stopped."""
    x_post, p_post, x_prior, p_prior, fs, nis, _ = filter_record(unit, u, y)
    if not np.all(np.isfinite(x_post)):
        return None
    xs, _ = rts_smooth(x_post, p_post, x_prior, p_prior, fs)
    return xs


# samples the process-noise search filters in all, every record its first share (one
# number per joint needs no more; fits on records of 20,000 samples spent most of their
# time in this search)
NOISE_SAMPLES = 2000
NOISE_SHARE_MIN = 200  # nor fewer than this of a record (all of a shorter one)


def estimate_process_noise(unit, recs, accel_scale: np.ndarray, fixed: float | None = None):
    """``sigma`` (n,) maximizing the innovations' likelihood over the records, and that maximum.

    ``accel_scale`` (the recordings' typical accelerations per joint) times a factor: the
    decades 1e-5 .. 1 first, then the half decades beside the best (8 points, each one
    compiled filter pass over :data:`NOISE_SAMPLES` samples in all, the first share of
    every record: one number per joint needs no more). ``fixed``: ``fixed * accel_scale``,
    no search.
    """
    if fixed is not None:
        return np.maximum(accel_scale * fixed, 1e-12), np.nan
    sigma, ll, _ = search_process_noise(unit, recs, accel_scale)
    return sigma, ll


def noise_records(recs: list) -> list:
    """Each record's first share of :data:`NOISE_SAMPLES` (at least :data:`NOISE_SHARE_MIN`)."""
    keep = min(1.0, NOISE_SAMPLES / sum(len(yi) for _, yi in recs))
    out = []
    for ui, yi in recs:
        n = max(int(np.ceil(keep * len(yi))), NOISE_SHARE_MIN)
        out.append((ui[:n], yi[:n]))
    return out


def search_process_noise(
    unit, recs, accel_scale: np.ndarray, around: float | None = None, fixed: float | None = None
):
    """:func:`estimate_process_noise` and the best exponent; ``around`` a warm start.

    From ``around`` (a similar model's best exponent) the half decades beside it, walking
    on while the best lies at an edge (3 filter passes where the optimum has not moved,
    instead of 8). ``fixed``: no search, ``sigma = fixed * accel_scale`` and its
    likelihood (one filter pass).
    """
    recs = noise_records(recs)

    def likelihood(exponent: float) -> float:
        sigma = np.maximum(accel_scale * 10.0**exponent, 1e-12)
        return log_likelihood([filter_record(unit, ui, yi, sigma) for ui, yi in recs])

    if fixed is not None:
        tried = {float(np.log10(fixed)): likelihood(float(np.log10(fixed)))}
    elif around is None:
        tried = {e: likelihood(e) for e in np.arange(-5.0, 0.5, 1.0)}
        best = max(tried, key=tried.get)
        for e in (best - 0.5, best + 0.5):
            tried[e] = likelihood(e)
    else:
        tried = {e: likelihood(e) for e in (around - 0.5, around, around + 0.5)}
        for _ in range(8):  # walk while the best is an edge of what was tried
            best = max(tried, key=tried.get)
            edge = best - 0.5 if best == min(tried) else best + 0.5 if best == max(tried) else None
            if edge is None or not -6.0 <= edge <= 1.0:
                break
            tried[edge] = likelihood(edge)
    best = max(tried, key=tried.get)
    return np.maximum(accel_scale * 10.0**best, 1e-12), tried[best], best


def head_state(unit, u: np.ndarray, y_head: np.ndarray):
    """The state at the head's last sample and the fitted outputs over the head.

    The filter and the RTS smoother give a first estimate of the head's first state;
    Gauss-Newton then fits the model's own run to every head sample (least squares in
    the measured outputs, :func:`agents.maths.initial_state.fit_starts`), so an exact head
    gives the exact state. The output over the head is that run.
    """
    h = y_head.shape[0]
    x_post, p_post, x_prior, p_prior, fs, _, _ = filter_record(unit, u[:h], y_head)
    if not np.all(np.isfinite(x_post[-1])):
        return None, np.full((h, unit.n_outputs), np.nan)
    xs, _ = rts_smooth(x_post, p_post, x_prior, p_prior, fs)
    if h == 1:
        return x_post[-1], xs[:, : unit.n_outputs]
    limit = limit_of(y_head)
    measured = np.isfinite(y_head)
    target = np.where(measured, y_head, 0.0)[None]
    inputs = u[None, : h - 1]

    def run(starts: np.ndarray):
        rest = runs_from(unit, starts, np.repeat(inputs, starts.shape[0], axis=0), limit)
        states = np.concatenate([starts[:, None], rest], axis=1)
        return np.where(measured, states[:, :, : unit.n_outputs], 0.0), states

    _, _, states = fit_starts(run, xs[:1], target, iterations=6, rel_step=1e-7)
    if not np.all(np.isfinite(states)):
        return x_post[-1], xs[:, : unit.n_outputs]
    return states[0, -1], states[0, :, : unit.n_outputs]


def runs_from(
    unit,
    states: np.ndarray,
    inputs: np.ndarray,
    limit: float,
    model=None,
    steps: int | None = None,
):
    """Free runs (B, H, ns) from states (B, ns) under inputs (B, H, m) (NaN after leaving limit).

    ``model``, ``steps``: a kernel model tuple and its RK4 steps per sample (default the
    unit's own).
    """
    steps = unit.steps if steps is None else steps
    out = np.empty((*inputs.shape[:2], unit.n_states))
    kernel.free_runs(
        np.ascontiguousarray(states, dtype=float),
        np.ascontiguousarray(inputs, dtype=float),
        unit.kernel_model() if model is None else model,
        unit.n_joints,
        unit.dt / steps,
        steps,
        limit,
        out,
    )
    return out


def simulate(unit, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The free run over ``u`` from the state filtered over the head ``y`` (smoothed there)."""
    n_s = u.shape[0]
    head = min(y.shape[0], n_s)
    out = np.full((n_s, unit.n_outputs), np.nan)
    state, head_out = head_state(unit, u, y[:head])
    out[:head] = head_out
    if state is None or head == n_s:
        return out
    run = runs_from(unit, state[None], u[None, head - 1 : n_s - 1], limit_of(y[:head]))
    out[head:] = run[0, :, : unit.n_outputs]
    return out


def predict(unit, u: np.ndarray, y: np.ndarray, steps: int) -> np.ndarray:
    """``steps``-ahead predictions: one filter pass, then ``steps`` steps from every origin.

    ``out[t]`` runs from the filtered state at ``t - steps`` (a filter pass stopped by a
    divergence leaves NaN from there). The first ``max_lag`` samples are the head of
    :func:`simulate` (smoothed) and until ``steps`` samples after it the head's run
    fills in, so a prediction longer than the record is the free run from the head.
    """
    n_s, head = u.shape[0], min(unit.max_lag, u.shape[0])
    x_post = filter_record(unit, u, y)[0]
    out = np.full((n_s, unit.n_outputs), np.nan)
    out[:head] = head_state(unit, u, y[:head])[1]
    if n_s == head:
        return out
    limit = limit_of(y)
    first = min(steps, n_s - head)  # t = head .. head - 1 + first from the head's end
    run = runs_from(unit, x_post[head - 1 : head], u[None, head - 1 : head - 1 + first], limit)
    out[head : head + first] = run[0, :, : unit.n_outputs]
    origins = np.arange(head, n_s - steps)
    if origins.size:
        windows = np.lib.stride_tricks.sliding_window_view(u[:-1], steps, axis=0)
        inputs = np.moveaxis(windows[origins], -1, 1)  # (B, steps, m)
        runs = runs_from(unit, x_post[origins], inputs, limit)
        out[origins + steps] = runs[:, -1, : unit.n_outputs]
    return out


class ObserverState:
    """The step API's state: the filter's ``x, P``, ``Q, R, H`` and the pending prediction.

    ``history`` keeps the last measured samples (:func:`measured_states`).
    """

    def __init__(self, x: np.ndarray, P: np.ndarray, unit) -> None:  # noqa: N803
        self.x, self.P = x, P
        self.Q, self.R, self.H = process_covariance(unit), noise_matrix(unit), measurement(unit)
        self.x_prev: np.ndarray | None = None  # the posterior before the pending step
        self.u_last: np.ndarray | None = None
        self.pending = False  # x, P are a prediction awaiting its measurement
        self.posterior: tuple | None = None  # (y, x, P): an update already computed for y
        # (y_j, u_(j-1), posterior_j, whether u_(j-1) differs from u_(j-2)), oldest first
        self.history: deque = deque(maxlen=unit.stencil)
        self.outliers = 0  # measurements the innovation gate refused (glitches)
        self.restarts = 0  # restarts after OUTLIER_RUN refusals in a row
        self.run = 0  # refusals in a row
        self.refused: list = []  # the measurements of that run (back in the history on restart)
        self.nu2: np.ndarray | None = None  # running mean square of the accepted innovations
        self.seen = 0  # innovations accepted

    def remember(self, y: np.ndarray, u: np.ndarray, x: np.ndarray | None) -> None:
        """Add a measured sample, the input that led to it and the filter's estimate."""
        last = self.history[-1][1] if self.history else None
        changed = last is not None and not np.array_equal(u, last)
        self.history.append((y, u, x, changed))


GATE = 6.0  # innovation standard deviations past which a measurement is a glitch
GATE_AFTER = 20  # accepted innovations before the gate closes (their running RMS is known)
OUTLIER_RUN = 3  # glitches in a row that mean the plant moved: restart from the measurement
LARGEST = 1e100  # a value whose square overflows a filter's arithmetic


def stream_start(unit, y_head: np.ndarray, u_head: np.ndarray) -> ObserverState:
    """A filter state from a head: filtered over it, ready to predict its next sample."""
    for name, values in (("y_head", y_head), ("u_head", u_head)):
        with np.errstate(over="ignore"):
            big = values[np.isfinite(values)]
            if big.size and not math.isfinite(float(big @ big)):
                raise ValueError(f"start: {name} holds values whose squares overflow float64")
    u = np.vstack([u_head, np.zeros((1, unit.n_inputs))])  # the last input is not used
    x_post, p_post = filter_record(unit, u[: y_head.shape[0]], y_head)[:2]
    state = ObserverState(x_post[-1].copy(), p_post[-1].copy(), unit)
    for j in range(y_head.shape[0]):
        before = u[j - 1] if j else np.full(unit.n_inputs, np.nan)
        state.remember(y_head[j], before, x_post[j])
    return state


@lru_cache(maxsize=32)
def _centre_weights(stencil: int, order: int, dt: float) -> np.ndarray:
    """Savitzky-Golay weights (2, 2, stencil): angle and velocity at the two centre samples."""
    c = stencil // 2
    out = np.array(
        [
            [savgol_coeffs(stencil, order, deriv=d, delta=dt, pos=p, use="dot") for d in (0, 1)]
            for p in (c - 1, c)
        ]
    )
    out.setflags(write=False)
    return out


def measured_states(unit, state: ObserverState, y: np.ndarray):
    """Two consecutive states ``s0, s1`` estimated from measurements alone, and their input.

    With the state measured, the last two samples; else the two centre samples of the
    last ``stencil`` measured angles (``y`` the newest) by the unit's Savitzky-Golay
    weights, ``stencil // 2`` samples late. The actuator's torques (with a lag) are the
    filter's. None while the history is too short, holds a lost sample, or spans a step
    of held inputs (where the acceleration jumps and a polynomial's velocity is biased:
    with 11 false alarms in 1,000 samples of the arm's payload novelty, none without).
    """
    need = 2 if unit.outputs == "state" else unit.stencil
    if len(state.history) < need - 1:
        return None
    last = state.history[-1][1]
    window = [*state.history, (y, state.u_last, None, not np.array_equal(state.u_last, last))]
    window = window[-need:]
    n = unit.n_joints
    ys = np.array([w[0] for w in window])
    if not math.isfinite(ys.sum() + window[need // 2][1].sum()):  # one test: a lost sample
        return None
    if unit.outputs == "state":
        q, v = ys[:, :n], ys[:, n:]
    else:
        changes = sum(w[3] for w in window[2:])  # of the inputs held between its samples
        if 0 < changes <= (need - 1) // 2:  # held steps, one inside: the acceleration jumps
            return None
        weights = _centre_weights(unit.stencil, unit.savgol_order, unit.dt)
        q, v = weights[:, 0] @ ys, weights[:, 1] @ ys
    k = need - 2 if unit.outputs == "state" else need // 2 - 1
    lag = [window[k][2], window[k + 1][2] if window[k + 1][2] is not None else state.x]
    s0, s1 = (np.concatenate([q[i], v[i], lag[i][2 * n :]]) for i in range(2))
    return s0, s1, window[k + 1][1]


def stream_step(unit, state: ObserverState, u: np.ndarray) -> np.ndarray:
    """The filter's prediction under input ``u``; returns the predicted measurement.

    An input that is not finite (or of the wrong size) is refused with a ValueError and
    the state kept: one NaN would otherwise stay in the state for good.
    """
    if u.shape != (unit.n_inputs,) or not math.isfinite(float(u @ u)):  # squares overflow too
        raise ValueError(
            f"step: the input must be {unit.n_inputs} finite value(s) whose squares do not "
            f"overflow, got {u.tolist()}; "
            "the state is kept"
        )
    x_out, p_out = np.empty_like(state.x), np.empty_like(state.P)
    kernel.predict_step(
        state.x,
        state.P,
        u,
        unit.kernel_model(),
        unit.n_joints,
        unit.dt / unit.steps,
        unit.steps,
        state.Q,
        x_out,
        p_out,
    )
    state.x_prev, state.u_last = state.x, u
    state.x, state.P, state.pending, state.posterior = x_out, p_out, True, None
    return x_out[: unit.n_outputs].copy()


def posterior(unit, state: ObserverState, y: np.ndarray):
    """The update of the pending prediction with ``y`` (computed once, kept for observe)."""
    if state.posterior is not None and np.array_equal(state.posterior[0], y):
        return state.posterior[1], state.posterior[2]
    x_out, p_out = np.empty_like(state.x), np.empty_like(state.P)
    innovation = np.empty(unit.n_outputs)
    update(state.x, state.P, y, state.H, state.R, x_out, p_out, innovation)
    state.posterior = (y.copy(), x_out, p_out)
    return x_out, p_out


def is_outlier(state: ObserverState, y: np.ndarray) -> bool:
    """Whether ``y`` lies outside the gate of the pending prediction (a glitch).

    An entry whose square overflows, or (after :data:`GATE_AFTER` accepted samples) whose
    innovation exceeds :data:`GATE` standard deviations of the innovation: the larger of the
    filter's own ``sqrt(P_ii + R_ii)`` and the running RMS of the innovations it accepted
    (a fitted model's error is larger than its filter believes). A per-channel test of the
    normalized innovation squared against a chi-square bound of one degree of freedom.
    """
    if not state.pending:
        return False
    m = y.shape[0]
    with np.errstate(all="ignore"):
        bad = np.abs(y) > LARGEST
        if state.seen >= GATE_AFTER:
            nu = y - state.x[:m]
            s = np.maximum(np.diagonal(state.P)[:m] + np.diagonal(state.R), state.nu2)
            bad |= nu * nu > GATE * GATE * s
    return bool(np.any(bad & np.isfinite(y)))


def _restart(unit, state: ObserverState, y: np.ndarray) -> None:
    """Restart the filter from the recent measurements, the refused ones put back.

    A run of :data:`OUTLIER_RUN` refusals means the plant changed (a payload), not the
    sensor: the refused samples return to the history (the online rows and the novelty
    see the change at once) and the filter starts afresh from that history.
    """
    state.restarts += 1
    entries = list(state.history)
    back = len(state.refused)
    for i, refused in enumerate(state.refused):
        _, u_before, x, changed = entries[len(entries) - back + i]
        entries[len(entries) - back + i] = (refused, u_before, x, changed)
    ys = np.array([e[0] for e in entries] + [y])
    us = np.array([e[1] for e in entries[1:]] + [state.u_last])
    usable = np.isfinite(ys).all(axis=1) & np.concatenate([[True], np.isfinite(us).all(axis=1)])
    first = int(np.flatnonzero(~usable)[-1]) + 1 if not usable.all() else 0
    fresh = stream_start(unit, ys[first:], us[first:])
    state.x, state.P = fresh.x, fresh.P
    state.history = deque(entries, maxlen=state.history.maxlen)
    state.remember(y.copy(), state.u_last, state.x)
    state.pending, state.posterior, state.x_prev = False, None, None
    state.run, state.nu2, state.seen = 0, None, 0
    state.refused.clear()


def stream_observe(unit, state: ObserverState, y: np.ndarray) -> None:
    """The measurement update (a free run without a pending prediction restarts from ``y``).

    Entries of ``y`` that are not finite are skipped (the filter's update ignores them);
    a state that a divergence left non-finite restarts from the next finite ``y``. A
    measurement outside the innovation gate (:func:`is_outlier`) is refused as a glitch
    (counted in ``state.outliers``; the prediction stands, the sample counts as lost);
    :data:`OUTLIER_RUN` refusals in a row restart the filter from the measurement (the
    plant did move: counted in ``state.restarts``).
    """
    if y.shape != (unit.n_outputs,):
        raise ValueError(f"observe: y must hold {unit.n_outputs} value(s), got shape {y.shape}")
    if is_outlier(state, y):
        state.outliers += 1
        state.run += 1
        if state.run < OUTLIER_RUN or np.any(np.abs(y) > LARGEST):
            state.pending, state.posterior = False, None
            state.remember(np.full_like(y, np.nan), state.u_last, state.x)  # a lost sample
            state.refused.append(y.copy())
            return
        _restart(unit, state, y)  # the plant moved: the refused samples were real
        return
    state.run = 0
    state.refused.clear()
    finite = np.isfinite(y)
    if not math.isfinite(state.x.sum() + state.P.sum()):
        if finite.all():  # recover: a fresh filter state from this one sample
            fresh = stream_start(unit, y[None], np.zeros((0, unit.n_inputs)))
            state.x, state.P, state.history = fresh.x, fresh.P, fresh.history
            state.pending, state.posterior, state.x_prev = False, None, None
        return
    if not state.pending:  # no prediction to correct: the measurement sets the measured part
        state.x = state.x.copy()
        state.x[: unit.n_outputs][finite] = y[finite]
        state.history.clear()
        state.remember(y.copy(), np.full(unit.n_inputs, np.nan), state.x)
        return
    nu2 = np.where(finite, (y - state.x[: unit.n_outputs]) ** 2, 0.0)
    state.nu2 = nu2 if state.nu2 is None else 0.99 * state.nu2 + 0.01 * nu2
    state.seen += 1
    state.x, state.P = posterior(unit, state, y)
    state.pending, state.posterior = False, None
    state.remember(y.copy(), state.u_last, state.x)
