"""Stiffness and statics: K_f is the Hessian of the strain energy and equals the classical
closed-form element matrices; with the consistent loads of `point_force` and
`gravity_force` it reproduces the exact static solutions of cantilevers and simply
supported beams (cubic Hermite elements are nodally exact for Euler-Bernoulli statics, and
exact everywhere when the exact deflection is cubic per element)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import fat_beam, fat_section, rel_err

from jflex.fem import Beam, BeamSection
from jflex.fem.kinematics import N_SECTION_POINTS as NS

# A unit-scaled section (E I ~ 1) with Iy != Iz and J != Iy + Iz, so that swapping bending
# planes or using the polar moment for torsion is seen.
SEC = BeamSection(E=3.0, G=1.2, rho=1.0, A=2.0, Iy=0.4, Iz=0.7, J=0.9)
E, G, A, IY, IZ, J = (float(getattr(SEC, k)) for k in ("E", "G", "A", "Iy", "Iz", "J"))
LENGTH = 1.7
FRACTIONS = (1.0, 0.43, 0.5)  # load points: tip, inside an element, midspan
# Nodal values of the FE solution are exact in exact arithmetic; what is left is the
# round-off of a solve with cond(K) <= ~1e6 (n <= 7): 1e-12 relative (observed ~1e-14).
EXACT = 1e-12


@eqx.filter_jit
def _static_data(beam):
    """Everything a static check needs, in one compile per beam structure: K_f; the
    elastic generalized forces (nf, 3) of unit global forces along x, y, z at each of
    FRACTIONS and of unit gravity along x, y, z, at the undeformed state (A = I); the
    undeformed mass points X (P, 3) and their Jacobian N = d points / d q_f (P, 3, nf)."""
    q0, eye = jnp.zeros(beam.n_coords), jnp.eye(3)
    point = {
        f: jax.vmap(lambda F, f=f: beam.point_force(eye, F, q0, f)[6:], out_axes=1)(eye)
        for f in FRACTIONS
    }
    gravity = jax.vmap(lambda g: beam.gravity_force(eye, g, q0)[6:], out_axes=1)(eye)
    return beam.stiffness(), point, gravity, beam.points(q0), jax.jacfwd(beam.points)(q0)


class Static:
    """Numpy view of `_static_data` with a solver and centre-line sampling."""

    def __init__(self, beam):
        self.beam = beam
        K, point, gravity, X, N = jax.tree.map(np.asarray, _static_data(beam))
        self.K, self.point, self.gravity, self.X, self.N = K, point, gravity, X, N
        self.x_nodes = np.concatenate([[0.0], np.cumsum(beam.element_fractions)]) * LENGTH

    def solve(self, Q):
        return np.linalg.solve(self.K, Q)

    def nodal(self, q):
        return np.asarray(self.beam.nodal(jnp.asarray(q)))

    def centerline(self, q):
        """(x, displacement (k, 3)) at every Gauss point: the mean over the section points
        (their offsets cancel) of `points`, which is exactly linear in q_f here."""
        ne = self.beam.n_elements
        d = np.einsum("pia,a->pi", self.N, q).reshape(ne, -1, NS, 3).mean(2).reshape(-1, 3)
        return self.X.reshape(ne, -1, NS, 3).mean(2)[..., 0].ravel(), d


@eqx.filter_jit
def _energy_checks(beam, q):
    return jax.hessian(beam.strain_energy)(q), beam.strain_energy(q), beam.stiffness()


def test_stiffness_is_hessian_of_strain_energy():
    beam = fat_beam(3)
    q = jnp.asarray(np.random.default_rng(0).normal(size=beam.n_coords))
    H, U, K = _energy_checks(beam, q)
    assert rel_err(K, H) < 1e-13  # the same quadratic form, both exact: round-off only
    assert abs(float(U) - 0.5 * float(q @ K @ q)) < 1e-13 * abs(float(U))
    # symmetric to round-off (K is an autodiff Hessian: forward-over-reverse)
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-15 * np.abs(K).max())
    assert np.linalg.eigvalsh(np.asarray(K)).min() > 0  # the clamped root removes rigid modes
    # K_f depends on the elastic section only: not on the formulation, rotary inertia or rho
    other = fat_beam(3, formulation="linear", rotary_inertia=False, section=fat_section(rho=7.0))
    np.testing.assert_array_equal(_energy_checks(other, q)[2], K)


def test_kept_stiffness_is_the_assembled_one_with_its_derivative():
    """`Beam.with_stiffness` (what the integrators call before their time loop) keeps K_f
    assembled once: the same matrix, and the same derivative of q^T K_f q in the section's
    modulus through the kept matrix (built from the traced E) as through the assembly."""
    beam = fat_beam(3)
    q = jnp.asarray(np.random.default_rng(1).normal(size=beam.n_coords))
    assert beam.stiffness_matrix is None
    np.testing.assert_array_equal(beam.with_stiffness().stiffness(), beam.stiffness())

    def energy(E, keep):
        sec = eqx.tree_at(lambda s: s.E, beam.sections[0], E)
        b = eqx.tree_at(lambda b: b.sections, beam, (sec,))
        return q @ (b.with_stiffness() if keep else b).stiffness() @ q

    E = beam.sections[0].E
    g_kept, g_assembled = (jax.grad(energy)(E, keep) for keep in (True, False))
    assert float(g_assembled) != 0.0
    assert abs(float(g_kept - g_assembled)) <= 1e-14 * abs(float(g_assembled))


def _classical_element(le, sec):
    """Closed-form 12x12 stiffness (Przemieniecki, Theory of Matrix Structural Analysis) in
    the dof order [u v w tx ty tz]_a [u v w tx ty tz]_b, with theta_z = v', theta_y = -w'."""
    e, g, a_, iy, iz, j = (float(getattr(sec, k)) for k in ("E", "G", "A", "Iy", "Iz", "J"))
    k = np.zeros((12, 12))
    k[np.ix_([0, 6], [0, 6])] = e * a_ / le * np.array([[1, -1], [-1, 1]])
    k[np.ix_([3, 9], [3, 9])] = g * j / le * np.array([[1, -1], [-1, 1]])
    a, b, c, d = 12 / le**3, 6 / le**2, 4 / le, 2 / le
    # x-y plane: (v_a, tz_a, v_b, tz_b), E Iz
    k[np.ix_([1, 5, 7, 11], [1, 5, 7, 11])] = (
        e * iz * np.array([[a, b, -a, b], [b, c, -b, d], [-a, -b, a, -b], [b, d, -b, c]])
    )
    # x-z plane: (w_a, ty_a, w_b, ty_b), E Iy; theta_y = -w' flips the w-theta couplings
    k[np.ix_([2, 4, 8, 10], [2, 4, 8, 10])] = (
        e * iy * np.array([[a, -b, -a, -b], [-b, c, b, d], [-a, b, a, b], [-b, d, b, c]])
    )
    return k


def test_element_stiffness_equals_closed_form():
    other = BeamSection(E=5.0, G=2.0, rho=1.0, A=0.3, Iy=0.02, Iz=0.05, J=0.04)
    beam = Beam(
        LENGTH, [SEC, other], 3, section_of_element=[0, 1, 0], element_fractions=[0.2, 0.5, 0.3]
    )
    ke = np.asarray(eqx.filter_jit(lambda b: b.element_stiffness())(beam))
    for e, (fr, sec) in enumerate(zip(beam.element_fractions, [SEC, other, SEC], strict=True)):
        # entries span l^-3 .. l: compared to the largest of the matrix, round-off only
        assert rel_err(ke[e], _classical_element(fr * LENGTH, sec)) < 1e-13, e


@pytest.mark.parametrize("n", [1, 2, 5, 7])
def test_cantilever_tip_loads_exact(n):
    """Tip force along x, y, z (through `point_force`) and tip torque: the exact cubic /
    linear deflection curves, at the nodes and at the Gauss points inside the elements."""
    st = Static(Beam(LENGTH, SEC, n, formulation="linear"))
    P, T, L = 0.3, 0.2, LENGTH
    torque = np.zeros(6 * (n + 1))
    torque[6 * n + 3] = T  # moment about x at the tip node
    qs = st.solve(np.column_stack([P * st.point[1.0], torque[st.beam.kept]]))
    bend = lambda x, EI: P * x**2 * (3 * L - x) / (6 * EI)
    # inside the elements (centre line at the Gauss points)
    curves = [lambda x: P * x / (E * A), lambda x: bend(x, E * IZ), lambda x: bend(x, E * IY)]
    for col, exact in enumerate(curves):
        x, d = st.centerline(qs[:, col])
        assert rel_err(d[:, col], exact(x)) < EXACT, col
        assert np.abs(np.delete(d, col, axis=1)).max() < 1e-14 * np.abs(d[:, col]).max()
    # at the nodes: values and slopes with the element's sign conventions
    x = st.x_nodes
    assert rel_err(st.nodal(qs[:, 0])[:, 0], P * x / (E * A)) < EXACT
    qn = st.nodal(qs[:, 1])
    assert rel_err(qn[:, 1], bend(x, E * IZ)) < EXACT
    assert rel_err(qn[:, 5], P * x * (2 * L - x) / (2 * E * IZ)) < EXACT  # theta_z = v'
    qn = st.nodal(qs[:, 2])
    assert rel_err(qn[:, 2], bend(x, E * IY)) < EXACT
    assert rel_err(qn[:, 4], -P * x * (2 * L - x) / (2 * E * IY)) < EXACT  # theta_y = -w'
    assert rel_err(st.nodal(qs[:, 3])[:, 3], T * x / (G * J)) < EXACT  # GJ, not polar
    # the tip values in their textbook form
    tip = [st.nodal(qs[:, c])[-1, c] for c in range(3)] + [st.nodal(qs[:, 3])[-1, 3]]
    textbook = [P * L / (E * A), P * L**3 / (3 * E * IZ), P * L**3 / (3 * E * IY), T * L / (G * J)]
    np.testing.assert_allclose(tip, textbook, rtol=EXACT)


@pytest.mark.parametrize("n", [2, 5])
def test_cantilever_point_load_inside_element(n):
    """A transverse force between nodes (x = 0.43 L): nodal deflections and slopes exact."""
    st = Static(Beam(LENGTH, SEC, n, formulation="linear"))
    P, a, x = 0.5, 0.43 * LENGTH, st.x_nodes
    qn = st.nodal(st.solve(P * st.point[0.43][:, 1]))
    v = np.where(x <= a, x**2 * (3 * a - x), a**2 * (3 * x - a)) * P / (6 * E * IZ)
    dv = np.where(x <= a, x * (2 * a - x), a**2) * P / (2 * E * IZ)
    assert rel_err(qn[:, 1], v) < EXACT
    assert rel_err(qn[:, 5], dv) < EXACT


@pytest.mark.parametrize("n,rotary", [(1, True), (5, True), (5, False)])
def test_cantilever_under_gravity_exact_at_nodes(n, rotary):
    """Gravity load q = rho A g: w(x) = q x^2 (6 L^2 - 4 L x + x^2) / (24 E Iy) at the nodes
    (consistent load from `gravity_force`), for Rayleigh and Euler-Bernoulli sections."""
    st = Static(Beam(LENGTH, SEC, n, formulation="linear", rotary_inertia=rotary))
    L, x, load = LENGTH, st.x_nodes, float(SEC.rho * SEC.A) * 9.81
    shape = x**2 * (6 * L**2 - 4 * L * x + x**2) / 24
    slope = x * (3 * L**2 - 3 * L * x + x**2) / 6
    qn = st.nodal(st.solve(9.81 * st.gravity[:, 2]))  # g along +z
    assert rel_err(qn[:, 2], load * shape / (E * IY)) < EXACT
    assert rel_err(qn[:, 4], -load * slope / (E * IY)) < EXACT
    qn = st.nodal(st.solve(9.81 * st.gravity[:, 1]))  # g along +y
    assert rel_err(qn[:, 1], load * shape / (E * IZ)) < EXACT
    assert rel_err(qn[:, 5], load * slope / (E * IZ)) < EXACT
    qn = st.nodal(st.solve(9.81 * st.gravity[:, 0]))  # g along +x: u = q (L x - x^2/2) / EA
    assert rel_err(qn[:, 0], load * (L * x - x**2 / 2) / (E * A)) < EXACT


@pytest.mark.parametrize("n", [2, 3])
def test_simply_supported_beam_exact_at_nodes(n):
    """Pinned-pinned (chord) frame: central force and uniform load, nodally exact."""
    st = Static(Beam(LENGTH, SEC, n, reference="pinned-pinned", formulation="linear"))
    L, P, x = LENGTH, 0.4, st.x_nodes
    s = np.minimum(x, L - x)
    qn = st.nodal(st.solve(P * st.point[0.5][:, 1]))
    assert rel_err(qn[:, 1], P * s * (3 * L**2 - 4 * s**2) / (48 * E * IZ)) < EXACT
    load = float(SEC.rho * SEC.A)
    qn = st.nodal(st.solve(st.gravity[:, 1]))
    assert rel_err(qn[:, 1], load * x * (L**3 - 2 * L * x**2 + x**3) / (24 * E * IZ)) < EXACT
    assert rel_err(qn[:, 5], load * (L**3 - 6 * L * x**2 + 4 * x**3) / (24 * E * IZ)) < EXACT
    # the reference condition removes v, w at both ends and u, theta_x at the root
    assert np.all(qn[0, :4] == 0) and np.all(qn[-1, 1:3] == 0)


def test_tip_deflection_is_differentiable_in_parameters():
    """d(tip deflection)/dE and /dL through the whole chain (section, stiffness, load,
    solve, marker) equal the derivatives of P L^3 / (3 E Iz): parameters are traced."""

    def tip(e, length):
        sec = BeamSection(E=e, G=G, rho=1.0, A=A, Iy=IY, Iz=IZ, J=J)
        beam = Beam(length, sec, 2, formulation="linear")
        Q = beam.point_force(jnp.eye(3), jnp.asarray([0.0, 0.3, 0.0]), jnp.zeros(12), 1.0)
        return beam.displacement_at(jnp.linalg.solve(beam.stiffness(), Q[6:]), 1.0)[1]

    L, P = LENGTH, 0.3
    dE, dL = jax.jit(jax.grad(tip, argnums=(0, 1)))(E, L)
    assert abs(float(dE) / (-P * L**3 / (3 * E**2 * IZ)) - 1) < 1e-12
    assert abs(float(dL) / (P * L**2 / (E * IZ)) - 1) < 1e-12


@eqx.filter_jit
def _damping_and_parts(beam, q):
    return beam.damping(q), beam.inertia(q).M_ff, beam.stiffness()


def test_rayleigh_damping_matrix():
    """damping(q_f) = a M_ff(q_f) + b K_f, at a deformed state (M_ff depends on q_f)."""
    beam = fat_beam(2, damping_mass=0.3, damping_stiffness=0.02)
    q = jnp.asarray(0.2 * np.random.default_rng(4).normal(size=beam.n_coords))
    C, M, K = (np.asarray(a) for a in _damping_and_parts(beam, q))
    assert rel_err(C, 0.3 * M + 0.02 * K) < 1e-15
    undamped = fat_beam(2)
    assert np.all(np.asarray(_damping_and_parts(undamped, q)[0]) == 0)


@eqx.filter_jit
def _ratio(beam, q):
    return beam.stiffening_ratio(q)


def test_stiffening_ratio():
    """For u0 = c x and v0 = a x^2 (or w0): |1/2 int EA c v0'^2| / (1/2 int EI v0''^2) =
    EA c L^2 / (3 EI), whatever the amplitude a; zero without deflection."""
    beam = Beam(LENGTH, SEC, 3)
    x = np.concatenate([[0.0], np.cumsum(beam.element_fractions)]) * LENGTH
    c = 1e-3

    def q_of(a_v, a_w):
        qn = np.stack([c * x, a_v * x**2, a_w * x**2, 0 * x, -2 * a_w * x, 2 * a_v * x], 1)
        return jnp.asarray(qn.ravel()[beam.kept])

    for a_v, a_w, EI in [(0.01, 0.0, E * IZ), (1.0, 0.0, E * IZ), (0.0, -0.2, E * IY)]:
        # exact quadrature of polynomials: round-off only
        assert (
            abs(float(_ratio(beam, q_of(a_v, a_w))) / (E * A * c * LENGTH**2 / (3 * EI)) - 1)
            < 1e-13
        )
    assert float(_ratio(beam, q_of(0.0, 0.0))) == 0.0
