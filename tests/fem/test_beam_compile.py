"""The beam is vectorised over elements (vmap == an explicit Python loop) and its parameter
values are traced leaves: new values never recompile, new structure does."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from helpers import fat_beam, fat_section, points, points_loop, rel_err

from jflex.fem import Beam, BeamSection


def _stepped_beam(formulation="nonlinear"):
    thin = BeamSection(E=1.5, G=0.7, rho=2.0, A=0.3, Iy=0.01, Iz=0.02, J=0.025)
    return Beam(
        1.3,
        [fat_section(), thin],
        3,
        section_of_element=[0, 1, 0],
        element_fractions=[0.3, 0.45, 0.25],
        formulation=formulation,
    )


def test_points_vmapped_equal_python_loop():
    """`points` (vmapped over elements, cumulative foreshortening by cumsum) equals the
    element-by-element loop of tests/helpers.py, for unequal elements of two sections."""
    for formulation in ("nonlinear", "linear"):
        beam = _stepped_beam(formulation)
        q = jnp.asarray(0.2 * np.random.default_rng(0).normal(size=beam.n_coords))
        loop = points_loop(beam, beam.nodal(q))
        # same arithmetic in another order: round-off of O(1) positions
        assert rel_err(points(beam, q), loop) < 1e-14


@eqx.filter_jit
def _elastic_vmapped(beam, q):
    return beam.strain_energy(q), beam.element_stiffness(), beam.stiffness()


@eqx.filter_jit
def _elastic_loop(beam, q):
    """Strain energy and element stiffnesses element by element, and K_f assembled by
    explicit index arithmetic."""
    d = beam.element_dofs(q)
    U, ke = 0.0, []
    for e in range(beam.n_elements):
        le = beam.length * beam.element_fractions[e]
        sec = beam.sections[beam.section_of_element[e]]
        U = U + beam._element_strain_energy(d[e], le, sec)
        ke.append(jax.hessian(beam._element_strain_energy)(jnp.zeros(12), le, sec))
    return U, jnp.stack(ke)


def test_elastic_terms_vmapped_equal_python_loop():
    beam = _stepped_beam()
    q = jnp.asarray(np.random.default_rng(1).normal(size=beam.n_coords))
    U, ke, K = _elastic_vmapped(beam, q)
    U_loop, ke_loop = _elastic_loop(beam, q)
    assert abs(float(U) / float(U_loop) - 1) < 1e-14
    assert rel_err(ke, ke_loop) < 1e-14
    n = 6 * beam.n_nodes
    K_full = np.zeros((n, n))
    for e in range(beam.n_elements):
        K_full[6 * e : 6 * e + 12, 6 * e : 6 * e + 12] += np.asarray(ke_loop[e])
    assert rel_err(K, K_full[np.ix_(beam.kept, beam.kept)]) < 1e-14


def test_new_parameter_values_do_not_recompile():
    traces = []

    @eqx.filter_jit
    def f(beam, q):
        traces.append(1)  # runs only while tracing
        return beam.strain_energy(q), beam.mass(), beam.points(q)

    beam = fat_beam(2)
    q = jnp.asarray(0.1 * np.random.default_rng(2).normal(size=beam.n_coords))
    U0, m0, p0 = f(beam, q)
    # (a strongly typed float64, like the fields BeamSection makes)
    stiffer = eqx.tree_at(
        lambda b: (b.sections[0].E, b.sections[0].G),
        beam,
        (2 * beam.sections[0].E, jnp.asarray(1.8, dtype=float)),
    )
    longer = fat_beam(2, length=2.6)
    denser = fat_beam(2, section=fat_section(rho=3.3, A=0.9, Iy=0.04))
    U1, m1, _ = f(stiffer, q)
    _, m2, p2 = f(longer, q)
    U3, m3, _ = f(denser, q)
    assert len(traces) == 1
    # ... and the new values are used, not baked in
    assert abs(float(U1) / float(U0) - 2.0) < 1e-14  # E and G doubled
    assert abs(float(m2) / float(m0) - 2.0) < 1e-14
    assert abs(float(m3) / float(m0) - 3.3 * 0.9 / (1.1 * 0.7)) < 1e-14
    assert float(p2[:, 0].max()) > 1.3
    # a new structure retraces
    f(fat_beam(3), jnp.zeros(18))
    assert len(traces) == 2
    f(fat_beam(2, formulation="linear"), q)
    assert len(traces) == 3
    f(fat_beam(2, rotary_inertia=False), q)
    assert len(traces) == 4
    # plain jax.jit works too: every field that is not static is an array leaf
    assert all(isinstance(x, jax.Array) for x in jax.tree.leaves(beam))
    np.testing.assert_allclose(jax.jit(lambda b: b.mass())(denser), m3, rtol=1e-15)


def test_vmap_over_parameter_batches():
    """A batch of beams (stacked parameter leaves, same structure) vmaps like a loop."""
    E = jnp.asarray([1.0, 2.0, 5.0])
    rho = jnp.asarray([0.5, 1.1, 3.0])
    make = lambda e, r: eqx.tree_at(
        lambda b: (b.sections[0].E, b.sections[0].rho), fat_beam(2), (e, r)
    )
    q = jnp.asarray(0.1 * np.random.default_rng(3).normal(size=12))
    single = lambda e, r: (make(e, r).strain_energy(q), make(e, r).mass())
    U, m = jax.jit(jax.vmap(single))(E, rho)
    for k in range(3):
        Uk, mk = jax.jit(single)(E[k], rho[k])
        np.testing.assert_allclose(U[k], Uk, rtol=1e-14)
        np.testing.assert_allclose(m[k], mk, rtol=1e-14)
    assert len(set(np.asarray(U).tolist())) == 3 and len(set(np.asarray(m).tolist())) == 3
