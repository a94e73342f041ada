"""Complex-valued units: CV-HONU and ECV-HONU (thesis chapter 5; docs/equations.md section 4).

Both run the same machinery as :class:`agents.HONU` in complex arithmetic: complex
regressors and weights, ``y = w . col^r(x)`` with no conjugation inside ``col``. The cost
is ``1/2 |y_r - y|^2`` (eq 67); gradients follow Wirtinger calculus, the descent being
along the conjugate weights: ``dw = mu e conj(c)`` for GD (NGD, Adam alike, Adam's second
moment on ``|g|^2``), complex RLS with a Hermitian covariance, and L-M / CG with conjugate
transposes (``J^H J``, ``colX^H y``, the erratum, docs/equations.md).

Real plants: a complex unit takes real inputs and outputs as complex numbers with zero
imaginary part. It minimizes ``|e|^2 = (Re e)^2 + (Im e)^2``, so the imaginary part of its
output is driven towards zero; read its prediction as the real part (``.real``).
The impedance plant's observation ``[Re z, Im z]`` maps to the complex signal
``z = obs[..., 0] + 1j * obs[..., 1]`` (:func:`as_complex`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from agents.learners.batch import LevenbergMarquardt, StaticProblem
from agents.learners.front import fit_batch
from agents.learners.varpro import VariableProjection
from agents.maths.output_maps import ExponentialBasis, PolynomialBasis
from agents.units.honu import HONU


def as_complex(pairs: np.ndarray) -> np.ndarray:
    """Map ``[..., 2]`` arrays of (real, imaginary) parts to complex ``[...]``.

    >>> as_complex(np.array([[10.0, 2.0], [10.5, 2.2]]))
    array([10. +2.j , 10.5+2.2j])
    """
    arr = np.asarray(pairs, dtype=np.float64)
    if arr.shape[-1] != 2:
        raise ValueError(f"pairs must end in a (real, imaginary) axis of 2, got shape {arr.shape}")
    return arr[..., 0] + 1j * arr[..., 1]


class CVHONU(HONU):
    """Complex-valued HONU (thesis eq 68-70): complex inputs, weights and outputs.

    Methods and save format as :class:`agents.HONU`; arrays are complex128;
    ``y(k+1) = w . col^r(x_k)`` with complex ``x_k``.

    Parameters
    ----------
    order : int
        r >= 1.
    ny, nu : int
        Output and input lags.
    n_outputs, n_inputs : int, optional
        Channel counts; None takes them from the first data given to ``fit``.
    normalize : bool
        Fit on standardized signals (complex mean and real std; saved with the unit).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(size=200) + 1j * rng.normal(size=200)
    >>> y = np.zeros(200, complex)
    >>> for k in range(199):
    ...     y[k + 1] = (0.5 + 0.3j) * y[k] + (1 - 2j) * u[k]
    >>> unit = CVHONU(order=1, ny=1, nu=1)
    >>> _ = unit.fit(u, y)
    >>> bool(np.allclose(unit.weights[0], [0, 0.5 + 0.3j, 1 - 2j]))
    True
    """

    dtype: ClassVar[type] = np.complex128
    itemsize: ClassVar[int] = 16


class ECVHONU(CVHONU):
    """Exponential complex-valued HONU (thesis eq 75-78).

    ``y = w . col^r(x) + sum_i (exp(omega_i x_i) - 1)`` over the non-constant regressor
    entries, complex w and omega. Not linear in its parameters: L-M recomputes the
    Jacobian ``[col^r(x), x exp(omega x)]`` every epoch, and ConjugateGradient is refused.
    A batch fit from zero weights starts from ``omega = omega0`` (a constructor argument,
    default 0.1) and the least-squares W for it.
    ``weights`` is ``[W | Omega]`` per output; :attr:`omega` is the second part.

    Parameters
    ----------
    order : int
        r >= 1.
    ny, nu : int
        Output and input lags.
    n_outputs, n_inputs : int, optional
        Channel counts; None takes them from the first data given to ``fit``.
    normalize : bool
        Fit on standardized signals (complex mean and real std; saved with the unit).
    omega0 : complex
        The exponents' starting value of a batch fit from zero weights.
    """

    def __init__(
        self,
        order: int,
        ny: int,
        nu: int,
        n_outputs: int | None = None,
        n_inputs: int | None = None,
        normalize: bool = False,
        omega0: complex = 0.1,
    ) -> None:
        if not np.isfinite(omega0):
            raise ValueError(f"omega0 must be a finite number, got {omega0!r}")
        self.omega0 = complex(omega0)
        super().__init__(order, ny, nu, n_outputs, n_inputs, normalize)

    def _meta(self) -> dict:
        return {**super()._meta(), "omega0": [self.omega0.real, self.omega0.imag]}

    def restore_settings(self, meta: dict) -> None:
        """Set ``omega0`` from saved metadata."""
        self.omega0 = complex(*meta["omega0"])

    def _make_basis(self, n: int) -> PolynomialBasis:
        """The ECV output map."""
        return ExponentialBasis(self.order, n)

    def default_learners(self, mode: str) -> list:
        """Static: variable projection (W by least squares, L-M on omega alone), else L-M.

        Measured on the pendulum's ECV-HONU(1, 6, 4): L-M stops at a loss of 1.1e-6 after
        100 epochs, variable projection at 5.5e-10 (scipy's level) in less time.
        """
        return [VariableProjection()] if mode == "static" else [LevenbergMarquardt()]

    def starts_from_static(self, mode: str, online: bool) -> bool:
        """A batch fit from zero weights starts from :meth:`static_solution`."""
        return not online and not np.any(self.weights)

    def static_solution(self, recs: list) -> np.ndarray:
        """``[W_ls(omega0) | omega0]``: least-squares W for small fixed exponents.

        ``omega = 0`` with the least-squares W is a stationary point of the ECV cost
        (``dy/domega_i = x_i`` lies in the span of the linear terms), from which L-M
        cannot move omega; a small ``omega0`` breaks that, and for fixed omega W is a
        linear least-squares problem (variable projection's inner step).
        """
        x, targets = self.lags.stacked(recs)
        omega = np.full((targets.shape[1], self.basis.n - 1), self.omega0, dtype=self.dtype)
        shift = np.sum(np.exp(x[:, None, 1:] * omega[None]) - 1.0, axis=2)
        problem = StaticProblem(self.basis.features(x), targets - shift)
        n_poly = self.basis.n_poly
        start = np.zeros(n_poly * targets.shape[1], self.dtype)
        w = fit_batch(problem, start, [LevenbergMarquardt()]).theta
        return np.concatenate([w.reshape(targets.shape[1], n_poly), omega], axis=1)

    @property
    def omega(self) -> np.ndarray:
        """The exponents omega, (n_outputs, n - 1)."""
        return self.weights[:, self.basis.n_poly :]

    def term_names(self) -> list[str]:
        """Polynomial terms, then ``exp(omega*x_i)`` for every non-constant entry."""
        names = super().term_names()[: self.basis.n_poly]
        return names + [f"exp(omega*{name})" for name in self.lags.names()[1:]]
