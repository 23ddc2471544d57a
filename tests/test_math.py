"""jflex._math: the small products and rotations against NumPy's and against their
definitions. Tolerances: a few ulps of the values compared (sums of 3 to 12 products of
O(1) numbers, each rounded once)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jflex._math import axis_angle, mm, rot_123, rotvec, skew, vee


@pytest.mark.parametrize(
    "sa, sb",
    [
        ((3, 3), (3, 3)),
        ((3, 3), (3,)),
        ((3,), (3, 3)),
        ((12,), (12,)),
        ((4, 12), (12,)),
        ((2, 3), (3, 4)),
        ((3, 0), (0,)),  # a rigid body's empty elastic part
        ((3, 3), (3, 0)),
    ],
)
def test_mm_is_the_matrix_product(sa, sb):
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=sa), rng.normal(size=sb)
    out = mm(jnp.asarray(a), jnp.asarray(b))
    assert out.shape == (a @ b).shape
    np.testing.assert_allclose(out, a @ b, rtol=1e-14, atol=1e-14)


def test_mm_derivatives_are_those_of_the_product():
    rng = np.random.default_rng(2)
    a, b = jnp.asarray(rng.normal(size=(3, 3))), jnp.asarray(rng.normal(size=(3, 4)))
    ja = jax.jacfwd(mm)(a, b)
    jb = jax.jacrev(mm, argnums=1)(a, b)
    np.testing.assert_allclose(ja, jax.jacfwd(jnp.matmul)(a, b), atol=1e-14)
    np.testing.assert_allclose(jb, jax.jacrev(jnp.matmul, argnums=1)(a, b), atol=1e-14)


@pytest.mark.parametrize(
    "sa, sb", [((2, 3, 3), (3,)), ((3, 3), (1,)), ((3, 1), (4, 2)), ((1,), (3,))]
)
def test_mm_refuses_what_matmul_refuses_or_batches(sa, sb):
    """Broadcasting would silently give a wrong product where the inner sizes differ."""
    with pytest.raises(ValueError, match=r"mm: operands of shapes"):
        mm(jnp.zeros(sa), jnp.zeros(sb))


def test_skew_is_the_cross_product_and_vee_its_inverse():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(skew(jnp.asarray(a)) @ b, np.cross(a, b), rtol=1e-14, atol=4e-15)
    np.testing.assert_array_equal(vee(skew(jnp.asarray(a))), a)  # 0.5 (a + a): exact
    # vee takes the skew part: the symmetric part of m is ignored (with the line above,
    # which fixes its signs, vee is the inverse of skew on every matrix)
    m = rng.normal(size=(3, 3))
    np.testing.assert_allclose(vee(jnp.asarray(m)), vee(jnp.asarray(0.5 * (m - m.T))), atol=1e-15)


def test_rotations_compose_their_elementary_rotations():
    t = np.random.default_rng(4).normal(size=3)
    e = np.eye(3)
    Rx, Ry, Rz = (np.asarray(axis_angle(jnp.asarray(e[i]), t[i])) for i in range(3))
    np.testing.assert_allclose(rot_123(jnp.asarray(t)), Rx @ Ry @ Rz, atol=2e-15)
    # Rodrigues about x against the closed form
    c, s = np.cos(t[0]), np.sin(t[0])
    np.testing.assert_allclose(Rx, [[1, 0, 0], [0, c, -s], [0, s, c]], atol=1e-15)
    # a rotation vector along x is the rotation about x by its length
    np.testing.assert_allclose(rotvec(jnp.asarray(t[0] * e[0])), Rx, atol=1e-15)
