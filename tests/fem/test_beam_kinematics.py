"""Kinematics of the beam: rigid inertia of the undeformed beam, rigid nodal motions give
rigid displacement fields, foreshortening of prescribed shapes equals its analytic integral
across element boundaries, markers, and the reference conditions' bookkeeping."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import fat_beam, fat_section, inertia0, points, points_loop, rel_err

from jflex._math import rot_123, rotvec, skew
from jflex.fem import Beam, BeamSection
from jflex.fem.kinematics import N_SECTION_POINTS as NS

FRACTIONS = (0.0, 0.1, 0.23, 0.5, 0.61, 0.77, 0.9, 1.0)  # nodes and points inside elements


def _q_from_nodal(beam, qn):
    qn = np.asarray(qn, dtype=float)
    assert np.all(np.delete(qn.ravel(), beam.kept) == 0), "not admissible for the reference"
    return jnp.asarray(qn.ravel()[beam.kept])


def _node_x(beam):
    return np.concatenate([[0.0], np.cumsum(beam.element_fractions)]) * float(beam.length)


@eqx.filter_jit
def _markers(beam, q, fractions):
    """(u_P, theta_P, A_P) at static fractions: positions (k, 3), rotations, frames; and
    the accumulated shortening before each element."""
    frames = [beam.marker_frame(q, f) for f in fractions]
    u, A = jnp.stack([f[0] for f in frames]), jnp.stack([f[1] for f in frames])
    r = jnp.stack([beam.rotation_at(q, f) for f in fractions])
    return u, r, A, beam.shortening_before(q)


# ---------------------------------------------------------------- rigid inertia
def _rigid_inertia(beam):
    """Mass, first moment and inertia tensor about the root of the straight beam, exact:
    sections of area A and second moments Iy, Iz on [x0, x0 + le], element by element."""
    m, S, Jt = 0.0, np.zeros(3), np.zeros((3, 3))
    x0 = 0.0
    for fr, k in zip(beam.element_fractions, beam.section_of_element, strict=True):
        s = beam.sections[k]
        rho, A, Iy, Iz = (float(getattr(s, a)) for a in ("rho", "A", "Iy", "Iz"))
        le = fr * float(beam.length)
        x1 = x0 + le
        m += rho * A * le
        S[0] += rho * A * (x1**2 - x0**2) / 2
        x2 = rho * A * (x1**3 - x0**3) / 3  # int rho A x^2 dx
        Jt += np.diag([rho * (Iy + Iz) * le, x2 + rho * Iy * le, x2 + rho * Iz * le])
        x0 = x1
    return m, S, Jt


@pytest.mark.parametrize("n,rotary", [(3, True), (1, False)])
def test_undeformed_mass_and_inertia_exact(n, rotary):
    """rho A L, centre of mass L / 2, and the inertia tensor about the root: Ixx = rho L
    (Iy + Iz), Iyy = rho A L^3 / 3 + rho Iy L, Izz = rho A L^3 / 3 + rho Iz L (EB: the
    same, the section points stay). Exact to round-off (1e-14)."""
    beam = fat_beam(n, rotary_inertia=rotary)
    I0 = inertia0(beam)
    L, s = 1.3, fat_section()
    rho, A, Iy, Iz = (float(getattr(s, a)) for a in ("rho", "A", "Iy", "Iz"))
    assert abs(float(I0.mass) / (rho * A * L) - 1) < 1e-14
    assert abs(float(beam.mass()) / (rho * A * L) - 1) < 1e-14
    np.testing.assert_allclose(I0.first_moment / I0.mass, [L / 2, 0, 0], rtol=1e-14, atol=1e-15)
    bend = rho * A * L**3 / 3
    ref = np.diag([rho * L * (Iy + Iz), bend + rho * Iy * L, bend + rho * Iz * L])
    assert rel_err(I0.inertia, ref) < 1e-14
    # coupling integrals: Nbar and M_tf are the rigid-body/elastic couplings, finite
    assert I0.Nbar.shape == (3, beam.n_coords) and I0.M_tf.shape == (3, beam.n_coords)


def test_undeformed_inertia_of_stepped_beam():
    """Several sections and unequal elements: every element's own section and length."""
    thin = BeamSection(E=1.0, G=1.0, rho=2.0, A=0.1, Iy=0.002, Iz=0.001, J=0.003)
    beam = Beam(
        2.0,
        [fat_section(), thin],
        3,
        section_of_element=[1, 0, 1],
        element_fractions=[0.5, 0.2, 0.3],
    )
    I0 = inertia0(beam)
    m, S, Jt = _rigid_inertia(beam)
    assert abs(float(I0.mass) / m - 1) < 1e-14
    assert rel_err(I0.first_moment, S) < 1e-14
    assert rel_err(I0.inertia, Jt) < 1e-14


# ---------------------------------------------------------------- rigid motions
def _rigid_nodal(beam, alpha, c):
    """Nodal field of the small rigid motion c + alpha x X: node displacement
    c + alpha x (x, 0, 0) and nodal rotations alpha (all nodes, no reference condition)."""
    X = np.stack([_node_x(beam), np.zeros(beam.n_nodes), np.zeros(beam.n_nodes)], 1)
    return np.concatenate([c + np.cross(alpha, X), np.tile(alpha, (beam.n_nodes, 1))], 1)


@pytest.mark.parametrize("seed", [0, 1])
def test_rigid_nodal_motion_gives_rigid_field(seed):
    """Linear formulation, Rayleigh sections: every mass point (section offsets included)
    moves by exactly c + alpha x X, for any axis, element interiors included."""
    rng = np.random.default_rng(seed)
    alpha, c = rng.normal(size=3), rng.normal(size=3)
    beam = fat_beam(3, formulation="linear", rotary_inertia=True)
    X = np.asarray(points_loop(beam, np.zeros((beam.n_nodes, 6))))
    u = np.asarray(points_loop(beam, _rigid_nodal(beam, alpha, c))) - X
    # the field is linear in the nodal values: round-off of O(1) numbers only
    assert rel_err(u, c + np.cross(alpha, X)) < 1e-14
    # Euler-Bernoulli drops the sections' tilt: only the centre line stays rigid
    eb = fat_beam(3, formulation="linear", rotary_inertia=False)
    u_eb = np.asarray(points_loop(eb, _rigid_nodal(eb, alpha, c))) - X
    mean = lambda p: p.reshape(-1, NS, 3).mean(1)
    assert rel_err(mean(u_eb), mean(c + np.cross(alpha, X))) < 1e-14
    assert rel_err(u_eb, c + np.cross(alpha, X)) > 1e-3  # control: the sections differ


@pytest.mark.parametrize("axis", [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.3, -0.5, 0.8)])
def test_foreshortening_is_second_order_of_a_rigid_rotation(axis):
    """Nonlinear formulation, small rotation alpha about an axis through the root: the
    centre line's axial displacement u0 + u_s = -(alpha_y^2 + alpha_z^2) x / 2 equals that
    of the exact rotation R(alpha) to O(alpha^4) in every element: the foreshortening is
    accumulated correctly over the elements."""
    beam = fat_beam(3, formulation="nonlinear")
    alpha = 1e-2 * np.asarray(axis) / np.linalg.norm(axis)
    X = np.asarray(points_loop(beam, np.zeros((beam.n_nodes, 6))))
    u = np.asarray(points_loop(beam, _rigid_nodal(beam, alpha, np.zeros(3)))) - X
    u_c = u.reshape(-1, NS, 3).mean(1)  # centre line at the Gauss points
    x = X.reshape(-1, NS, 3).mean(1)[:, 0]
    exact = (np.asarray(rotvec(jnp.asarray(alpha))) @ np.stack([x, 0 * x, 0 * x]))[0] - x
    second = -(alpha[1] ** 2 + alpha[2] ** 2) * x / 2
    # u is a difference of positions O(1): round-off 1e-15 absolute (u_s itself ~1e-4)
    np.testing.assert_allclose(u_c[:, 0], second, rtol=0, atol=1e-15)
    assert np.abs(u_c[:, 0] - exact).max() <= np.linalg.norm(alpha) ** 4 * x.max()
    if alpha[1] ** 2 + alpha[2] ** 2 > 0:
        assert np.abs(second).max() > 1e3 * np.linalg.norm(alpha) ** 4 * x.max()


# ---------------------------------------------------------------- foreshortening
SHAPES = {
    # name: (v coefficients, w coefficients) of polynomials in x (powers 0..3)
    "v quadratic": ([0, 0, 0.2, 0], [0, 0, 0, 0]),
    "w quadratic": ([0, 0, 0, 0], [0, 0, -0.3, 0]),
    "cubic, both planes": ([0, 0, 0.1, 0.05], [0, 0, 0.15, -0.08]),
}


def _shape_nodal(beam, cv, cw, twist=0.0, axial=0.0):
    """Nodal values of v(x), w(x) (exactly representable: cubic), linear twist and
    stretch, with theta_z = v', theta_y = -w', theta_x = twist x."""
    P = np.polynomial.polynomial
    x = _node_x(beam)
    v, w, dv, dw = (
        P.polyval(x, cv),
        P.polyval(x, cw),
        P.polyval(x, P.polyder(cv)),
        P.polyval(x, P.polyder(cw)),
    )
    return np.stack([axial * x, v, w, twist * x, -dw, dv], 1)


def _shortening(x, cv, cw):
    """u_s(x) = -1/2 int_0^x (v'^2 + w'^2) ds, exactly, by polynomial algebra."""
    P = np.polynomial.polynomial
    dv, dw = P.polyder(cv), P.polyder(cw)
    integrand = P.polyadd(P.polymul(dv, dv), P.polymul(dw, dw))
    return -0.5 * P.polyval(x, P.polyint(integrand))


@pytest.mark.parametrize("name", SHAPES)
def test_foreshortening_of_prescribed_shapes(name):
    """u_s of a cubic deflected shape equals its analytic integral at nodes, at points
    inside the elements (markers) and at every Gauss point (`points`), across unequal
    elements; the elastic transverse displacements are reproduced exactly."""
    cv, cw = SHAPES[name]
    beam = fat_beam(3, formulation="nonlinear")
    q = _q_from_nodal(beam, _shape_nodal(beam, cv, cw))
    P = np.polynomial.polynomial
    x = np.asarray(FRACTIONS) * 1.3
    u, r, _, before = (np.asarray(a) for a in _markers(beam, q, FRACTIONS))
    # round-off of sums of O(0.1) numbers: 1e-14 of the largest value
    assert rel_err(u[:, 0] - x, _shortening(x, cv, cw)) < 1e-13
    assert rel_err(u[:, 1:], np.stack([P.polyval(x, cv), P.polyval(x, cw)], 1)) < 1e-14
    # at the Gauss points, from the mass points (section means: the tilts cancel)
    X = np.asarray(points(beam, jnp.zeros(beam.n_coords))).reshape(-1, NS, 3).mean(1)
    ug = np.asarray(points(beam, q)).reshape(-1, NS, 3).mean(1) - X
    assert rel_err(ug[:, 0], _shortening(X[:, 0], cv, cw)) < 1e-13
    # accumulated shortening of the preceding elements (paper Fig. 2)
    starts = _node_x(beam)[:-1]
    assert rel_err(before[1:], _shortening(starts, cv, cw)[1:]) < 1e-13
    assert before[0] == 0.0


# ---------------------------------------------------------------- markers
def test_marker_rotations_and_frames():
    """rotation_at = (phi, -w', v') at nodes and inside elements; marker_frame gives
    rot_123 of it, orthonormal, whose x-axis is the deformed centre line's tangent and
    y-axis the deformed section's y direction, to first order."""
    cv, cw, twist = [0, 0, 0.1, 0.05], [0, 0, 0.15, -0.08], 0.07
    beam = fat_beam(3, formulation="nonlinear")
    q = _q_from_nodal(beam, _shape_nodal(beam, cv, cw, twist=twist, axial=0.01))
    u, r, A, _ = (np.asarray(a) for a in _markers(beam, q, FRACTIONS))
    P = np.polynomial.polynomial
    x = np.asarray(FRACTIONS) * 1.3
    dv, dw = P.polyval(x, P.polyder(cv)), P.polyval(x, P.polyder(cw))
    assert rel_err(r, np.stack([twist * x, -dw, dv], 1)) < 1e-14
    for k in range(len(x)):
        np.testing.assert_allclose(A[k], np.asarray(rot_123(jnp.asarray(r[k]))), atol=1e-15)
        np.testing.assert_allclose(A[k].T @ A[k], np.eye(3), atol=1e-15)
        assert abs(np.linalg.det(A[k]) - 1) < 1e-14
        # first order in theta: A = I + skew(theta) + O(theta^2); columns (1, v', w') and
        # (-v', 1, phi): the tangent and the section's y direction
        second = 2 * np.abs(r[k]).max() ** 2
        np.testing.assert_allclose(
            A[k], np.eye(3) + np.asarray(skew(jnp.asarray(r[k]))), atol=second
        )
        np.testing.assert_allclose(A[k][:, 0], [1, dv[k], dw[k]], atol=second)
        np.testing.assert_allclose(A[k][:, 1], [-dv[k], 1, twist * x[k]], atol=second)


def test_locate():
    beam = Beam(2.0, fat_section(), 3, element_fractions=[0.2, 0.5, 0.3])
    assert beam.locate(0.0) == (0, 0.0)
    assert beam.locate(1.0) == (2, 1.0)
    e, xi = beam.locate(0.45)
    assert e == 1 and abs(xi - 0.5) < 1e-14
    e, xi = beam.locate(0.2)  # a node belongs to the element that starts there
    assert e == 1 and abs(xi) < 1e-14
    e, xi = beam.locate(0.85)
    assert e == 2 and abs(xi - 0.5) < 1e-14


# ---------------------------------------------------------------- reference conditions
def test_reference_conditions_keep_the_right_coordinates():
    n = 3
    cf = Beam(1.0, fat_section(), n, reference="clamped-free")
    pp = Beam(1.0, fat_section(), n, reference="pinned-pinned")
    assert cf.n_coords == 6 * n and pp.n_coords == 6 * (n + 1) - 6
    np.testing.assert_array_equal(cf.kept, np.arange(6, 6 * (n + 1)))
    removed = sorted(set(range(6 * (n + 1))) - set(pp.kept.tolist()))
    assert removed == [0, 1, 2, 3, 6 * n + 1, 6 * n + 2]  # u v w theta_x at root, v w at tip
    q = jnp.arange(1.0, pp.n_coords + 1.0)
    qn = np.asarray(pp.nodal(q))
    assert np.all(qn[0, :4] == 0) and np.all(qn[-1, 1:3] == 0)
    np.testing.assert_array_equal(qn.ravel()[pp.kept], q)  # nodal() inverts kept
    assert np.all(np.asarray(cf.nodal(jnp.ones(cf.n_coords)))[0] == 0)


def test_point_masses_and_section_points():
    """Mass points: Gauss weights times rho A l, split over 3 section points (a cos t,
    b sin t), t = 0, 2 pi / 3, 4 pi / 3, with a^2 = 2 Iz / A, b^2 = 2 Iy / A: the rule
    integrates 1, y, z, y^2, z^2 and yz exactly (A, 0, 0, Iz, Iy, 0), all that the
    inertia terms take from a section (they are quadratic in the point's (y, z))."""
    beam = fat_beam(3)
    w = np.asarray(beam.point_masses())
    X = np.asarray(points(beam, jnp.zeros(beam.n_coords)))
    s = fat_section()
    assert w.shape == (3 * 6 * NS,) and np.all(w > 0)
    assert abs(w.sum() / float(s.rho * s.A * 1.3) - 1) < 1e-14
    rho = float(s.rho)
    np.testing.assert_allclose(w @ X[:, 1] ** 2, rho * float(s.Iz) * 1.3, rtol=1e-14)
    np.testing.assert_allclose(w @ X[:, 2] ** 2, rho * float(s.Iy) * 1.3, rtol=1e-14)
    scale = float(s.rho * s.A * 1.3) * np.abs(X[:, 1:]).max() ** 2
    np.testing.assert_allclose(w @ (X[:, 1] * X[:, 2]), 0.0, atol=1e-15 * scale)  # principal
    for k in (1, 2):  # the section's centroid: the offsets cancel at every Gauss point
        per_gauss = (w * X[:, k]).reshape(-1, NS).sum(1)
        assert np.abs(per_gauss).max() < 1e-15 * np.abs(w * X[:, k]).max() * NS
