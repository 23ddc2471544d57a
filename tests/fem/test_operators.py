"""The precomputed element operators (jflex.fem.operators) against a second derivation:
autodiff of the point kinematics and of the strain energy they replace in the time loop,
and the textbook matrices of the 3D beam element (Przemieniecki's stiffness, the consistent
geometric stiffness of a unit axial force)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import THIN_SECTION, fat_section, rel_err, two_section_beam

from jflex._math import axis_angle, rot_123, skew, vee
from jflex.fem import Beam, kinematics
from jflex.fem.operators import BENDING
from jflex.fem.quadrature import gauss_legendre

THIN = THIN_SECTION


def _beam(rotary_inertia=True):
    return two_section_beam(rotary_inertia=rotary_inertia)


@pytest.mark.parametrize("rotary_inertia", [True, False])
def test_point_quadratics_reproduce_the_kinematics(rotary_inertia):
    """u_p(d) = X_p + L_p d + e_x (-1/2 d^T G_g d) equals point_position at a large random d
    for every mass point (the quadratic is exact, so only round-off may differ)."""
    beam = _beam(rotary_inertia)
    ops = eqx.filter_jit(lambda b: b.operators())(beam)
    xg, _ = gauss_legendre(beam.quadrature_order)
    d = jnp.asarray(0.3 * np.random.default_rng(3).normal(size=(beam.n_elements, 12)))
    secs = beam.element_sections()

    @jax.jit
    def reference(d):
        def element(de, le, xe, sec):
            yz, _ = kinematics.section_points(sec)
            at = lambda xi, p: kinematics.point_position(
                de, le, xe, 0.0, xi, p[0], p[1], nonlinear=True, rotary_inertia=rotary_inertia
            )
            return jax.vmap(lambda xi: jax.vmap(lambda p: at(xi, p))(yz))(jnp.asarray(xg))

        u = jax.vmap(element)(d, beam.element_lengths(), beam.element_starts(), secs)
        return u.reshape(beam.n_elements, -1, 3)

    short = -0.5 * jnp.einsum("ea,egab,eb->eg", d, ops.shortening, d)
    u = ops.positions + jnp.einsum("epia,ea->epi", ops.linear, d)
    u = u.at[..., 0].add(jnp.repeat(short, kinematics.N_SECTION_POINTS, axis=1))
    assert rel_err(u, reference(d)) < 1e-15
    # whole elements: G_e against the foreshortening integral at xi = 1
    whole = jax.vmap(lambda de, le: kinematics.partial_shortening(de, le, jnp.ones(())))(
        d, beam.element_lengths()
    )
    assert rel_err(-0.5 * jnp.einsum("ea,eab,eb->e", d, ops.element_shortening, d), whole) < 1e-14
    assert rel_err(ops.masses.reshape(-1), beam.point_masses()) == 0.0


def test_element_stiffness_is_the_strain_energy_hessian_and_przemieniecki():
    beam = _beam()
    K = eqx.filter_jit(lambda b: b.element_stiffness())(beam)
    hess = jax.vmap(lambda l, s: jax.hessian(beam._element_strain_energy)(jnp.zeros(12), l, s))
    assert rel_err(K, hess(beam.element_lengths(), beam.element_sections())) < 1e-14
    # the textbook 3D Euler-Bernoulli element (Przemieniecki 1968), coordinates
    # (u, v, w, theta_x, theta_y, theta_z) per node, for element 1 (the thin section)
    s, l = THIN, float(beam.element_lengths()[1])
    E, G = s.E, s.G
    ref = np.zeros((12, 12))

    def put(i, j, value):
        ref[i, j] = ref[j, i] = value

    for a, b, k in ((0, 6, E * s.A / l), (3, 9, G * s.J / l)):
        put(a, a, k), put(b, b, k), put(a, b, -k)
    # bending in x-y (v, theta_z: 1, 5, 7, 11) with Iz; in x-z (w, theta_y: 2, 4, 8, 10)
    # with Iy, where theta_y = -w' flips the sign of the coupling terms
    for (v1, t1, v2, t2), EI, sgn in (
        ((1, 5, 7, 11), E * s.Iz, 1.0),
        ((2, 4, 8, 10), E * s.Iy, -1.0),
    ):
        put(v1, v1, 12 * EI / l**3), put(v2, v2, 12 * EI / l**3), put(v1, v2, -12 * EI / l**3)
        put(v1, t1, sgn * 6 * EI / l**2), put(v1, t2, sgn * 6 * EI / l**2)
        put(v2, t1, -sgn * 6 * EI / l**2), put(v2, t2, -sgn * 6 * EI / l**2)
        put(t1, t1, 4 * EI / l), put(t2, t2, 4 * EI / l), put(t1, t2, 2 * EI / l)
    np.testing.assert_allclose(K[1], ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_element_shortening_is_the_consistent_geometric_stiffness():
    """G_e is the geometric stiffness of a unit axial force: (1 / 30 l) [36, 3l, -36, 3l;
    3l, 4l^2, -3l, -l^2; ...] in each bending plane (e.g. Cook et al., Concepts and
    Applications of Finite Element Analysis, eq. 18.3-7)."""
    beam = _beam()
    Ge = eqx.filter_jit(lambda b: b.operators().element_shortening)(beam)
    for e, l in enumerate(np.asarray(beam.element_lengths())):
        kg = np.array(
            [[36, 3 * l, -36, 3 * l], [3 * l, 4 * l**2, -3 * l, -(l**2)],
             [-36, -3 * l, 36, -3 * l], [3 * l, -(l**2), -3 * l, 4 * l**2]]
        ) / (30 * l)  # fmt: skip
        ref = np.zeros((12, 12))
        for idx, sgn in (((1, 5, 7, 11), 1.0), ((2, 4, 8, 10), -1.0)):
            flip = np.array([1.0, sgn, 1.0, sgn])  # theta_y = -w'
            ref[np.ix_(idx, idx)] = kg * np.outer(flip, flip)
        np.testing.assert_allclose(Ge[e], ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_the_foreshortening_acts_on_the_bending_coordinates_alone():
    """G_g and G_e are zero outside the rows and columns of BENDING (v'^2 + w'^2 involves
    no axial or twist coordinate), so their (8, 8) blocks give the same quadratic forms."""
    beam = _beam()
    ops = eqx.filter_jit(lambda b: b.operators())(beam)
    others = np.setdiff1d(np.arange(12), BENDING)
    for full, block in (
        (ops.shortening, ops.bending_shortening),
        (ops.element_shortening, ops.bending_element_shortening),
    ):
        full, block = np.asarray(full), np.asarray(block)
        assert np.all(full[..., others, :] == 0.0) and np.all(full[..., :, others] == 0.0)
        assert np.abs(full).max() > 0.0
        d = np.random.default_rng(5).normal(size=(full.shape[0], 12))
        lead = "eg" if full.ndim == 4 else "e"
        forms = np.einsum(f"ea,{lead}ab,eb->{lead}", d, full, d)
        db = d[:, BENDING]
        assert rel_err(np.einsum(f"ea,{lead}ab,eb->{lead}", db, block, db), forms) < 1e-14


def test_kept_operators_give_the_same_terms_and_gradients():
    """`with_constants` keeps operators and matrices that give the terms computed without
    them, and the gradients in the length and the modulus pass through them."""
    rng = np.random.default_rng(5)
    beam = _beam()
    q = jnp.asarray(0.2 * rng.normal(size=beam.n_coords))
    qd = jnp.asarray(rng.normal(size=beam.n_coords))
    omega = jnp.asarray(rng.normal(size=3))

    def scalar(length, E, keep):
        b = eqx.tree_at(lambda b: (b.length, b.sections[1].E), beam, (length, E))
        b = b.with_constants() if keep else b
        inert, qv = b.terms(omega, q, qd)
        return jnp.sum(inert.M_ff) + jnp.sum(qv) + b.elastic_force(q) @ q

    grad = jax.jit(jax.grad(scalar, argnums=(0, 1)), static_argnums=2)
    args = (jnp.asarray(1.3), jnp.asarray(1.5))
    kept, fresh = grad(*args, True), grad(*args, False)
    for a, b in zip(kept, fresh):
        assert rel_err(a, b) < 1e-14
    h = 1e-6
    for i, g in enumerate(fresh):
        up = [*args]
        dn = [*args]
        up[i], dn[i] = args[i] + h, args[i] - h
        fd = (scalar(*up, False) - scalar(*dn, False)) / (2 * h)
        assert abs(float(g) - float(fd)) < 1e-6 * max(1.0, abs(float(fd)))


def test_compact_rotation_helpers():
    """rot_123 is R_x R_y R_z (each by Rodrigues' formula); skew and vee are the cross
    product and its inverse."""
    rng = np.random.default_rng(2)
    theta, a, b = (jnp.asarray(rng.normal(size=3)) for _ in range(3))
    axes = jnp.eye(3)
    product = axis_angle(axes[0], theta[0]) @ axis_angle(axes[1], theta[1])
    product = product @ axis_angle(axes[2], theta[2])
    assert rel_err(rot_123(theta), product) < 1e-15
    assert rel_err(skew(a) @ b, jnp.cross(a, b)) < 1e-15
    assert rel_err(vee(skew(a)), a) < 1e-15
    m = jnp.asarray(rng.normal(size=(3, 3)))
    assert rel_err(vee(m), vee(0.5 * (m - m.T))) < 1e-15


def test_pieces_of_a_beam_with_a_section_per_element_keep_their_own():
    """A piece of :meth:`Beam.split` holds all of the parent's sections but uses only its
    own elements': its element matrices are the parent's for those elements, and a body on
    two frames has the beam's mass (a section left unused by a beam is ignored too)."""
    from jflex.mbs import FlexibleBody

    sections = [fat_section(E=1.0 + i, rho=1.0 + 0.5 * i) for i in range(4)]
    beam = Beam(1.3, sections, 4, element_fractions=[0.3, 0.2, 0.25, 0.25])
    K = beam.element_stiffness()
    for piece, (a, b) in zip(beam.split(2), ((0, 2), (2, 4))):
        np.testing.assert_array_equal(piece.element_sections().E, [1.0 + i for i in range(a, b)])
        assert rel_err(piece.element_stiffness(), K[a:b]) < 1e-14
        assert (
            rel_err(piece.with_constants().operators().masses, beam.operators().masses[a:b]) < 1e-15
        )
    body = FlexibleBody("b", beam, frames=2).with_constants()
    mass = eqx.filter_jit(lambda b: b.inertia(jnp.zeros(b.n_coords)).mass)(body)
    assert rel_err(mass, beam.mass()) < 1e-15
    unused = Beam(1.3, [sections[1], sections[2]], 1, section_of_element=[0])
    assert rel_err(unused.mass(), Beam(1.3, sections[1], 1).mass()) == 0.0
    assert unused.element_stiffness().shape == (1, 12, 12)
