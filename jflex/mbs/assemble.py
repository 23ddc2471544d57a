"""Assembly of the system equations M*(q, t) q_ddot = Q*(q, q_dot, t) (paper eq. 3.10).

Body poses follow by composing transforms outward from the ground (a flexible parent
contributes its marker frame, which depends on its elastic coordinates). Body
quasi-velocities ``v_b = J_b q_dot + j_b`` come from ``jax.jvp`` of the pose map in (q, t);
then ``M* = sum J_b^T M_b J_b`` and ``Q* = sum J_b^T (Q_b - M_b a_b)``, where the bias
acceleration ``a_b = dv_b/dt`` at ``q_ddot = 0`` is one more jvp. Prescribed joints enter
through the t-direction.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._math import mm, rotvec, vee
from .marker import parse_marker
from .model import GROUND, Model


def marker_global(model: Model, poses, ref: str):
    """Global position (3,) and axes (3, 3) of the marker `ref` given the body poses of
    :func:`body_poses`."""
    body, marker = parse_marker(ref)
    if body == GROUND:
        return jnp.zeros(3), jnp.eye(3)
    i = model.topology.body_names.index(body)
    R, A, qf = poses[i]
    u, Am = model.bodies[i].marker_frame(qf, marker)
    return R + mm(A, u), mm(A, Am)


def body_poses(model: Model, q: Float[Array, " n"], t, delta=None) -> list:
    """Pose (R, A, q_f) of every body (in model order) at coordinates q and time t.

    `delta` (k, 6), optional: a virtual displacement (translation, rotation vector) of each
    tree joint's child marker frame, in its own axes (used to compute joint reactions)."""
    top = model.topology
    poses: list = [None] * len(model.bodies)
    for i, b in enumerate(model.bodies):
        a, e = top.elastic_slices[i]
        poses[i] = [None, None, q[a:e]]
    for k, j in enumerate(model.joints):
        sl = top.joint_slices[k]
        qj = j.coordinates(t, q[sl[0] : sl[1]] if sl is not None else jnp.zeros(0))
        Rp, Ap = marker_global(model, poses, j.parent)
        tj, Rj = j.motion.transform(qj)
        Rm, Am = Rp + mm(Ap, tj), mm(Ap, Rj)
        if delta is not None:
            Rm, Am = Rm + mm(Am, delta[k, :3]), mm(Am, rotvec(delta[k, 3:]))
        c = top.child_body[k]
        _, cm = parse_marker(j.child)
        uc, Ac = model.bodies[c].marker_frame(poses[c][2], cm)
        A = mm(Am, Ac.T)
        poses[c][0], poses[c][1] = Rm - mm(A, uc), A
    return [tuple(p) for p in poses]


def poses_and_velocities(model: Model, q, qd, t) -> tuple[list, list]:
    """:func:`body_poses` and :func:`body_velocities` from one pass through the tree."""
    t = jnp.asarray(t, dtype=q.dtype)
    poses, dposes = jax.jvp(
        lambda q_, t_: body_poses(model, q_, t_), (q, t), (qd, jnp.ones_like(t))
    )
    out = []
    for (R, A, qf), (Rd, Ad, qfd) in zip(poses, dposes):
        out.append(jnp.concatenate([Rd, vee(mm(A.T, Ad)), qfd]))
    return poses, out


def body_velocities(model: Model, q, qd, t) -> list:
    """Quasi-velocity ``[R_dot, omega (body frame), q_f_dot]`` of every body."""
    return poses_and_velocities(model, q, qd, t)[1]


def equations_of_motion(model: Model, q: Float[Array, " n"], qd: Float[Array, " n"], t):
    """System mass matrix M* (n, n) and generalized force Q* (n,) (paper eq. 3.10)."""
    t = jnp.asarray(t, dtype=q.dtype)
    vel = lambda q_, qd_, t_: body_velocities(model, q_, qd_, t_)
    v = vel(q, qd, t)
    J = jax.jacfwd(vel, argnums=1)(q, qd, t)
    _, a = jax.jvp(vel, (q, qd, t), (qd, jnp.zeros_like(qd), jnp.ones_like(t)))
    poses = body_poses(model, q, t)
    n = model.n_coords
    M, Q = jnp.zeros((n, n)), jnp.zeros(n)
    for b, (R, A, qf), vb, Jb, ab in zip(model.bodies, poses, v, J, a):
        omega, qfd = vb[3:6], vb[6:]
        Mb, Qb = b.terms(A, omega, qf, qfd, model.gravity)
        Qb = Qb - Mb @ ab
        M = M + Jb.T @ Mb @ Jb
        Q = Q + Jb.T @ Qb
    Q = Q + joint_forces(model, q, qd, t) + load_forces(model, q, t, poses, J)
    return 0.5 * (M + M.T), Q


def pose_jets(model: Model, q: Float[Array, " n"], qd: Float[Array, " n"], qdd, t):
    """The body poses (R, A, q_f) of :func:`body_poses` with their first and second
    derivatives along the motion ``q(s) = q + s q_dot + s^2/2 q_ddot, t + s`` at s = 0:
    three lists (in model order) of the same structure. The bodies' accelerations and the
    cut joints' constraints at acceleration level follow from these by the chain rule,
    without another second-order pass through the tree."""
    t = jnp.asarray(t, dtype=q.dtype)

    def first(q_, qd_, t_):
        poses = lambda a, b: body_poses(model, a, b)
        return jax.jvp(poses, (q_, t_), (qd_, jnp.ones_like(t_)))

    (poses, dposes), (_, ddposes) = jax.jvp(first, (q, qd, t), (qd, qdd, jnp.ones_like(t)))
    return poses, dposes, ddposes


def dynamic_residual(
    model: Model,
    q: Float[Array, " n"],
    qd: Float[Array, " n"],
    qdd: Float[Array, " n"],
    t,
    jets: tuple | None = None,
) -> Float[Array, " n"]:
    """``M*(q, t) q_ddot - Q*(q, q_dot, t)`` (n,) without forming M* or the body Jacobians.

    By d'Alembert: ``sum_b J_b^T (M_b v_dot_b - Q_b - F_b) - Q_joints``, where the body
    quasi-velocities and accelerations ``v_dot_b = J_b q_ddot + a_b`` follow from the pose
    jets (:func:`pose_jets`; pass `jets` when they are at hand): ``v = [R', vee(A^T A'),
    q_f']``, ``v_dot = [R'', vee(A'^T A' + A^T A''), q_f'']``; ``J_b^T`` is the vjp of the
    velocity map in q_dot (the map is affine in q_dot). The same terms as
    :func:`equations_of_motion` (tested to round-off) with no n-column Jacobian inside:
    what an implicit integrator's Newton residual needs."""
    t = jnp.asarray(t, dtype=q.dtype)
    poses, dposes, ddposes = pose_jets(model, q, qd, qdd, t) if jets is None else jets
    y = []
    for b, (_, A, qf), (Rd, Ad, qfd), (Rdd, Add, qfdd) in zip(model.bodies, poses, dposes, ddposes):
        vb = jnp.concatenate([Rd, vee(mm(A.T, Ad)), qfd])
        ab = jnp.concatenate([Rdd, vee(mm(Ad.T, Ad) + mm(A.T, Add)), qfdd])
        y.append(b.dynamic_force(A, vb, ab, qf, model.gravity))
    for ld in model.loads:
        body, marker = parse_marker(ld.marker)
        if body == GROUND:
            continue
        i = model.topology.body_names.index(body)
        y[i] = y[i] - _load_force(model, ld, i, marker, poses[i], t)
    _, transpose = jax.vjp(lambda qd_: body_velocities(model, q, qd_, t), qd)
    return transpose(y)[0] - joint_forces(model, q, qd, t)


def joint_forces(model: Model, q, qd, t):
    """Springs, dampers and actuators acting on the free joint coordinates."""
    Q = jnp.zeros(model.n_coords)
    for j, sl in zip(model.joints, model.topology.joint_slices):
        if sl is None:
            continue
        qj, qdj = q[sl[0] : sl[1]], qd[sl[0] : sl[1]]
        f = -j.stiffness * (qj - j.rest) - j.damping * qdj
        if j.actuator is not None:
            f = f + jnp.reshape(jnp.asarray(j.actuator(t, qj, qdj), dtype=float), (j.n_coords,))
        Q = Q.at[sl[0] : sl[1]].add(f)
    return Q


def load_forces(model: Model, q, t, poses, J):
    """Point forces on markers, mapped through the body Jacobians."""
    Q = jnp.zeros(model.n_coords)
    for ld in model.loads:
        body, marker = parse_marker(ld.marker)
        if body == GROUND:
            continue
        i = model.topology.body_names.index(body)
        Q = Q + J[i].T @ _load_force(model, ld, i, marker, poses[i], t)
    return Q


def _load_force(model: Model, ld, i: int, marker, pose, t):
    """Body-level generalized force of the load `ld` on body i (in its quasi-velocities)."""
    R, A, qf = pose
    F = ld.value(t)
    if ld.frame == "marker":
        _, Am = model.bodies[i].marker_frame(qf, marker)
        F = A @ Am @ F
    return model.bodies[i].marker_force(A, F, qf, marker)


def accelerations(model: Model, q, qd, t) -> Float[Array, " n"]:
    """q_ddot = M*^{-1} Q* by a Cholesky solve (M* is symmetric positive definite)."""
    M, Q = equations_of_motion(model, q, qd, t)
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(M), Q)


def generalized_momentum(model: Model, q, qd, t) -> Float[Array, " n"]:
    """``p = dT/dq_dot = sum_b J_b^T M_b v_b`` (n,) without forming a mass matrix: the body
    momenta (:meth:`jflex.mbs.AbstractBody.momentum`) mapped by the transposed velocity
    map (affine in q_dot, so its vjp is J_b^T)."""
    t = jnp.asarray(t, dtype=q.dtype)
    v, transpose = jax.vjp(lambda qd_: body_velocities(model, q, qd_, t), qd)
    poses = body_poses(model, q, t)
    mom = [b.momentum(A, vb, qf) for b, (R, A, qf), vb in zip(model.bodies, poses, v)]
    return transpose(mom)[0]


def generalized_momentum_bias(model: Model, q, t) -> Float[Array, " n"]:
    """``sum J_b^T M_b j_b``: the generalized momentum at q_dot = 0 (prescribed motion)."""
    return generalized_momentum(model, q, jnp.zeros_like(q), t)


def mass_matrix(model: Model, q, t) -> Float[Array, "n n"]:
    return equations_of_motion(model, q, jnp.zeros_like(q), t)[0]


def kinetic_energy(model: Model, q, qd, t) -> Float[Array, ""]:
    """Total kinetic energy [J] (absolute motion, prescribed joints included)."""
    v = body_velocities(model, q, qd, t)
    poses = body_poses(model, q, t)
    return sum(b.kinetic_energy(A, vb, qf) for b, (R, A, qf), vb in zip(model.bodies, poses, v))


def strain_energy(model: Model, q) -> Float[Array, ""]:
    """Elastic strain energy [J] of all beams plus joint springs."""
    top = model.topology
    e = jnp.zeros(())
    for b, (a, s) in zip(model.bodies, top.elastic_slices):
        e = e + b.strain_energy(q[a:s])
    for j, sl in zip(model.joints, top.joint_slices):
        if sl is not None:
            e = e + 0.5 * jnp.sum(j.stiffness * (q[sl[0] : sl[1]] - j.rest) ** 2)
    return e


def gravity_energy(model: Model, q, t) -> Float[Array, ""]:
    """Potential energy of gravity [J]: -g . (m R + A S) summed over bodies."""
    poses = body_poses(model, q, t)
    e = jnp.zeros(())
    for b, (R, A, qf) in zip(model.bodies, poses):
        inert = b.inertia(qf)
        e = e - model.gravity @ (inert.mass * R + A @ inert.first_moment)
    return e


def marker_pose(model: Model, q, t, ref: str):
    """Global position (3,) and axes (3, 3) of a marker ("body" or "body.marker")."""
    return marker_global(model, body_poses(model, q, t), ref)
