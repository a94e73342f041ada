"""A mechanism's equation error: the weak form, the pointwise rows and the one-sample balance.

Both structures write joint i's equation as ``(inertia part) + (point part) - drive = 0``,
linear in theta, where the inertia part is ``d/dt p_i - c_i`` with a momentum ``p``
(consistent: ``dT/dq'``; free: ``M q'``) and a correction ``c`` (``dT/dq``; ``dM/dt q'``).
Multiplying by a smooth test function ``phi`` that vanishes with its first derivatives at
both ends of its support and integrating by parts::

    int phi dp_i/dt dt = -int phi' p_i dt          (no acceleration is formed)
    int phi q_j' dt = -int phi' q_j dt               (a velocity column: exact in the angles)
    -int phi' p dt = int phi'' q dt                  (a momentum with constant coefficients)

so the inputs enter as ``int phi u dt`` whatever their shape (held steps, smooth or
broadband signals), and the remaining terms are evaluated on smoothed angles and
velocities. This is the weak SINDy idea of Messenger and Bortz (J. Comput. Phys. 443,
2021). The test functions are ``phi(t) = (1 - ((t - c) / r)^2)^4`` on ``[c - r, c + r]``,
their centres ``r / 2`` apart.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

POWER = 4  # phi = (1 - s^2)^4: phi, phi', phi'' and phi''' vanish at the support's ends


def test_functions(n_samples: int, width: int, dt: float):
    """The test functions' centres (K,) and their kernels at the samples of one support.

    ``width`` samples per support (odd: ``r = (width - 1) / 2`` periods), centres every
    ``max(1, r // 2)`` samples. Kernels (width,) of ``phi dt``, ``phi' dt``, ``phi'' dt``
    and (width - 1,) of ``int phi`` over each sample period (exact: ``phi`` is a
    polynomial), for :func:`integrate`.
    """
    half = (width - 1) // 2
    centres = np.arange(half, n_samples - half, max(1, half // 2))
    s = np.arange(-half, half + 1) / half
    base = 1.0 - s**2
    r = half * dt
    phi = base**POWER * dt
    d1 = -2.0 * POWER * s * base ** (POWER - 1) / r * dt
    curve = 4.0 * POWER * (POWER - 1) * s**2 * base ** (POWER - 2)
    d2 = (curve - 2.0 * POWER * base ** (POWER - 1)) / r**2 * dt
    coeffs = np.polynomial.polynomial.polyint(
        np.polynomial.polynomial.polypow([1.0, 0.0, -1.0], POWER), lbnd=-1.0
    )
    interval = np.diff(np.polynomial.polynomial.polyval(s, coeffs)) * r
    return centres, (phi, d1, d2, interval)


def integrate(kernel: np.ndarray, f: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """``sum_k kernel[k] f[s + k]`` for every support start s: (K,) or (K, columns)."""
    return np.lib.stride_tricks.sliding_window_view(f, kernel.size, axis=0)[starts] @ kernel


def period_means(u: np.ndarray, lag: float | None, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The actuator's torques: their mean over every sample period and their sample values.

    ``tau x' = u - x`` from ``x = u[0]`` with ``u`` held over each period; the mean over
    period k is ``u[k] + (x[k] - u[k]) (tau / dt) (1 - exp(-dt / tau))``. Without a lag
    both are ``u``.
    """
    if not lag:
        return u, u
    a = np.exp(-dt / lag)
    mean_factor = lag / dt * (1.0 - a)
    # x[k+1] = a x[k] + (1 - a) u[k], x[0] = u[0]: a first-order filter
    zi = (a * u[0])[None, :]  # the filter's state that starts x at u[0]
    x = np.empty_like(u, dtype=float)
    x[0] = u[0]
    x[1:] = lfilter([1.0 - a], [1.0, -a], u[:-1], axis=0, zi=zi)[0]
    return u + (x - u) * mean_factor, x


def _inputs(terms, drive: np.ndarray, rows: np.ndarray, scale_offset: np.ndarray) -> None:
    """Write the gain (``-drive``) and offset (``-scale_offset``) columns into ``rows``."""
    n = terms.n
    eye = np.eye(n)
    gain = -drive[:, None, None, :] * eye[None, :, :, None]  # (N, n, n, m): row i, col (i, k)
    rows[:, :, terms.slices["gain"]] = gain.reshape(drive.shape[0], n, n * terms.m)
    if terms.offset:
        rows[:, :, terms.slices["offset"]] = -scale_offset[:, None, None] * eye


def equation_rows(terms, q, v, a, x, scale: float = 1.0) -> np.ndarray:
    """Pointwise rows (N, n, p): ``rows[:, i] . theta`` is joint i's residual at ``q, v, a``.

    ``x`` (N, m): the inputs (or the actuator's torques); ``scale``: the Coulomb scale.
    """
    out = terms.point_columns(q, v, scale)
    out[:, :, terms.slices[terms.inertia_block]] = terms.inertia_rows(q, v, a)
    _inputs(terms, x - q if terms.reference else x, out, np.ones(q.shape[0]))
    return out


def balance_rows(terms, dt: float, s0, s1, x0, x1, scale: float = 1.0) -> np.ndarray:
    """Rows (n, p) of the balance over one sample between states ``s0`` and ``s1`` (2n,).

    ``p(t1) - p(t0) - dt/2 (c(t0) + c(t1))`` for the inertia part and the trapezoid rule
    for the rest, the torques ``x0``, ``x1`` at both ends.
    """
    n = terms.n
    q = np.stack([s0[:n], s1[:n]])
    v = np.stack([s0[n : 2 * n], s1[n : 2 * n]])
    rows = terms.point_columns(q, v, scale)
    x = np.stack([x0, x1])
    _inputs(terms, x - q if terms.reference else x, rows, np.ones(2))
    rows = 0.5 * dt * (rows[0] + rows[1])
    p, c = terms.momentum(q, v), terms.correction(q, v)
    rows[:, terms.slices[terms.inertia_block]] = p[1] - p[0] - 0.5 * dt * (c[0] + c[1])
    return rows


def weak_rows(terms, q_raw, q, v, torque, dt: float, width: int, scale: float) -> np.ndarray:
    """Weak-form rows (K n, p) of one recording: ``rows . theta = 0`` per test function and joint.

    ``q_raw`` the measured angles (for the exact by-parts terms), ``q, v`` the smoothed
    angles and velocities, ``torque`` (N, m) the period means of the inputs (or of the
    actuator's torques), ``scale`` the Coulomb velocity scale. Joint i's rows are
    ``i::n``.
    """
    n_s, n = q.shape
    centres, (phi, d1, d2, interval) = test_functions(n_s, width, dt)
    starts = centres - (width - 1) // 2

    def weigh(kernel: np.ndarray, f: np.ndarray) -> np.ndarray:
        flat = f.reshape(n_s, -1)
        return integrate(kernel, flat, starts).reshape(starts.size, *f.shape[1:])

    out = weigh(phi, terms.point_columns(q, v, scale))
    inertia = -weigh(d1, terms.momentum(q, v)) - weigh(phi, terms.correction(q, v))
    const = terms.constant_inertia()
    if const.any():  # constant coefficients: -int phi' p = int phi'' p(q), exact in the angles
        inertia[:, :, const] = weigh(d2, terms.momentum(q, q_raw)[:, :, const])
    out[:, :, terms.slices[terms.inertia_block]] = inertia
    for c, i, j, k in terms.linear_columns().T:  # a velocity by parts, an angle as it is
        out[:, i, c] = -weigh(d1, q_raw[:, j]) if k else weigh(phi, q_raw[:, j])
    held = integrate(interval, torque[:-1], starts)  # u[k] held over [t_k, t_k+1]
    if terms.reference:  # the P loop's torque B (u - q): its angle part exact in the angles
        held = held - weigh(phi, q_raw)
    _inputs(terms, held, out, np.full(starts.size, float(np.sum(phi))))
    return out.reshape(-1, terms.n_parameters)
