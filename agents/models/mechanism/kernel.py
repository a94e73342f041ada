"""A mechanism's dynamics, compiled: accelerations, the step, its Jacobians, the filter pass.

Both structures (:mod:`.consistent`, :mod:`.free`) give ``M(q) q'' + r(q, q', x) = 0``
for a state ``s = [q, q', x]`` (``x`` the actuator's lagged torques, present with a lag
``tau``: ``tau x' = u - x``), ``r`` everything but the ``M q''`` part:

- consistent (Euler-Lagrange of ``T = 1/2 w^T P w``, ``w_(j,t) = psi_t q'_j``)::

      r_i = sum_t psi'_t (P w)_(i,t) + psi_t (P w')_(i,t) - sum_(j,t) dpsi_t/dq_i q'_j (P w)_(j,t)
            + dV/dq_i + k_i q_i + d_i q'_i + f_i tanh(q'_i / s) - (B x)_i - tau0_i

- free (every entry a HONU): ``M_ij = mass_ij . psi``, ``r_i = bias_i . h(q, q') - (B x)_i``.

The model tuple (:func:`model_tuple`) carries both structures' arrays, the unused ones
empty, so one compiled specialization serves both. A sample is ``substeps`` steps of the
chosen integrator with the input held (:func:`sample_step`). The step's Jacobian is exact
by the complex step, ``Im f(s + i h e_j) / h`` (every function here is analytic; ``h =
1e-30`` leaves no truncation error), which the extended Kalman filter
(:mod:`agents.estimation.kalman`) takes. Compiled with numba (cached on disk); every loop
runs on small arrays, so nothing calls BLAS.
"""

from __future__ import annotations

import numpy as np

from agents.core.jit import njit
from agents.estimation.kalman import predict_covariance, small_matmul, update

COMPLEX_STEP = 1e-30
CONSISTENT, FREE = 0.0, 1.0  # opts[0]: which structure the tuple holds
RK4, IMPLICIT = 0.0, 1.0  # opts[6]: the integrator
GAMMA = 1.0 + 1.0 / np.sqrt(2.0)  # ROS2's: L-stable, second order
_EMPTY1, _EMPTY_INT = np.zeros(0), np.zeros((1, 0), dtype=np.int64)


def model_tuple(kind: float, joints, mass_rows, gain, scale, lag, reference, **arrays) -> tuple:
    """The compiled kernels' view of a model: one tuple type for both structures.

    ``arrays``: the structure's own (consistent: ``inertia, potential, waves, spring,
    viscous, coulomb, offset``; free: ``mass, bias, grav_rows, trig_rows, vel_rows`` and
    the flags ``spring, coulomb``). Everything is C-contiguous float64 or int64, so no
    second specialization is ever compiled.
    """
    n = gain.shape[0]

    def f(name, default):
        return np.ascontiguousarray(arrays.get(name, default), dtype=float)

    def i(name):
        return np.ascontiguousarray(arrays.get(name, _EMPTY_INT), dtype=np.int64)

    opts = np.array(
        [
            kind,
            scale or 1.0,
            lag or 0.0,
            1.0 if reference else 0.0,
            1.0 if arrays.get("spring_flag") else 0.0,
            1.0 if arrays.get("coulomb_flag") else 0.0,
            IMPLICIT if arrays.get("implicit") else RK4,
        ]
    )
    return (
        opts,
        np.ascontiguousarray(joints, dtype=np.int64),
        np.ascontiguousarray(mass_rows, dtype=np.int64),
        np.ascontiguousarray(gain, dtype=float),
        f("inertia", np.zeros((0, 0))),
        f("potential", _EMPTY1),
        np.ascontiguousarray(arrays.get("waves", np.zeros((0, n))), dtype=np.int64),
        f("spring", _EMPTY1),
        f("viscous", _EMPTY1),
        f("coulomb", _EMPTY1),
        f("offset", _EMPTY1),
        f("mass", np.zeros((0, 0, 0))),
        f("bias", np.zeros((0, 0))),
        i("grav_rows"),
        i("trig_rows"),
        i("vel_rows"),
    )


@njit(error_model="numpy")
def col_terms(z, dz, rows, out, dout):
    """``col`` terms of ``z`` into ``out`` and their derivatives ``dz``-chained into ``dout``.

    ``rows`` (r, l): each term's factor indices into ``z``; ``dz`` (m, v): d z_m / d var_k;
    ``dout`` (l, v). Works for real and complex ``z``.
    """
    order = rows.shape[0]
    for t in range(rows.shape[1]):
        prod = 1.0 + 0.0 * z[0]
        for p in range(order):
            prod *= z[rows[p, t]]
        out[t] = prod
        for k in range(dz.shape[1]):
            acc = 0.0 * z[0]
            for p in range(order):
                other = 1.0 + 0.0 * z[0]
                for p2 in range(order):
                    if p2 != p:
                        other *= z[rows[p2, t]]
                acc += other * dz[rows[p, t], k]
            dout[t, k] = acc


@njit(error_model="numpy")
def _product(z, rows, t):
    """One term ``prod_p z[rows[p, t]]``."""
    out = 1.0 + 0.0 * z[0]
    for p in range(rows.shape[0]):
        out *= z[rows[p, t]]
    return out


@njit(error_model="numpy")
def _trig(q, joints, z, dz):
    """``[1, sin q_j, cos q_j]`` over ``joints`` into ``z`` and its q-derivative into ``dz``."""
    dz[:, :] = 0.0
    z[0] = 1.0
    n_j = joints.size
    for c in range(n_j):
        j = joints[c]
        s, co = np.sin(q[j]), np.cos(q[j])
        z[1 + c] = s
        z[1 + n_j + c] = co
        dz[1 + c, j] = co
        dz[1 + n_j + c, j] = -s


@njit
def workspace(n, model, dt):
    """Work arrays of :func:`accelerations` for ``n`` joints, of dtype ``dt`` (allocated once)."""
    joints, mass_rows = model[1], model[2]
    n_l = mass_rows.shape[1]
    n_z = 1 + 2 * joints.size
    return (
        np.empty(n_z, dt),
        np.empty((n_z, n), dt),
        np.empty(n_l, dt),
        np.empty((n_l, n), dt),
        np.empty(n_l, dt),
        np.empty(n * n_l, dt),
        np.empty(n * n_l, dt),
        np.empty(n * n_l, dt),
        np.empty(n * n_l, dt),
        np.empty((n, n), dt),
        np.empty(n, dt),
        np.empty(1 + 2 * n, dt),
        np.empty(1 + n, dt),
    )


@njit(error_model="numpy")
def _tanh(z):
    """``tanh(z)`` for a real or complex-step argument (numba's complex tanh is NaN past 355)."""
    if abs(z.real) > 20.0:  # saturated: the derivative (< 2e-17) is below every step's
        return np.sign(z.real) + 0.0 * z
    return np.tanh(z)


@njit(error_model="numpy")
def accelerations(s, n, x, model, ds, work):
    """``ds[n:2n] = q'' = -M(q)^-1 r(q, q', x)`` of ``s = [q, q', ...]``; False if singular.

    Any float or complex dtype; ``work``: :func:`workspace` of the same dtype. The state
    is read and the result written in place (no slices: a view's layout would make the
    loops slower).
    """
    if model[0][0] == FREE:
        return _free_accelerations(s, n, x, model, ds, work)
    opts, joints, mass_rows, gain = model[0], model[1], model[2], model[3]
    inertia, potential, waves, spring, viscous, coulomb, offset = model[4:11]
    z, dz, psi, dpsi, psi_dot, w, w_dot, pw, pw_dot, m, r = work[:11]
    reference = opts[3] > 0
    n_l = mass_rows.shape[1]
    n_k = n * n_l
    _trig(s, joints, z, dz)
    col_terms(z, dz, mass_rows, psi, dpsi)
    for t in range(n_l):
        acc = 0.0 * psi[t]
        for k in range(n):
            acc += dpsi[t, k] * s[n + k]
        psi_dot[t] = acc
    for j in range(n):
        for t in range(n_l):
            w[j * n_l + t] = psi[t] * s[n + j]
            w_dot[j * n_l + t] = psi_dot[t] * s[n + j]
    for i in range(n_k):
        acc = 0.0 * w[0]
        acc_dot = 0.0 * w[0]
        for j in range(n_k):
            acc += inertia[i, j] * w[j]
            acc_dot += inertia[i, j] * w_dot[j]
        pw[i] = acc
        pw_dot[i] = acc_dot
    for i in range(n):
        acc = 0.0 * w[0]
        for t in range(n_l):
            acc += psi_dot[t] * pw[i * n_l + t] + psi[t] * pw_dot[i * n_l + t]
        for j in range(n):
            for t in range(n_l):
                acc -= dpsi[t, i] * s[n + j] * pw[j * n_l + t]
        r[i] = acc
    for k in range(waves.shape[0]):  # dV/dq = sum_k (-c_k sin(k.q) + s_k cos(k.q)) k
        phase = 0.0 * s[0]
        for i in range(n):
            phase += waves[k, i] * s[i]
        slope = -potential[2 * k] * np.sin(phase) + potential[2 * k + 1] * np.cos(phase)
        for i in range(n):
            r[i] += slope * waves[k, i]
    for i in range(n):
        if spring.size:
            r[i] += spring[i] * s[i]
        r[i] += viscous[i] * s[n + i]
        if coulomb.size:
            r[i] += coulomb[i] * _tanh(s[n + i] / opts[1])
        for k in range(gain.shape[1]):  # B x, or with reference inputs a P loop's B (x - q)
            r[i] -= gain[i, k] * (x[k] - s[k] if reference else x[k])
        if offset.size:
            r[i] -= offset[i]
    for i in range(n):
        for j in range(n):
            acc = 0.0 * w[0]
            for t in range(n_l):
                for t2 in range(n_l):
                    acc += psi[t] * inertia[i * n_l + t, j * n_l + t2] * psi[t2]
            m[i, j] = acc
    return _solve(m, r, ds, n)


@njit(error_model="numpy")
def _free_accelerations(s, n, x, model, ds, work):
    """The free structure's ``a``: ``M_ij = mass_ij . psi``, ``r_i = bias_i . h - (B x)_i``.

    ``h = [col^rg(b), col^rc(b) (x) col^rv([1, q'])_(>0), q (spring), tanh(q'/s) (Coulomb)]``
    with ``b = [1, sin q, cos q]`` over every joint.
    """
    opts, joints, mass_rows = model[0], model[1], model[2]
    mass, bias, grav_rows, trig_rows, vel_rows = model[11:16]
    z, dz, psi = work[0], work[1], work[2]
    m, r, zall, zv = work[9], work[10], work[11], work[12]
    _trig(s, joints, z, dz)
    for t in range(mass_rows.shape[1]):
        psi[t] = _product(z, mass_rows, t)
    zall[0] = 1.0
    zv[0] = 1.0
    for k in range(n):
        zall[1 + k] = np.sin(s[k])
        zall[1 + n + k] = np.cos(s[k])
        zv[1 + k] = s[n + k]
    gain, reference = model[3], opts[3] > 0
    for i in range(n):
        acc = 0.0 * zall[0]  # a zero of the dtype (r is uninitialized: 0 * NaN is NaN)
        for k in range(gain.shape[1]):  # B x, or with reference inputs a P loop's B (x - q)
            acc -= gain[i, k] * (x[k] - s[k] if reference else x[k])
        r[i] = acc
    col = 0
    for t in range(grav_rows.shape[1]):
        f = _product(zall, grav_rows, t)
        for i in range(n):
            r[i] += bias[i, col] * f
        col += 1
    for tc in range(trig_rows.shape[1]):
        c = _product(zall, trig_rows, tc)
        for tv in range(1, vel_rows.shape[1]):
            f = c * _product(zv, vel_rows, tv)
            for i in range(n):
                r[i] += bias[i, col] * f
            col += 1
    if opts[4] > 0:
        for j in range(n):
            for i in range(n):
                r[i] += bias[i, col] * s[j]
            col += 1
    if opts[5] > 0:
        for j in range(n):
            f = _tanh(s[n + j] / opts[1])
            for i in range(n):
                r[i] += bias[i, col] * f
            col += 1
    for i in range(n):
        for j in range(n):
            acc = 0.0 * psi[0]
            for t in range(mass_rows.shape[1]):
                acc += mass[i, j, t] * psi[t]
            m[i, j] = acc
    return _solve(m, r, ds, n)


@njit(error_model="numpy")
def _solve(m, r, out, off):
    """``out[off:off + n] = -m^-1 r`` by Gaussian elimination, pivoting (m, r overwritten)."""
    n = r.shape[0]
    if n == 1:
        if m[0, 0] == 0:
            return False
        out[off] = -r[0] / m[0, 0]
        return True
    for c in range(n):
        p = c
        for k in range(c + 1, n):
            if abs(m[k, c]) > abs(m[p, c]):
                p = k
        if m[p, c] == 0:
            return False
        for k in range(n):
            m[c, k], m[p, k] = m[p, k], m[c, k]
        r[c], r[p] = r[p], r[c]
        for k in range(c + 1, n):
            f = m[k, c] / m[c, c]
            for j in range(c, n):
                m[k, j] -= f * m[c, j]
            r[k] -= f * r[c]
    for c in range(n - 1, -1, -1):
        acc = -r[c]
        for j in range(c + 1, n):
            acc -= m[c, j] * out[off + j]
        out[off + c] = acc / m[c, c]
    return True


@njit
def batch_accelerations(q, v, x, model, out):
    """``q''`` (B, n) of states ``q, v`` (B, n) under torques ``x`` (B, m); NaN where singular."""
    n = q.shape[1]
    work = workspace(n, model, np.float64)
    s, ds = np.empty(2 * n), np.empty(2 * n)
    for b in range(q.shape[0]):
        s[:n], s[n:] = q[b], v[b]
        if accelerations(s, n, x[b], model, ds, work):
            out[b] = ds[n:]
        else:
            out[b] = np.nan


@njit(error_model="numpy")
def _rates(s, x, model, n, ds, work):
    """``ds[:2n] = [q', q'']`` of state ``s`` under torque inputs ``x``; False if M is singular."""
    ok = accelerations(s, n, x, model, ds, work)
    for i in range(n):
        ds[i] = s[n + i]
    return ok


@njit(error_model="numpy")
def sample_step(s, u, model, n, h, substeps, work, stages):
    """The state one sample later (``substeps`` RK4 steps of ``h``, ``u`` held); NaN if singular.

    The actuator's lag ``tau x' = u - x`` is linear: it is integrated exactly,
    ``x(t) = u + (x_0 - u) exp(-t / tau)``, and the RK4 stages see ``x`` at their times
    (0, h/2, h/2, h), so a fast actuator makes the step no stiffer. ``work``:
    :func:`workspace`; ``stages``: (5, ns) of the state's dtype.
    """
    lag = model[0][2]
    ns, m = s.shape[0], u.shape[0]
    out = s.copy()
    k1, k2, k3, k4, tmp = stages[0], stages[1], stages[2], stages[3], stages[4]
    xs = np.empty((3, m), s.dtype)  # the torques at a step's start, middle and end
    e_half = np.exp(-0.5 * h / lag) if lag > 0 else 0.0
    e_full = e_half * e_half
    for _ in range(substeps):
        for k in range(m):
            if lag > 0:
                x0 = out[2 * n + k]
                xs[0, k] = x0
                xs[1, k] = u[k] + (x0 - u[k]) * e_half
                xs[2, k] = u[k] + (x0 - u[k]) * e_full
            else:
                xs[0, k] = xs[1, k] = xs[2, k] = u[k]
        ok = _rates(out, xs[0], model, n, k1, work)
        for i in range(2 * n):
            tmp[i] = out[i] + 0.5 * h * k1[i]
        ok &= _rates(tmp, xs[1], model, n, k2, work)
        for i in range(2 * n):
            tmp[i] = out[i] + 0.5 * h * k2[i]
        ok &= _rates(tmp, xs[1], model, n, k3, work)
        for i in range(2 * n):
            tmp[i] = out[i] + h * k3[i]
        ok &= _rates(tmp, xs[2], model, n, k4, work)
        for i in range(2 * n):
            out[i] = out[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for k in range(ns - 2 * n):
            out[2 * n + k] = xs[2, k]
        if not ok:
            out[:] = np.nan
            break
    return out


@njit
def stepper(n, ns, model):
    """The work arrays of :func:`step`: real and complex workspaces and RK4 stages."""
    return (
        workspace(n, model, np.float64),
        np.empty((5, ns)),
        workspace(n, model, np.complex128),
        np.empty((5, ns), np.complex128),
        np.empty(ns, np.complex128),
    )


@njit(error_model="numpy")
def step(s, u, model, n, h, substeps, buffers):
    """The state one sample later: RK4 (:func:`sample_step`) or ROS2 (:func:`implicit_step`)."""
    if model[0][6] == IMPLICIT:
        return implicit_step(s, u, model, n, h, substeps, buffers)
    return sample_step(s, u, model, n, h, substeps, buffers[0], buffers[1])


@njit
def _full_rates(s, u, model, n, ds, work):
    """``ds = s'`` of the whole state: ``[q', q'', (u - x) / tau]``; False if M is singular."""
    lag = model[0][2]
    x = s[2 * n :] if lag > 0 else u
    ok = _rates(s, x, model, n, ds, work)
    for k in range(s.shape[0] - 2 * n):
        ds[2 * n + k] = (u[k] - s[2 * n + k]) / lag
    return ok


@njit
def _linear_solve(a, b):
    """``a^-1 b`` (b a vector or the columns of a matrix) by Gaussian elimination, pivoting."""
    n = a.shape[0]
    m = a.copy()
    x = b.copy()
    for c in range(n):
        p = c
        for k in range(c + 1, n):
            if abs(m[k, c]) > abs(m[p, c]):
                p = k
        for k in range(n):
            m[c, k], m[p, k] = m[p, k], m[c, k]
        for k in range(x.shape[1]):
            x[c, k], x[p, k] = x[p, k], x[c, k]
        for k in range(c + 1, n):
            f = m[k, c] / m[c, c]
            for j in range(c, n):
                m[k, j] -= f * m[c, j]
            for j in range(x.shape[1]):
                x[k, j] -= f * x[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(x.shape[1]):
            acc = x[c, j]
            for k in range(c + 1, n):
                acc -= m[c, k] * x[k, j]
            x[c, j] = acc / m[c, c]
    return x


@njit
def implicit_step(s, u, model, n, h, substeps, buffers, jac=None):
    """``substeps`` ROS2 steps of ``h`` (Verwer et al. 1999), ``u`` held; NaN if singular.

    ``W = I - gamma h A`` with ``A = ds'/ds`` at the step's start (complex step, exact),
    ``W k1 = f(s)``, ``W k2 = f(s + h k1) - 2 k1``, ``s+ = s + 3/2 h k1 + 1/2 h k2``: linearly
    implicit (one solve, no iteration), L-stable (a stiff mode's factor goes to 0, not
    -1), second order. Where RK4 would need thousands of steps a sample (a tiny mass
    behind a damper), this stays stable at any ``h``. ``jac`` (ns, ns): if given, the
    product of the steps' linearized factors ``R(h A) = I + 3/2 h W^-1 A + 1/2 h W^-1 (A +
    h A W^-1 A - 2 W^-1 A)``, the EKF's Jacobian.
    """
    ns = s.shape[0]
    work = buffers[0]
    f0, f1, tmp = buffers[1][0], buffers[1][1], buffers[1][2]
    a_mat = np.empty((ns, ns))
    out = s.copy()
    if jac is not None:
        jac[:, :] = np.eye(ns)
    for _ in range(substeps):
        _rate_matrix(out, u, model, n, buffers, a_mat)
        w = np.eye(ns) - GAMMA * h * a_mat
        ok = _full_rates(out, u, model, n, f0, work)
        k1 = _linear_solve(w, f0.reshape(ns, 1))[:, 0]
        for i in range(ns):
            tmp[i] = out[i] + h * k1[i]
        ok &= _full_rates(tmp, u, model, n, f1, work)
        for i in range(ns):
            f1[i] -= 2.0 * k1[i]
        k2 = _linear_solve(w, f1.reshape(ns, 1))[:, 0]
        for i in range(ns):
            out[i] = out[i] + 1.5 * h * k1[i] + 0.5 * h * k2[i]
        if jac is not None:
            wa = _linear_solve(w, a_mat)  # W^-1 A
            inner = a_mat + h * small_matmul(a_mat, wa) - 2.0 * wa
            factor = np.eye(ns) + 1.5 * h * wa + 0.5 * h * _linear_solve(w, inner)
            jac[:, :] = small_matmul(factor, jac)
        if not (ok and np.isfinite(out).all()):
            out[:] = np.nan
            break
    return out


@njit
def step_jacobian(s, u, model, n, h, substeps, jac, buffers):
    """The next state and ``jac = d(next)/ds`` (RK4: the complex step, exact to rounding)."""
    if model[0][6] == IMPLICIT:  # its own linearized factors: no complex step through a solve
        return implicit_step(s, u, model, n, h, substeps, buffers, jac)
    ns = s.shape[0]
    work, stages, cwork, cstages, sc = buffers
    uc = u.astype(np.complex128)
    for j in range(ns):
        for i in range(ns):
            sc[i] = s[i]
        sc[j] += 1j * COMPLEX_STEP
        out = sample_step(sc, uc, model, n, h, substeps, cwork, cstages)
        for i in range(ns):
            jac[i, j] = out[i].imag / COMPLEX_STEP
    return sample_step(s, u, model, n, h, substeps, work, stages)


@njit
def _rate_matrix(s, u, model, n, buffers, a_mat):
    """``a_mat = ds'/ds`` at state ``s`` under ``u`` (complex step: ``ns`` evaluations).

    With an actuator lag the torques are the state's (``x' = (u - x) / tau``).
    """
    ns = s.shape[0]
    cwork, rates, sc = buffers[2], buffers[3][0], buffers[4]
    lag = model[0][2]
    a_mat[:, :] = 0.0
    for j in range(ns):
        for i in range(ns):
            sc[i] = s[i]
        sc[j] += 1j * COMPLEX_STEP
        xc = sc[2 * n :] if lag > 0 else u.astype(np.complex128)
        _rates(sc, xc, model, n, rates, cwork)
        for i in range(2 * n):
            a_mat[i, j] = rates[i].imag / COMPLEX_STEP
    for k in range(ns - 2 * n):
        a_mat[2 * n + k, 2 * n + k] = -1.0 / lag


@njit
def rate_matrices(states, inputs, model, n, out):
    """``out[b] = d[q', q'']/d[q, q']`` (B, 2n, 2n) at states (B, ns) under inputs (B, m)."""
    buffers = stepper(n, states.shape[1], model)
    a_mat = np.empty((states.shape[1], states.shape[1]))
    for b in range(states.shape[0]):
        _rate_matrix(states[b], inputs[b], model, n, buffers, a_mat)
        out[b] = a_mat[: 2 * n, : 2 * n]


@njit
def linearized_step(s, u, model, n, h, substeps, jac, buffers):
    """The next state and the Jacobian of RK4 on the rates linearized at ``s``.

    ``A = d(rates)/ds`` at ``s`` (complex step), then ``jac = R(h A)^substeps`` with RK4's
    polynomial ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``: the step's exact Jacobian for a
    linear model, and the usual EKF linearization for a nonlinear one, at a fraction of
    :func:`step_jacobian`'s cost. With an actuator lag (integrated exactly, not by RK4) it
    is :func:`step_jacobian`.
    """
    ns = s.shape[0]
    if model[0][2] > 0:  # the actuator is integrated exactly: so is its part of the Jacobian
        return step_jacobian(s, u, model, n, h, substeps, jac, buffers)
    a_mat = np.empty((ns, ns))
    _rate_matrix(s, u, model, n, buffers, a_mat)
    z = h * a_mat
    r = np.eye(ns)
    term = np.eye(ns)
    for order in range(1, 5):
        term = small_matmul(term, z) / order
        r += term
    jac[:, :] = r
    for _ in range(substeps - 1):
        jac[:, :] = small_matmul(jac, r)
    return sample_step(s, u, model, n, h, substeps, buffers[0], buffers[1])


@njit
def free_runs(s0, inputs, model, n, h, substeps, limit, out):
    """Runs from states ``s0`` (B, ns) under ``inputs`` (B, H, m) into ``out`` (B, H, ns).

    ``out[b, k]`` is the state after input ``inputs[b, k]``; a run whose angles leave
    ``limit`` (or turn non-finite) is NaN from there on.
    """
    buffers = stepper(n, s0.shape[1], model)
    for b in range(s0.shape[0]):
        s = s0[b].copy()
        alive = True
        for k in range(inputs.shape[1]):
            if alive:
                s = step(s, inputs[b, k], model, n, h, substeps, buffers)
                for i in range(n):
                    if not abs(s[i]) < limit:
                        alive = False
            if not alive:
                out[b, k] = np.nan
            else:
                out[b, k] = s


@njit
def filter_pass(z, inputs, model, n, h, substeps, Q, R, H, x0, P0, limit):  # noqa: N803
    """An extended Kalman filter pass over measurements ``z`` (N, nz) under ``inputs`` (N, m).

    The prediction of sample k steps the filtered state of k - 1 under ``inputs[k - 1]``.
    Returns the filtered states and covariances, the predictions and their covariances
    (index 0: the prior ``x0, P0``), the step Jacobians ``F[k]`` (k -> k + 1), and the
    normalized innovation squares and innovation log-determinants per sample. A run whose
    angles leave ``limit`` stops: later samples are NaN.
    """
    n_s, ns = z.shape[0], x0.shape[0]
    x_post = np.full((n_s, ns), np.nan)
    p_post = np.full((n_s, ns, ns), np.nan)
    x_prior = np.full((n_s, ns), np.nan)
    p_prior = np.full((n_s, ns, ns), np.nan)
    fs = np.full((n_s, ns, ns), np.nan)
    nis = np.full(n_s, np.nan)
    logdet = np.full(n_s, np.nan)
    innovation = np.empty(H.shape[0])
    jac = np.empty((ns, ns))
    buffers = stepper(n, ns, model)
    x, p = x0.copy(), P0.copy()
    for k in range(n_s):
        if k > 0:
            x = linearized_step(x_post[k - 1], inputs[k - 1], model, n, h, substeps, jac, buffers)
            fs[k - 1] = jac
            predict_covariance(p_post[k - 1], jac, Q, p)
            ok = np.isfinite(p).all()  # a stiff or diverging step leaves no usable estimate
            for i in range(ns):
                if not abs(x[i]) < limit:
                    ok = False
            if not ok:
                break
        x_prior[k], p_prior[k] = x, p
        nis[k], logdet[k] = update(x, p, z[k], H, R, x_post[k], p_post[k], innovation)
    fs[n_s - 1] = np.eye(ns)
    return x_post, p_post, x_prior, p_prior, fs, nis, logdet


@njit
def predict_step(x, P, u, model, n, h, substeps, Q, x_out, P_out):  # noqa: N803
    """One filter prediction of a stream: ``x_out = f(x, u)``, ``P_out = F P F^T + Q``.

    The work arrays are made here: allocating them costs less than passing them in.
    """
    jac = np.empty((x.shape[0], x.shape[0]))
    buffers = stepper(n, x.shape[0], model)
    x_out[:] = linearized_step(x, u, model, n, h, substeps, jac, buffers)
    predict_covariance(P, jac, Q, P_out)


@njit
def _sample_terms(q, v, x, model, pair_a, pair_b, offsets, pi, gamma, rest):
    """One sample's momentum, ``dT/dq`` and other features (the consistent rows' parts).

    ``pi`` (n, pairs) the momentum features, ``gamma`` (n, pairs) those of ``dT/dq``, ``rest``
    (n, p) the other blocks' columns (the inertia block left 0). ``offsets``: where each
    block starts in theta: inertia, potential, spring, viscous, coulomb, gain, offset, end.
    """
    opts, joints, mass_rows, gain = model[0], model[1], model[2], model[3]
    waves, spring, coulomb, offset = model[6], model[7], model[9], model[10]
    n = q.shape[0]
    n_l = mass_rows.shape[1]
    z = np.empty(1 + 2 * joints.size)
    dz = np.empty((z.size, n))
    _trig(q, joints, z, dz)
    psi = np.empty(n_l)
    dpsi = np.empty((n_l, n))
    col_terms(z, dz, mass_rows, psi, dpsi)
    w = np.empty(n * n_l)
    for j in range(n):
        for t in range(n_l):
            w[j * n_l + t] = psi[t] * v[j]
    for c in range(pair_a.size):
        a, b = pair_a[c], pair_b[c]
        ja, ta, jb, tb = a // n_l, a % n_l, b // n_l, b % n_l
        for i in range(n):
            # pi_i = A_i^a w_b + A_i^b w_a,  gamma_i = G_i^a w_b + G_i^b w_a  (once if a = b)
            p_val = psi[ta] * w[b] if i == ja else 0.0
            g_val = dpsi[ta, i] * v[ja] * w[b]
            if a != b:
                p_val += psi[tb] * w[a] if i == jb else 0.0
                g_val += dpsi[tb, i] * v[jb] * w[a]
            pi[i, c] = p_val
            gamma[i, c] = g_val
    rest[:, :] = 0.0
    for k in range(waves.shape[0]):
        phase = 0.0
        for i in range(n):
            phase += waves[k, i] * q[i]
        s, co = np.sin(phase), np.cos(phase)
        for i in range(n):
            rest[i, offsets[1] + 2 * k] = -s * waves[k, i]
            rest[i, offsets[1] + 2 * k + 1] = co * waves[k, i]
    m = gain.shape[1]
    for i in range(n):
        if spring.size:
            rest[i, offsets[2] + i] = q[i]
        rest[i, offsets[3] + i] = v[i]
        if coulomb.size:
            rest[i, offsets[4] + i] = np.tanh(v[i] / opts[1])
        for k in range(m):
            rest[i, offsets[5] + i * m + k] = -(x[k] - q[k]) if opts[3] > 0 else -x[k]
        if offset.size:
            rest[i, offsets[6] + i] = -1.0


@njit
def balance_rows(s0, s1, u, model, n, dt, pair_a, pair_b, offsets):
    """Rows (n, p) of the consistent momentum balance over one sample from ``s0`` to ``s1``.

    ``p(t1) - p(t0) + dt/2 [(-dT/dq + dV/dq + k q + d q' + f tanh - B x - tau0)(t0) + (t1)]``
    for every parameter (the trapezoid rule; ``x`` the lag states, or ``u`` held).
    """
    lag = model[0][2]
    n_p = offsets[7]
    n_pairs = pair_a.size
    pi0, pi1 = np.empty((n, n_pairs)), np.empty((n, n_pairs))
    g0, g1 = np.empty((n, n_pairs)), np.empty((n, n_pairs))
    r0, r1 = np.empty((n, n_p)), np.empty((n, n_p))
    x0 = s0[2 * n :] if lag > 0 else u
    x1 = s1[2 * n :] if lag > 0 else u
    _sample_terms(s0[:n], s0[n : 2 * n], x0, model, pair_a, pair_b, offsets, pi0, g0, r0)
    _sample_terms(s1[:n], s1[n : 2 * n], x1, model, pair_a, pair_b, offsets, pi1, g1, r1)
    rows = 0.5 * dt * (r0 + r1)
    for i in range(n):
        for c in range(n_pairs):
            rows[i, offsets[0] + c] = pi1[i, c] - pi0[i, c] - 0.5 * dt * (g0[i, c] + g1[i, c])
    return rows
