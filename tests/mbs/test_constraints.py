"""Loop-closure constraints: joint equations, derivatives, assembly, checks, reactions."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from loops import bar, four_bar

import jflex
from jflex import mbs
from jflex._math import rotvec
from jflex.mbs import constraints

rng = np.random.default_rng(7)

MOTIONS = [
    mbs.Revolute("j", "a", "b", axis=(0.3, -0.5, 0.8)).motion,
    mbs.Prismatic("j", "a", "b", axis=(1.0, 2.0, -0.5)).motion,
    mbs.Cylindrical("j", "a", "b", axis=(0.0, 1.0, 1.0)).motion,
    mbs.Universal("j", "a", "b", axis1=(1, 0, 0), axis2=(0, 1, 0)).motion,
    mbs.Spherical("j", "a", "b").motion,
    mbs.Fixed("j", "a", "b").motion,
    mbs.Free("j", "a", "b").motion,
]


@pytest.mark.parametrize("motion", MOTIONS, ids=lambda m: m.kind)
def test_cut_joint_equations_vanish_exactly_on_the_joint_motion(motion):
    """A joint's constraint rows are zero on every relative pose its tree transform can
    produce, and they have full rank n_constraints = 6 - n_coords against general pose
    perturbations (so they remove exactly the directions the joint locks)."""
    assert motion.n_constraints == 6 - motion.n_coords
    for _ in range(3):
        q = jnp.asarray(rng.normal(size=motion.n_coords))
        r, A = motion.transform(q)
        np.testing.assert_allclose(motion.constraint(r, A), 0.0, atol=1e-14)

        def perturbed(d, r=r, A=A):
            return motion.constraint(r + d[:3], rotvec(d[3:]) @ A)

        G = jax.jacfwd(perturbed)(jnp.zeros(6))
        assert np.linalg.matrix_rank(np.asarray(G), tol=1e-9) == motion.n_constraints


def test_point_on_line_and_plane_equations():
    line = mbs.PointOnLine("s", "a", "b", axis=(0, 0, 2)).motion
    plane = mbs.PointOnPlane("p", "a", "b", normal=(0, 0, 1)).motion
    eye = jnp.eye(3)
    np.testing.assert_allclose(line.constraint(jnp.array([0.0, 0.0, 5.0]), eye), 0.0)
    np.testing.assert_allclose(
        jnp.linalg.norm(line.constraint(jnp.array([0.3, -0.4, 5.0]), eye)), 0.5, rtol=1e-14
    )
    np.testing.assert_allclose(plane.constraint(jnp.array([0.3, -0.4, 0.0]), eye), 0.0)
    np.testing.assert_allclose(plane.constraint(jnp.array([0.3, -0.4, 0.7]), eye), [0.7])
    with pytest.raises(NotImplementedError):
        line.transform(jnp.zeros(0))


def test_velocity_and_bias_match_finite_differences_along_a_path():
    """Along q(t) = q0 + v t + a t^2 / 2: dC/dt = C_q q' + C_t and
    d2C/dt2 = C_q a - gamma, by central differences of C itself (h = 1e-4: truncation
    ~1e-9, round-off ~1e-16 / h^2 = 1e-8)."""
    model = four_bar()
    q0, _ = model.initial_state()
    v = jnp.asarray(rng.normal(size=model.n_coords))
    a = jnp.asarray(rng.normal(size=model.n_coords))
    C = lambda t: constraints.constraint_residual(model, q0 + v * t + 0.5 * a * t**2, t)
    h = 1e-4
    dC = (C(h) - C(-h)) / (2 * h)
    d2C = (C(h) - 2 * C(0.0) + C(-h)) / h**2
    np.testing.assert_allclose(constraints.constraint_velocity(model, q0, v, 0.0), dC, atol=1e-8)
    Cq = constraints.constraint_jacobian(model, q0, 0.0)
    gamma = constraints.constraint_bias(model, q0, v, 0.0)
    np.testing.assert_allclose(Cq @ a - gamma, d2C, atol=1e-6)


@pytest.mark.parametrize("name", ["four-bar", "flexible slider-crank"])
def test_acceleration_rows_from_the_pose_jets(name):
    """constraint_acceleration (the cut joints' second derivative from the pose jets, what
    the generalized-alpha start solves) equals C_q a - gamma from jacfwd and nested jvps of
    C(q, t) itself, on a rigid four-bar and on the slider-crank, whose flexible crank
    carries the rod and whose cut joints sit on beams; and the dynamic residual from the
    same jets equals M q_ddot - Q of the dense route."""
    from jflex import examples
    from jflex.mbs import assemble

    model = four_bar() if name == "four-bar" else examples.slider_crank().with_constants()
    q0, _ = model.initial_state()
    r = np.random.default_rng(11)
    q = q0 + jnp.asarray(1e-3 * r.normal(size=model.n_coords))
    v, a = (jnp.asarray(r.normal(size=model.n_coords)) for _ in range(2))

    @jax.jit
    def both(q, v, a):
        jets = assemble.pose_jets(model, q, v, a, 0.3)
        new = constraints.constraint_acceleration(model, jets)
        Cq = constraints.constraint_jacobian(model, q, 0.3)
        old = Cq @ a - constraints.constraint_bias(model, q, v, 0.3)
        M, Q = assemble.equations_of_motion(model, q, v, 0.3)
        return new, old, assemble.dynamic_residual(model, q, v, a, 0.3, jets=jets), M @ a - Q

    new, old, r_jets, r_dense = both(q, v, a)
    # the same derivatives in another order: a few ulps of the largest entry (2e-16 seen)
    scale = np.max(np.abs(old))
    np.testing.assert_allclose(new, old, rtol=0, atol=1e-14 * scale)
    np.testing.assert_allclose(r_jets, r_dense, rtol=0, atol=1e-14 * np.max(np.abs(r_dense)))


def test_assembly_closes_the_loop_with_the_closed_form_geometry():
    """The coupler angle starts 0.01 rad off; assembling keeps the crank where it is only
    approximately (minimum-norm), so compare the rocker angle for the assembled crank."""
    model = four_bar()
    q, qd = constraints.assemble_state(model, *model.initial_state(), 0.0)
    np.testing.assert_allclose(constraints.constraint_residual(model, q, 0.0), 0.0, atol=1e-12)
    np.testing.assert_allclose(constraints.constraint_velocity(model, q, qd, 0.0), 0.0, atol=1e-12)
    _, _, theta4 = __import__("loops").coupler_point(float(q[0]))
    np.testing.assert_allclose(float(q[2]), theta4, atol=1e-10)


def test_redundant_planar_revolute_is_reported_by_name():
    model = four_bar(closing="revolute")
    q, _ = model.initial_state()
    with pytest.raises(ValueError, match=r"redundant or conflicting.*joint 'C' \(3 of its 5"):
        constraints.check_constraints(model, q, 0.0)
    with pytest.raises(ValueError, match="joint 'C'"):
        jflex.simulate(model, 0.1)


def test_conflicting_second_closure_is_reported_by_name():
    model0 = four_bar()
    extra = mbs.PointOnLine("C2", "coupler.end", "rocker.end", axis=(0, 0, 1))
    model = jflex.Model(model0.bodies, list(model0.joints) + list(model0.cut_joints) + [extra])
    q, _ = constraints.assemble_state(model, *model.initial_state(), 0.0)
    with pytest.raises(ValueError, match=r"joint 'C2' \(2 of its 2 equations\)"):
        constraints.check_constraints(model, q, 0.0)


def test_a_loop_that_cannot_close_is_reported_by_name():
    model = four_bar(offset=1.0)  # rocker pivot 1.3 m away: b + c = 0.55 m cannot reach
    with pytest.raises(ValueError, match="start is not assemblable: joint 'C'"):
        jflex.simulate(model, 0.1)


def test_slider_line_that_misses_the_rod_is_reported():
    """A rigid slider-crank whose slider line lies 1 m above the pivot: the crank (0.1 m)
    and rod (0.3 m) cannot reach it."""
    rail = mbs.RigidBody("rail", mass=0.0, markers={"line": mbs.Frame((0.0, 1.0, 0.0))})
    model = jflex.Model(
        [rail, bar("crank", 0.1), bar("rod", 0.3)],
        [
            mbs.Fixed("rail_weld", "ground", "rail"),
            mbs.Revolute("pivot", "ground", "crank"),
            mbs.Revolute("pin", "crank.end", "rod"),
            mbs.PointOnLine("slider", "rail.line", "rod.end", axis=(1, 0, 0)),
        ],
    )
    with pytest.raises(ValueError, match="start is not assemblable: joint 'slider'"):
        constraints.assemble_state(model, *model.initial_state(), 0.0)


def test_index1_accelerations_satisfy_the_constraints_and_lagrange():
    """q'' and lambda from the index-1 solve satisfy M q'' + C_q^T lambda = Q and
    C_q q'' = gamma to round-off; Baumgarte adds -2 alpha C' - beta^2 C on the right."""
    model = four_bar()
    q, qd = constraints.assemble_state(model, *model.initial_state(), 0.0)
    q = q + 1e-3  # off the manifold: the Baumgarte terms are non-zero
    M, Q = mbs.assemble.equations_of_motion(model, q, qd, 0.0)
    Cq = constraints.constraint_jacobian(model, q, 0.0)
    gamma = constraints.constraint_bias(model, q, qd, 0.0)
    C = constraints.constraint_residual(model, q, 0.0)
    Cd = constraints.constraint_velocity(model, q, qd, 0.0)
    qdd, lam = constraints.constrained_accelerations(model, q, qd, 0.0, 3.0, 4.0)
    np.testing.assert_allclose(M @ qdd + Cq.T @ lam, Q, atol=1e-12)
    np.testing.assert_allclose(Cq @ qdd, gamma - 6.0 * Cd - 16.0 * C, atol=1e-12)


G = 9.81


def test_reactions_of_a_rod_released_from_horizontal():
    """A uniform rod (m, L) pinned at one end, released at rest horizontally: angular
    acceleration 3g/2L, pin force m g / 4 upwards, no moment about the pin axis."""
    m, L = 2.0, 1.5
    rod = mbs.RigidBody("rod", mass=m, inertia=(0, m * L**2 / 12, m * L**2 / 12), com=(L / 2, 0, 0))
    model = jflex.Model([rod], [mbs.Revolute("pin", "ground", "rod")], gravity=(0, -G, 0))
    q, qd = model.initial_state()
    qdd, lam = eqx.filter_jit(constraints.constrained_accelerations)(model, q, qd, 0.0)
    np.testing.assert_allclose(qdd, [-1.5 * G / L], rtol=1e-14)
    R = eqx.filter_jit(mbs.reactions.tree_joint_reactions)(model, q, qd, qdd, lam, 0.0)
    np.testing.assert_allclose(R[0], [0, m * G / 4, 0, 0, 0, 0], atol=1e-12)


def test_driving_torque_of_a_driven_joint():
    """A rod driven about z with constant angular acceleration alpha (horizontal plane, no
    gravity), on a second body so the model has a coordinate: the reaction about the axis
    is I_pin alpha; the pin force is the centripetal + tangential one, -m a_com."""
    m, L, alpha, t = 2.0, 1.5, 3.0, 0.4
    rod = mbs.RigidBody(
        "rod",
        mass=m,
        inertia=(0, m * L**2 / 12, m * L**2 / 12),
        com=(L / 2, 0, 0),
        markers={"end": mbs.Frame((L, 0, 0))},
    )
    bead = mbs.RigidBody("bead", mass=0.0)
    model = jflex.Model(
        [rod, bead],
        [
            mbs.Revolute("pin", "ground", "rod", driver=lambda t: 0.5 * alpha * t**2),
            mbs.Prismatic("slide", "rod.end", "bead", axis=(1, 0, 0)),
        ],
    )
    q, qd = jnp.zeros(1), jnp.zeros(1)
    qdd = jnp.zeros(1)  # the massless bead does not matter
    R = eqx.filter_jit(mbs.reactions.tree_joint_reactions)(model, q, qd, qdd, jnp.zeros(0), t)
    w = alpha * t
    np.testing.assert_allclose(R[0, 5], m * L**2 / 3 * alpha, rtol=1e-12)
    # in the rod's axes: centripetal -w^2 L/2 along x, tangential alpha L/2 along y
    np.testing.assert_allclose(R[0, :2], [-m * w**2 * L / 2, m * alpha * L / 2], rtol=1e-12)


def test_cut_joint_wrench_of_a_welded_body_under_gravity():
    """A body on a free joint welded to the ground by a cut Fixed joint: the weld carries
    the weight (force m g up, moment -r_com x m g), the free joint nothing."""
    m = 2.0
    com = np.array([0.3, -0.2, 0.1])
    bob = mbs.RigidBody("bob", mass=m, inertia=(0.1, 0.2, 0.3), com=com)
    model = jflex.Model(
        [bob],
        [mbs.Free("free", "ground", "bob"), mbs.Fixed("weld", "ground", "bob")],
        gravity=(0, -G, 0),
    )
    q, qd = model.initial_state()
    qdd, lam = eqx.filter_jit(constraints.constrained_accelerations)(model, q, qd, 0.0)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-13)
    W = eqx.filter_jit(constraints.cut_joint_wrenches)(model, q, 0.0, lam)
    weight = np.array([0.0, -m * G, 0.0])
    np.testing.assert_allclose(W[0, :3], -weight, atol=1e-12)
    np.testing.assert_allclose(W[0, 3:], -np.cross(com, weight), atol=1e-12)
    R = eqx.filter_jit(mbs.reactions.tree_joint_reactions)(model, q, qd, qdd, lam, 0.0)
    np.testing.assert_allclose(R, 0.0, atol=1e-12)
