"""Joint reactions: the force and moment each joint transmits (paper Sec. 3.3).

Tree joints have no multipliers in the minimal coordinates, so their reactions come from
virtual work: each tree joint's child marker frame gets a virtual displacement delta (3
translations, 3 rotations, in the marker's axes; see
:func:`jflex.mbs.assemble.body_poses`). At delta = 0 the generalized equation of delta is

    R_delta = sum_b J_delta,b^T (M_b v_b' - Q_b) - Q_loads,delta + C_delta^T lambda,

the wrench (force [N], moment about the marker origin [N m]) that the parent side applies
to the child side. Along a joint's free directions it equals the joint's own generalized
force (actuator, spring, or, for a driven joint, the driving force or torque).
Cut joints' reactions follow from their multipliers
(:func:`jflex.mbs.constraints.cut_joint_wrenches`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._math import vee
from . import assemble, constraints
from .marker import parse_marker
from .model import GROUND, Model


def _velocities(model, q, qd, t, delta, delta_dot):
    poses, dposes = jax.jvp(
        lambda q_, t_, d_: [tuple(p) for p in assemble.body_poses(model, q_, t_, d_)],
        (q, t, delta),
        (qd, jnp.ones_like(t), delta_dot),
    )
    return [
        jnp.concatenate([Rd, vee(A.T @ Ad), qfd])
        for (R, A, qf), (Rd, Ad, qfd) in zip(poses, dposes)
    ]


def tree_joint_reactions(model: Model, q, qd, qdd, lam, t) -> Float[Array, "k 6"]:
    """Wrench (force (3,) [N], moment about the child marker origin (3,) [N m]) applied by
    the parent side on the child side of every tree joint, in the child marker's axes,
    given the state, the accelerations `qdd` and the cut-joint multipliers `lam`."""
    k = len(model.joints)
    t = jnp.asarray(t, dtype=q.dtype)
    d0 = jnp.zeros((k, 6), dtype=q.dtype)
    vel = lambda q_, qd_, t_: _velocities(model, q_, qd_, t_, d0, d0)
    J = jax.jacfwd(vel, argnums=1)(q, qd, t)
    _, a = jax.jvp(vel, (q, qd, t), (qd, jnp.zeros_like(qd), jnp.ones_like(t)))
    Jd = jax.jacfwd(lambda dd: _velocities(model, q, qd, t, d0, dd))(d0)  # (nb,) (6+nf, k, 6)
    v = vel(q, qd, t)
    poses = assemble.body_poses(model, q, t)
    R = jnp.zeros((k, 6), dtype=q.dtype)
    for b, (_, A, qf), vb, Jb, ab, Jdb in zip(model.bodies, poses, v, J, a, Jd):
        Mb, Qb = b.terms(A, vb[3:6], qf, vb[6:], model.gravity)
        Fb = Mb @ (Jb @ qdd + ab) - Qb
        R = R + jnp.einsum("i,ikl->kl", Fb, Jdb)
    for ld in model.loads:
        body, marker = parse_marker(ld.marker)
        if body == GROUND:
            continue
        i = model.topology.body_names.index(body)
        _, A, qf = poses[i]
        F = ld.value(t)
        if ld.frame == "marker":
            _, Am = model.bodies[i].marker_frame(qf, marker)
            F = A @ Am @ F
        f = model.bodies[i].marker_force(A, F, qf, marker)
        R = R - jnp.einsum("i,ikl->kl", f, Jd[i])
    if model.n_constraints:
        Cd = jax.jacfwd(lambda d: constraints.constraint_residual(model, q, t, d))(d0)
        R = R + jnp.einsum("m,mkl->kl", lam, Cd)
    return R


def tree_joint_frames(model: Model, q, t) -> Float[Array, "k 3 3"]:
    """Global axes of every tree joint's child marker frame (the reactions' axes)."""
    poses = assemble.body_poses(model, q, t)
    return jnp.stack([assemble.marker_global(model, poses, j.child)[1] for j in model.joints])
