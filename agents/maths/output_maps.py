"""Output maps of the units: what a unit computes from one regressor and how it changes.

A unit with ``n_out`` outputs holds parameters ``P`` (n_out, p), one row per output; its
output map gives, for a regressor ``x``:

- ``step(x, P) -> (y, direct)``: the outputs (n_out,) and ``dy_o / dP_o`` (n_out, p),
  the derivative of each output in its own row (the other rows do not enter it);
- ``input_gradient(x, P, entries) -> dy/dx`` restricted to ``entries`` (the recurrent
  Jacobian needs the output lags);
- batched ``outputs(X, P)`` and ``jacobian(X, P)`` for the batch learners.

:class:`PolynomialBasis` is the HONU, ``y = W col^r(x)``, linear in its parameters.
:class:`ExponentialBasis` is the ECV-HONU (thesis eq 75-78), which is not.
"""

from __future__ import annotations

import numpy as np

from agents.maths.polynomial import col, col_one, index_table, n_features, output_gradient


def shared_direct(c: np.ndarray, P: np.ndarray) -> np.ndarray:  # noqa: N803
    """``dy_o/dP_o = c`` for every output row of P, as (n_out, p) without copying c."""
    return c[None, :] if P.shape[0] == 1 else np.broadcast_to(c, P.shape)


class PolynomialBasis:
    """``y = W col^r(x)`` (thesis eq 4), ``P = W`` (n_out, l), ``l = C(n + r - 1, r)``."""

    linear = True

    def __init__(self, order: int, n: int) -> None:
        self.order, self.n = order, n
        self.n_params = n_features(n, order)

    def features(self, x: np.ndarray) -> np.ndarray:
        """``col^r`` of regressors (N, n): the constant Jacobian of every output."""
        return col(x, self.order)

    def step(self, x: np.ndarray, P: np.ndarray):  # noqa: N803
        """Outputs ``W col(x)`` and their derivative ``col(x)`` for every output row."""
        c = col_one(x, self.order)
        return P @ c, shared_direct(c, P)

    def input_gradient(self, x: np.ndarray, P: np.ndarray, entries: slice) -> np.ndarray:  # noqa: N803
        """``d(W col(x)) / dx[entries]``, shape (n_out, len(entries))."""
        return output_gradient(x, P, self.order, entries)

    def outputs(self, x: np.ndarray, P: np.ndarray, phi: np.ndarray | None = None):  # noqa: N803
        """Batched outputs (N, n_out); ``phi`` may pass ``col^r(x)`` computed before."""
        return (self.features(x) if phi is None else phi) @ P.T

    def jacobian(self, x: np.ndarray, P: np.ndarray, phi: np.ndarray | None = None):  # noqa: N803
        """``dy_o / dP_o`` of every sample, (N, n_out, p)."""
        phi = self.features(x) if phi is None else phi
        return np.broadcast_to(phi[:, None, :], (phi.shape[0], P.shape[0], phi.shape[1]))


class ExponentialBasis(PolynomialBasis):
    """ECV-HONU, thesis eq 75-78: ``y = w col^r(x) + sum_i (exp(omega_i x_i) - 1)``.

    The sum runs over the non-constant entries ``x_1 .. x_{n-1}`` (default, docs/equations.md), each
    output with its own ``omega``; ``P = [W | Omega]``, (n_out, l + n - 1). Derivatives,
    per element (eq 84/86 erratum): ``dy/domega_i = x_i exp(omega_i x_i)`` and
    ``dy/dx_i = (W dcol/dx)_i + omega_i exp(omega_i x_i)``. The map is holomorphic in P
    and x, so complex Gauss-Newton (``J^H J``) and Wirtinger gradients apply.
    """

    linear = False

    def __init__(self, order: int, n: int) -> None:
        super().__init__(order, n)
        self.n_poly = self.n_params
        self.n_params = self.n_poly + n - 1

    def step(self, x: np.ndarray, P: np.ndarray):  # noqa: N803
        """Outputs and ``[col(x), x exp(omega x)]`` per output row."""
        c = col_one(x, self.order)
        w, omega = P[:, : self.n_poly], P[:, self.n_poly :]
        expo = np.exp(omega * x[1:])
        y = w @ c + np.sum(expo - 1.0, axis=1)
        direct = np.concatenate([np.broadcast_to(c, w.shape), x[1:] * expo], axis=1)
        return y, direct

    def input_gradient(self, x: np.ndarray, P: np.ndarray, entries: slice) -> np.ndarray:  # noqa: N803
        """``(W dcol/dx)_i + omega_i exp(omega_i x_i)`` at ``entries``."""
        w, omega = P[:, : self.n_poly], P[:, self.n_poly :]
        grad = output_gradient(x, w, self.order, entries)
        idx = np.arange(self.n)[entries]  # entries of x; omega_i belongs to x_i, i >= 1
        om = omega[:, idx - 1]
        return grad + om * np.exp(om * x[idx])

    def outputs(self, x: np.ndarray, P: np.ndarray, phi: np.ndarray | None = None):  # noqa: N803
        """Batched outputs (N, n_out); ``phi`` may pass ``col^r(x)`` computed before."""
        w, omega = P[:, : self.n_poly], P[:, self.n_poly :]
        expo = np.exp(x[:, None, 1:] * omega[None])  # (N, n_out, n - 1)
        phi = self.features(x) if phi is None else phi
        return phi @ w.T + np.sum(expo - 1.0, axis=2)

    def jacobian(self, x: np.ndarray, P: np.ndarray, phi: np.ndarray | None = None):  # noqa: N803
        """``[col(x), x exp(omega x)]`` of every sample and output, (N, n_out, p)."""
        w, omega = P[:, : self.n_poly], P[:, self.n_poly :]
        phi = self.features(x) if phi is None else phi
        expo = x[:, None, 1:] * np.exp(x[:, None, 1:] * omega[None])
        poly = np.broadcast_to(phi[:, None, :], (phi.shape[0], w.shape[0], phi.shape[1]))
        return np.concatenate([poly, expo], axis=2)


class SinusoidalBasis(PolynomialBasis):
    """A HONU over sines and cosines too: ``y = W col^r(z) + V x_pass``, linear in [W, V].

    ``z = [A x, sin(a x_j), cos(a x_j)]`` for the chosen regressor entries j and
    frequencies a (thesis motivation: plants with sinusoidal nonlinearity), so
    ``col^r(z)`` holds the polynomial terms, the sinusoids and their products up to
    order r. ``A`` is the identity by default; a unit for angle outputs passes the map
    to output increments and inputs, and the latest outputs as ``x_pass`` (they then
    enter linearly only, which keeps the map periodic in the angles). The input
    gradient follows the chain rule,
    ``dy/dx = (dy/dz_lin) A + sum_a a (cos(a x_j) dy/dsin_ja - sin(a x_j) dy/dcos_ja) e_j
    + V e_pass``.

    Parameters
    ----------
    order : int
        r.
    n : int
        Length of x (constant first).
    entries : sequence of int
        Entries of x (>= 1) that get sinusoids.
    frequencies : sequence of float
        Frequencies a (rad per unit of the entry).
    linear_map : array (n_lin, n), optional
        ``A``; its first row must pick the constant (``A[0] = e_0``). Default: identity.
    passthrough : sequence of int
        Entries of x that enter linearly, outside ``col^r`` (default none).
    degree_limits : sequence of (sequence of int, int)
        ``(group, d)``: keep only the terms of ``col^r(z)`` of degree at most d in the
        entries ``group`` of z (physical prior: a mechanism is linear in its torques, so
        terms of higher degree in the inputs only extrapolate badly).
    """

    def __init__(
        self,
        order: int,
        n: int,
        entries,
        frequencies=(1.0,),
        linear_map=None,
        passthrough=(),
        degree_limits=(),
    ) -> None:
        self.entries = np.asarray(entries, dtype=np.intp).reshape(-1)
        self.freqs = np.asarray(frequencies, dtype=float).reshape(-1)
        self.passthrough = np.asarray(passthrough, dtype=np.intp).reshape(-1)
        for name, idx in (("entries", self.entries), ("passthrough", self.passthrough)):
            if idx.size and (idx.min() < 1 or idx.max() >= n):
                raise ValueError(f"{name} must be regressor entries in 1..{n - 1}, got {list(idx)}")
        if self.entries.size == 0:
            raise ValueError("entries must name at least one regressor entry")
        if self.freqs.size == 0 or not np.all(np.isfinite(self.freqs)) or np.any(self.freqs == 0):
            raise ValueError(f"frequencies must be finite and non-zero, got {list(self.freqs)}")
        self.linear_map = None
        if linear_map is not None:
            a = np.asarray(linear_map, dtype=float)
            e0 = np.eye(1, n).ravel()
            if a.ndim != 2 or a.shape[1] != n or not np.array_equal(a[0], e0):
                raise ValueError(
                    f"linear_map must be (n_lin, {n}) with the constant first (row e_0)"
                )
            self.linear_map = a
        self.n_x = n
        self.n_lin = n if self.linear_map is None else self.linear_map.shape[0]
        n_sin = self.entries.size * self.freqs.size
        super().__init__(order, self.n_lin + 2 * n_sin)
        self.keep = None  # columns of col^r(z) kept under the degree limits
        table = index_table(self.n, order)
        keep = np.ones(table.shape[0], dtype=bool)
        for group, limit in degree_limits:
            keep &= np.isin(table, np.asarray(group, dtype=np.intp)).sum(axis=1) <= int(limit)
        if not keep.all():
            self.keep = np.flatnonzero(keep)
            self.n_params = self.keep.size
        self.n_poly = self.n_params
        self.n_params = self.n_poly + self.passthrough.size
        # a x_j for every (frequency, entry) pair, frequency-major
        self.phase_entries = np.tile(self.entries, self.freqs.size)
        self.phase_freqs = np.repeat(self.freqs, self.entries.size)

    def augment(self, x: np.ndarray) -> np.ndarray:
        """``z = [A x, sin(a x_j), cos(a x_j)]`` of regressors (N, n) or (n,)."""
        phase = x[..., self.phase_entries] * self.phase_freqs
        lin = x if self.linear_map is None else x @ self.linear_map.T
        return np.concatenate([lin, np.sin(phase), np.cos(phase)], axis=-1)

    def features(self, x: np.ndarray) -> np.ndarray:
        """``[col^r(z(x)), x_pass]``, (N, p)."""
        phi = col(self.augment(x), self.order)
        if self.keep is not None:
            phi = phi[..., self.keep]
        if not self.passthrough.size:
            return phi
        return np.concatenate([phi, x[..., self.passthrough]], axis=-1)

    def step(self, x: np.ndarray, P: np.ndarray):  # noqa: N803
        """Outputs ``P [col(z), x_pass]`` and their derivative ``[col(z), x_pass]``."""
        c = col_one(self.augment(x), self.order)
        if self.keep is not None:
            c = c[self.keep]
        if self.passthrough.size:
            c = np.concatenate([c, x[self.passthrough]])
        return P @ c, shared_direct(c, P)

    def poly_weights(self, P: np.ndarray) -> np.ndarray:  # noqa: N803
        """The weights of every term of ``col^r(z)``, zero where a degree limit drops one."""
        if self.keep is None:
            return P[:, : self.n_poly]
        full = np.zeros((P.shape[0], n_features(self.n, self.order)), dtype=P.dtype)
        full[:, self.keep] = P[:, : self.n_poly]
        return full

    def chain(self, gz: np.ndarray, x: np.ndarray, P: np.ndarray) -> np.ndarray:  # noqa: N803
        """``dy/dx`` (..., n_out, n) from ``dy/dz`` (..., n_out, n_z) at regressors x (..., n)."""
        lin = gz[..., : self.n_lin]
        g = lin.copy() if self.linear_map is None else lin @ self.linear_map
        k = self.phase_entries.size
        phase = x[..., None, self.phase_entries] * self.phase_freqs
        chain = gz[..., self.n_lin : self.n_lin + k] * (self.phase_freqs * np.cos(phase))
        chain -= gz[..., self.n_lin + k :] * (self.phase_freqs * np.sin(phase))
        np.add.at(g, (..., self.phase_entries), chain)  # an entry may carry several frequencies
        if self.passthrough.size:
            g[..., self.passthrough] += P[:, self.n_poly :]
        return g

    def input_gradient(self, x: np.ndarray, P: np.ndarray, entries: slice) -> np.ndarray:  # noqa: N803
        """``dy/dx[entries]`` by the chain rule through ``A`` and the sinusoids."""
        gz = output_gradient(self.augment(x), self.poly_weights(P), self.order)
        return self.chain(gz, x, P)[:, entries]


def _input_gradient_batch(z: np.ndarray, P: np.ndarray, order: int) -> np.ndarray:  # noqa: N803
    """``d(W col^r(z)) / dz`` for a batch of regressors (B, n): (B, n_out, n)."""
    from agents.maths.polynomial import _derivative_tables

    red, mult = _derivative_tables(z.shape[1], order)
    lower = col(z, order - 1) if order > 1 else np.ones((z.shape[0], 1), dtype=z.dtype)
    # dcol/dz_j for every sample: (B, n, l) = mult_j * lower[:, red_j]
    dcol = mult[None, :, :] * lower[:, red]
    return np.einsum("ol,bjl->boj", P, dcol)


def step_batch(basis: PolynomialBasis, x: np.ndarray, P: np.ndarray):  # noqa: N803
    """Outputs (B, n_out) and direct derivatives (B, p) of a batch of regressors (B, n).

    For the maps linear in their parameters (polynomial, sinusoidal) the derivative of
    every output in its own row is the same feature vector, so one (B, p) array holds it.
    """
    if not basis.linear:
        raise TypeError(
            f"batched steps need a map linear in its parameters, got {type(basis).__name__}"
        )
    phi = basis.features(x)
    return phi @ P.T, phi


def input_gradient_batch(basis: PolynomialBasis, x: np.ndarray, P: np.ndarray, entries: slice):  # noqa: N803
    """``dy/dx[entries]`` for a batch of regressors (B, n): (B, n_out, len(entries))."""
    if isinstance(basis, SinusoidalBasis):
        gz = _input_gradient_batch(basis.augment(x), basis.poly_weights(P), basis.order)
        return basis.chain(gz, x, P)[:, :, entries]
    return _input_gradient_batch(x, P, basis.order)[:, :, entries]
