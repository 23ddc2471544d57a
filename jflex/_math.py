"""Small rotation and vector helpers: pure, jit- and vmap-able."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float


def skew(v: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Skew-symmetric matrix with ``skew(a) @ b == cross(a, b)``."""
    x, y, z = v[0], v[1], v[2]
    zero = jnp.zeros_like(x)
    return jnp.stack(
        [
            jnp.stack([zero, -z, y]),
            jnp.stack([z, zero, -x]),
            jnp.stack([-y, x, zero]),
        ]
    )


def vee(m: Float[Array, "3 3"]) -> Float[Array, "3"]:
    """Inverse of :func:`skew` (takes the skew part of ``m``)."""
    return 0.5 * jnp.stack([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def rot_x(a):
    c, s = jnp.cos(a), jnp.sin(a)
    one, zero = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack(
        [jnp.stack([one, zero, zero]), jnp.stack([zero, c, -s]), jnp.stack([zero, s, c])]
    )


def rot_y(a):
    c, s = jnp.cos(a), jnp.sin(a)
    one, zero = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack(
        [jnp.stack([c, zero, s]), jnp.stack([zero, one, zero]), jnp.stack([-s, zero, c])]
    )


def rot_z(a):
    c, s = jnp.cos(a), jnp.sin(a)
    one, zero = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack(
        [jnp.stack([c, -s, zero]), jnp.stack([s, c, zero]), jnp.stack([zero, zero, one])]
    )


def rot_123(theta: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rotation matrix of the 1-2-3 (x, then y, then z; body-fixed) Euler sequence."""
    return rot_x(theta[0]) @ rot_y(theta[1]) @ rot_z(theta[2])


def axis_angle(axis: Float[Array, "3"], angle) -> Float[Array, "3 3"]:
    """Rotation by ``angle`` [rad] about the unit vector ``axis`` (Rodrigues)."""
    k = skew(axis)
    return jnp.eye(3) + jnp.sin(angle) * k + (1.0 - jnp.cos(angle)) * (k @ k)


def rotvec(phi: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rotation matrix exp(skew(phi)) of a rotation vector; smooth (and differentiable) at 0."""
    t2 = phi @ phi
    small = t2 < 1e-12
    t2s = jnp.where(small, 1.0, t2)
    t = jnp.sqrt(t2s)
    a = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / t2s)
    k = skew(phi)
    return jnp.eye(3) + a * k + b * (k @ k)
