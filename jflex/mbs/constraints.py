"""Loop-closure constraints of the cut joints: C(q, t) = 0 (paper Sec. 3.3-3.4).

Each cut joint compares its two marker frames, both placed by the spanning tree: the child
marker's position and axes in the parent marker frame enter the joint's
:meth:`~jflex.mbs.joint.AbstractMotion.constraint`. Derivatives are by autodiff:
``C_q`` by ``jax.jacfwd``, the velocity residual ``C_q q_dot + C_t`` by ``jax.jvp`` in
(q, t), and the acceleration bias ``gamma`` (so that ``C_q q_ddot = gamma``) by one more
jvp. Sign convention of the multipliers: ``M q_ddot + C_q^T lambda = Q``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._math import mm, rotvec
from . import assemble
from .model import Model


def _cut_frames(model: Model, poses):
    out = []
    for j in model.cut_joints:
        rp, Ap = assemble.marker_global(model, poses, j.parent)
        rc, Ac = assemble.marker_global(model, poses, j.child)
        out.append((rp, Ap, rc, Ac))
    return out


def constraint_of_poses(model: Model, poses) -> Float[Array, " m"]:
    """C (m,) of all cut joints for the body poses of :func:`jflex.mbs.assemble.body_poses`."""
    parts = []
    for j, (rp, Ap, rc, Ac) in zip(model.cut_joints, _cut_frames(model, poses)):
        parts.append(j.motion.constraint(mm(Ap.T, rc - rp), mm(Ap.T, Ac)))
    return jnp.concatenate(parts)


def constraint_residual(model: Model, q: Float[Array, " n"], t, delta=None) -> Float[Array, " m"]:
    """C(q, t) (m,) of all cut joints, in joint order ([m] for positions, [-] for axes).
    `delta`: see :func:`jflex.mbs.assemble.body_poses`."""
    if model.n_constraints == 0:
        return jnp.zeros(0, dtype=q.dtype)
    return constraint_of_poses(model, assemble.body_poses(model, q, t, delta))


def constraint_acceleration(model: Model, jets) -> Float[Array, " m"]:
    """d^2/dt^2 C along the motion of :func:`jflex.mbs.assemble.pose_jets` (m,), from its
    pose jets ``(P, P', P'')``: the second derivative of C(P + s P' + s^2/2 P'') at s = 0
    (``C_q q_ddot - gamma``, the index-1 rows), through the cut joints' marker frames only."""
    poses, dposes, ddposes = jets
    if model.n_constraints == 0:
        return jnp.zeros(0, dtype=poses[0][2].dtype) if poses else jnp.zeros(0)

    def along(s):
        path = jax.tree.map(
            lambda p, dp, ddp: p + s * dp + 0.5 * s**2 * ddp, poses, dposes, ddposes
        )
        return constraint_of_poses(model, path)

    rate = lambda s: jax.jvp(along, (s,), (jnp.ones_like(s),))[1]
    zero = jnp.zeros((), dtype=poses[0][0].dtype)
    return jax.jvp(rate, (zero,), (jnp.ones_like(zero),))[1]


def constraint_jacobian(model: Model, q: Float[Array, " n"], t) -> Float[Array, "m n"]:
    """C_q (m, n)."""
    return jax.jacfwd(lambda q_: constraint_residual(model, q_, t))(q)


def constraint_velocity(model: Model, q, qd, t) -> Float[Array, " m"]:
    """dC/dt = C_q q_dot + C_t (m,)."""
    t = jnp.asarray(t, dtype=q.dtype)
    _, cd = jax.jvp(
        lambda q_, t_: constraint_residual(model, q_, t_), (q, t), (qd, jnp.ones_like(t))
    )
    return cd


def constraint_bias(model: Model, q, qd, t) -> Float[Array, " m"]:
    """gamma (m,) with C_q q_ddot = gamma on the constraint manifold:
    gamma = -(d/dt (C_q q_dot + C_t) at q_ddot = 0)."""
    t = jnp.asarray(t, dtype=q.dtype)
    _, a = jax.jvp(
        lambda q_, qd_, t_: constraint_velocity(model, q_, qd_, t_),
        (q, qd, t),
        (qd, jnp.zeros_like(qd), jnp.ones_like(t)),
    )
    return -a


def constrained_accelerations(
    model: Model, q, qd, t, alpha: float | Array = 0.0, beta: float | Array = 0.0
) -> tuple[Float[Array, " n"], Float[Array, " m"]]:
    """Index-1 solve ``[M C_q^T; C_q 0][q_ddot; lambda] = [Q; gamma - 2 alpha C_dot -
    beta^2 C]`` (Baumgarte stabilisation with rates `alpha`, `beta` [1/s]) by the Schur
    complement of the Cholesky-factored M. Returns (q_ddot (n,), lambda (m,))."""
    M, Q = assemble.equations_of_motion(model, q, qd, t)
    cho = jax.scipy.linalg.cho_factor(M)
    qdd0 = jax.scipy.linalg.cho_solve(cho, Q)
    if model.n_constraints == 0:
        return qdd0, jnp.zeros(0, dtype=q.dtype)
    C = constraint_residual(model, q, t)
    Cq = constraint_jacobian(model, q, t)
    rhs = constraint_bias(model, q, qd, t)
    rhs = rhs - 2.0 * alpha * constraint_velocity(model, q, qd, t) - beta**2 * C
    X = jax.scipy.linalg.cho_solve(cho, Cq.T)  # M^-1 C_q^T (n, m)
    S = Cq @ X
    lam = jnp.linalg.solve(S, Cq @ qdd0 - rhs)
    return qdd0 - X @ lam, lam


# ----------------------------------------------------------------------------- checks


def _joint_of_row(model: Model) -> list[str]:
    names = []
    for j, (a, b) in zip(model.cut_joints, model.topology.constraint_slices):
        names += [j.name] * (b - a)
    return names


_RANK_TOL = 1e-9  # relative to the largest singular value of C_q


def check_constraints(model: Model, q, t, *, tol: float = _RANK_TOL) -> None:
    """Raise ValueError naming the cut joint(s) whose constraint rows are redundant or
    conflicting (rank-deficient C_q at the state q, t); no-op for open trees.

    Rows are taken joint by joint in order; a joint whose rows do not raise the rank of
    the rows before it is reported (tolerance `tol` relative to the largest singular value).
    """
    if model.n_constraints == 0 or not _is_concrete(model, q, t):
        return
    _check_rank(model, np.asarray(_jacobian(model, jnp.asarray(q), t)), tol)


def _check_rank(model: Model, Cq: np.ndarray, tol: float) -> None:
    """:func:`check_constraints` on the constraint Jacobian `Cq` (m, n)."""
    scale = max(np.linalg.norm(Cq, 2), 1e-300)
    kept = np.zeros((0, Cq.shape[1]))
    bad = []
    for j, (a, b) in zip(model.cut_joints, model.topology.constraint_slices):
        trial = np.vstack([kept, Cq[a:b]])
        rank = np.linalg.matrix_rank(trial, tol=tol * scale) if trial.size else 0
        if rank < trial.shape[0]:
            lost = trial.shape[0] - rank
            bad.append(f"{j.name!r} ({lost} of its {b - a} equations)")
            # keep only the independent part so later joints are judged on their own
            u, s, vt = np.linalg.svd(trial)
            kept = vt[:rank]
        else:
            kept = trial
    if bad:
        raise ValueError(
            "redundant or conflicting loop constraints (C_q is rank deficient) at joint "
            + ", ".join(bad)
            + ": the tree already fixes those directions. Use a joint with fewer equations "
            "(e.g. a planar loop closes with a PointOnLine along the plane normal instead of "
            "a Revolute, or a Spherical instead of a Revolute) or remove the joint."
        )


@eqx.filter_jit
def _jacobian(model, q, t):
    """:func:`constraint_jacobian` as one compiled program (not op by op)."""
    return constraint_jacobian(model, q, t)


def _is_concrete(*xs) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(xs))


def assemble_state(
    model: Model, q, qd, t, *, tol: float = 1e-9, iterations: int = 12, check: bool = False
) -> tuple[Float[Array, " n"], Float[Array, " n"]]:
    """Consistent initial conditions: the smallest change of the tree-joint coordinates
    with C(q, t) = 0 (`iterations` Gauss-Newton steps with minimum-norm corrections), then
    of their rates with C_q q_dot + C_t = 0; elastic coordinates are left as given.
    Differentiable (a fixed number of steps). `check`: also run
    :func:`check_constraints` at the assembled state (from the same compiled program).

    **Raises:** ValueError naming the cut joint with the largest residual when the
    position equations cannot be satisfied (the start is not assemblable); checked only
    for concrete values (not under jit/vmap/grad).
    """
    q = jnp.asarray(q, dtype=float)
    qd = jnp.asarray(qd, dtype=float)
    if model.n_constraints == 0:
        return q, qd
    q, qd, C, Cd, Cq = _assemble(model, q, qd, t, iterations)
    if _is_concrete(model, q, t):
        # the residuals come out of the compiled program: evaluated here op by op, they
        # would compile hundreds of one-operation programs
        C, Cd = np.asarray(C), np.asarray(Cd)
        if np.all(np.isfinite(C)) and np.max(np.abs(C)) <= tol and np.max(np.abs(Cd)) > 1e-8:
            names = _joint_of_row(model)
            worst = int(np.argmax(np.abs(Cd)))
            raise ValueError(
                f"the initial velocities cannot satisfy joint {names[worst]!r} with the "
                f"joint rates alone (residual {float(np.abs(Cd[worst])):.3g}); give "
                "consistent elastic rates in y0"
            )
        if not np.all(np.isfinite(C)) or np.max(np.abs(C)) > tol:
            names = _joint_of_row(model)
            finite = np.where(np.isfinite(C), np.abs(C), np.inf)
            worst = int(np.argmax(finite))
            raise ValueError(
                f"the start is not assemblable: joint {names[worst]!r} cannot be closed "
                f"(residual {float(finite[worst]):.3g} after {iterations} Newton steps); "
                "check the marker positions, the joint axes and the initial joint coordinates"
            )
        if check:
            _check_rank(model, np.asarray(Cq), _RANK_TOL)
    return q, qd


def _joint_mask(model: Model) -> np.ndarray:
    """1 for the free tree-joint coordinates, 0 for the elastic ones."""
    mask = np.zeros(model.n_coords)
    for sl in model.topology.joint_slices:
        if sl is not None:
            mask[sl[0] : sl[1]] = 1.0
    return mask


def _linearized(model, q, t):
    """(C, C_q, C_t) at (q, t) from one batched evaluation: jacfwd of C in (q, t) with C
    itself as the primal (one copy of the constraint residual in the program)."""
    t = jnp.asarray(t, dtype=q.dtype)
    f = lambda q_, t_: (lambda c: (c, c))(constraint_residual(model, q_, t_))
    (Cq, Ct), C = jax.jacfwd(f, argnums=(0, 1), has_aux=True)(q, t)
    return C, Cq, Ct


@eqx.filter_jit
def _assemble(model, q, qd, t, iterations):
    # only the joint coordinates move: the beams stay as given (a loop that closes only by
    # deforming a beam is not assemblable)
    mask = jnp.asarray(_joint_mask(model))

    def newton(k, c):
        # iteration `iterations` only linearizes at the result (one residual copy)
        q = c[0]
        C, Cq, Ct = _linearized(model, q, t)
        step = mask * (jnp.linalg.pinv(Cq * mask[None, :]) @ C)
        return jnp.where(k < iterations, q - step, q), C, Cq, Ct

    m = model.n_constraints
    init = (q, jnp.zeros(m), jnp.zeros((m, q.size)), jnp.zeros(m))
    q, C, Cq, Ct = jax.lax.fori_loop(0, iterations + 1, newton, init)
    qd = qd - mask * (jnp.linalg.pinv(Cq * mask[None, :]) @ (Cq @ qd + Ct))
    return q, qd, C, Cq @ qd + Ct, Cq


def project_velocity(model: Model, q, qd, t, M=None):
    """The velocity closest to `qd` in the kinetic-energy metric with C_q qd + C_t = 0
    (the response of the closed loop to an impulse): qd - M^-1 C_q^T S^-1 (C_q qd + C_t)."""
    if model.n_constraints == 0:
        return qd
    if M is None:
        M = assemble.mass_matrix(model, q, t)
    Cq = constraint_jacobian(model, q, t)
    cho = jax.scipy.linalg.cho_factor(M)
    X = jax.scipy.linalg.cho_solve(cho, Cq.T)
    mu = jnp.linalg.solve(Cq @ X, constraint_velocity(model, q, qd, t))
    return qd - X @ mu


# ------------------------------------------------------------------------- reactions


def cut_joint_wrenches(model: Model, q, t, lam: Float[Array, " m"]) -> Float[Array, "k 6"]:
    """Reaction on the child side of each cut joint from the multipliers: force (3,) [N]
    and moment about the child marker origin (3,) [N m], both in global axes."""
    if model.n_constraints == 0:
        return jnp.zeros((0, 6), dtype=q.dtype)
    out = []
    frames = _cut_frames(model, assemble.body_poses(model, q, t))
    for j, (rp, Ap, rc, Ac), (a, b) in zip(
        model.cut_joints, frames, model.topology.constraint_slices
    ):

        def residual(d, j=j, rp=rp, Ap=Ap, rc=rc, Ac=Ac):
            rc2, Ac2 = rc + d[:3], rotvec(d[3:]) @ Ac  # global virtual displacement
            return j.motion.constraint(Ap.T @ (rc2 - rp), Ap.T @ Ac2)

        G = jax.jacfwd(residual)(jnp.zeros(6, dtype=q.dtype))  # (nc, 6)
        out.append(-G.T @ lam[a:b])
    return jnp.stack(out)


def cut_joint_frames(model: Model, q, t) -> Float[Array, "k 3 3"]:
    """Global axes of every cut joint's child marker."""
    if not model.cut_joints:
        return jnp.zeros((0, 3, 3), dtype=q.dtype)
    return jnp.stack([Ac for (_, _, _, Ac) in _cut_frames(model, assemble.body_poses(model, q, t))])


def momentum_jump(model: Model, y: Float[Array, " 2n"], tk) -> Float[Array, " 2n"]:
    """Velocity after an impulsive rate jump of a driver at tk (generalized momentum kept).

    p(q, q_dot, t) is affine in q_dot, ``M* q_dot + b(t)``: one batched evaluation of
    :func:`jflex.mbs.assemble.generalized_momentum` at the unit velocities, at zero (M*'s
    columns) and at q_dot on both sides of tk gives M* and the jump b(tk-) - b(tk+) that
    M* (q_dot+ - q_dot-) balances; then a closed loop's velocity constraint is restored."""
    n = model.n_coords
    q, qd = y[:n], y[n:]
    eps = 1e-9
    tk = jnp.reshape(jnp.asarray(tk, dtype=q.dtype), ())
    W = jnp.concatenate([jnp.eye(n, dtype=q.dtype), jnp.zeros((1, n)), qd[None], qd[None]])
    T = jnp.concatenate([jnp.full(n + 1, tk), jnp.stack([tk - eps, tk + eps])])
    P = jax.vmap(lambda w, t_: assemble.generalized_momentum(model, q, w, t_))(W, T)
    M = P[:n] - P[n : n + 1]  # rows p(e_i) - p(0) = M* e_i (M* symmetric)
    M = 0.5 * (M + M.T)
    dqd = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(M), P[n + 1] - P[n + 2])
    qd = project_velocity(model, q, qd + dqd, tk + eps, M)
    return jnp.concatenate([q, qd])
