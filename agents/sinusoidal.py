"""HONUs with sinusoidal terms for plants with sinusoidal nonlinearity (the research unit).

``y = W col^r(z)``, ``z = [x, sin(a x_j), cos(a x_j)]``: still linear in the weights, so
every learner of :mod:`agents` applies unchanged (static L-M is one least-squares solve,
RLS is exact), and the dynamic L-M runs on the exact recurrent Jacobian through the
sinusoids.
"""

from __future__ import annotations

from typing import Any, Sequence

from agents.basis import PolynomialBasis, SinusoidalBasis
from agents.units import HONU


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
    ) -> None:
        self.sin_entries = None if sin_entries is None else [int(j) for j in sin_entries]
        self.frequencies = [float(a) for a in frequencies]
        super().__init__(order, ny, nu, n_outputs, n_inputs, normalize)

    def _make_basis(self, n: int) -> PolynomialBasis:
        """The sinusoidal output map over the chosen entries."""
        entries = self.sin_entries
        if entries is None:  # every output-lag entry
            entries = list(range(self._lags.y_slice.start, self._lags.y_slice.stop))
        return SinusoidalBasis(self.order, n, entries, self.frequencies)

    def term_names(self) -> list[str]:
        """Products of regressors and ``sin(a*...)``, ``cos(a*...)`` names."""
        from agents.features import term_names

        base = self.lags.names()
        b = self.basis
        fmt = lambda a: "" if a == 1.0 else f"{a:g}*"  # noqa: E731
        sins = [f"sin({fmt(a)}{base[j]})" for a, j in zip(b._freq, b._ent, strict=True)]
        coss = [f"cos({fmt(a)}{base[j]})" for a, j in zip(b._freq, b._ent, strict=True)]
        return term_names(self.order, base + sins + coss)

    def _meta(self) -> dict[str, Any]:
        return {**super()._meta(), "sin_entries": self.sin_entries, "frequencies": self.frequencies}

    def _restore_settings(self, meta: dict[str, Any]) -> None:
        self.sin_entries, self.frequencies = meta["sin_entries"], meta["frequencies"]
