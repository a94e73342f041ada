"""The free run of a HONU and its recurrent Jacobian, compiled (numba, cached on disk).

One step of a free run is a regressor of a dozen numbers, its ``col^r`` and a dot
product: in numpy each is a call of about a microsecond, so the calls were the cost
(a dynamic CNU ran at 2.2x a plain numpy loop of the same arithmetic). Compiled, the
loop is the arithmetic. The equations are :func:`agents.maths.recurrent.free_run`'s for
:class:`agents.maths.output_maps.PolynomialBasis`::

    yhat_{k+1,o} = W_o . col^r(x_k)
    S_{k+1} = blockdiag_o(col^r(x_k)) + sum_j (dyhat_{k+1}/dyhat_{k-j}) S_{k-j}

with ``dyhat_{k+1,o}/dx_i = sum_t W_ot d(prod_p x_(t_p))/dx_i``, summed term by term
(the product of the other factors), so no derivative tables are needed.
"""

from __future__ import annotations

import numpy as np

from agents.core.jit import njit


@njit
def poly_free_run(P, rows, ny, nu, u, y, jac, limit, x, c, g):  # noqa: N803
    """Run ``y`` (N, n_out) on from its first rows; return the diverged sample or -1.

    The first ``max(ny, nu, 1)`` rows of ``y`` are the initial values. ``P`` (n_out, l)
    weights, ``rows`` (r, l) the factor indices of every ``col^r`` term,
    ``u`` (N, n_in); ``jac`` (N, n_out, n_out l) zeros to fill, or (0, 0, 0) for none;
    ``x`` (n,), ``c`` (l,), ``g`` (n_out, n) work arrays of the result's dtype.
    """
    n_samples, n_in = u.shape
    n_out, n_p = P.shape
    order = rows.shape[0]
    m = max(ny, nu, 1)
    y_end = 1 + ny * n_out
    with_jac = jac.shape[0] > 0
    for k in range(m - 1, n_samples - 1):
        x[0] = 1.0
        for j in range(ny):  # lag-major: x[1 + j n_out + o] = y[k - j, o]
            for o in range(n_out):
                x[1 + j * n_out + o] = y[k - j, o]
        for j in range(nu):
            for i in range(n_in):
                x[y_end + j * n_in + i] = u[k - j, i]
        for t in range(n_p):
            prod = x[rows[0, t]]
            for p in range(1, order):
                prod *= x[rows[p, t]]
            c[t] = prod
        finite = True
        for o in range(n_out):
            acc = P[o, 0] * c[0]
            for t in range(1, n_p):
                acc += P[o, t] * c[t]
            y[k + 1, o] = acc
            if not abs(acc) < limit:  # also NaN and inf
                finite = False
        if not finite:
            for o in range(n_out):
                y[k + 1, o] = np.nan
            return k + 1
        if not with_jac:
            continue
        s = jac[k + 1]
        for o in range(n_out):
            for t in range(n_p):
                s[o, o * n_p + t] = c[t]
        if ny == 0:
            continue
        g[:, :] = 0.0  # dyhat_o / dx_i over the output-lag entries i < y_end
        for t in range(n_p):
            for p in range(order):
                i = rows[p, t]
                if i == 0 or i >= y_end:
                    continue
                other = 1.0
                for q in range(order):
                    if q != p:
                        other *= x[rows[q, t]]
                for o in range(n_out):
                    g[o, i] += P[o, t] * other
        for o in range(n_out):
            for j in range(ny):
                for o2 in range(n_out):
                    coef = g[o, 1 + j * n_out + o2]
                    if coef != 0.0:
                        past = jac[k - j, o2]
                        for q in range(past.shape[0]):
                            s[o, q] += coef * past[q]
    return -1
