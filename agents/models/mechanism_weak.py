"""The mechanism unit's weak-form fit: the equation of motion integrated against test functions.

Multiplying ``sum_j M_ij(q) q_j'' + h_i(q, q') = B_i u`` by a smooth test function
``phi`` that vanishes with its first derivatives at both ends of its support and
integrating by parts moves every time derivative of the angles onto ``phi``:

- ``int phi q_j'' dt = int phi'' q_j dt`` (a constant mass entry),
- ``int phi f(q) q_j'' dt = -int (phi' f(q) + phi df(q)/dt) q_j' dt`` (an angle-dependent one),
- ``int phi q_j' dt = -int phi' q_j dt`` (viscous friction),

so no acceleration is estimated and the torques enter as ``int phi u dt`` whatever their
shape (held steps, smooth or broadband signals). The remaining velocity terms (Coriolis,
``q'^2``, Coulomb) use the velocity of a Savitzky-Golay fit; the integrals average the
noise out. This is the weak SINDy idea of Messenger and Bortz (J. Comput. Phys. 443,
2021) with the mechanism's library. The test functions are
``phi(t) = (1 - ((t - c) / r)^2)^4`` on ``[c - r, c + r]``; their centres are spaced
``r / 2`` apart.
"""

from __future__ import annotations

import time

import numpy as np

from agents.core.results import FitResult
from agents.models.mechanism_fit import solve_joints
from agents.models.mechanism_structure import Mechanism, angle_base, trig_col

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
    interval = np.diff(_antiderivative(s)) * r
    return centres, (phi, d1, d2, interval)


def integrate(kernel: np.ndarray, f: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """``sum_k kernel[k] f[s + k]`` for every support start s: (K,) or (K, columns)."""
    return np.lib.stride_tricks.sliding_window_view(f, kernel.size, axis=0)[starts] @ kernel


def _antiderivative(s: np.ndarray) -> np.ndarray:
    """``int_{-1}^{s} (1 - x^2)^4 dx`` (s clipped to [-1, 1])."""
    coeffs = np.polynomial.polynomial.polyint(
        np.polynomial.polynomial.polypow([1.0, 0.0, -1.0], POWER), lbnd=-1.0
    )
    return np.polynomial.polynomial.polyval(s, coeffs)


def trig_rate(unit: Mechanism, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``d/dt col^rm([1, sin q, cos q])`` along the motion (N, l_m), exact for polynomials.

    The features are polynomials in ``[1, sin q, cos q]`` whose rate is
    ``[0, cos q q', -sin q q']``; a central difference in that direction is exact to
    rounding for degrees up to 2 and to ``eps^2`` above.
    """
    base = angle_base(q)
    rate = np.concatenate([np.zeros(q.shape[:-1] + (1,)), np.cos(q) * v, -np.sin(q) * v], axis=-1)
    eps = 1e-4
    hi = trig_col(base + eps * rate, unit.mass_degree)
    lo = trig_col(base - eps * rate, unit.mass_degree)
    return (hi - lo) / (2 * eps)


def weak_rows(unit: Mechanism, u: np.ndarray, q: np.ndarray, width: int):
    """Weak-form rows (K, n, p) and targets (K, n) of one recording, as :meth:`design`'s.

    ``u`` are the torques (after the actuator lag), ``q`` the measured angles.
    """
    n_samples, n = q.shape
    centres, (phi, d1, d2, interval) = test_functions(n_samples, width, unit.dt)

    def weigh(kernel: np.ndarray, f: np.ndarray) -> np.ndarray:
        return integrate(kernel, f, centres - (width - 1) // 2)

    v = unit.smooth(q, 1)
    base = angle_base(q)
    trig = trig_col(base, unit.mass_degree)
    trig_dt = trig_rate(unit, q, v)
    hw = weigh(phi, unit.bias_features(base, v, q))
    _, h_names = unit.term_name_lists(n)
    for j in range(n):  # viscous terms: int phi q_j' = -int phi' q_j (no velocity estimate)
        if f"q{j + 1}'" in h_names:
            hw[:, h_names.index(f"q{j + 1}'")] = -weigh(d1, q[:, j])
    uw = weigh(interval, u[:-1])  # u[k] held over [t_k, t_k+1]
    rows = []
    for i in range(n):
        blocks = []
        for j in range(n):
            moving = -(weigh(d1, trig * v[:, [j]]) + weigh(phi, trig_dt * v[:, [j]]))
            moving[:, 0] = weigh(d2, q[:, j])  # the constant entry: exact
            blocks.append(moving[:, 1:] if j == i else moving)
        rows.append(np.hstack([*blocks, hw, -uw]))
    targets = -weigh(d2, q)
    return np.stack(rows, axis=1), targets


def weak_least_squares(unit: Mechanism, recs: list, width: int, sparsity: float = 0.0) -> FitResult:
    """Fit ``unit`` by least squares on the weak form; the scale and lag by a grid search.

    ``recs``: (u, q) pairs. With ``coulomb=True`` the Coulomb velocity scale and with
    ``actuator_lag="fit"`` the actuator time constant are chosen on a grid by the
    weak-form residual, each candidate one least-squares solve.
    """
    start = time.perf_counter()
    for _, yi in recs:
        if yi.shape[0] < max(width, unit.stencil):
            raise ValueError(
                f"a recording needs at least {max(width, unit.stencil)} samples, got {yi.shape[0]}"
            )
    v_rms = float(np.sqrt(np.mean(np.vstack([unit.smooth(yi, 1) for _, yi in recs]) ** 2)))
    scales = [unit.coulomb_scale]
    if unit.coulomb is True:
        scales = list(v_rms * np.array([0.003, 0.01, 0.03, 0.1, 0.3]) + 1e-12)
    lags = [unit.lag]
    if unit.actuator_lag == "fit":
        lags = list(unit.dt * np.array([0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0]))
    best = None
    for scale in scales:
        for lag in lags:
            unit.coulomb_scale, unit.lag = scale, lag
            parts = [weak_rows(unit, unit.torques(ui), yi, width) for ui, yi in recs]
            design = np.concatenate([p[0] for p in parts])
            if design.shape[0] <= design.shape[-1]:
                raise ValueError(
                    f"too few equations for the weights: {design.shape[0]} test function(s) "
                    f"of {width} samples for {design.shape[-1]} weights per joint: record "
                    "longer (or pass a smaller width)"
                )
            targets = np.concatenate([p[1] for p in parts])
            weights, squared = solve_joints(design, targets, sparsity)
            score = float(np.sum(squared / np.mean(targets**2, axis=0)))
            if best is None or score < best[0]:
                best = (score, scale, lag, weights, squared, design.shape[0])
    _, unit.coulomb_scale, unit.lag, weights, squared, n_rows = best
    unit.set_weights(weights)
    unit.support = weights != 0 if sparsity > 0 else None
    chosen = []
    if unit.coulomb is True:
        chosen.append(f"Coulomb scale {unit.coulomb_scale:.3g} rad/s")
    if unit.actuator_lag == "fit":
        chosen.append(f"actuator lag {unit.lag:.3g} s")
    return FitResult(
        theta=weights.ravel(),
        loss=[float(np.mean(squared))],
        status="converged",
        message=f"weak form: {n_rows} test functions of {width} samples"
        + (f"; {', '.join(chosen)} (grid)" if chosen else ""),
        n_epochs=1,
        seconds=time.perf_counter() - start,
        learners=["least squares (weak form)"],
    )
