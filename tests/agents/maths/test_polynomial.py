import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.maths.polynomial import (
    col,
    col_one,
    index_table,
    n_features,
    output_gradient,
    term_names,
)


def brute_force_col(x, r):
    return np.array(
        [
            math.prod(row[i] for i in combo)
            for row in x
            for combo in itertools.combinations_with_replacement(range(x.shape[1]), r)
        ]
    ).reshape(x.shape[0], -1)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 9), r=st.integers(1, 5))
def test_length_formula_matches_enumeration(n, r):
    count = sum(1 for _ in itertools.combinations_with_replacement(range(n), r))
    assert (
        n_features(n, r)
        == count
        == math.factorial(n + r - 1) // (math.factorial(r) * math.factorial(n - 1))
    )
    assert index_table(n, r).shape == (count, r)


def test_thesis_example_length():
    assert n_features(11, 3) == 286


@pytest.mark.parametrize("n, r", [(1, 1), (2, 4), (4, 3), (6, 2), (5, 5)])
def test_features_equal_brute_force_products(n, r):
    rng = np.random.default_rng(n * 10 + r)
    x = rng.normal(size=(7, n))
    x[:, 0] = 1.0
    expected = brute_force_col(x, r)
    np.testing.assert_allclose(col(x, r), expected, rtol=1e-13)
    np.testing.assert_allclose(col_one(x[3], r), expected[3], rtol=1e-13)


def test_complex_features_have_no_conjugation():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(3, 4)) + 1j * rng.normal(size=(3, 4))
    x[:, 0] = 1.0
    np.testing.assert_allclose(col(x, 3), brute_force_col(x, 3), rtol=1e-13)


def test_constant_first_and_every_lower_degree_monomial_present():
    x = np.array([1.0, 2.0, 3.0])
    c = col(x, 3)
    assert c[0] == 1.0
    # degree <= 3 monomials in (2, 3): 1, 2, 3, 4, 6, 9, 8, 12, 18, 27
    assert sorted(c) == sorted([1, 2, 3, 4, 6, 9, 8, 12, 18, 27])


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_output_gradient_matches_finite_differences(r):
    rng = np.random.default_rng(r)
    n = 5
    x = rng.normal(size=n)
    x[0] = 1.0
    w = rng.normal(size=(2, n_features(n, r)))
    grad = output_gradient(x, w, r)
    h = 1e-6
    fd = np.zeros_like(grad)
    for j in range(n):
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        fd[:, j] = (w @ col_one(xp, r) - w @ col_one(xm, r)) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8)


def test_term_names_read_as_products():
    names = term_names(3, ["1", "y(k-1)", "u1(k-1)"])
    assert names[:3] == ["1", "y(k-1)", "u1(k-1)"]
    assert "y(k-1)^2u1(k-1)" in names and "u1(k-1)^3" in names
    assert len(names) == n_features(3, 3)


def test_bad_sizes_are_named():
    with pytest.raises(ValueError, match="order must be an integer >= 1"):
        n_features(3, 0)
    with pytest.raises(ValueError, match="n \\(the length of x"):
        n_features(0, 2)
    with pytest.raises(ValueError, match="x must have shape"):
        col(np.zeros((2, 2, 2)), 2)
