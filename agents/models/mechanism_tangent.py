"""The refinement's windows run compiled, with their exact Jacobian (the RK4 tangent).

The output-error refinement of :class:`agents.models.mechanism.MechanismHONU` needs, for
every window, the free run of the angles and its derivative with respect to the fitted
weights and the window's start. Forward differences ran p + 1 + 2n weight sets (the arm:
105 sets, 128 s a refinement); here each window runs once and carries the sensitivity
``S = ds/dtheta`` of its state ``s = [q, q']`` through the same RK4 stages (the tangent
of the integrator, so the Jacobian is that of the discrete run, exact to rounding)::

    k_i = f(s_i),            dk_i = J(s_i) S_i + B(s_i),    S_i = S + c_i h dk_(i-1)
    s  <- s + h/6 (k_1 + 2 k_2 + 2 k_3 + k_4),  S <- S + h/6 (dk_1 + 2 dk_2 + 2 dk_3 + dk_4)

with ``f = [q', a]``, ``a = M(q)^-1 (B u - h(q, q'))`` and its derivatives::

    da/dq_k = M^-1 (dr/dq_k - dM/dq_k a),  da/dq'_k = M^-1 dr/dq'_k   (r = B u - h)
    da/dmass_ijt = -M^-1 e_i col_t a_j,  da/dbias_il = -M^-1 e_i hf_l,  da/dgain_ik = M^-1 e_i u_k

The features and their derivatives come term by term from the ``col^r`` factor tables
(a term's derivative is the product of its other factors), chained through
``d sin q / dq = cos q`` and ``d cos q / dq = -sin q``. Compiled with numba (cached).
The forward-difference Jacobian of :class:`agents.models.mechanism_windows.WindowedFreeRun`
is the tests' reference.
"""

from __future__ import annotations

import math

import numpy as np

from agents.core.jit import njit
from agents.maths.polynomial import factor_rows


def rows_of(length: int, degree: int) -> np.ndarray:
    """Factor indices (degree, l) of ``col^degree`` of a vector whose entry 0 is 1.

    Degree 0 is the constant alone (one factor, entry 0).
    """
    if degree == 0:
        return np.zeros((1, 1), dtype=np.int64)
    return np.ascontiguousarray(factor_rows(length, degree), dtype=np.int64)


def column_map(masks) -> np.ndarray:
    """For every fitted weight (the packed order of ``pack_weights``): kind, i, a, b.

    Kind 0: ``mass[i, a, b]``; 1: ``bias[i, a]``; 2: ``gain[i, a]``.
    """
    parts = []
    for kind, mask in enumerate(masks):
        idx = np.nonzero(mask)  # C order: the order of a[mask]
        cols = np.zeros((4, idx[0].size), dtype=np.int64)
        cols[0] = kind
        for d, values in enumerate(idx):
            cols[1 + d] = values
        parts.append(cols)
    return np.concatenate(parts, axis=1)


@njit
def col_terms(z, dz, rows, out, dout):
    """``col`` terms of ``z`` into ``out`` and their derivatives ``dz``-chained into ``dout``.

    ``dz`` (m, v): d z_m / d var_k; ``dout`` (l, v).
    """
    order = rows.shape[0]
    n_var = dz.shape[1]
    for t in range(rows.shape[1]):
        prod = 1.0
        for p in range(order):
            prod *= z[rows[p, t]]
        out[t] = prod
        for k in range(n_var):
            dout[t, k] = 0.0
        for p in range(order):
            other = 1.0
            for p2 in range(order):
                if p2 != p:
                    other *= z[rows[p2, t]]
            m = rows[p, t]
            for k in range(n_var):
                dout[t, k] += other * dz[m, k]


@njit
def _inverse(m, inv, work):
    """``inv = m^-1`` by Gauss-Jordan with partial pivoting; False if singular."""
    n = m.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = m[i, j]
            inv[i, j] = 1.0 if i == j else 0.0
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(work[r, c]) > abs(work[p, c]):
                p = r
        if work[p, c] == 0.0:
            return False
        for k in range(n):
            work[c, k], work[p, k] = work[p, k], work[c, k]
            inv[c, k], inv[p, k] = inv[p, k], inv[c, k]
        d = work[c, c]
        for k in range(n):
            work[c, k] /= d
            inv[c, k] /= d
        for r in range(n):
            if r != c:
                f = work[r, c]
                for k in range(n):
                    work[r, k] -= f * work[c, k]
                    inv[r, k] -= f * inv[c, k]
    return True


@njit
def _solved(minv, r, out):
    """``out = minv r`` (the solution of ``M x = r``, ``minv = M^-1``)."""
    for i in range(r.shape[0]):
        s = 0.0
        for j in range(r.shape[0]):
            s += minv[i, j] * r[j]
        out[i] = s


@njit
def _stage(q, v, u, mass, bias, gain, tables, options, cols, buf, a, da_dq, da_dv, da_dw):
    """Accelerations ``a`` of one state and their derivatives; False if singular."""
    mass_rows, grav_rows, trig_rows, vel_rows = tables
    spring, scale = options
    n = q.shape[0]
    (
        base,
        dbase,
        vz,
        dvz,
        mv,
        dmv,
        grav,
        dgrav,
        trig,
        dtrig,
        vel,
        dvel,
        hf,
        dhf_q,
        dhf_v,
        m,
        minv,
        mwork,
        r,
        dr,
    ) = buf
    base[0] = 1.0
    dbase[:, :] = 0.0
    for k in range(n):
        base[1 + k] = np.sin(q[k])
        base[1 + n + k] = np.cos(q[k])
        dbase[1 + k, k] = base[1 + n + k]  # d sin/dq = cos, d cos/dq = -sin: computed once
        dbase[1 + n + k, k] = -base[1 + k]
    vz[0] = 1.0
    dvz[:, :] = 0.0
    for k in range(n):
        vz[1 + k] = v[k]
        dvz[1 + k, k] = 1.0
    col_terms(base, dbase, mass_rows, mv, dmv)
    col_terms(base, dbase, grav_rows, grav, dgrav)
    col_terms(base, dbase, trig_rows, trig, dtrig)
    col_terms(vz, dvz, vel_rows, vel, dvel)
    n_h = 0  # h's features and their derivatives in q and q'
    for t in range(grav_rows.shape[1]):
        hf[n_h] = grav[t]
        for k in range(n):
            dhf_q[n_h, k] = dgrav[t, k]
            dhf_v[n_h, k] = 0.0
        n_h += 1
    for t in range(trig_rows.shape[1]):
        for j in range(1, vel_rows.shape[1]):
            hf[n_h] = trig[t] * vel[j]
            for k in range(n):
                dhf_q[n_h, k] = dtrig[t, k] * vel[j]
                dhf_v[n_h, k] = trig[t] * dvel[j, k]
            n_h += 1
    if spring:
        for i in range(n):
            hf[n_h] = q[i]
            for k in range(n):
                dhf_q[n_h, k] = 1.0 if k == i else 0.0
                dhf_v[n_h, k] = 0.0
            n_h += 1
    if scale > 0.0:
        for i in range(n):
            th = np.tanh(v[i] / scale)
            hf[n_h] = th
            for k in range(n):
                dhf_q[n_h, k] = 0.0
                dhf_v[n_h, k] = (1.0 - th * th) / scale if k == i else 0.0
            n_h += 1
    for i in range(n):
        acc = 0.0
        for k in range(u.shape[0]):
            acc += gain[i, k] * u[k]
        for l in range(n_h):  # noqa: E741
            acc -= bias[i, l] * hf[l]
        r[i] = acc
        for j in range(n):
            s = 0.0
            for t in range(mass_rows.shape[1]):
                s += mass[i, j, t] * mv[t]
            m[i, j] = s
    if not _inverse(m, minv, mwork):
        return False
    _solved(minv, r, a)
    # da/dq_k = M^-1 (dr/dq_k - dM/dq_k a),  da/dv_k = M^-1 dr/dv_k
    for k in range(n):
        for i in range(n):
            s = 0.0
            for l in range(n_h):  # noqa: E741
                s -= bias[i, l] * dhf_q[l, k]
            for j in range(n):
                dm = 0.0
                for t in range(mass_rows.shape[1]):
                    dm += mass[i, j, t] * dmv[t, k]
                s -= dm * a[j]
            dr[i] = s
        _solved(minv, dr, da_dq[:, k])
        for i in range(n):
            s = 0.0
            for l in range(n_h):  # noqa: E741
                s -= bias[i, l] * dhf_v[l, k]
            dr[i] = s
        _solved(minv, dr, da_dv[:, k])
    for c in range(cols.shape[1]):
        kind, i, p1, p2 = cols[0, c], cols[1, c], cols[2, c], cols[3, c]
        if kind == 0:
            f = -mv[p2] * a[p1]
        elif kind == 1:
            f = -hf[p1]
        else:
            f = u[p1]
        for row in range(n):
            da_dw[row, c] = minv[row, i] * f
    return True


@njit
def _rates(q, v, u, model, S, a, dk):  # noqa: N803
    """The stage's ``a`` and ``dk = J S + B`` (2n, P); False if singular.

    ``model``: the run's constants and work arrays (see :func:`run`).
    """
    mass, bias, gain, tables, options, cols, buf, da_dq, da_dv, da_dw = model
    n = q.shape[0]
    if not _stage(q, v, u, mass, bias, gain, tables, options, cols, buf, a, da_dq, da_dv, da_dw):
        return False
    n_w = cols.shape[1]
    for c in range(S.shape[1]):
        for i in range(n):
            dk[i, c] = S[n + i, c]  # d q'/dtheta = d v/dtheta
            s = da_dw[i, c] if c < n_w else 0.0
            for k in range(n):
                s += da_dq[i, k] * S[k, c] + da_dv[i, k] * S[n + k, c]
            dk[n + i, c] = s
    return True


@njit
def forward(
    q0, v0, inputs, mass, bias, gain, tables, options, h, substeps, limit, trajectory, q_end,
    v_end,
):  # fmt: skip
    """:func:`run` without the sensitivity: the free runs' angles and last states only.

    The accelerations are :func:`_stage`'s values, written out in this one function on
    rows of ``work`` (0 the trigonometric base, 1 ``[1, q']``, 2-5 the mass, gravity,
    trigonometric and velocity terms, 6 h's features then the right-hand side): a call
    a stage with its arrays costs their reference counts, 30x the arithmetic on one
    joint (measured 9.4 -> 0.3 us a sample).
    """
    n_win, n = q0.shape
    spring, scale = options
    mass_rows, grav_rows, trig_rows, vel_rows = tables
    width = max(1 + 2 * n, mass_rows.shape[1], grav_rows.shape[1], trig_rows.shape[1])
    width = max(width, vel_rows.shape[1], bias.shape[1] + n)
    work = np.zeros((7, width))
    m, minv, mwork = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    qs, vs, acc = np.empty((4, n)), np.empty((4, n)), np.empty((4, n))
    for w in range(n_win):
        for i in range(n):
            qs[0, i], vs[0, i] = q0[w, i], v0[w, i]
        alive = True
        for k in range(inputs.shape[1]):
            if alive:
                for _ in range(substeps):
                    ok = True
                    for st in range(4):
                        if st:
                            cst = 1.0 if st == 3 else 0.5  # stage i starts at s + c_i h k_(i-1)
                            for i in range(n):
                                qs[st, i] = qs[0, i] + cst * h * vs[st - 1, i]
                                vs[st, i] = vs[0, i] + cst * h * acc[st - 1, i]
                        work[0, 0] = 1.0
                        work[1, 0] = 1.0
                        for j in range(n):
                            work[0, 1 + j] = math.sin(qs[st, j])
                            work[0, 1 + n + j] = math.cos(qs[st, j])
                            work[1, 1 + j] = vs[st, j]
                        # the col terms (col_terms' values), each table written out: numba
                        # iterates no tuple of arrays of several layouts
                        for t in range(mass_rows.shape[1]):
                            prod = 1.0
                            for p in range(mass_rows.shape[0]):
                                prod *= work[0, mass_rows[p, t]]
                            work[2, t] = prod
                        for t in range(grav_rows.shape[1]):
                            prod = 1.0
                            for p in range(grav_rows.shape[0]):
                                prod *= work[0, grav_rows[p, t]]
                            work[3, t] = prod
                        for t in range(trig_rows.shape[1]):
                            prod = 1.0
                            for p in range(trig_rows.shape[0]):
                                prod *= work[0, trig_rows[p, t]]
                            work[4, t] = prod
                        for t in range(vel_rows.shape[1]):
                            prod = 1.0
                            for p in range(vel_rows.shape[0]):
                                prod *= work[1, vel_rows[p, t]]
                            work[5, t] = prod
                        n_h = 0
                        for t in range(grav_rows.shape[1]):
                            work[6, n_h] = work[3, t]
                            n_h += 1
                        for t in range(trig_rows.shape[1]):
                            for j in range(1, vel_rows.shape[1]):
                                work[6, n_h] = work[4, t] * work[5, j]
                                n_h += 1
                        if spring:
                            for i in range(n):
                                work[6, n_h] = qs[st, i]
                                n_h += 1
                        if scale > 0.0:
                            for i in range(n):
                                work[6, n_h] = math.tanh(vs[st, i] / scale)
                                n_h += 1
                        for i in range(n):
                            s = 0.0
                            for j in range(gain.shape[1]):
                                s += gain[i, j] * inputs[w, k, j]
                            for j in range(n_h):
                                s -= bias[i, j] * work[6, j]
                            work[6, n_h + i] = s
                            for j in range(n):
                                s = 0.0
                                for t in range(mass_rows.shape[1]):
                                    s += mass[i, j, t] * work[2, t]
                                m[i, j] = s
                        if n == 1:  # one joint: a division
                            ok &= m[0, 0] != 0.0
                            acc[st, 0] = work[6, n_h] / m[0, 0] if ok else np.nan
                        elif _inverse(m, minv, mwork):
                            for i in range(n):
                                s = 0.0
                                for j in range(n):
                                    s += minv[i, j] * work[6, n_h + j]
                                acc[st, i] = s
                        else:
                            ok = False
                            acc[st, :] = np.nan
                    for i in range(n):
                        dq = vs[0, i] + 2.0 * vs[1, i] + 2.0 * vs[2, i] + vs[3, i]
                        dv = acc[0, i] + 2.0 * acc[1, i] + 2.0 * acc[2, i] + acc[3, i]
                        qs[0, i] = qs[0, i] + h / 6 * dq
                        vs[0, i] = vs[0, i] + h / 6 * dv
                    if not ok:
                        alive = False
                for i in range(n):
                    if not abs(qs[0, i]) < limit:
                        alive = False
            for i in range(n):
                trajectory[w, k, i] = qs[0, i] if alive else np.nan
        for i in range(n):
            q_end[w, i] = qs[0, i] if alive else np.nan
            v_end[w, i] = vs[0, i] if alive else np.nan


@njit
def run(
    q0,
    v0,
    inputs,
    mass,
    bias,
    gain,
    tables,
    options,
    cols,
    h,
    substeps,
    limit,
    trajectory,
    sensitivity,
    q_end,
    v_end,
):
    """Free runs of windows ``q0, v0`` (W, n) under ``inputs`` (W, H, n_in), one weight set.

    Angles after every sample into ``trajectory`` (W, H, n), the last state into
    ``q_end, v_end`` (W, n); with ``sensitivity`` (W, H, n, p + 2n) of nonzero size also
    the angles' derivative in the packed weights (``cols``) and the window's start
    ``[q0, v0]``. A window that leaves ``limit`` (or meets a singular mass matrix) is NaN
    from there on.
    """
    if sensitivity.shape[0] == 0:  # values only: the kernel without tangents
        forward(
            q0,
            v0,
            inputs,
            mass,
            bias,
            gain,
            tables,
            options,
            h,
            substeps,
            limit,
            trajectory,
            q_end,
            v_end,
        )
        return
    n_win, n = q0.shape
    n_steps = inputs.shape[1]
    n_w = cols.shape[1]
    n_par = n_w + 2 * n
    mass_rows, grav_rows, trig_rows, vel_rows = tables
    width = max(1 + 2 * n, mass_rows.shape[1], grav_rows.shape[1], trig_rows.shape[1])
    width = max(width, vel_rows.shape[1], bias.shape[1] + 1)
    buf = (
        np.empty(1 + 2 * n),
        np.empty((1 + 2 * n, n)),
        np.empty(1 + n),
        np.empty((1 + n, n)),
        np.empty(width),
        np.empty((width, n)),
        np.empty(width),
        np.empty((width, n)),
        np.empty(width),
        np.empty((width, n)),
        np.empty(width),
        np.empty((width, n)),
        np.empty(width),
        np.empty((width, n)),
        np.empty((width, n)),
        np.empty((n, n)),
        np.empty((n, n)),
        np.empty((n, n)),
        np.empty(n),
        np.empty(n),
    )
    da_dq, da_dv = np.empty((n, n)), np.empty((n, n))
    da_dw = np.empty((n, max(n_w, 1)))
    # the RK4 stages: states (4, n), accelerations (4, n), their tangents (4, 2n, P)
    qs, vs, acc = np.empty((4, n)), np.empty((4, n)), np.empty((4, n))
    shape = (2 * n, n_par)
    S, Ss = np.zeros(shape), np.zeros(shape)
    dk = np.zeros((4, *shape))
    c = (0.0, 0.5, 0.5, 1.0)  # stage i starts at s + c_i h k_(i-1)
    b = (1.0, 2.0, 2.0, 1.0)  # s <- s + h/6 sum_i b_i k_i
    model = (mass, bias, gain, tables, options, cols, buf, da_dq, da_dv, da_dw)
    for w in range(n_win):
        q, v = q0[w].copy(), v0[w].copy()
        S[:, :] = 0.0
        for i in range(2 * n):
            S[i, n_w + i] = 1.0  # d s / d start
        alive = True
        for k in range(n_steps):
            uk = inputs[w, k]
            if alive:
                for _ in range(substeps):
                    vs[0] = v  # stage 1 is the state itself
                    ok = _rates(q, v, uk, model, S, acc[0], dk[0])
                    for st in range(1, 4):  # k_i = [v_i, a_i], dk_i = J_i S_i + B_i
                        for i in range(n):
                            qs[st, i] = q[i] + c[st] * h * vs[st - 1, i]
                            vs[st, i] = v[i] + c[st] * h * acc[st - 1, i]
                        Ss[:, :] = S + c[st] * h * dk[st - 1]
                        ok &= _rates(qs[st], vs[st], uk, model, Ss, acc[st], dk[st])
                    for i in range(n):
                        q[i] = q[i] + h / 6 * (
                            b[0] * vs[0, i] + b[1] * vs[1, i] + b[2] * vs[2, i] + b[3] * vs[3, i]
                        )
                        v[i] = v[i] + h / 6 * (
                            b[0] * acc[0, i]
                            + b[1] * acc[1, i]
                            + b[2] * acc[2, i]
                            + b[3] * acc[3, i]
                        )
                    S[:, :] = S + h / 6 * (
                        b[0] * dk[0] + b[1] * dk[1] + b[2] * dk[2] + b[3] * dk[3]
                    )
                    if not ok:
                        alive = False
                for i in range(n):
                    if not abs(q[i]) < limit:
                        alive = False
            if not alive:
                trajectory[w, k, :] = np.nan
                sensitivity[w, k] = np.nan
                continue
            trajectory[w, k, :] = q
            sensitivity[w, k] = S[:n]
        for i in range(n):
            q_end[w, i] = q[i] if alive else np.nan
            v_end[w, i] = v[i] if alive else np.nan
