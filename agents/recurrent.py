"""Free-run simulation of a dynamic unit and its exact recurrent Jacobian.

A dynamic (parallel, NOE) unit feeds its own outputs back:
``yhat_{k+1} = W col^r(xhat_k)`` with ``xhat_k = [1, yhat_k, ..., yhat_{k-ny+1}, u_k, ...]``.
Its sensitivity to the weights ``theta = W.ravel()`` is recurrent (real-time recurrent
learning, SPEC section 1)::

    S_{k+1} = dyhat_{k+1}/dtheta = blockdiag_o(col^r(xhat_k))
              + sum_j (dyhat_{k+1}/dyhat_{k-j}) S_{k-j}

where ``dyhat_{k+1}/dyhat_{k-j}`` is the unit's gradient in its output-lag entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.features import col_one, output_gradient
from agents.regressors import Lags


@dataclass
class FreeRun:
    """Result of a free run: outputs, optional Jacobian, and where it diverged.

    Attributes
    ----------
    y : ndarray, shape (N, n_out)
        The first ``max_lag`` rows are the given initial values; NaN after a divergence.
    jacobian : ndarray, shape (N, n_out, n_out * l) or None
        ``dyhat_k / dtheta``; zero on the initial rows.
    diverged_at : int or None
        The first sample whose output was non-finite or beyond ``limit``.
    """

    y: np.ndarray
    jacobian: np.ndarray | None
    diverged_at: int | None


def free_run(
    W: np.ndarray,  # noqa: N803
    order: int,
    lags: Lags,
    u: np.ndarray,
    y_init: np.ndarray,
    jacobian: bool = False,
    limit: float = np.inf,
) -> FreeRun:
    """Simulate a dynamic unit over one recording, optionally with its exact Jacobian.

    Parameters
    ----------
    W : ndarray, shape (n_out, l)
        Weights.
    order : int
        r.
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
    n_out, n_w = W.shape
    dtype = np.result_type(W, u, y_init)
    y = np.full((n_samples, n_out), np.nan, dtype=dtype)
    y[:m] = y_init[:m]
    jac = np.zeros((n_samples, n_out, n_out * n_w), dtype=dtype) if jacobian else None
    x = np.empty(lags.n, dtype=dtype)
    diverged = None
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected below
        for k in range(m - 1, n_samples - 1):
            diverged = _advance(x, lags, y, u, k, W, order, jac, limit)
            if diverged is not None:
                break
    return FreeRun(y=y, jacobian=jac, diverged_at=diverged)


def _advance(x, lags, y, u, k, W, order, jac, limit) -> int | None:  # noqa: N803
    """One free-run step: write y[k+1] (and S_{k+1}); return k+1 if it diverged."""
    fill_regressor(x, lags, y, u, k)
    c = col_one(x, order)
    y_next = W @ c
    if not np.all(np.abs(y_next) < limit):  # also catches NaN and inf
        return k + 1
    y[k + 1] = y_next
    if jac is not None:
        sensitivity_step(jac, k, c, x, W, order, lags)
    return None


def fill_regressor(x: np.ndarray, lags: Lags, y: np.ndarray, u: np.ndarray, k: int) -> None:
    """Write ``x_k = [1, y_k, ..., y_{k-ny+1}, u_k, ..., u_{k-nu+1}]`` into ``x`` in place."""
    x[0] = 1.0
    # lag-major: the rows y_k, y_{k-1}, ... are y[k-ny+1 : k+1] reversed, flattened
    if lags.ny:
        x[lags.y_slice] = y[k - lags.ny + 1 : k + 1][::-1].ravel()
    if lags.nu:
        x[lags.y_slice.stop :] = u[k - lags.nu + 1 : k + 1][::-1].ravel()


def sensitivity_step(
    jac: np.ndarray,
    k: int,
    c: np.ndarray,
    x: np.ndarray,
    W: np.ndarray,  # noqa: N803
    order: int,
    lags: Lags,
) -> None:
    """Write ``S_{k+1} = blockdiag(c) + sum_j dyhat_{k+1}/dyhat_{k-j} S_{k-j}`` into jac[k+1].

    ``jac`` (N, n_out, n_out * l) holds ``S_0 .. S_k``; rows before the first
    prediction are zero (measured initial values do not depend on the weights).
    """
    n_out, n_w = W.shape
    s = jac[k + 1]
    s[:] = 0.0
    for o in range(n_out):
        s[o, o * n_w : (o + 1) * n_w] = c
    if lags.ny:
        g = output_gradient(x, W, order, lags.y_slice)  # (n_out, ny * n_out)
        # lag-major stack [S_k; S_{k-1}; ...] matches the layout of the y entries of x
        past = jac[k - lags.ny + 1 : k + 1][::-1].reshape(lags.ny * n_out, -1)
        s += g @ past
