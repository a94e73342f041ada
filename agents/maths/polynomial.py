"""The HONU polynomial basis ``col^r(x)`` (thesis eq 4-8) and its derivative in ``x``.

For ``x = [1, x_1, ..., x_{n-1}]``, ``col^r(x)`` holds every product ``x_i x_j ... x_k``
with ``i <= j <= ... <= k`` (r factors), in ``itertools.combinations_with_replacement``
order. Because ``x_0 = 1`` it holds every monomial of degree <= r, the constant first.
Its length is ``l = C(n + r - 1, r)`` (eq 8).
"""

from __future__ import annotations

import itertools
import math
from functools import lru_cache

import numpy as np

from agents.core.checks import check_int, is_int


def n_features(n: int, order: int) -> int:
    """Length of ``col^r(x)`` for ``len(x) = n``: ``C(n + r - 1, r)`` (eq 8).

    Examples
    --------
    >>> n_features(11, 3)  # 1 + 6 + 4 regressors, a CNU
    286
    """
    _check_sizes(n, order)
    return math.comb(n + order - 1, order)


def _check_sizes(n: int, order: int) -> None:
    check_int("order", order, 1)
    if not is_int(n) or n < 1:
        raise ValueError(f"n (the length of x, constant included) must be >= 1, got {n!r}")


@lru_cache(maxsize=128)
def index_table(n: int, order: int) -> np.ndarray:
    """The factor indices of every term, shape (l, r), read-only and cached."""
    _check_sizes(n, order)
    table = np.array(list(itertools.combinations_with_replacement(range(n), order)), dtype=np.intp)
    table.setflags(write=False)
    return table


@lru_cache(maxsize=128)
def _suffix_starts(n: int, order: int) -> tuple[tuple[int, ...], ...]:
    """For each degree d <= r: where the terms whose first index is i start, i = 0..n."""
    starts = []
    for d in range(1, order + 1):
        table = index_table(n, d)
        starts.append(tuple(np.searchsorted(table[:, 0], np.arange(n + 1))))
    return tuple(starts)


def col(x: np.ndarray, order: int) -> np.ndarray:
    """``col^r(x)`` of every row of ``x``: one multiplication per output entry.

    Built degree by degree in one array: because ``x_0 = 1``, ``col^(d-1)`` is the first
    block of ``col^d``, so the array's first ``l_(d-1)`` columns already hold it; the
    other blocks are ``x_i`` times the terms of ``col^(d-1)`` whose first index is
    ``>= i`` (a contiguous suffix in lexicographic order). Column-major, so each block is
    written contiguously (the result is a Fortran-ordered array).

    Parameters
    ----------
    x : ndarray, shape (N, n) or (n,)
        Regressors with the constant 1 first (``x[..., 0] == 1``), real or complex.
    order : int
        r >= 1.

    Returns
    -------
    ndarray, shape (N, l) or (l,)

    Examples
    --------
    >>> col(np.array([1.0, 2.0, 3.0]), 2)
    array([1., 2., 3., 4., 6., 9.])
    """
    x = np.asarray(x)
    single = x.ndim == 1
    x2 = x[None, :] if single else x
    if x2.ndim != 2:
        raise ValueError(f"x must have shape (N, n) or (n,), got {x.shape}")
    n = x2.shape[1]
    x2 = np.asfortranarray(x2)  # contiguous columns x_i
    starts = _suffix_starts(n, order)
    out = np.empty((x2.shape[0], n_features(n, order)), dtype=x2.dtype, order="F")
    out[:, :n] = x2
    for d in range(2, order + 1):
        s = starts[d - 2]
        prev_len = n_features(n, d - 1)
        pos = prev_len  # block i = 0 is col^(d-1) itself, already in place
        for i in range(1, n):
            width = prev_len - s[i]
            np.multiply(x2[:, i : i + 1], out[:, s[i] : prev_len], out=out[:, pos : pos + width])
            pos += width
    return out[0] if single else out


@lru_cache(maxsize=128)
def factor_rows(n: int, order: int) -> np.ndarray:
    """``index_table(n, order).T`` contiguous: row p holds every term's p-th factor."""
    rows = np.ascontiguousarray(index_table(n, order).T)
    rows.setflags(write=False)
    return rows


def col_one(x: np.ndarray, order: int) -> np.ndarray:
    """``col^r(x)`` of one regressor (n,) by a cached gather: the fast path per sample."""
    factors = x[factor_rows(x.shape[0], order)]  # (r, l)
    out = factors[0]
    for p in range(1, order):
        out = out * factors[p]
    return out


@lru_cache(maxsize=128)
def _derivative_tables(n: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Where ``d col^r / dx_j`` reads ``col^(r-1)``: indices and multiplicities, (n, l) each.

    ``d/dx_j (x_{i_1} ... x_{i_r}) = m_j x_{i_1} ... (x_j removed once) ... x_{i_r}``, with
    ``m_j`` the multiplicity of j in the term: the reduced product is a term of
    ``col^(r-1)`` (the constant 1 for r = 1).
    """
    table = index_table(n, order)
    reduced_index = {}
    if order > 1:
        reduced_index = {tuple(t): k for k, t in enumerate(index_table(n, order - 1))}
    red = np.zeros((n, table.shape[0]), dtype=np.intp)
    mult = np.zeros((n, table.shape[0]))
    for t, combo in enumerate(table):
        for j in set(combo.tolist()):
            rest = list(combo)
            rest.remove(j)
            red[j, t] = reduced_index[tuple(rest)] if order > 1 else 0
            mult[j, t] = list(combo).count(j)
    red.setflags(write=False)
    mult.setflags(write=False)
    return red, mult


def output_gradient(
    x: np.ndarray, weights: np.ndarray, order: int, entries: slice | None = None
) -> np.ndarray:
    """``d(W col^r(x)) / dx`` for one regressor: the unit's sensitivity to its inputs.

    ``d col^r / dx_j`` is ``col^(r-1)(x)`` gathered and scaled by multiplicities (see
    :func:`_derivative_tables`), so ``dy/dx_j = W (m_j * col^(r-1)(x)[red_j])``.

    Parameters
    ----------
    x : ndarray, shape (n,)
        One regressor, constant first.
    weights : ndarray, shape (n_out, l)
        The unit's weights.
    order : int
        r.
    entries : slice, optional
        Only these entries of x (the recurrent Jacobian needs the output lags only).

    Returns
    -------
    ndarray, shape (n_out, n) or (n_out, len(entries))
    """
    n = x.shape[0]
    red, mult = _derivative_tables(n, order)
    if entries is not None:
        red, mult = red[entries], mult[entries]
    lower = col_one(x, order - 1) if order > 1 else np.ones(1, dtype=x.dtype)
    return weights @ (mult * lower[red]).T


def term_names(order: int, regressor_names: list[str]) -> list[str]:
    """Names of the terms of ``col^r``: products of regressor names, ``"1"`` for the constant.

    Examples
    --------
    >>> term_names(2, ["1", "y(k-1)", "u1(k-1)"])
    ['1', 'y(k-1)', 'u1(k-1)', 'y(k-1)^2', 'y(k-1)u1(k-1)', 'u1(k-1)^2']
    """
    names = []
    for combo in index_table(len(regressor_names), order):
        factors = [regressor_names[i] for i in combo if i != 0]
        if not factors:
            names.append("1")
            continue
        parts = []
        for name, group in itertools.groupby(factors):
            power = len(list(group))
            parts.append(name if power == 1 else f"{name}^{power}")
        names.append("".join(parts))
    return names


def format_equation(
    outputs: list[str], names: list[str], weights: np.ndarray, precision: int, threshold: float
) -> str:
    """``y(k) = 1.305 y(k-1) - ...``: one line per output row of ``weights`` over ``names``.

    Terms with ``|w| <= threshold`` or below the printed precision are left out; complex
    weights print in parentheses.
    """
    lines = []
    for name, row in zip(outputs, weights, strict=True):
        parts = []
        for w, term in zip(row, names, strict=True):
            if abs(w) <= threshold or abs(w) < 0.5 * 10.0**-precision:
                continue
            mag = f"{abs(w):.{precision}f}" if np.isrealobj(row) else f"({w:.{precision}f})"
            sign = "-" if np.isrealobj(row) and w < 0 else "+"
            text = mag if term == "1" else f"{mag} {term}"
            parts.append((sign, text))
        if not parts:
            lines.append(f"{name}(k) = 0")
            continue
        first_sign, first = parts[0]
        body = ("-" if first_sign == "-" else "") + first
        body += "".join(f" {s} {t}" for s, t in parts[1:])
        lines.append(f"{name}(k) = {body}")
    return "\n".join(lines)
