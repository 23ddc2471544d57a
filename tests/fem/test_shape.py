"""Shape functions of the 12-DOF element: nodal interpolation, the sign conventions
theta_z = v0', theta_y = -w0', exact cubics, and the closed-form derivatives vs autodiff."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jflex.fem.shape import N_ELEM_DOF, centerline_derivatives, centerline_rows, hermite

L_E = 0.37  # an element length != 1, so that missing length factors show
XI = np.linspace(0.0, 1.0, 11)
ROWS_AT = jax.jit(jax.vmap(centerline_derivatives, in_axes=(0, None)))


def test_hermite_nodal_conditions():
    """h1, h3 interpolate the end values, h2, h4 the end slopes (w.r.t. xi); exact."""
    dh = jax.vmap(jax.jacfwd(hermite))
    H0, H1 = hermite(jnp.asarray([0.0, 1.0])), dh(jnp.asarray([0.0, 1.0]))
    np.testing.assert_array_equal(H0, [[1, 0], [0, 0], [0, 1], [0, 0]])
    np.testing.assert_allclose(H1.T, [[0, 0], [1, 0], [0, 0], [0, 1]], atol=1e-15)
    # partition of unity of the value functions
    np.testing.assert_allclose(np.asarray(hermite(jnp.asarray(XI)))[[0, 2]].sum(0), 1.0, atol=1e-15)


def test_rows_interpolate_nodal_coordinates():
    """At the nodes, (u0, v0, w0, phi) and (v0', -w0') equal the nodal (u, v, w, theta_x)
    and (theta_z, theta_y): the sign conventions of the element."""
    d = jnp.asarray(np.random.default_rng(0).normal(size=N_ELEM_DOF))
    S0, S1, _ = ROWS_AT(jnp.asarray([0.0, 1.0]), L_E)
    for k, node in enumerate((d[:6], d[6:])):
        u, v, w, tx, ty, tz = node
        np.testing.assert_allclose(S0[k] @ d, [u, v, w, tx], atol=1e-15)
        np.testing.assert_allclose(S1[k][1] @ d, tz, atol=1e-14)  # theta_z = v0'
        np.testing.assert_allclose(-(S1[k][2] @ d), ty, atol=1e-14)  # theta_y = -w0'


def test_rows_reproduce_cubics_and_lines_exactly():
    """Any cubic v0, w0 and linear u0, phi are represented exactly from their nodal values
    and slopes: values, first and second x-derivatives all along the element."""
    rng = np.random.default_rng(1)
    cv, cw = rng.normal(size=4), rng.normal(size=4)  # cubic coefficients in x
    cu, cp = rng.normal(size=2), rng.normal(size=2)  # linear
    P = np.polynomial.polynomial
    poly = lambda c, x, m=0: P.polyval(x, P.polyder(c, m)) if m else P.polyval(x, c)
    d = []
    for x in (0.0, L_E):
        d += [poly(cu, x), poly(cv, x), poly(cw, x), poly(cp, x)]
        d += [-poly(cw, x, 1), poly(cv, x, 1)]
    d = jnp.asarray(d)
    S0, S1, S2 = ROWS_AT(jnp.asarray(XI), L_E)
    x = XI * L_E
    # round-off of O(1) sums: 1e-14 relative; second derivatives carry 1/l^2 ~ 7
    np.testing.assert_allclose(
        S0 @ d, np.stack([poly(c, x) for c in (cu, cv, cw, cp)], 1), atol=1e-14
    )
    np.testing.assert_allclose((S1 @ d)[:, 1], poly(cv, x, 1), atol=1e-13)
    np.testing.assert_allclose((S1 @ d)[:, 2], poly(cw, x, 1), atol=1e-13)
    np.testing.assert_allclose((S1 @ d)[:, 0], cu[1], atol=1e-13)
    np.testing.assert_allclose((S2 @ d)[:, 1], poly(cv, x, 2), atol=1e-12)
    np.testing.assert_allclose((S2 @ d)[:, 2], poly(cw, x, 2), atol=1e-12)
    np.testing.assert_allclose((S2 @ d)[:, [0, 3]], 0.0, atol=1e-12)


@pytest.mark.parametrize("length", [1.0, L_E, 4.2])
def test_derivative_rows_equal_autodiff(length):
    """The closed-form S', S'' equal d/dx of the value rows by autodiff (x = xi l)."""
    f = lambda xi: centerline_rows(xi, length)
    d1 = jax.vmap(jax.jacfwd(f))(jnp.asarray(XI)) / length
    d2 = jax.vmap(jax.jacfwd(jax.jacfwd(f)))(jnp.asarray(XI)) / length**2
    S0, S1, S2 = ROWS_AT(jnp.asarray(XI), length)
    np.testing.assert_allclose(S0, jax.vmap(f)(jnp.asarray(XI)), rtol=0, atol=1e-15)
    np.testing.assert_allclose(S1, d1, rtol=0, atol=1e-14)
    np.testing.assert_allclose(S2, d2, rtol=0, atol=1e-13)
    # u0 and phi are linear: no curvature rows
    assert np.all(S2[:, [0, 3]] == 0.0)
