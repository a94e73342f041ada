"""The mechanism unit's step API and its online regressor rows (agents.core.protocol).

A state holds the angles and the (hidden, or with ``outputs="state"`` measured) velocity,
and the last ``stencil`` measured angles and torques, from which :func:`adaptation`
forms the inverse-dynamics rows an online learner adapts the weights with.
"""

from __future__ import annotations

import math
from collections import deque
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.signal import savgol_coeffs

from agents.maths.initial_state import fit_starts
from agents.maths.regressors import as_head, step_sample
from agents.models.mechanism_structure import Mechanism


class MechanismState:
    """One free run's state: angles and velocity (1, n), and the measured history."""

    def __init__(self, y0: np.ndarray, stencil: int) -> None:
        self.q, self.v, self.q_prev = y0, None, None
        self.u_last: np.ndarray | None = None
        self.provisional = False  # whether q is a prediction awaiting its measurement
        self.y_hist: deque = deque([y0[0]], maxlen=stencil)  # measured angles, newest last
        self.u_hist: deque = deque(maxlen=stencil)  # the torques applied, newest last


def start(unit: Mechanism, y_head: Any, u_head: Any = None) -> MechanismState:
    """A state from measured angles ``y_head`` (h, n) and torques ``u_head`` (h - 1, m).

    Two samples fix the angle and velocity (shooting, as ``simulate``); a head of one
    gives a state whose :func:`step` returns None until :func:`observe` adds one.
    ``u_head`` None: zero torque.
    """
    if unit.mass is None:
        raise RuntimeError("the unit is not fitted yet: call fit() first")
    n_out = unit.mass.shape[0] * (2 if unit.outputs == "state" else 1)
    y2, u2 = as_head(y_head, u_head, unit.gain.shape[1], n_out)
    state = MechanismState(unit.angles_of(y2[:1]), unit.stencil)
    if unit.outputs == "state":
        state.v = y2[:1, state.q.shape[1] :]
    for k in range(1, y2.shape[0]):
        state.u_last = u2[k - 1 : k]
        state.u_hist.append(u2[k - 1])
        unit.observe(state, y2[k])
    return state


def step(unit: Mechanism, state: MechanismState, u: Any) -> np.ndarray | None:
    """Advance angle and (hidden) velocity one sample under torque ``u`` (held).

    An input that is not finite (or of the wrong size) is refused with a ValueError and
    the state kept: one NaN would otherwise stay in the state for good.
    """
    ua = step_sample("step: u", u, unit.gain.shape[1], float).reshape(1, -1)
    if not math.isfinite(ua.sum()):  # one test a step
        raise ValueError(
            f"step: the input must be {unit.gain.shape[1]} finite value(s), got "
            f"{ua[0].tolist()}; the state is kept"
        )
    state.u_last = ua
    state.u_hist.append(ua[0])
    if state.v is None:
        state.provisional = False
        return None
    state.q_prev = state.q
    state.q, state.v = unit.advance(state.q, state.v, ua)  # compiled: no numpy warnings
    state.provisional = True
    if unit.outputs == "state":
        return np.concatenate([state.q[0], state.v[0]])
    return state.q[0].copy()


def state_row(unit: Mechanism, state: MechanismState) -> np.ndarray:
    """The free run's state as one row ``[q, v]`` (2n,): what :func:`step_rows` advances."""
    if state.v is None:
        raise ValueError("the state has no velocity yet: start it from two samples")
    return np.concatenate([state.q[0], state.v[0]])


def start_row(unit: Mechanism, y_head: Any, u_head: Any = None) -> np.ndarray:
    """``state_row(start(y_head, u_head))``; with ``outputs="state"`` the head's last sample.

    A measured state needs no shooting: the row is the last measured angles and
    velocities (what :func:`start` ends with), at a tenth of its cost.
    """
    if unit.outputs != "state":
        return state_row(unit, start(unit, y_head, u_head))
    if unit.mass is None:
        raise RuntimeError("the unit is not fitted yet: call fit() first")
    y = np.asarray(y_head)
    n_out = 2 * unit.mass.shape[0]
    well_formed = y.dtype.kind in "biuf" and y.ndim == 2 and y.shape[0] > 0
    if not (well_formed and y.shape[1] == n_out and np.isfinite(y).all()):
        return state_row(unit, start(unit, y_head, u_head))  # start names what is wrong
    return y[-1].astype(float)


def step_rows(unit: Mechanism, rows: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`step` of B free runs at once: ``rows`` (B, 2n) ``[q, v]``, ``u`` (B, m) held.

    One compiled call over the stack (``unit.advance``), row for row what :func:`step`
    gives. Returns the next rows and the outputs (B, n_out): the rows themselves with
    ``outputs="state"``, the angles otherwise.
    """
    n = rows.shape[1] // 2
    q, v = unit.advance(
        np.ascontiguousarray(rows[:, :n]),
        np.ascontiguousarray(rows[:, n:]),
        np.ascontiguousarray(u, dtype=float),
    )
    nxt = np.concatenate([q, v], axis=1)
    return nxt, (nxt if unit.outputs == "state" else q)


def observe(unit: Mechanism, state: MechanismState, y: Any) -> None:
    """The measured angles replace the prediction; the velocity is shot anew to reach them.

    Shooting from the previous angles under the held torque (three Gauss-Newton
    steps from the predicted velocity, or from the difference quotient). A measurement
    that is not finite is skipped (the prediction stands); a state a divergence left
    non-finite restarts from the next finite one (as a head of one sample).
    """
    n_out = unit.mass.shape[0] * (2 if unit.outputs == "state" else 1)
    y2 = step_sample("observe: y", y, n_out, float).reshape(1, -1)
    if not np.all(np.isfinite(y2)):  # a lost measurement: the prediction stands
        state.provisional = False
        return
    if not (np.all(np.isfinite(state.q)) and (state.v is None or np.all(np.isfinite(state.v)))):
        state.q, state.v, state.provisional = unit.angles_of(y2), None, False  # restart
        if unit.outputs == "state":
            state.v = y2[:, y2.shape[1] // 2 :]
        state.y_hist.append(state.q[0])
        return
    if unit.outputs == "state":  # angles and velocities measured: nothing to shoot
        state.q, state.v = unit.angles_of(y2), y2[:, y2.shape[1] // 2 :]
        state.provisional = False
        state.y_hist.append(state.q[0])
        return
    previous = state.q_prev if state.provisional else state.q
    v_start = state.v if state.provisional else None
    with np.errstate(all="ignore"):
        try:
            iterations = 3 if v_start is not None else 6
            state.v = unit.shoot_velocity(
                previous, y2, state.u_last, iterations=iterations, v_start=v_start
            )
        except np.linalg.LinAlgError:
            state.v = np.full_like(y2, np.nan)
    state.q = y2
    state.provisional = False
    state.y_hist.append(y2[0])


def adaptation(
    unit: Mechanism, state: MechanismState, y: Any
) -> tuple[np.ndarray, np.ndarray] | None:
    """``(C, e)`` of the inverse dynamics at the stencil's centre, for online learners.

    The last ``stencil`` measured angles (``y`` the newest) give the centre sample's
    velocity and acceleration by the fit's Savitzky-Golay stencil, so the row lags the
    plant by ``stencil // 2`` samples. ``C`` is :meth:`design`'s row of each joint and
    ``e = -q''_i - C_i . w_i`` its equation error. None until the stencil is full or
    when the torque changed inside it (the acceleration jumps there).
    """
    window = [*list(state.y_hist)[1 - unit.stencil :], unit.angles_of(np.asarray(y, float).ravel())]
    inputs = list(state.u_hist)[1 - unit.stencil :]
    if len(window) < unit.stencil or len(inputs) < unit.stencil - 1:
        return None
    if any(np.any(u_k != inputs[0]) for u_k in inputs[1:]):
        return None
    win = np.array(window)  # (stencil, n)
    coeffs = centre_coefficients(unit.stencil, unit.stencil_order, unit.dt)
    q, v, a = win[unit.stencil // 2][None], (coeffs[0] @ win)[None], (coeffs[1] @ win)[None]
    rows = unit.design(q, v, a, inputs[0][None])[0]  # (n, p)
    e = -a[0] - np.einsum("ip,ip->i", rows, unit.parameters)
    return rows, e


@lru_cache(maxsize=32)
def centre_coefficients(stencil: int, order: int, dt: float) -> np.ndarray:
    """Savitzky-Golay weights (2, stencil) of the centre's velocity and acceleration."""
    coeffs = np.array([savgol_coeffs(stencil, order, deriv=d, delta=dt, use="dot") for d in (1, 2)])
    coeffs.setflags(write=False)
    return coeffs


def head_fit(unit: Mechanism, u: np.ndarray, y: np.ndarray, iterations: int = 4):
    """The free runs that best fit heads ``y`` (B, h, n) under torques ``u`` (B, >= h - 1, m).

    Least squares over every head sample on each head's 2n initial values
    (:func:`agents.maths.initial_state.fit_starts`, every head and perturbation in one
    batch), started from a straight line through its first five samples (two samples:
    shooting through them). Returns the states at the heads' ends, ``q, v`` (B, n),
    and the fitted trajectories (B, h, n).
    """
    n_b, h, n = y.shape
    first = y[:, : min(h, 5)]  # a straight line through the first samples starts it
    t = np.arange(first.shape[1]) * unit.dt
    slope = ((t - t.mean())[None, :, None] * (first - first.mean(axis=1, keepdims=True))).sum(1)
    slope = slope / float(np.sum((t - t.mean()) ** 2))
    theta = np.concatenate([first.mean(axis=1) - slope * t.mean(), slope], axis=1)  # (B, 2n)

    def run(th: np.ndarray):  # (K, 2n), K a multiple of B -> angles, end velocities
        q, v = th[:, :n], th[:, n:]
        torque = np.repeat(u, th.shape[0] // n_b, axis=0)
        out = np.empty((th.shape[0], h, n))
        out[:, 0] = q
        for k in range(1, h):
            q, v = unit.advance(q, v, torque[:, k - 1])
            out[:, k] = q
        return out, v

    _, traj, v_end = fit_starts(run, theta, y, iterations)
    return traj[:, -1], v_end, traj


def origin_states(unit: Mechanism, u: np.ndarray, y: np.ndarray, origins: np.ndarray):
    """States (B, n) at every origin from the ``stencil`` samples up to it (:func:`head_fit`).

    Origins with fewer samples before them use all they have.
    """
    window = unit.stencil
    q, v = np.empty((origins.size, y.shape[1])), np.empty((origins.size, y.shape[1]))
    late = origins >= window - 1
    if late.any():
        idx = origins[late][:, None] + np.arange(1 - window, 1)[None, :]  # (B, window)
        q[late], v[late], _ = head_fit(unit, u[idx[:, :-1]], y[idx])
    for i in np.flatnonzero(~late):
        t0 = origins[i]
        q[i : i + 1], v[i : i + 1], _ = head_fit(unit, u[None, :t0], y[None, : t0 + 1])
    return q, v


def runs(unit: Mechanism, u: np.ndarray, y: np.ndarray, steps: int | None) -> np.ndarray:
    """``steps``-ahead predictions from every origin (None: the free run from the head ``y``).

    Every k-step origin's state comes from two measured samples (shooting) or, with the
    state measured, from one; all trajectories advance in one batch. The free run starts
    from the state fitted to every sample of ``y`` (:func:`head_fit`; the output over
    the head is that fitted trajectory). Only ``y`` sets the divergence limit.
    """
    u = unit.torques(u)
    n_samples, state = u.shape[0], unit.outputs == "state"
    out = np.full((n_samples, y.shape[1]), np.nan)
    limit = 1e3 * (1.0 + float(np.max(np.abs(y[:n_samples]))))
    with np.errstate(all="ignore"):
        try:
            if steps is None:  # the free run: one trajectory from the head
                head = min(y.shape[0], n_samples)
                origins = np.array([head - 1])
                steps = n_samples - head
                if state:  # the velocity is measured
                    out[:head] = y[:head]
                    q, v = unit.angles_of(y[head - 1 : head]), y[head - 1 : head, y.shape[1] // 2 :]
                else:
                    q, v, trajectory = head_fit(unit, u[None, : head - 1], y[None, :head])
                    out[:head] = trajectory[0]
                    if steps > 0:  # the angles alone: one compiled run
                        out[head:] = unit.free_run(q[0], v[0], u[head - 1 : n_samples - 1], limit)
                    return out
            else:
                out[:2] = y[:2]
                origins = np.arange(1, n_samples - 1)
                q = unit.angles_of(y[origins])
                if state:
                    v = y[origins, q.shape[1] :]
                else:
                    q, v = origin_states(unit, u, y, origins)
        except np.linalg.LinAlgError:
            return out
        for s in range(1, steps + 1):
            t = origins + s  # trajectories predict y[t] after s steps
            try:
                q, v = unit.advance(q, v, u[np.minimum(t - 1, n_samples - 1)])
            except np.linalg.LinAlgError:  # a singular fitted mass matrix
                break
            bad = ~(np.abs(q) < limit).all(axis=1)
            q[bad], v[bad] = np.nan, np.nan
            pred = np.concatenate([q, v], axis=1) if state else q
            if origins[0] + s < n_samples and (s < steps or origins.size == 1):
                out[origins[0] + s] = pred[0]  # start-up: the first trajectory
            if s == steps:
                ok = t < n_samples
                out[t[ok]] = pred[ok]
            if origins.size == 1 and bad.all():
                break
    return out
