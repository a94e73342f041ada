"""Free-run simulation of a dynamic unit and its exact recurrent Jacobian.

A dynamic (parallel, NOE) unit feeds its own outputs back:
``yhat_{k+1} = f(xhat_k; P)`` with ``xhat_k = [1, yhat_k, ..., yhat_{k-ny+1}, u_k, ...]``
(``f = W col^r`` for a HONU; any output map of :mod:`agents.maths.output_maps`). Its sensitivity to
the parameters ``theta = P.ravel()`` is recurrent (real-time recurrent learning, docs/equations.md
section 1)::

    S_{k+1} = dyhat_{k+1}/dtheta = blockdiag_o(df_o/dP_o (xhat_k))
              + sum_j (dyhat_{k+1}/dyhat_{k-j}) S_{k-j}

where ``dyhat_{k+1}/dyhat_{k-j}`` is the map's gradient in its output-lag entries
(``blockdiag(col^r(xhat_k))`` for a HONU).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.maths.free_run_kernel import poly_free_run
from agents.maths.initial_state import fit_starts
from agents.maths.output_maps import PolynomialBasis
from agents.maths.polynomial import factor_rows
from agents.maths.regressors import Lags


@dataclass
class FreeRun:
    """Result of a free run: outputs, optional Jacobian, and where it diverged.

    Attributes
    ----------
    y : ndarray, shape (N, n_out)
        The first ``max_lag`` rows are the given initial values; NaN after a divergence.
    jacobian : ndarray, shape (N, n_out, n_out * p) or None
        ``dyhat_k / dtheta``; zero on the initial rows.
    diverged_at : int or None
        The first sample whose output was non-finite or beyond ``limit``.
    """

    y: np.ndarray
    jacobian: np.ndarray | None
    diverged_at: int | None


def free_run(
    basis,
    P: np.ndarray,  # noqa: N803
    lags: Lags,
    u: np.ndarray,
    y_init: np.ndarray,
    jacobian: bool = False,
    limit: float = np.inf,
) -> FreeRun:
    """Simulate a dynamic unit over one recording, optionally with its exact Jacobian.

    Parameters
    ----------
    basis : output map
        ``PolynomialBasis`` (HONU) or another map of :mod:`agents.maths.output_maps`.
    P : ndarray, shape (n_out, p)
        Parameters, one row per output.
    lags : Lags
        Regressor layout.
    u : ndarray, shape (N, n_in)
        Inputs (measured).
    y_init : ndarray, shape (>= max_lag, n_out)
        Initial outputs; the first ``max_lag`` are used.
    jacobian : bool
        Also compute ``S_k = dyhat_k / dtheta`` by the recursion above.
    limit : float
        An output with ``|y| >= limit`` (or NaN) counts as divergence: the run stops.

    Returns
    -------
    FreeRun
    """
    n_samples, m = u.shape[0], lags.max_lag
    n_out, n_p = P.shape
    dtype = np.result_type(P, u, y_init)
    y = np.full((n_samples, n_out), np.nan, dtype=dtype)
    y[:m] = y_init[:m]
    jac = np.zeros((n_samples, n_out, n_out * n_p), dtype=dtype) if jacobian else None
    x = np.empty(lags.n, dtype=dtype)
    if type(basis) is PolynomialBasis:  # a HONU: the compiled loop (free_run_kernel)
        at = poly_free_run(
            np.ascontiguousarray(P, dtype=dtype),
            factor_rows(lags.n, basis.order),
            lags.ny,
            lags.nu,
            np.ascontiguousarray(u, dtype=dtype),
            y,
            np.zeros((0, 0, 0), dtype=dtype) if jac is None else jac,
            float(limit),
            x,
            np.empty(n_p, dtype=dtype),
            np.zeros((n_out, lags.n), dtype=dtype),
        )
        return FreeRun(y=y, jacobian=jac, diverged_at=None if at < 0 else int(at))
    diverged = None
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected below
        for k in range(m - 1, n_samples - 1):
            fill_regressor(x, lags, y, u, k)
            y_next, direct = basis.step(x, P)
            if not (np.abs(y_next) < limit).all():  # also catches NaN and inf
                diverged = k + 1
                break
            y[k + 1] = y_next
            if jac is not None:
                sensitivity_step(jac, k, direct, x, P, basis, lags)
    return FreeRun(y=y, jacobian=jac, diverged_at=diverged)


def fill_regressor(x: np.ndarray, lags: Lags, y: np.ndarray, u: np.ndarray, k: int) -> None:
    """Write ``x_k = [1, y_k, ..., y_{k-ny+1}, u_k, ..., u_{k-nu+1}]`` into ``x`` in place."""
    # newest first: the rows y_k, y_{k-1}, ... are y[k-ny+1 : k+1] reversed
    lags.fill(x, y[k - lags.ny + 1 : k + 1][::-1], u[k - lags.nu + 1 : k + 1][::-1])


def sensitivity_step(
    jac: np.ndarray,
    k: int,
    direct: np.ndarray,
    x: np.ndarray,
    P: np.ndarray,  # noqa: N803
    basis,
    lags: Lags,
) -> None:
    """Write ``S_{k+1} = blockdiag(direct) + sum_j dyhat_{k+1}/dyhat_{k-j} S_{k-j}``.

    ``jac`` (N, n_out, n_out * p) holds ``S_0 .. S_k``; rows before the first prediction
    are zero (measured initial values do not depend on the parameters). ``direct`` is
    ``df_o / dP_o`` (n_out, p).
    """
    n_out, n_p = P.shape
    s = jac[k + 1]
    s[:] = 0.0
    for o in range(n_out):
        s[o, o * n_p : (o + 1) * n_p] = direct[o]
    if lags.ny:
        g = basis.input_gradient(x, P, lags.y_slice)  # (n_out, ny * n_out)
        # lag-major stack [S_k; S_{k-1}; ...] matches the layout of the y entries of x
        past = jac[k - lags.ny + 1 : k + 1][::-1].reshape(lags.ny * n_out, -1)
        s += g @ past


def free_run_batch(
    basis,
    P: np.ndarray,  # noqa: N803
    lags: Lags,
    u: np.ndarray,
    y_init: np.ndarray,
    jacobian: bool = False,
    limit: float = np.inf,
) -> FreeRun:
    """:func:`free_run` of B equal-length recordings at once (one numpy call per step).

    ``u`` (B, N, n_in), ``y_init`` (B, >= max_lag, n_out); the result's ``y`` is
    (B, N, n_out), ``jacobian`` (B, N, n_out, n_out * p), and ``diverged_at`` the first
    sample at which any recording diverged (None if none did). For output maps linear in
    their parameters; multiple shooting runs its windows through it.
    """
    from agents.maths.output_maps import input_gradient_batch, step_batch

    n_b, n_samples, m = u.shape[0], u.shape[1], lags.max_lag
    n_out, n_p = P.shape
    dtype = np.result_type(P, u, y_init)
    y = np.full((n_b, n_samples, n_out), np.nan, dtype=dtype)
    y[:, :m] = y_init[:, :m]
    jac = np.zeros((n_b, n_samples, n_out, n_out * n_p), dtype=dtype) if jacobian else None
    x = np.empty((n_b, lags.n), dtype=dtype)
    ys, n_y = lags.y_slice, lags.ny * n_out
    diverged = None
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(m - 1, n_samples - 1):
            y_recent = y[:, k - lags.ny + 1 : k + 1][:, ::-1]
            lags.fill(x, y_recent, u[:, k - lags.nu + 1 : k + 1][:, ::-1])
            y_next, phi = step_batch(basis, x, P)
            if not (np.abs(y_next) < limit).all():
                diverged = k + 1
                break
            y[:, k + 1] = y_next
            if jac is not None:
                s = jac[:, k + 1]
                for o in range(n_out):
                    s[:, o, o * n_p : (o + 1) * n_p] = phi
                if lags.ny:
                    g = input_gradient_batch(basis, x, P, ys)  # (B, n_out, ny * n_out)
                    past = jac[:, k - lags.ny + 1 : k + 1][:, ::-1].reshape(n_b, n_y, -1)
                    s += np.einsum("boj,bjq->boq", g, past)
    return FreeRun(y=y, jacobian=jac, diverged_at=diverged)


def k_step(
    basis, P: np.ndarray, lags: Lags, u: np.ndarray, y: np.ndarray, steps: int
) -> np.ndarray:  # noqa: N803
    """``steps``-ahead predictions from every origin at once (see ``HONU.predict``).

    Every origin ``k0 = max_lag - 1 .. N - 2`` starts a trajectory from its measured
    lags; all advance together. The first ``max_lag`` rows copy ``y``; before
    ``max_lag + steps - 1`` the first trajectory's shorter runs fill in.
    """
    lags, m, n_samples = lags, lags.max_lag, y.shape[0]
    out = y.astype(np.result_type(y, P))
    if n_samples <= m:
        return out
    # every origin k0 = m-1 .. N-2 starts a trajectory from measured lags; all advance
    # together, step s using the regressor at time k0 + s to predict y[k0 + s + 1]
    origins = np.arange(m - 1, n_samples - 1)
    hist = y[origins[:, None] - np.arange(lags.ny)]  # (origins, ny, n_out), newest first
    x = np.empty((origins.size, lags.n), dtype=out.dtype)
    for s in range(steps):
        t = np.minimum(origins + s, n_samples - 1)  # late trajectories are discarded
        lags.fill(x, hist, u[t[:, None] - np.arange(lags.nu)])
        pred = basis.outputs(x, P)
        if s < steps - 1 and m + s < n_samples:
            out[m + s] = pred[0]  # start-up: the first trajectory, s + 1 steps
        if lags.ny:
            hist = np.concatenate([pred[:, None, :], hist[:, :-1]], axis=1)
    targets = origins + steps
    keep = targets < n_samples
    out[targets[keep]] = pred[keep]
    return out


def fit_initial(
    basis,
    P: np.ndarray,
    lags: Lags,
    u: np.ndarray,
    y_head: np.ndarray,
    iterations: int = 4,  # noqa: N803
) -> np.ndarray:
    """Initial outputs (max_lag, n_out) whose free run best fits every sample of ``y_head``.

    Least squares over the head (h, n_out), the initial values included
    (:func:`agents.maths.initial_state.fit_starts`: Gauss-Newton, every perturbed start
    run in one batch by :func:`free_run_batch`), from the measured values. A head of
    ``max_lag`` samples is returned as it is (nothing to fit).
    """
    m, (h, n_out) = lags.max_lag, y_head.shape
    best = y_head[:m].copy()
    if h <= m or not np.isrealobj(y_head):
        return best
    uh = u[None, :h]

    def runs(starts: np.ndarray):  # (K, m n_out) -> (K, h, n_out), no extra
        k = starts.shape[0]
        out = free_run_batch(basis, P, lags, np.repeat(uh, k, axis=0), starts.reshape(k, m, n_out))
        return out.y, None

    with np.errstate(all="ignore"):  # a diverging unit's head cost is inf: nothing fitted
        theta = fit_starts(runs, best.reshape(1, -1), y_head[None], iterations)[0]
    return theta.reshape(m, n_out)
