"""Small rotation and vector helpers: pure, jit- and vmap-able."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

# Levi-Civita symbol: cross(a, b)_i = EPS[i, j, k] a_j b_k
_EPS = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _EPS[_i, _j, _k], _EPS[_i, _k, _j] = 1.0, -1.0


def mm(a, b):
    """``a @ b`` for matrices and vectors (3 x 3 rotations and marker offsets; also a
    body's matrices times a vector) as a broadcast product and a sum. XLA fuses the
    product, and the operations that compute its operands, into the sum's kernel, while on
    CPU it runs every dot, however small, as a kernel of its own; a time step's residual is hundreds of such products, and each
    kernel costs compile time and a dispatch per evaluation (benchmarks/RESULTS.md). Same
    values to round-off. Products batched over a beam's elements stay einsums: there one
    batched dot serves every element, and stays one under ``jax.vmap`` (Newton's batched
    matrix), where a product and a sum measured slower."""
    if a.ndim not in (1, 2) or b.ndim not in (1, 2) or a.shape[-1] != b.shape[0]:
        raise ValueError(
            f"mm: operands of shapes {a.shape} and {b.shape} (matrices or vectors whose "
            "inner dimensions agree)"
        )
    if a.ndim == 2 and b.ndim == 2:
        return jnp.sum(a[:, :, None] * b[None, :, :], axis=1)
    if a.ndim == 2:
        return jnp.sum(a * b[None, :], axis=1)
    if b.ndim == 2:
        return jnp.sum(a[:, None] * b, axis=0)
    return jnp.sum(a * b)


def skew(v: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Skew-symmetric matrix with ``skew(a) @ b == cross(a, b)``: ``EPS[i, j, k] v_j``, a
    product with the constant Levi-Civita symbol and a sum (one fused kernel, whose
    transpose in reverse mode is one too; built from the components, it was a pad per
    entry there), in v's dtype. Exact for finite v: every entry is one component, its sign
    flipped or zero; a NaN or infinite component spreads to the entries that should be
    zero (as 0 times it)."""
    eps = jnp.asarray(_EPS, dtype=v.dtype)
    return jnp.sum(eps * v[None, :, None], axis=1)


def vee(m: Float[Array, "3 3"]) -> Float[Array, "3"]:
    """Inverse of :func:`skew` (takes the skew part of ``m``): ``1/2 EPS[i, j, k] m_kj``,
    as :func:`skew` a product with the symbol and a sum, in m's dtype (a NaN or infinite
    entry anywhere in m spreads to every component)."""
    eps = jnp.asarray(_EPS, dtype=m.dtype)
    return 0.5 * jnp.sum(eps * m.T[None, :, :], axis=(1, 2))


def _elementary_rotations():
    """(P, C, S) (3, 3, 3): the rotation about axis i by a is P[i] + cos(a) C[i] + sin(a) S[i]."""
    P, C = np.zeros((3, 3, 3)), np.zeros((3, 3, 3))
    for i in range(3):
        P[i, i, i] = 1.0
        C[i] = np.eye(3) - P[i]
    S = np.einsum("ajb,ij->iab", _EPS, np.eye(3))  # S[i] = skew(e_i)
    return P, C, S


_ROT_P, _ROT_C, _ROT_S = _elementary_rotations()


def rot_123(theta: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rotation matrix of the 1-2-3 (x, then y, then z; body-fixed) Euler sequence,
    ``R_x(theta_0) R_y(theta_1) R_z(theta_2)``."""
    R = _ROT_P + jnp.cos(theta)[:, None, None] * _ROT_C + jnp.sin(theta)[:, None, None] * _ROT_S
    return mm(mm(R[0], R[1]), R[2])


def axis_angle(axis: Float[Array, "3"], angle) -> Float[Array, "3 3"]:
    """Rotation by ``angle`` [rad] about the unit vector ``axis`` (Rodrigues)."""
    k = skew(axis)
    return jnp.eye(3) + jnp.sin(angle) * k + (1.0 - jnp.cos(angle)) * mm(k, k)


def rotvec(phi: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rotation matrix exp(skew(phi)) of a rotation vector; smooth (and differentiable) at 0."""
    t2 = jnp.sum(phi * phi)
    small = t2 < 1e-12
    t2s = jnp.where(small, 1.0, t2)
    t = jnp.sqrt(t2s)
    a = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / t2s)
    k = skew(phi)
    return jnp.eye(3) + a * k + b * mm(k, k)
