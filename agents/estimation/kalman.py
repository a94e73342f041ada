"""Kalman filtering and Rauch-Tung-Striebel smoothing for any model with a hidden state.

The filter knows no mechanics: a model supplies its discrete step ``x_{k+1} = f(x_k, u_k)``
and that step's Jacobian ``F_k = df/dx``; the measurement is linear, ``z_k = H x_k + r_k``
(a model's measured part of its state). With ``w_k ~ N(0, Q)`` and ``r_k ~ N(0, R)``:

- predict: ``x^- = f(x, u)``, ``P^- = F P F^T + Q``;
- update: ``S = H P^- H^T + R``, ``K = P^- H^T S^-1``, ``x = x^- + K (z - H x^-)``,
  ``P = (I - K H) P^- (I - K H)^T + K R K^T`` (Joseph form: symmetric, positive);
- smooth (RTS, backward): ``C_k = P_k F_k^T (P^-_{k+1})^-1``,
  ``xs_k = x_k + C_k (xs_{k+1} - x^-_{k+1})``, ``Ps_k = P_k + C_k (Ps_{k+1} - P^-_{k+1}) C_k^T``.

With a linear ``f`` this is the Kalman filter itself. The numbered functions are compiled
(numba, cached) so that a model's own compiled filter pass can call them sample by sample;
:class:`ExtendedKalmanFilter` wraps them for a step-by-step stream (filterpy's names: ``x``,
``P``, ``Q``, ``R``; ``predict`` then ``update``). :func:`kinematic_smoother` estimates
velocities and accelerations of noisy signals with no model at all (a white-jerk prior).
"""

from __future__ import annotations

import math

import numpy as np

from agents.core.checks import check_positive
from agents.core.jit import njit

LOG_2PI = math.log(2.0 * math.pi)
HUGE = 1e150  # a measurement this large squares to overflow in the innovation's norm


@njit
def small_matmul(a, b):
    """``a @ b`` of small matrices by loops (numba's ``@`` calls BLAS: slower below 8 x 8)."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            aik = a[i, k]
            for j in range(b.shape[1]):
                out[i, j] += aik * b[k, j]
    return out


@njit
def small_matvec(a, v):
    """``a @ v`` of a small matrix and vector by loops."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            out[i] += a[i, k] * v[k]
    return out


@njit
def predict_covariance(P, F, Q, out):  # noqa: N803
    """``out = F P F^T + Q`` (symmetrized)."""
    fp = small_matmul(F, P)
    full = small_matmul(fp, F.T) + Q
    n = full.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (full[i, j] + full[j, i])


@njit
def _cholesky(a):
    """The lower Cholesky factor of a small symmetric positive definite ``a`` (loops, no LAPACK).

    A few samples' covariances are 1 x 1 to 6 x 6: LAPACK's call costs more than the
    arithmetic. A non-positive pivot is clipped to 1e-300 (the update then trusts that
    coordinate fully rather than failing).
    """
    n = a.shape[0]
    low = np.zeros_like(a)
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= low[j, k] * low[j, k]
        low[j, j] = np.sqrt(max(d, 1e-300))
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = s / low[j, j]
    return low


@njit
def _cho_solve(low, b):
    """``A^-1 b`` for ``A = low low^T`` and ``b`` (n,) or (n, k), by two triangular sweeps."""
    n = low.shape[0]
    x = b.copy()
    flat = x.reshape(n, -1)
    for c in range(flat.shape[1]):
        for i in range(n):  # low y = b
            s = flat[i, c]
            for k in range(i):
                s -= low[i, k] * flat[k, c]
            flat[i, c] = s / low[i, i]
        for i in range(n - 1, -1, -1):  # low^T x = y
            s = flat[i, c]
            for k in range(i + 1, n):
                s -= low[k, i] * flat[k, c]
            flat[i, c] = s / low[i, i]
    return x


@njit
def update(x, P, z, H, R, x_out, P_out, innovation):  # noqa: N803
    """The measurement update of ``(x, P)`` with ``z``; returns ``(nis, log det S)``.

    ``innovation`` receives ``z - H x``; ``nis = innovation^T S^-1 innovation`` (the
    normalized innovation squared). A coordinate of ``z`` that is NaN is not used (its
    row of H is skipped): the update with the rest is exact.
    """
    n_z, n_x = H.shape
    use = np.empty(n_z, dtype=np.bool_)
    m = 0
    for i in range(n_z):
        use[i] = z[i] == z[i]
        if use[i]:
            m += 1
    if m == 0:
        x_out[:] = x
        P_out[:, :] = P
        innovation[:] = np.nan
        return 0.0, 0.0
    h = np.empty((m, n_x))
    r = np.empty((m, m))
    nu = np.empty(m)
    hx = small_matvec(H, x)
    a = 0
    for i in range(n_z):
        innovation[i] = z[i] - hx[i] if use[i] else np.nan
        if not use[i]:
            continue
        h[a] = H[i]
        nu[a] = z[i] - hx[i]
        b = 0
        for j in range(n_z):
            if use[j]:
                r[a, b] = R[i, j]
                b += 1
        a += 1
    ph = small_matmul(P, h.T)
    s = small_matmul(h, ph) + r
    s = 0.5 * (s + s.T)
    chol = _cholesky(s)
    k = _cho_solve(chol, np.ascontiguousarray(ph.T)).T  # K = P H^T S^-1 (S symmetric)
    x_out[:] = x + small_matvec(k, nu)
    ikh = np.eye(n_x) - small_matmul(k, h)
    joseph = small_matmul(small_matmul(ikh, P), ikh.T) + small_matmul(small_matmul(k, r), k.T)
    for i in range(n_x):
        for j in range(n_x):
            P_out[i, j] = 0.5 * (joseph[i, j] + joseph[j, i])
    w = _cho_solve(chol, nu)
    nis = 0.0
    logdet = 0.0
    for i in range(m):
        nis += nu[i] * w[i]
        logdet += 2.0 * math.log(chol[i, i])
    return nis, logdet


@njit
def rts_smooth(x_post, P_post, x_prior, P_prior, F):  # noqa: N803
    """Rauch-Tung-Striebel smoothing of a filter pass (all arrays over samples k).

    ``x_post, P_post`` (N, n), (N, n, n): the filtered estimates; ``x_prior[k], P_prior[k]``
    the predictions of sample k made at k - 1 (index 0 unused); ``F[k]`` the Jacobian of
    the step from k to k + 1. Returns the smoothed ``xs, Ps``.
    """
    n_s = x_post.shape[0]
    xs = x_post.copy()
    ps = P_post.copy()
    for k in range(n_s - 2, -1, -1):
        # C_k = P_k F_k^T (P^-_{k+1})^-1
        chol = _cholesky(0.5 * (P_prior[k + 1] + P_prior[k + 1].T))
        c = _cho_solve(chol, small_matmul(F[k], P_post[k])).T
        xs[k] = x_post[k] + small_matvec(c, xs[k + 1] - x_prior[k + 1])
        full = P_post[k] + small_matmul(small_matmul(c, ps[k + 1] - P_prior[k + 1]), c.T)
        ps[k] = 0.5 * (full + full.T)
    return xs, ps


@njit
def linear_pass(z, F, Q, H, R, x0, P0):  # noqa: N803
    """A Kalman filter pass of the time-invariant model ``x' = F x``; smoothed by RTS.

    Returns the smoothed states (N, n), their covariances and the innovations'
    log-likelihood ``-1/2 sum (nis + log det S + m log 2 pi)`` over the samples.
    """
    n_s, n_x = z.shape[0], F.shape[0]
    x_post = np.empty((n_s, n_x))
    p_post = np.empty((n_s, n_x, n_x))
    x_prior = np.empty((n_s, n_x))
    p_prior = np.empty((n_s, n_x, n_x))
    fs = np.empty((n_s, n_x, n_x))
    innovation = np.empty(H.shape[0])
    x, p = x0.copy(), P0.copy()
    loglik = 0.0
    for k in range(n_s):
        if k > 0:
            x = small_matvec(F, x_post[k - 1])
            predict_covariance(p_post[k - 1], F, Q, p)
        x_prior[k], p_prior[k] = x, p
        nis, logdet = update(x, p, z[k], H, R, x_post[k], p_post[k], innovation)
        if k > 0:
            loglik -= 0.5 * (nis + logdet + z.shape[1] * LOG_2PI)
        fs[k] = F
    xs, ps = rts_smooth(x_post, p_post, x_prior, p_prior, fs)
    return xs, ps, loglik


class ExtendedKalmanFilter:
    """An extended Kalman filter for a stream: ``predict(x_next, F)``, then ``update(z)``.

    Parameters
    ----------
    x : array (n,)
        Initial state estimate.
    P : array (n, n)
        Its covariance.
    Q : array (n, n)
        Process noise covariance (per step).
    R : array (m, m)
        Measurement noise covariance.
    H : array (m, n)
        The measurement matrix: ``z = H x + r``.

    Attributes
    ----------
    x, P, Q, R, H : ndarray
        As the parameters; ``x`` and ``P`` hold the latest estimate.
    nis : float
        The normalized innovation squared of the latest update (NaN before one).

    Examples
    --------
    >>> import numpy as np
    >>> F = np.array([[1.0, 0.1], [0.0, 1.0]])
    >>> kf = ExtendedKalmanFilter(np.zeros(2), np.eye(2), 1e-4 * np.eye(2), np.eye(1) * 0.01,
    ...                           np.array([[1.0, 0.0]]))
    >>> kf.predict(F @ kf.x, F)
    >>> innovation = kf.update(np.array([0.5]))
    >>> bool(0 < kf.x[0] < 0.5), innovation
    (True, array([0.5]))
    """

    def __init__(self, x, P, Q, R, H) -> None:  # noqa: N803
        self.x = _vector("x", x, None)
        n = self.x.size
        self.P = _covariance("P", P, n)
        self.Q = _covariance("Q", Q, n)
        self.H = np.array(H, dtype=float, ndmin=2)
        if self.H.ndim != 2 or self.H.shape[1] != n or not np.all(np.isfinite(self.H)):
            raise ValueError(
                f"H must be a finite matrix of {n} columns (the state's size), got {self.H.shape}"
            )
        self.R = _covariance("R", R, self.H.shape[0])
        self.nis = math.nan
        self._innovation = np.empty(self.H.shape[0])

    def predict(self, x_next: np.ndarray, F: np.ndarray) -> None:  # noqa: N803
        """Take the model's prediction ``x_next = f(x, u)`` and its Jacobian ``F``."""
        n = self.x.size
        x_next = _vector("x_next", x_next, n)
        F = np.asarray(F, dtype=float)  # noqa: N806
        if F.shape != (n, n):
            raise ValueError(f"F must be ({n}, {n}) (the state's Jacobian), got shape {F.shape}")
        if not np.all(np.isfinite(F)):
            raise ValueError("F must hold finite numbers (the state's Jacobian)")
        p = np.empty_like(self.P)
        predict_covariance(self.P, np.ascontiguousarray(F), self.Q, p)
        if not np.all(np.isfinite(p)):  # refused before it replaces the estimate
            raise ValueError("F P F^T + Q overflows: the Jacobian F is far too large")
        self.x, self.P = x_next, p

    def update(self, z: np.ndarray) -> np.ndarray:
        """Correct the estimate with measurement ``z`` (NaN entries unused); the innovation."""
        x, p = np.empty_like(self.x), np.empty_like(self.P)
        z = np.asarray(z, dtype=float).reshape(-1)
        if z.size != self.H.shape[0]:
            raise ValueError(f"z must hold {self.H.shape[0]} measurements (H's rows), got {z.size}")
        if np.any(np.abs(z) > HUGE):  # inf, or a value whose square overflows the filter
            raise ValueError(
                f"z must hold finite measurements (NaN: missing) below {HUGE:g}, got {z}"
            )
        self.nis, _ = update(self.x, self.P, z, self.H, self.R, x, p, self._innovation)
        self.x, self.P = x, p
        return self._innovation.copy()


def _vector(name: str, a, n: int | None) -> np.ndarray:
    out = np.array(a, dtype=float).reshape(-1)
    if (n is not None and out.size != n) or not np.all(np.isfinite(out)) or not out.size:
        size = "a finite vector" if n is None else f"{n} finite entries"
        raise ValueError(f"{name} must hold {size}, got shape {np.shape(a)}")
    return out


def _covariance(name: str, a, n: int, definite: bool = False) -> np.ndarray:
    """A finite symmetric ``(n, n)`` covariance, positive semi-definite (definite: P)."""
    out = np.array(a, dtype=float, ndmin=2)
    if out.shape != (n, n) or not np.all(np.isfinite(out)):
        raise ValueError(f"{name} must be a finite ({n}, {n}) matrix, got shape {out.shape}")
    if not np.allclose(out, out.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(out).max())):
        raise ValueError(f"{name} must be symmetric (a covariance)")
    smallest = float(np.linalg.eigvalsh(out).min())
    scale = max(1.0, float(np.abs(out).max()))
    if smallest < -1e-12 * scale or (definite and smallest <= 0):
        kind = "positive definite" if definite else "positive semi-definite"
        raise ValueError(
            f"{name} must be {kind} (a covariance): its smallest eigenvalue is {smallest:.3g}"
        )
    return out


def noise_floor(y: np.ndarray, order: int = 4) -> np.ndarray:
    """Measurement noise standard deviation of each column of ``y`` (N, c), from its roughness.

    White noise of deviation ``sigma`` gives ``order``-th differences of variance
    ``C(2 order, order) sigma^2``; a smooth signal's are far smaller. The median absolute
    deviation makes the estimate robust to the few samples where the signal bends
    sharply (``1.4826 MAD`` estimates a normal deviation).
    """
    y = np.asarray(y, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    d = np.diff(y, n=order, axis=0)
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    return 1.4826 * mad / math.sqrt(math.comb(2 * order, order))


def white_jerk(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``F`` and unit ``Q`` of position, velocity and acceleration driven by white jerk.

    ``Q = q [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]``
    for jerk of spectral density q (here 1).
    """
    F = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])  # noqa: N806
    Q = np.array(  # noqa: N806
        [
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ]
    )
    return F, Q


def _smooth_column(y, seen, sigma, spread, dt, F, Q1, jerk, c, n_columns):  # noqa: N803
    """One column's smoothed ``[q, q', q'']`` (N, 3), the best jerk of the grid."""
    z = np.ascontiguousarray(y[:, None])
    H = np.array([[1.0, 0.0, 0.0]])  # noqa: N806
    R = np.array([[sigma**2]])  # noqa: N806
    x0 = np.array([y[seen][0], 0.0, 0.0])
    p0 = np.diag([sigma**2, (spread / dt) ** 2, (spread / dt**2) ** 2])
    if jerk is None:
        # the jerk that makes one sample's innovation about the noise: the grid's centre
        centre = math.log10(sigma**2 / dt**5)
        grid = 10.0 ** (centre + np.arange(-4.0, 8.5, 1.0))
    else:
        grid = np.atleast_1d(np.broadcast_to(jerk, n_columns)[c])
    best = None
    for q in grid:
        xs, _, loglik = linear_pass(z, F, q * Q1, H, R, x0, p0)
        if best is None or loglik > best[0]:
            best = (loglik, xs)
    return best[1]


def kinematic_smoother(
    y: np.ndarray, dt: float, noise_std: np.ndarray | None = None, jerk: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed values, velocities and accelerations of signals ``y`` (N, c), no model needed.

    Each column is filtered and RTS-smoothed as position, velocity and acceleration driven
    by white jerk (:func:`white_jerk`). ``noise_std`` (c,): the measurement noise (default
    :func:`noise_floor`, at least 1e-9 of the signal's spread, raised where an exact record's
    covariances would underflow to NaN). ``jerk`` (c,): the jerk's
    spectral density; default the maximum of the innovations' likelihood on a grid of
    decades (estimated from the data, not set by hand). A NaN sample is a lost one: the
    filter predicts over it (its smoothed value is the model's, finite).
    """
    dt = check_positive("dt", dt)
    y = np.asarray(y, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    if y.ndim != 2 or not y.size:
        raise ValueError(f"y must be a non-empty (N, c) array, got shape {y.shape}")
    if np.isinf(y).any():
        raise ValueError("y must hold finite samples or NaN (lost), not inf")
    seen = np.isfinite(y)
    if not seen.any(axis=0).all():
        raise ValueError("every column of y needs a finite sample (a column is all NaN)")
    if seen.sum(axis=0).min() < 5:  # the noise estimate takes fourth differences
        raise ValueError(
            f"every column of y needs at least 5 finite samples, got {seen.sum(axis=0).min()}"
        )
    if noise_std is None:  # the roughness of the finite samples, each column apart
        sigma = np.array([noise_floor(y[seen[:, c], c])[0] for c in range(y.shape[1])])
    else:
        sigma = np.broadcast_to(np.asarray(noise_std, dtype=float), y.shape[1])
        if not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ValueError(f"noise_std must be finite and >= 0, got {noise_std!r}")
    # a constant column has no spread: a tiny one keeps the filter's variances positive
    spread = np.maximum(np.nanstd(y, axis=0), 1e-12 * np.maximum(1.0, np.nanmax(np.abs(y), axis=0)))
    F, Q1 = white_jerk(dt)  # noqa: N806
    out = np.empty((3, *y.shape))
    for c in range(y.shape[1]):
        # at 1e-9 of the spread an exact record's covariances can underflow to NaN: raised
        # a hundredfold until the pass is finite (a noisy record never gets there)
        for floor in (1e-9, 1e-7, 1e-5, 1e-3):
            xs = _smooth_column(
                y[:, c],
                seen[:, c],
                max(sigma[c], floor * spread[c]),
                spread[c],
                dt,
                F,
                Q1,
                jerk,
                c,
                y.shape[1],
            )
            if np.isfinite(xs).all():
                break
        out[:, :, c] = xs.T
    return out[0], out[1], out[2]
