"""Shape functions of the 2-node, 12-DOF 3D beam element.

Nodal coordinates per node: ``(u, v, w, theta_x, theta_y, theta_z)``; element vector
``d = [node a (6), node b (6)]``. Axial u0 and twist phi are linear; the deflections v0, w0
are cubic Hermite with ``theta_z = dv0/dx`` and ``theta_y = -dw0/dx`` (right-hand rule),
``theta_x = phi``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

N_NODE_DOF = 6
N_ELEM_DOF = 12


def hermite(xi):
    """Cubic Hermite basis on [0, 1]: values, slopes (times l) at the two ends."""
    return jnp.stack(
        [
            1.0 - 3.0 * xi**2 + 2.0 * xi**3,
            xi - 2.0 * xi**2 + xi**3,
            3.0 * xi**2 - 2.0 * xi**3,
            -(xi**2) + xi**3,
        ]
    )


def centerline_rows(xi, length) -> Float[Array, "4 12"]:
    """Rows mapping ``d`` to ``(u0, v0, w0, phi)`` at local coordinate ``xi`` in [0, 1]."""
    h1, h2, h3, h4 = hermite(xi)
    zero = jnp.zeros_like(xi)
    lin_a, lin_b = 1.0 - xi, xi
    l = length
    #               u      v        w         tx     ty        tz       (node a) | node b
    u0 = jnp.stack([lin_a, zero, zero, zero, zero, zero, lin_b, zero, zero, zero, zero, zero])
    v0 = jnp.stack([zero, h1, zero, zero, zero, l * h2, zero, h3, zero, zero, zero, l * h4])
    w0 = jnp.stack([zero, zero, h1, zero, -l * h2, zero, zero, zero, h3, zero, -l * h4, zero])
    ph = jnp.stack([zero, zero, zero, lin_a, zero, zero, zero, zero, zero, lin_b, zero, zero])
    return jnp.stack([u0, v0, w0, ph])


def centerline_derivatives(xi, length) -> tuple[Array, Array, Array]:
    """``(S, S', S'')``: :func:`centerline_rows` and its first two x-derivatives (by autodiff)."""
    f = lambda s: centerline_rows(s, length)
    d1 = jax.jacfwd(f)
    d2 = jax.jacfwd(d1)
    return f(xi), d1(xi) / length, d2(xi) / length**2
