"""Fixed-step integrators for continuous plants, batched over the leading axis.

Every plant's dynamics has python-control's signature ``f(t, x, u, params) -> dxdt``
with ``x`` of shape (B, nx) and ``u`` of shape (B, nu). The input is held constant over
one sampling period (zero-order hold), as a digital controller applies it.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

Dynamics = Callable[[np.ndarray, np.ndarray, np.ndarray, Any], np.ndarray]

INTEGRATORS = ("rk4", "euler")


def check_integrator(method: str, substeps: int) -> None:
    """Raise ``ValueError`` for an unknown integrator or a non-positive substep count."""
    if method not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {method!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")


def integrate(
    f: Dynamics,
    t: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    params: Any,
    dt: float,
    substeps: int = 1,
    method: str = "rk4",
) -> np.ndarray:
    """Advance ``x`` by one sampling period ``dt`` under a zero-order-hold input.

    RK4 with ``substeps`` steps of ``h = dt / substeps``::

        k1 = f(t, x), k2 = f(t + h/2, x + h/2 k1), k3 = f(t + h/2, x + h/2 k2),
        k4 = f(t + h, x + h k3),  x <- x + h/6 (k1 + 2 k2 + 2 k3 + k4)

    Forward Euler (thesis eq 11): ``x <- x + h f(t, x)``.

    Parameters
    ----------
    f : callable
        Dynamics ``f(t, x, u, params)`` returning dx/dt of the shape of ``x``.
    t : ndarray, shape (B,)
        Time of each plant at the start of the period (s).
    x : ndarray, shape (B, nx)
        States at the start of the period.
    u : ndarray, shape (B, nu)
        Inputs held over the period.
    params : object
        Passed to ``f`` unchanged.
    dt : float
        Sampling period (s).
    substeps : int
        Integration steps per period.
    method : {"rk4", "euler"}
        Integration scheme.

    Returns
    -------
    ndarray, shape (B, nx)
        States at ``t + dt``.
    """
    h = dt / substeps
    for i in range(substeps):
        ti = t + i * h
        if method == "euler":
            x = x + h * f(ti, x, u, params)
            continue
        k1 = f(ti, x, u, params)
        k2 = f(ti + 0.5 * h, x + (0.5 * h) * k1, u, params)
        k3 = f(ti + 0.5 * h, x + (0.5 * h) * k2, u, params)
        k4 = f(ti + h, x + h * k3, u, params)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def integrate_second_order(
    acceleration: Callable[[Any, Any], Any],
    q: Any,
    v: Any,
    dt: float,
    substeps: int = 1,
    method: str = "rk4",
) -> tuple[Any, Any]:
    """:func:`integrate` for ``q'' = acceleration(q, q')`` on floats or on arrays alike.

    The state ``x = [q, v]`` with ``x' = [v, acceleration(q, v)]``; the stages and the
    sums are those of :func:`integrate`, written per component, so one plant (Python
    floats, ``math.sin``) and a batch (arrays, ``np.sin``) run the same operations in the
    same order and give the same bits. One plant costs 3.7 us for RK4 x 4 this way
    against 106 us through arrays of one (a per-component loop over lists: 11.7 us).

    Parameters
    ----------
    acceleration : callable
        ``(q, v) -> q''`` with the input held (a closure over it).
    q, v : float or ndarray (B,)
        Position and velocity at the start of the period.
    dt, substeps, method
        As :func:`integrate`.

    Returns
    -------
    tuple
        ``(q, v)`` at the end of the period.
    """
    h = dt / substeps
    half = 0.5 * h
    sixth = h / 6.0
    for _ in range(substeps):
        if method == "euler":
            q, v = q + h * v, v + h * acceleration(q, v)
            continue
        a1 = acceleration(q, v)
        q2, v2 = q + half * v, v + half * a1
        a2 = acceleration(q2, v2)
        q3, v3 = q + half * v2, v + half * a2
        a3 = acceleration(q3, v3)
        q4, v4 = q + h * v3, v + h * a3
        a4 = acceleration(q4, v4)
        q, v = (
            q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4),
            v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        )
    return q, v
