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

from agents.features import col, col_one, n_features, output_gradient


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

    The sum runs over the non-constant entries ``x_1 .. x_{n-1}`` (SPEC default), each
    output with its own ``omega``; ``P = [W | Omega]``, (n_out, l + n - 1). Derivatives,
    per element (SPEC erratum for eq 84/86): ``dy/domega_i = x_i exp(omega_i x_i)`` and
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
    """A HONU over sines and cosines too: ``y = W col^r(z)``, linear in W.

    ``z = [x, sin(a x_j), cos(a x_j)]`` for the chosen regressor entries j and
    frequencies a (thesis motivation: plants with sinusoidal nonlinearity), so
    ``col^r(z)`` holds the polynomial terms, the sinusoids and their products up to
    order r. The input gradient follows the chain rule,
    ``dy/dx_j = dy/dz_j + sum_a a (cos(a x_j) dy/dsin_ja - sin(a x_j) dy/dcos_ja)``.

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
    """

    def __init__(self, order: int, n: int, entries, frequencies=(1.0,)) -> None:
        self.entries = np.asarray(entries, dtype=np.intp).reshape(-1)
        self.freqs = np.asarray(frequencies, dtype=float).reshape(-1)
        if self.entries.size == 0 or self.entries.min() < 1 or self.entries.max() >= n:
            raise ValueError(
                f"entries must be regressor entries in 1..{n - 1}, got {list(self.entries)}"
            )
        if self.freqs.size == 0 or not np.all(np.isfinite(self.freqs)) or np.any(self.freqs == 0):
            raise ValueError(f"frequencies must be finite and non-zero, got {list(self.freqs)}")
        self.n_x = n
        n_sin = self.entries.size * self.freqs.size
        super().__init__(order, n + 2 * n_sin)
        # a x_j for every (frequency, entry) pair, frequency-major
        self._ent = np.tile(self.entries, self.freqs.size)
        self._freq = np.repeat(self.freqs, self.entries.size)

    def augment(self, x: np.ndarray) -> np.ndarray:
        """``z = [x, sin(a x_j), cos(a x_j)]`` of regressors (N, n) or (n,)."""
        phase = x[..., self._ent] * self._freq
        return np.concatenate([x, np.sin(phase), np.cos(phase)], axis=-1)

    def features(self, x: np.ndarray) -> np.ndarray:
        """``col^r(z(x))``, (N, l)."""
        return col(self.augment(x), self.order)

    def step(self, x: np.ndarray, P: np.ndarray):  # noqa: N803
        """Outputs ``W col(z)`` and their derivative ``col(z)``."""
        return super().step(self.augment(x), P)

    def input_gradient(self, x: np.ndarray, P: np.ndarray, entries: slice) -> np.ndarray:  # noqa: N803
        """``dy/dx[entries]`` by the chain rule through the sinusoids."""
        z = self.augment(x)
        gz = output_gradient(z, P, self.order)  # (n_out, n_z)
        g = gz[:, : self.n_x].copy()
        k = self._ent.size
        phase = x[self._ent] * self._freq
        d_sin = gz[:, self.n_x : self.n_x + k] * (self._freq * np.cos(phase))
        d_cos = gz[:, self.n_x + k :] * (-self._freq * np.sin(phase))
        np.add.at(g, (slice(None), self._ent), d_sin + d_cos)
        return g[:, entries]

    def outputs(self, x: np.ndarray, P: np.ndarray, phi: np.ndarray | None = None):  # noqa: N803
        """Batched outputs (N, n_out)."""
        return (self.features(x) if phi is None else phi) @ P.T


def _input_gradient_batch(z: np.ndarray, P: np.ndarray, order: int) -> np.ndarray:  # noqa: N803
    """``d(W col^r(z)) / dz`` for a batch of regressors (B, n): (B, n_out, n)."""
    from agents.features import _derivative_tables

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
        z = basis.augment(x)
        gz = _input_gradient_batch(z, P, basis.order)
        g = gz[:, :, : basis.n_x].copy()
        k = basis._ent.size
        phase = x[:, basis._ent] * basis._freq
        chain = gz[:, :, basis.n_x : basis.n_x + k] * (basis._freq * np.cos(phase))[:, None, :]
        chain -= gz[:, :, basis.n_x + k :] * (basis._freq * np.sin(phase))[:, None, :]
        for i, j in enumerate(basis._ent):
            g[:, :, j] += chain[:, :, i]
        return g[:, :, entries]
    return _input_gradient_batch(x, P, basis.order)[:, :, entries]
