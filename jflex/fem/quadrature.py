"""Gauss-Legendre quadrature on the unit interval (static NumPy data)."""

from __future__ import annotations

import numpy as np


def gauss_legendre(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points and weights on [0, 1].

    **Arguments:**
    - `order`: number of points n >= 1; the rule integrates polynomials of degree 2n - 1
      exactly.

    **Returns:** `(points, weights)`, NumPy arrays of shape (n,), weights summing to 1.
    """
    if not isinstance(order, int | np.integer) or order < 1:
        raise ValueError(f"quadrature order must be a positive integer, got {order!r}")
    x, w = np.polynomial.legendre.leggauss(int(order))
    return 0.5 * (x + 1.0), 0.5 * w
