"""HONUs with sinusoidal terms for plants with sinusoidal nonlinearity (the research unit).

``y = W col^r(z)``, ``z = [x, sin(a x_j), cos(a x_j)]``: still linear in the weights, so
every learner of :mod:`agents` applies unchanged (static L-M is one least-squares solve,
RLS is exact), and the dynamic L-M runs on the exact recurrent Jacobian through the
sinusoids.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from agents.core.checks import check_int
from agents.maths.output_maps import PolynomialBasis, SinusoidalBasis
from agents.units.honu import HONU


class SinusoidalHONU(HONU):
    """A HONU whose regressor is extended by sines and cosines of chosen entries.

    Parameters
    ----------
    order, ny, nu, n_outputs, n_inputs, normalize
        As :class:`agents.HONU` (``normalize`` scales signals before the sinusoids, so
        keep it False when the entries are angles).
    sin_entries : sequence of int, optional
        Entries of ``x`` (1 .. n-1, SysIdentPy order of :meth:`HONU.term_names`' regressors)
        that get ``sin`` and ``cos``; default every output-lag entry.
    frequencies : sequence of float
        Frequencies a of ``sin(a x_j)``, ``cos(a x_j)`` (default 1: angles in radians).
    angle_outputs : bool
        The outputs are angles of a mechanism (a pendulum that may swing over the top,
        robot joints): the unit is made periodic in them,
        ``y(k+1) = V y(k) + W col^r([1, y(k-i) - y(k-i-1), u(k-j), sin, cos])``, so the
        polynomial terms see only output increments and inputs, and an angle beyond the
        training range (a full turn) is not an extrapolation. Default sinusoid entries:
        the latest output of each channel.
    input_degree, increment_degree, sinusoid_degree : int, optional
        With ``angle_outputs``: the highest degree of a term in the inputs, in the output
        increments and in the sines and cosines (a pendulum's dynamics are linear in its
        torque and in ``sin(theta)``: low degrees keep a unit from extrapolating wildly
        at larger inputs and to angles it has not seen). None: up to the order.

    Examples
    --------
    >>> unit = SinusoidalHONU(order=1, ny=2, nu=1, n_inputs=1, n_outputs=1)
    >>> unit.term_names()[4:]
    ['sin(y(k-1))', 'sin(y(k-2))', 'cos(y(k-1))', 'cos(y(k-2))']
    """

    def __init__(
        self,
        order: int,
        ny: int,
        nu: int,
        n_outputs: int | None = None,
        n_inputs: int | None = None,
        normalize: bool = False,
        sin_entries: Sequence[int] | None = None,
        frequencies: Sequence[float] = (1.0,),
        angle_outputs: bool = False,
        input_degree: int | None = None,
        increment_degree: int | None = None,
        sinusoid_degree: int | None = None,
    ) -> None:
        self.sin_entries = None if sin_entries is None else [int(j) for j in sin_entries]
        self.frequencies = [float(a) for a in frequencies]
        self.angle_outputs = bool(angle_outputs)
        self.input_degree, self.increment_degree = input_degree, increment_degree
        self.sinusoid_degree = sinusoid_degree
        limits = (input_degree, increment_degree, sinusoid_degree)
        if not self.angle_outputs and limits != (None, None, None):
            raise ValueError(
                "input_degree, increment_degree and sinusoid_degree apply with angle_outputs=True"
            )
        for name in ("input_degree", "increment_degree", "sinusoid_degree"):
            d = getattr(self, name)
            if d is not None:
                check_int(name, d, 0)
        if self.angle_outputs and ny < 1:
            raise ValueError("angle_outputs needs at least one output lag (ny >= 1)")
        super().__init__(order, ny, nu, n_outputs, n_inputs, normalize)

    def _make_basis(self, n: int) -> PolynomialBasis:
        """The sinusoidal output map over the chosen entries."""
        lags, entries = self._lags, self.sin_entries
        if not self.angle_outputs:
            if entries is None:  # every output-lag entry
                entries = list(range(lags.y_slice.start, lags.y_slice.stop))
            return SinusoidalBasis(self.order, n, entries, self.frequencies)
        latest = list(range(1, 1 + lags.n_out))  # y_o(k) sits at 1 + o (lag-major)
        n_inc = (lags.ny - 1) * lags.n_out  # z = [1, increments, inputs, sin, cos]
        n_lin = 1 + n_inc + lags.nu * lags.n_in
        n_sin = len(latest if entries is None else entries) * len(self.frequencies)
        groups = {
            "increment_degree": range(1, 1 + n_inc),
            "input_degree": range(1 + n_inc, n_lin),
            "sinusoid_degree": range(n_lin, n_lin + 2 * n_sin),
        }
        limits = [(g, getattr(self, k)) for k, g in groups.items() if getattr(self, k) is not None]
        return SinusoidalBasis(
            self.order,
            n,
            latest if entries is None else entries,
            self.frequencies,
            linear_map=self._increment_map(n)[0],
            passthrough=latest,
            degree_limits=limits,
        )

    def _increment_map(self, n: int) -> tuple[np.ndarray, list[str]]:
        """Rows picking ``1``, every output increment ``y_o(k-i) - y_o(k-i-1)``, the inputs.

        Returns the map and the names of its rows.
        """
        lags = self._lags
        base = lags.names()
        rows, names = [np.eye(1, n).ravel()], ["1"]
        for i in range(lags.ny - 1):
            for o in range(lags.n_out):
                now, before = 1 + i * lags.n_out + o, 1 + (i + 1) * lags.n_out + o
                row = np.zeros(n)
                row[now], row[before] = 1.0, -1.0
                rows.append(row)
                names.append(f"({base[now]}-{base[before]})")
        rows += list(np.eye(n)[lags.y_slice.stop :])
        names += base[lags.y_slice.stop :]
        return np.array(rows), names

    def term_names(self) -> list[str]:
        """Products of regressors and ``sin(a*...)``, ``cos(a*...)`` names."""
        from agents.maths.polynomial import term_names

        base = self.lags.names()
        b = self.basis
        fmt = lambda a: "" if a == 1.0 else f"{a:g}*"  # noqa: E731
        phases = list(zip(b.phase_freqs, b.phase_entries, strict=True))
        sins = [f"sin({fmt(a)}{base[j]})" for a, j in phases]
        coss = [f"cos({fmt(a)}{base[j]})" for a, j in phases]
        lin = self._increment_map(self.lags.n)[1] if self.angle_outputs else base
        names = term_names(self.order, lin + sins + coss)
        if b.keep is not None:
            names = [names[i] for i in b.keep]
        return names + [base[j] for j in b.passthrough]

    def _meta(self) -> dict[str, Any]:
        return {
            **super()._meta(),
            "sin_entries": self.sin_entries,
            "frequencies": self.frequencies,
            "angle_outputs": self.angle_outputs,
            "input_degree": self.input_degree,
            "increment_degree": self.increment_degree,
            "sinusoid_degree": self.sinusoid_degree,
        }

    def restore_settings(self, meta: dict[str, Any]) -> None:
        """Set the sinusoidal settings from saved metadata."""
        self.sin_entries, self.frequencies = meta["sin_entries"], meta["frequencies"]
        self.angle_outputs = bool(meta.get("angle_outputs", False))
        self.input_degree = meta.get("input_degree")
        self.increment_degree = meta.get("increment_degree")
        self.sinusoid_degree = meta.get("sinusoid_degree")
