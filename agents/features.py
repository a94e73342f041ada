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
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be an integer >= 1, got {order!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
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

    Built degree by degree: the terms of ``col^d`` whose first factor is ``x_i`` are
    ``x_i`` times the terms of ``col^(d-1)`` whose first index is ``>= i`` (a contiguous
    suffix in lexicographic order), as sklearn's PolynomialFeatures does.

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
    starts = _suffix_starts(n, order)
    prev = x2
    for d in range(2, order + 1):
        s = starts[d - 2]
        out = np.empty((x2.shape[0], n_features(n, d)), dtype=np.result_type(x2, prev))
        pos = 0
        for i in range(n):
            block = prev[:, s[i] :]
            out[:, pos : pos + block.shape[1]] = block if i == 0 else x2[:, i : i + 1] * block
            pos += block.shape[1]
        prev = out
    return prev[0] if single else prev


@lru_cache(maxsize=128)
def _derivative_maps(n: int, order: int) -> tuple[np.ndarray, ...]:
    """One-hot maps ``E_p`` (l, n): term t's p-th factor is ``x_{E_p[t]}``."""
    table = index_table(n, order)
    maps = []
    for p in range(order):
        onehot = np.zeros((table.shape[0], n))
        onehot[np.arange(table.shape[0]), table[:, p]] = 1.0
        onehot.setflags(write=False)
        maps.append(onehot)
    return tuple(maps)


def col_one(x: np.ndarray, order: int) -> np.ndarray:
    """``col^r(x)`` of one regressor (n,) by a cached gather: the fast path per sample."""
    return np.prod(x[index_table(x.shape[0], order)], axis=1)


def output_gradient(x: np.ndarray, weights: np.ndarray, order: int) -> np.ndarray:
    """``d(W col^r(x)) / dx`` for one regressor: the unit's sensitivity to its inputs.

    ``d/dx_j prod_p x_{i_p} = sum_p [i_p = j] prod_{q != p} x_{i_q}``, so
    ``dy/dx = sum_p (W * others_p) E_p`` with ``E_p`` the one-hot map of factor p.

    Parameters
    ----------
    x : ndarray, shape (n,)
        One regressor, constant first.
    weights : ndarray, shape (n_out, l)
        The unit's weights.
    order : int
        r.

    Returns
    -------
    ndarray, shape (n_out, n)
    """
    n = x.shape[0]
    factors = x[index_table(n, order)]  # (l, r)
    maps = _derivative_maps(n, order)
    grad = np.zeros((weights.shape[0], n), dtype=np.result_type(x, weights))
    for p in range(order):
        others = np.prod(np.delete(factors, p, axis=1), axis=1) if order > 1 else 1.0
        grad += (weights * others) @ maps[p]
    return grad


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
