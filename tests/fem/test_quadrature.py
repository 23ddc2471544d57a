"""Gauss-Legendre rule on [0, 1]: exact to degree 2n - 1 and no further."""

import numpy as np
import pytest

from jflex.fem import gauss_legendre


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 8])
def test_points_and_weights(n):
    x, w = gauss_legendre(n)
    assert x.shape == w.shape == (n,)
    assert np.all((0.0 < x) & (x < 1.0)) and np.all(np.diff(x) > 0)
    assert np.all(w > 0)
    # symmetric about 1/2 (Legendre points are), weights sum to the interval length
    np.testing.assert_allclose(x + x[::-1], 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(w, w[::-1], rtol=0, atol=1e-15)
    assert abs(w.sum() - 1.0) < 1e-15


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 8])
def test_exact_to_degree_2n_minus_1(n):
    x, w = gauss_legendre(n)
    for k in range(2 * n):
        # int_0^1 x^k dx = 1/(k+1); round-off of n products of O(1) numbers: 1e-14
        assert abs(w @ x**k - 1.0 / (k + 1)) < 1e-14, k
    # degree 2n is not integrated exactly: the error is the rule's remainder term,
    # (n!)^4 / ((2n+1) ((2n)!)^3) on [0, 1] for x^(2n) (well above round-off for n <= 8)
    from math import factorial

    remainder = factorial(n) ** 4 / ((2 * n + 1) * factorial(2 * n) ** 3)
    err = 1.0 / (2 * n + 1) - w @ x ** (2 * n)
    np.testing.assert_allclose(err, remainder * factorial(2 * n), rtol=1e-6)


@pytest.mark.parametrize("bad", [0, -1, 2.5, "3", None])
def test_bad_order(bad):
    with pytest.raises(ValueError, match="quadrature order"):
        gauss_legendre(bad)
