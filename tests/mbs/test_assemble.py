"""System assembly M*(q, t) q_ddot = Q*(q, q_dot, t) against the Lagrangian route.

The reference uses none of the assembly's velocity or body-term code: body poses come
from `body_poses` (checked joint by joint in test_joint.py), and

    T = sum_beams 1/2 sum_p w_p |d/dt (R + A u_p(q_f))|^2
      + sum_rigid  1/2 m |d/dt (R + A c)|^2 + 1/2 tr(A_dot E A_dot^T),  E = int rho x x^T,
    V = -g . (sum_p w_p r_p + sum_rigid m r_c),

with time derivatives by `jax.jvp` of the poses in (q, t) (prescribed joints included).
Lagrange's equations with an explicitly time-dependent T then give

    M*  = d^2 T / dqd^2
    Q*  = dT/dq - (d^2 T / dqd dq) qd - d^2 T / dqd dt  - dV/dq - dU/dq + sum (dr_P/dq)^T F.

Two models: a flexible one with every kind of coupling (a driven hub, a Universal joint
with springs to a beam with unequal elements, a rigid payload on a Revolute at the beam's
tip, point forces on a beam marker and, in marker axes, on the payload) and a rigid chain
(Free, Spherical, Cylindrical joints; rotation-vector coordinates). Each is one compile;
gravity and load values vary without recompiling.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import fat_beam, rel_err
from mbs_models import double_pendulum, random_inertia, random_rotation

import jflex
from jflex import mbs
from jflex.mbs import assemble
from jflex.mbs.body import FlexibleBody

# Both routes are exact in exact arithmetic; float64 round-off over a few hundred mass
# points gives ~1e-14 (observed). A wrong or missing term (Coriolis, the driver's
# t-derivative, a joint Jacobian) shows at O(1) relative.
RTOL = 1e-10
N_STATES = 3


def flexible_model(gravity=(0.0, 0.0, 0.0), f_mid=(0.0, 0.0, 0.0), f_pad=(0.0, 0.0, 0.0)):
    rng = np.random.default_rng(0)
    hub = mbs.RigidBody(
        "hub",
        1.3,
        inertia=random_inertia(rng, 0.2),
        com=(0.05, 0.1, -0.02),
        markers={"rim": mbs.Frame((0.4, 0.1, 0.0), random_rotation(rng))},
    )
    beam = mbs.FlexibleBody("beam", fat_beam(2), markers={"mid": 0.6})
    payload = mbs.RigidBody(
        "payload",
        0.4,
        inertia=random_inertia(rng, 0.05),
        com=(0.1, -0.05, 0.08),
        markers={"pad": mbs.Frame((0.2, 0.1, -0.1), random_rotation(rng))},
    )
    joints = [
        mbs.Revolute("spin", "ground", "hub", axis=(0.2, 1.0, 0.1), driver=mbs.SpinUp(1.5, 2.0)),
        mbs.Universal(
            "gimbal",
            "hub.rim",
            "beam",
            axis1=(0.0, 0.0, 1.0),
            axis2=(0.3, 1.0, 0.0),
            stiffness=(0.5, 0.3),
            rest=(0.1, -0.2),
        ),
        mbs.Revolute("wrist", "beam.tip", "payload", axis=(1.0, 0.2, 0.4), stiffness=0.2),
    ]
    loads = [
        mbs.PointForce("push", "beam.mid", f_mid),
        mbs.PointForce("press", "payload.pad", f_pad, frame="marker"),
    ]
    return jflex.Model([hub, beam, payload], joints, loads, gravity=gravity)


def rigid_chain(gravity=(0.0, 0.0, 0.0), f_mid=(0.0, 0.0, 0.0), f_pad=(0.0, 0.0, 0.0)):
    rng = np.random.default_rng(1)
    bodies = [
        mbs.RigidBody(
            name,
            m,
            inertia=random_inertia(rng, 0.1),
            com=rng.normal(size=3) * 0.2,
            markers={"m": mbs.Frame(rng.normal(size=3) * 0.5, random_rotation(rng))},
        )
        for name, m in (("a", 1.0), ("b", 0.6), ("c", 0.9))
    ]
    joints = [
        mbs.Free("float", "ground", "a"),
        mbs.Spherical("ball", "a.m", "b"),
        mbs.Cylindrical("slide", "b.m", "c", axis=(0.3, -0.5, 1.0), stiffness=(2.0, 0.5)),
    ]
    loads = [
        mbs.PointForce("push", "b.m", f_mid),
        mbs.PointForce("press", "c.m", f_pad, frame="marker"),
    ]
    return jflex.Model(bodies, joints, loads, gravity=gravity)


MODELS = {"flexible": flexible_model, "rigid": rigid_chain}
GRAVITY = (0.7, -9.81, 1.3)
F_MID, F_PAD = (0.3, -1.2, 0.8), (-0.5, 0.4, 1.1)


def _states(model, seed):
    """Random states: joint coordinates and all rates O(1), beam coordinates 0.05 (a few
    per cent of the 1.3 m beam: deformed, but in the FFR beam's range), t in [0, 3] s
    (the SpinUp driver of the flexible model ramps up until 2 s)."""
    rng = np.random.default_rng(seed)
    n = model.n_coords
    scale = np.ones(n)
    for b, (a, e) in zip(model.bodies, model.topology.elastic_slices):
        scale[a:e] = 0.05
    q = rng.normal(size=(N_STATES, n)) * scale
    qd = rng.normal(size=(N_STATES, n))
    t = rng.uniform(0.0, 3.0, N_STATES)
    return jnp.asarray(q), jnp.asarray(qd), jnp.asarray(t)


def _point_clouds(model, q, t):
    """Per body: global positions of its mass points (beams) or of its centre of mass and
    axes (rigid bodies), straight from the body poses."""
    out = []
    for b, (R, A, qf) in zip(model.bodies, assemble.body_poses(model, q, t)):
        if isinstance(b, FlexibleBody):
            out.append(R[None, :] + b.beam.points(qf) @ A.T)
        else:
            out.append((R + A @ b.com, A))
    return out


def kinetic_energy_ref(model, q, qd, t):
    clouds, rates = jax.jvp(
        lambda q_, t_: _point_clouds(model, q_, t_), (q, t), (qd, jnp.ones_like(t))
    )
    T = jnp.zeros(())
    for b, c, dc in zip(model.bodies, clouds, rates):
        if isinstance(b, FlexibleBody):
            T = T + 0.5 * jnp.sum(b.beam.point_masses()[:, None] * dc**2)
        else:
            J = b.inertia_com
            E = 0.5 * jnp.trace(J) * jnp.eye(3) - J  # int rho x x^T about the centre
            vc, Ad = dc
            T = T + 0.5 * b.mass * vc @ vc + 0.5 * jnp.trace(Ad @ E @ Ad.T)
    return T


def gravity_energy_ref(model, q, t):
    V = jnp.zeros(())
    for b, c in zip(model.bodies, _point_clouds(model, q, t)):
        if isinstance(b, FlexibleBody):
            V = V - jnp.sum(b.beam.point_masses() * (c @ model.gravity))
        else:
            V = V - b.mass * (model.gravity @ c[0])
    return V


def load_forces_ref(model, q, t):
    """sum over loads of (d r_P / dq)^T F with r_P the marker's global position."""
    Q = jnp.zeros_like(q)
    for ld in model.loads:
        r = lambda q_: assemble.marker_pose(model, q_, t, ld.marker)[0]
        F = ld.value(t)
        if ld.frame == "marker":
            F = assemble.marker_pose(model, q, t, ld.marker)[1] @ F
        Q = Q + jax.jacfwd(r)(q).T @ F
    return Q


@eqx.filter_jit
def routes(model, q, qd, t):
    """Assembly and Lagrangian quantities at a batch of states."""

    def one(q, qd, t):
        M, Q = assemble.equations_of_motion(model, q, qd, t)
        qdd = 2.0 * jnp.cos(3.0 * q) - qd  # any accelerations
        T = lambda q_, qd_, t_: kinetic_energy_ref(model, q_, qd_, t_)
        dT_dqd = jax.grad(T, argnums=1)
        # d/dt (dT/dqd) at qdd = 0: (d^2T/dqd dq) qd + d^2T/dqd dt
        _, ddt = jax.jvp(lambda q_, t_: dT_dqd(q_, qd, t_), (q, t), (qd, jnp.ones_like(t)))
        T_asm = lambda qd_: assemble.kinetic_energy(model, q, qd_, t)
        return dict(
            M=M,
            Q=Q,
            bias=assemble.generalized_momentum_bias(model, q, t),
            T=assemble.kinetic_energy(model, q, qd, t),
            T_ref=T(q, qd, t),
            hess_T=jax.hessian(T_asm)(qd),
            hess_ref=jax.jacfwd(dT_dqd, argnums=1)(q, qd, t),
            p_ref_at_rest=dT_dqd(q, jnp.zeros_like(qd), t),
            inertial_ref=jax.grad(T, argnums=0)(q, qd, t) - ddt,
            V=assemble.gravity_energy(model, q, t),
            V_ref=gravity_energy_ref(model, q, t),
            dV=jax.grad(lambda q_: gravity_energy_ref(model, q_, t))(q),
            dU=jax.grad(lambda q_: assemble.strain_energy(model, q_))(q),
            loads_ref=load_forces_ref(model, q, t),
            residual=assemble.dynamic_residual(model, q, qd, qdd, t),
            residual_ref=M @ qdd - Q,
        )

    return jax.vmap(one)(q, qd, t)


@pytest.fixture(scope="module", params=list(MODELS))
def case(request):
    """Routes at the same random states for the bare model, with gravity, with loads."""
    build = MODELS[request.param]
    bare = build()
    q, qd, t = _states(bare, seed=len(request.param))
    out = {
        "bare": routes(bare, q, qd, t),
        "gravity": routes(build(gravity=GRAVITY), q, qd, t),
        "loads": routes(build(f_mid=F_MID, f_pad=F_PAD), q, qd, t),
    }
    return request.param, bare, jax.tree.map(np.asarray, out)


def test_models_have_the_intended_coordinates(case):
    name, model, _ = case
    # flexible: gimbal (2) + wrist (1) + 12 elastic (2 clamped-free elements); the driven
    # hub has none. Rigid: Free (6) + Spherical (3) + Cylindrical (2).
    assert model.n_coords == {"flexible": 15, "rigid": 11}[name]


def test_mass_matrix_symmetric_positive_definite(case):
    _, _, out = case
    for M in out["bare"]["M"]:
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
        ev = np.linalg.eigvalsh(M)
        assert ev.min() > 1e-8 * ev.max()


def test_kinetic_energy_matches_point_mass_sum(case):
    """The assembly's T (quasi-velocities through the body mass matrices) equals the
    direct sum over mass points of |r_dot|^2 (and over rigid bodies' m v_c^2 + spin)."""
    _, _, out = case
    b = out["bare"]
    assert rel_err(b["T"], b["T_ref"]) < RTOL


def test_mass_matrix_is_hessian_of_kinetic_energy(case):
    _, _, out = case
    b = out["bare"]
    for key in ("hess_T", "hess_ref"):
        for M, H in zip(b["M"], b[key]):
            assert rel_err(M, H) < RTOL, key


def test_generalized_momentum_bias_is_momentum_at_rest(case):
    """sum J_b^T M_b j_b = dT/dqd at qd = 0 (the prescribed motion's momentum; zero for
    the rigid chain, which has no driver)."""
    name, _, out = case
    b = out["bare"]
    scale = np.abs(b["M"]).max()
    np.testing.assert_allclose(b["bias"], b["p_ref_at_rest"], atol=RTOL * scale)
    if name == "flexible":
        assert np.abs(b["bias"]).max() > 1e-3 * scale  # the driver does enter


def test_inertial_and_elastic_forces_follow_lagrange(case):
    """No gravity, no loads: Q* = dT/dq - d/dt(dT/dqd)|qdd=0 - dU/dq (beam elasticity and
    joint springs; no damping in these models)."""
    _, _, out = case
    b = out["bare"]
    for Q, fi, dU in zip(b["Q"], b["inertial_ref"], b["dU"]):
        assert rel_err(Q, fi - dU) < RTOL


def test_elastic_forces_at_rest_are_minus_strain_energy_gradient():
    """At qd = 0 and t = 0 (the SpinUp driver starts with zero rate and acceleration) every
    inertial force vanishes: Q* = -dU/dq alone, beam stiffness plus joint springs."""
    model = flexible_model()
    q, _, _ = _states(model, seed=5)
    zero = jnp.zeros_like(q)
    out = routes(model, q, zero, jnp.zeros(N_STATES))
    for Q, dU, fi in zip(out["Q"], out["dU"], out["inertial_ref"]):
        assert rel_err(Q, -dU) < RTOL
        assert np.abs(fi).max() < 1e-12 * np.abs(dU).max()
    # the beam's part is K_f q_f
    a, e = model.topology.elastic_slices[model.body_index("beam")]
    K = eqx.filter_jit(lambda beam: beam.stiffness())(model.body("beam").beam)
    np.testing.assert_allclose(out["dU"][:, a:e], q[:, a:e] @ K.T, rtol=1e-10, atol=1e-14)


def test_gravity_forces_are_minus_potential_gradient(case):
    _, _, out = case
    b, g = out["bare"], out["gravity"]
    assert rel_err(g["V"], g["V_ref"]) < RTOL
    dQ = g["Q"] - b["Q"]
    assert np.abs(dQ).max() > 1e-2  # gravity does act
    for dq, dV in zip(dQ, g["dV"]):
        assert rel_err(dq, -dV) < RTOL


def test_point_forces_are_marker_jacobian_transpose_times_force(case):
    """Q*_load = (d r_P/dq)^T F, with F in global axes for one load and in the marker's
    (moving) axes for the other."""
    _, _, out = case
    b, ld = out["bare"], out["loads"]
    for dq, ref in zip(ld["Q"] - b["Q"], ld["loads_ref"]):
        assert rel_err(dq, ref) < RTOL


def test_dynamic_residual_is_mass_matrix_times_accelerations_minus_forces(case):
    """The matrix-free residual (body accelerations by a jvp, J^T by a vjp) equals
    M* q_ddot - Q* of the assembled equations, bare, with gravity and with point loads
    (global and marker axes), at random states: the same sums in another order."""
    _, _, out = case
    for variant in out.values():
        for r, ref in zip(variant["residual"], variant["residual_ref"]):
            assert rel_err(r, ref) < 1e-12


def test_accelerations_and_mass_matrix_helpers():
    """`accelerations` solves M* qdd = Q*, `mass_matrix` is M* (these only wrap
    equations_of_motion: checked eagerly on a small rigid model)."""
    model = double_pendulum(gravity=GRAVITY)
    q, qd, t = jnp.array([0.4, -1.1]), jnp.array([0.7, 2.0]), 0.3
    three = eqx.filter_jit(
        lambda m, q, qd, t: (
            assemble.equations_of_motion(m, q, qd, t),
            assemble.accelerations(m, q, qd, t),
            assemble.mass_matrix(m, q, t),
        )
    )
    (M, Q), a, M2 = three(model, q, qd, t)
    assert rel_err(M @ a, Q) < 1e-12  # Cholesky solve of a well-conditioned (1e2) system
    np.testing.assert_allclose(M2, M, rtol=1e-14, atol=1e-15)


@eqx.filter_jit
def _hub_motion(model, q, qd, t):
    def one(q, qd, t):
        _, A, _ = assemble.body_poses(model, q, t)[0]
        v = assemble.body_velocities(model, q, qd, t)[0]
        drv = model.joint("spin").driver
        return A, v, drv(t), jax.grad(drv)(t)

    return jax.vmap(one)(q, qd, t)


def test_driven_hub_pose_and_rate_follow_the_driver():
    """The prescribed hub turns about its (normalised) axis by the SpinUp angle, and its
    body angular velocity is the driver's rate about that axis, whatever the free
    coordinates are doing."""
    model = flexible_model()
    axis = np.array([0.2, 1.0, 0.1]) / np.linalg.norm([0.2, 1.0, 0.1])
    q, qd, t = _states(model, seed=9)
    A, v, angle, rate = (np.asarray(x) for x in _hub_motion(model, q, qd, t))
    assert np.all(rate > 0.1)
    np.testing.assert_allclose(A @ axis, np.broadcast_to(axis, (N_STATES, 3)), atol=1e-14)
    np.testing.assert_allclose(np.trace(A, axis1=1, axis2=2), 1 + 2 * np.cos(angle), atol=1e-13)
    np.testing.assert_allclose(v[:, :3], 0.0, atol=1e-14)  # the hub frame sits on the axis
    np.testing.assert_allclose(v[:, 3:6], rate[:, None] * axis, atol=1e-13)
