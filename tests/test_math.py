"""jflex._math: the small products and rotations against NumPy's and against their
definitions (round-off tolerances: three- to twelve-term sums of O(1) values)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jflex._math import axis_angle, mm, rot_123, rotvec, skew, vee

RNG = np.random.default_rng(7)


@pytest.mark.parametrize(
    "sa, sb", [((3, 3), (3, 3)), ((3, 3), (3,)), ((3,), (3, 3)), ((12,), (12,)), ((4, 12), (12,))]
)
def test_mm_is_the_matrix_product(sa, sb):
    a, b = RNG.normal(size=sa), RNG.normal(size=sb)
    np.testing.assert_allclose(mm(jnp.asarray(a), jnp.asarray(b)), a @ b, rtol=0, atol=1e-14)


def test_mm_derivatives_are_those_of_the_product():
    a, b = jnp.asarray(RNG.normal(size=(3, 3))), jnp.asarray(RNG.normal(size=(3, 4)))
    ja = jax.jacfwd(mm)(a, b)
    jb = jax.jacrev(mm, argnums=1)(a, b)
    np.testing.assert_allclose(ja, jax.jacfwd(jnp.matmul)(a, b), atol=1e-14)
    np.testing.assert_allclose(jb, jax.jacrev(jnp.matmul, argnums=1)(a, b), atol=1e-14)


def test_mm_refuses_batched_operands():
    with pytest.raises(ValueError, match=r"mm: operands of shapes \(2, 3, 3\)"):
        mm(jnp.zeros((2, 3, 3)), jnp.zeros(3))


def test_skew_is_the_cross_product_and_vee_its_inverse():
    a, b = RNG.normal(size=3), RNG.normal(size=3)
    np.testing.assert_allclose(skew(jnp.asarray(a)) @ b, np.cross(a, b), atol=1e-15)
    np.testing.assert_array_equal(vee(skew(jnp.asarray(a))), a)
    m = RNG.normal(size=(3, 3))
    np.testing.assert_allclose(vee(jnp.asarray(m)), vee(jnp.asarray(0.5 * (m - m.T))), atol=1e-15)


def test_rotations_compose_their_elementary_rotations():
    t = RNG.normal(size=3)
    e = np.eye(3)
    Rx, Ry, Rz = (np.asarray(axis_angle(jnp.asarray(e[i]), t[i])) for i in range(3))
    np.testing.assert_allclose(rot_123(jnp.asarray(t)), Rx @ Ry @ Rz, atol=1e-15)
    # Rodrigues about x against the closed form
    c, s = np.cos(t[0]), np.sin(t[0])
    np.testing.assert_allclose(Rx, [[1, 0, 0], [0, c, -s], [0, s, c]], atol=1e-15)
    # a rotation vector along x is the rotation about x by its length
    np.testing.assert_allclose(rotvec(jnp.asarray(t[0] * e[0])), Rx, atol=1e-15)
