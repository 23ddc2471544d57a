"""BeamSection: defaults, closed-form sections, and that its fields are JAX leaves."""

import jax
import jax.numpy as jnp
import numpy as np

from jflex.fem import BeamSection


def test_defaults_and_derived():
    s = BeamSection(E=7e10, G=2.7e10, rho=3000.0, A=4e-4, Iy=2e-7)
    assert float(s.Iz) == 2e-7  # Iz defaults to Iy
    assert float(s.J) == 4e-7  # J defaults to Iy + Iz (polar moment)
    s = BeamSection(E=7e10, G=2.7e10, rho=3000.0, A=4e-4, Iy=2e-7, Iz=3e-7)
    assert float(s.J) == 5e-7
    assert float(s.EA) == 7e10 * 4e-4
    assert float(s.mass_per_length) == 3000.0 * 4e-4
    s = BeamSection(E=1.0, G=1.0, rho=1.0, A=1.0, Iy=2.0, Iz=3.0, J=0.5)
    assert (float(s.Iy), float(s.Iz), float(s.J)) == (2.0, 3.0, 0.5)


def test_rectangle():
    b, h = 0.02, 0.05
    s = BeamSection.rectangle(b, h, E=2e11, rho=7850.0, nu=0.3)
    assert np.isclose(float(s.A), b * h, rtol=1e-15)
    assert np.isclose(float(s.Iy), b * h**3 / 12, rtol=1e-15)  # int z^2 dA, z along h
    assert np.isclose(float(s.Iz), h * b**3 / 12, rtol=1e-15)
    assert np.isclose(float(s.G), 2e11 / 2.6, rtol=1e-15)
    # Saint-Venant torsion constant of a square: 0.1406 a^4 (Roark, Table 10.7: beta = 0.141);
    # the series approximation used is within 0.2 %
    sq = BeamSection.rectangle(0.1, 0.1, E=1.0, rho=1.0)
    assert abs(float(sq.J) / 0.1**4 - 0.1406) < 0.0003
    # very thin strip: J -> b t^3 / 3 (thin-walled limit), to O(t / b)
    strip = BeamSection.rectangle(1.0, 1e-3, E=1.0, rho=1.0)
    assert abs(float(strip.J) / (1e-9 / 3) - 1.0) < 1e-3


def test_circle():
    d = 0.03
    s = BeamSection.circle(d, E=7e10, rho=2700.0, G=2.6e10)
    assert np.isclose(float(s.A), np.pi * d**2 / 4, rtol=1e-15)
    assert np.isclose(float(s.Iy), np.pi * d**4 / 64, rtol=1e-15)
    assert float(s.Iy) == float(s.Iz)
    assert np.isclose(float(s.J), np.pi * d**4 / 32, rtol=1e-15)  # exact for a circle
    assert float(s.G) == 2.6e10


def test_fields_are_leaves_and_differentiable():
    s = BeamSection(E=2.0, G=1.0, rho=3.0, A=0.5, Iy=0.1, Iz=0.2, J=0.3)
    leaves = jax.tree.leaves(s)
    assert len(leaves) == 7 and all(isinstance(x, jax.Array) for x in leaves)
    assert all(x.dtype == jnp.float64 for x in leaves)
    # a batch of sections is a section with batched fields (vmap-able)
    batch = jax.tree.map(lambda *x: jnp.stack(x), s, s, s)
    ea = jax.vmap(lambda sec: sec.EA)(batch)
    np.testing.assert_array_equal(ea, [1.0, 1.0, 1.0])
    # gradients flow through the fields
    g = jax.grad(lambda sec: sec.E * sec.A + sec.rho)(s)
    assert (float(g.E), float(g.A), float(g.rho), float(g.Iy)) == (0.5, 2.0, 1.0, 0.0)
