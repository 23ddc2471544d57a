"""Shape functions of the 2-node, 12-DOF 3D beam element.

Nodal coordinates per node: ``(u, v, w, theta_x, theta_y, theta_z)``; element vector
``d = [node a (6), node b (6)]``. Axial u0 and twist phi are linear; the deflections v0, w0
are cubic Hermite with ``theta_z = dv0/dx`` and ``theta_y = -dw0/dx`` (right-hand rule),
``theta_x = phi``.

The rows are stored as polynomial coefficients in xi (NumPy constants), so evaluating them
and their x-derivatives costs a handful of traced operations; the tests check the
derivatives against autodiff.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

N_NODE_DOF = 6
N_ELEM_DOF = 12

# polynomial coefficients [1, xi, xi^2, xi^3] of the 1-d bases
_LIN_A = [1.0, -1.0, 0.0, 0.0]
_LIN_B = [0.0, 1.0, 0.0, 0.0]
_H1 = [1.0, 0.0, -3.0, 2.0]
_H2 = [0.0, 1.0, -2.0, 1.0]  # slope basis, scaled by the element length
_H3 = [0.0, 0.0, 3.0, -2.0]
_H4 = [0.0, 0.0, -1.0, 1.0]  # slope basis, scaled by the element length


def _coefficients():
    """(C, D): rows(xi, l) = sum_k xi^k (C[k] + l D[k]); shapes (4 powers, 4 rows, 12)."""
    C = np.zeros((4, 4, N_ELEM_DOF))
    D = np.zeros((4, 4, N_ELEM_DOF))
    C[:, 0, 0], C[:, 0, 6] = _LIN_A, _LIN_B  # u0
    C[:, 1, 1], D[:, 1, 5], C[:, 1, 7], D[:, 1, 11] = _H1, _H2, _H3, _H4  # v0 (theta_z)
    C[:, 2, 2], C[:, 2, 8] = _H1, _H3  # w0
    D[:, 2, 4], D[:, 2, 10] = -np.asarray(_H2), -np.asarray(_H4)  # w0 (theta_y = -w0')
    C[:, 3, 3], C[:, 3, 9] = _LIN_A, _LIN_B  # phi
    return C, D


_C, _D = _coefficients()


def hermite(xi):
    """Cubic Hermite basis on [0, 1]: values, slopes (times l) at the two ends."""
    p = jnp.stack([jnp.ones_like(xi), xi, xi**2, xi**3])
    return jnp.asarray(np.array([_H1, _H2, _H3, _H4])) @ p


def _rows(p, length):
    return jnp.tensordot(p, _C, axes=1) + length * jnp.tensordot(p, _D, axes=1)


def centerline_rows(xi, length) -> Float[Array, "4 12"]:
    """Rows mapping ``d`` to ``(u0, v0, w0, phi)`` at local coordinate ``xi`` in [0, 1]."""
    one = jnp.ones_like(xi)
    return _rows(jnp.stack([one, xi, xi**2, xi**3]), length)


def centerline_derivatives(xi, length) -> tuple[Array, Array, Array]:
    """``(S, S', S'')``: :func:`centerline_rows` and its first two x-derivatives (from
    NumPy constants where `xi` is a fixed number rather than a JAX array)."""
    if isinstance(xi, float | int | np.floating | np.ndarray):
        (a0, b0), (a1, b1), (a2, b2) = (static_rows(np.reshape(xi, -1), k) for k in (0, 1, 2))
        shape = np.shape(xi) + (4, 12)
        rows = lambda a, b, k: jnp.reshape(
            (a + length * b) / length**k if k else a + length * b, shape
        )
        return rows(a0, b0, 0), rows(a1, b1, 1), rows(a2, b2, 2)
    one, zero = jnp.ones_like(xi), jnp.zeros_like(xi)
    p0 = jnp.stack([one, xi, xi**2, xi**3])
    p1 = jnp.stack([zero, one, 2.0 * xi, 3.0 * xi**2]) / length
    p2 = jnp.stack([zero, zero, 2.0 * one, 6.0 * xi]) / length**2
    return _rows(p0, length), _rows(p1, length), _rows(p2, length)


def static_rows(xi, order: int) -> tuple[np.ndarray, np.ndarray]:
    """NumPy parts (a, b) of the `order`-th x-derivative (0, 1 or 2) of
    :func:`centerline_rows` at fixed local coordinates `xi` (n,):
    ``d^k rows / dx^k = (a + l b) / l^k``, shapes (n, 4, 12). For element matrices built
    from constants and powers of the length l alone."""
    xi = np.asarray(xi, dtype=float)
    one, zero = np.ones_like(xi), np.zeros_like(xi)
    p = {
        0: [one, xi, xi**2, xi**3],
        1: [zero, one, 2.0 * xi, 3.0 * xi**2],
        2: [zero, zero, 2.0 * one, 6.0 * xi],
    }[order]
    p = np.stack(p, axis=-1)  # (n, 4 powers)
    return np.einsum("nk,kra->nra", p, _C), np.einsum("nk,kra->nra", p, _D)
