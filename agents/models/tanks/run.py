"""The tank cascade's free run, compiled: the loop the output-error fit spends its time in.

A free run steps a few levels through ``N x substeps x 4`` rate evaluations; in numpy each
is a dozen calls on arrays of a few numbers (2.65 M calls of ``rates`` in one fit start),
so the call overhead was all the cost. Compiled with numba (cached on disk, so the
compilation, about 4 s, happens once per install) a fit start runs 22x faster (23.7 ->
1.06 s on the Cascaded Tanks data). The equations are
:meth:`agents.models.tanks.TankCascadeHONU.rates` (the numpy form, kept as the reference
the tests compare against) and ``_advance``'s overflow.
"""

from __future__ import annotations

import numpy as np

from agents.core.jit import njit
from agents.maths.polynomial import index_table


def factor_tables(n_inputs: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """``col^r`` factor indices of tank 1's HONU input and of the others' (order, l) each."""
    first = np.ascontiguousarray(index_table(3 + n_inputs, order).T, dtype=np.int64)
    rest = np.ascontiguousarray(index_table(4, order).T, dtype=np.int64)
    return first, rest


@njit
def _rates(x, u, w, bounds, first, rest, z, out):
    """``dx_i/dt = w_i . col^r(z_i)`` of every tank into ``out``.

    ``z_1 = [1, u, sqrt x_1, x_1]``, ``z_i = [1, sqrt x_(i-1), sqrt x_i, x_i]`` (a level
    below zero reads as zero under the root).
    """
    n = x.shape[0]
    for i in range(n):
        z[0] = 1.0
        if i == 0:
            for j in range(u.shape[0]):
                z[1 + j] = u[j]
            z[1 + u.shape[0]] = np.sqrt(max(x[0], 0.0))
            z[2 + u.shape[0]] = x[0]
            rows = first
        else:
            z[1] = np.sqrt(max(x[i - 1], 0.0))
            z[2] = np.sqrt(max(x[i], 0.0))
            z[3] = x[i]
            rows = rest
        b = bounds[i]
        rate = 0.0
        for t in range(rows.shape[1]):
            term = w[b + t]
            for p in range(rows.shape[0]):
                term *= z[rows[p, t]]
            rate += term
        out[i] = rate


@njit
def _advance_one(x, u, w, bounds, first, rest, capacity, h, substeps, work):
    """One sample period of one parameter row: RK4 substeps, each then its overflow."""
    n = x.shape[0]
    z = work[0]  # the HONU input, up to 3 + m entries
    k1, k2, k3, k4, s = work[1, :n], work[2, :n], work[3, :n], work[4, :n], work[5, :n]
    spill = w[bounds[n] :]
    for _ in range(substeps):
        _rates(x, u, w, bounds, first, rest, z, k1)
        for i in range(n):
            s[i] = x[i] + 0.5 * h * k1[i]
        _rates(s, u, w, bounds, first, rest, z, k2)
        for i in range(n):
            s[i] = x[i] + 0.5 * h * k2[i]
        _rates(s, u, w, bounds, first, rest, z, k3)
        for i in range(n):
            s[i] = x[i] + h * k3[i]
        _rates(s, u, w, bounds, first, rest, z, k4)
        for i in range(n):
            x[i] = max(x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]), 0.0)
        if capacity >= 0.0:  # negative: no overflow
            for i in range(n):
                excess = max(x[i] - capacity, 0.0)
                x[i] -= excess
                if i < n - 1:
                    x[i + 1] += spill[i] * excess


@njit
def advance(x, u, params, bounds, first, rest, capacity, h, substeps, limit):
    """One sample period of every row: levels (P, n) in place, inputs (P, m), params (P, .)."""
    work = np.empty((6, max(x.shape[1], 3 + u.shape[1]) + 1))
    for r in range(x.shape[0]):
        xr = x[r]
        if np.isnan(xr[0]):
            continue
        _advance_one(xr, u[r], params[r], bounds, first, rest, capacity, h, substeps, work)
        for i in range(xr.shape[0]):
            if not abs(xr[i]) < limit:  # diverged (or NaN): NaN from here on
                xr[:] = np.nan
                break


@njit
def run(u, levels, params, bounds, first, rest, capacity, h, substeps, limit, states):  # noqa: E501
    """Outputs (P, N) of free runs from levels (P, n); ``states`` (P, N, n) or (0, 0, 0)."""
    n_rows, n_samples, n = levels.shape[0], u.shape[0], levels.shape[1]
    out = np.empty((n_rows, n_samples))
    keep = states.shape[0] > 0
    work = np.empty((6, max(n, 3 + u.shape[1]) + 1))
    top = capacity if capacity >= 0.0 else np.inf
    for r in range(n_rows):
        x = np.empty(n)
        for i in range(n):
            x[i] = min(max(levels[r, i], 0.0), top)
        w = params[r]
        for k in range(n_samples):
            out[r, k] = x[n - 1]
            if keep:
                states[r, k] = x
            if np.isnan(x[0]):
                continue
            _advance_one(x, u[k], w, bounds, first, rest, capacity, h, substeps, work)
            for i in range(n):
                if not abs(x[i]) < limit:
                    x[:] = np.nan
                    break
    return out
