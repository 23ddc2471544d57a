"""FFR beam pieces as body terms: one floating frame, or a chain of them (substructuring).

A beam carried by k floating frames is k consecutive clamped-free FFR pieces
(:meth:`jflex.fem.Beam.split`): piece 0's frame is the body frame, and piece i's frame is
clamped to the tip frame of piece i - 1 (its position u_G(L_i) and the rotation of its
small tip rotations, paper 3.7), so the pieces chain outward with no extra coordinate and no
constraint. The body keeps one set of quasi-velocities ``v = [R_dot, omega, q_f_dot]`` with
q_f the pieces' elastic coordinates in order; each piece's quasi-velocity
``v_i = [R_dot_i, omega_i, q_fi_dot]`` is linear in v,

    R_dot_i = R_dot + A (omega x r_i + dr_i/dt),   omega_i = C_i^T omega + vee(C_i^T dC_i/dt),

with (r_i, C_i) the frame of piece i in the body frame. The body's d'Alembert force is then
assembled inside the body exactly as :mod:`jflex.mbs.assemble` assembles a model: the piece
accelerations are one jvp of that map along the motion, and ``J_i^T`` its vjp in v. Each
piece's own terms are the single-frame beam's (:func:`beam_dynamic_force`), so the
foreshortening accumulates within a piece and the large rotation is carried by the chain of
frames (co-rotational in the limit of many pieces).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._math import mm, skew, vee
from ..fem import ffr, structured
from ..fem.beam import Beam


# ---------------------------------------------------------------- one floating frame
def beam_terms(beam: Beam, A, omega, q_f, q_f_dot, gravity):
    """Mass matrix (6 + nf, 6 + nf) and applied forces (Q_v + Q_g - K_f q_f - D q_f_dot)
    of one FFR beam on its own floating frame."""
    inert, qv_body = beam.terms(omega, q_f, q_f_dot)  # element-level sums
    qv = structured.quadratic_velocity(A, qv_body)
    K = beam.stiffness()
    elastic = -mm(K, q_f) - (
        beam.damping_mass * mm(inert.M_ff, q_f_dot) + beam.damping_stiffness * mm(K, q_f_dot)
    )
    Q = qv + ffr.gravity_force(A, gravity, inert) + jnp.concatenate([jnp.zeros(6), elastic])
    return ffr.mass_matrix(A, inert), Q


def beam_dynamic_force(beam: Beam, A, v, v_dot, q_f, gravity):
    """``M_b v_dot - Q_b`` (6 + nf,) of one FFR beam on its own floating frame, O(nf)."""
    f, mff_qd = beam.inertial_force(A, v, v_dot, q_f, gravity)  # O(nf): no M_b
    q_f_dot = v[6:]
    elastic = beam.elastic_force(q_f) + (
        beam.damping_mass * mff_qd + beam.damping_stiffness * beam.elastic_force(q_f_dot)
    )
    return f + jnp.concatenate([jnp.zeros(6, dtype=f.dtype), elastic])


# ---------------------------------------------------------------- a chain of frames
def coordinate_bounds(pieces: tuple[Beam, ...]) -> np.ndarray:
    """Offsets (k + 1,) of each piece's elastic coordinates in the body's q_f (static)."""
    return np.concatenate([[0], np.cumsum([p.n_coords for p in pieces])]).astype(int)


def node_offsets(pieces: tuple[Beam, ...]) -> np.ndarray:
    """The whole beam's node (static, (k,)) at each piece's root: piece i's local node m is
    the beam's node ``offset_i + m``."""
    return np.concatenate([[0], np.cumsum([p.n_elements for p in pieces])[:-1]]).astype(int)


def fraction_bounds(pieces: tuple[Beam, ...], element_fractions) -> np.ndarray:
    """Where each piece starts and ends as fractions of the whole length (static, (k + 1,))."""
    sizes = [p.n_elements for p in pieces]
    fr = np.concatenate([[0.0], np.cumsum(element_fractions)])
    b = fr[np.concatenate([[0], np.cumsum(sizes)])]
    b[-1] = 1.0
    return b


def locate_piece(bounds: np.ndarray, fraction: float) -> tuple[int, float]:
    """The piece holding the point at `fraction` of the whole length and the fraction of
    that piece's length there (static); a point on a boundary belongs to the piece it is
    the root of (its frame then depends on fewer coordinates)."""
    f = float(fraction)
    i = int(min(np.searchsorted(bounds, f, side="right") - 1, bounds.size - 2))
    local = (f - bounds[i]) / (bounds[i + 1] - bounds[i])
    return i, float(min(max(local, 0.0), 1.0))


def split_coords(pieces: tuple[Beam, ...], q_f) -> list:
    """The body's q_f (nf,) cut into each piece's elastic coordinates."""
    b = coordinate_bounds(pieces)
    return [q_f[b[i] : b[i + 1]] for i in range(len(pieces))]


def _structure_groups(pieces: tuple[Beam, ...]) -> list[list[int]]:
    """The pieces of one static structure (element count, fractions, sections), in order
    (static): each group's terms are one vmapped program, so the traced program grows with
    the number of distinct pieces (one or two), not with k."""
    groups: dict = {}
    for i, p in enumerate(pieces):
        groups.setdefault(jax.tree.structure(p), []).append(i)
    return list(groups.values())


def per_piece(pieces: tuple[Beam, ...], fn, *args, shared=()) -> list:
    """``[fn(piece_i, args[0][i], ..., *shared) for each piece]``, vmapped over the pieces of
    each structure (`args`: per-piece lists of arrays, equal shapes within a group)."""
    out: list = [None] * len(pieces)
    for idx in _structure_groups(pieces):
        if len(idx) == 1:
            i = idx[0]
            out[i] = fn(pieces[i], *(a[i] for a in args), *shared)
            continue
        stack = lambda *xs: jnp.stack(xs)
        group = jax.tree.map(stack, *(pieces[i] for i in idx))
        res = jax.vmap(lambda p, *a: fn(p, *a, *shared))(
            group, *(stack(*(a[i] for i in idx)) for a in args)
        )
        for j, i in enumerate(idx):
            out[i] = jax.tree.map(lambda x: x[j], res)
    return out


def piece_frames(pieces: tuple[Beam, ...], q_f) -> tuple:
    """Frames of the pieces in the body frame at q_f: origins r (k, 3) and rotations
    C (k, 3, 3), piece 0 at the body frame, each next one at the tip frame of the one
    before."""
    tips = per_piece(pieces, lambda p, q: p.marker_frame(q, 1.0), split_coords(pieces, q_f))
    r, C = [jnp.zeros(3, dtype=q_f.dtype)], [jnp.eye(3, dtype=q_f.dtype)]
    for u, A_tip in tips[:-1]:
        r.append(r[-1] + mm(C[-1], u))
        C.append(mm(C[-1], A_tip))
    return jnp.stack(r), jnp.stack(C)


def piece_velocities(pieces: tuple[Beam, ...], A, q_f, v) -> list:
    """Quasi-velocity ``[R_dot_i, omega_i, q_fi_dot]`` of every piece (linear in v)."""
    qfd = v[6:]
    (r, C), (dr, dC) = jax.jvp(lambda q: piece_frames(pieces, q), (q_f,), (qfd,))
    omega = v[3:6]
    X = jnp.cross(omega[None, :], r) + dr
    R_dot = v[None, :3] + jnp.sum(X[:, None, :] * A[None, :, :], axis=2)  # rows A X_i
    rel = jnp.sum(C[:, :, :, None] * dC[:, :, None, :], axis=1)  # C_i^T dC_i, skew
    omega_i = jnp.sum(C * omega[None, :, None], axis=1) + jax.vmap(vee)(rel)
    return [
        jnp.concatenate([R_dot[i], omega_i[i], qd_i])
        for i, qd_i in enumerate(split_coords(pieces, qfd))
    ]


def dynamic_force(pieces: tuple[Beam, ...], A, v, v_dot, q_f, gravity):
    """``M_b v_dot - Q_b`` (6 + nf,) of the chained body: ``sum_i J_i^T f_i`` with f_i the
    pieces' single-frame d'Alembert forces at their accelerations ``J_i v_dot + a_i``.

    With ``f_i = [F_i, T_i, G_i]`` (force, moment in the piece's axes, elastic part),
    ``v_i . f_i = F_i . (R_dot + A (omega x r_i + dr_i)) + T_i . (C_i^T omega +
    vee(C_i^T dC_i)) + G_i . q_fi_dot``; the terms in (dr_i, dC_i), linear in q_f_dot through
    the frames' jvp, transpose by one vjp of the frames with the cotangents A^T F_i and
    ``1/2 C_i skew(T_i)`` (since ``T . vee(M) = 1/2 <skew(T), M>`` for a skew M)."""
    vel = lambda A_, q_, v_: piece_velocities(pieces, A_, q_, v_)
    v_i, vdot_i = jax.jvp(vel, (A, q_f, v), (mm(A, skew(v[3:6])), v[6:], v_dot))
    (r, C), frames_vjp = jax.vjp(lambda q: piece_frames(pieces, q), q_f)
    A_i = list(jnp.sum(A[None, :, :, None] * C[:, None, :, :], axis=2))
    forces = per_piece(
        pieces, beam_dynamic_force, A_i, v_i, vdot_i, split_coords(pieces, q_f), shared=(gravity,)
    )
    F = jnp.stack([f[:3] for f in forces])
    T = jnp.stack([f[3:6] for f in forces])
    F_body = jnp.sum(F[:, :, None] * A[None, :, :], axis=1)  # rows A^T F_i
    moment = jnp.sum(jnp.cross(r, F_body) + jnp.sum(C * T[:, None, :], axis=2), axis=0)
    C_skew_T = jnp.sum(C[:, :, :, None] * jax.vmap(skew)(T)[:, None, :, :], axis=2)
    elastic = frames_vjp((F_body, 0.5 * C_skew_T))[0]
    elastic = elastic + jnp.concatenate([f[6:] for f in forces])
    return jnp.concatenate([jnp.sum(F, axis=0), moment, elastic])


def terms(pieces: tuple[Beam, ...], A, omega, q_f, q_f_dot, gravity):
    """Mass matrix and applied forces ``(M_b, Q_b)`` of the chained body: M_b is the FFR
    matrix of its composed mass integrals (:func:`inertia`), and, since the d'Alembert force
    is affine in v_dot (and independent of R_dot), -Q_b is its value at v_dot = 0."""
    v = jnp.concatenate([jnp.zeros(3, dtype=q_f.dtype), omega, q_f_dot])
    zero = jnp.zeros_like(v)
    Q = -dynamic_force(pieces, A, v, zero, q_f, gravity)
    return ffr.mass_matrix(A, inertia(pieces, q_f)), Q


def inertia(pieces: tuple[Beam, ...], q_f) -> ffr.BodyInertia:
    """The body's mass integrals at q_f, read from the blocks of its mass matrix in the
    body frame (``ffr.mass_matrix`` with A = I): the chained body is an FFR body whose
    points move as ``u(q_f) = r_i + C_i u_i(q_fi)``, so that matrix is
    ``sum_i J_i^T M_i J_i`` with M_i piece i's own at its axes C_i and J_i the map from
    ``[R_dot, omega, q_f_dot]`` to the piece's quasi-velocity (:func:`piece_velocities`),
    ``[[I, -skew(r_i), dr_i/dq_f], [0, C_i^T, Theta_i], [0, 0, E_i]]``, where column j of
    Theta_i is ``vee(C_i^T dC_i/dq_j)`` and E_i picks the piece's coordinates. Only the
    frames' first derivatives enter: a much smaller program than the Jacobian of
    :func:`dynamic_force` in v_dot, which is the same matrix (tested against it)."""
    nf, dt = q_f.shape[0], q_f.dtype
    frames = lambda q: piece_frames(pieces, q)
    r, C = frames(q_f)
    dr, dC = jax.jacfwd(frames)(q_f)  # (k, 3, nf), (k, 3, 3, nf)
    rel = jnp.einsum("kji,kjlm->kmil", C, dC)  # C_i^T dC_i/dq_m, skew
    theta = jnp.swapaxes(jax.vmap(jax.vmap(vee))(rel), 1, 2)  # (k, 3, nf)
    b = coordinate_bounds(pieces)
    inert = per_piece(pieces, lambda p, q: p.inertia(q), split_coords(pieces, q_f))
    eye = jnp.eye(nf, dtype=dt)
    M = jnp.zeros((6 + nf, 6 + nf), dtype=dt)
    for i, inert_i in enumerate(inert):
        J = jnp.block(
            [
                [jnp.eye(3, dtype=dt), -skew(r[i]), dr[i]],
                [jnp.zeros((3, 3), dtype=dt), C[i].T, theta[i]],
                [jnp.zeros((b[i + 1] - b[i], 6), dtype=dt), eye[b[i] : b[i + 1]]],
            ]
        )
        M = M + J.T @ ffr.mass_matrix(C[i], inert_i) @ J
    return ffr.BodyInertia(
        mass=M[0, 0],
        first_moment=vee(-M[0:3, 3:6]),
        inertia=M[3:6, 3:6],
        Nbar=M[0:3, 6:],
        M_tf=M[3:6, 6:],
        M_ff=M[6:, 6:],
    )


def point_frame(pieces: tuple[Beam, ...], bounds, q_f, fraction: float):
    """Body-frame position (3,) and rotation (3, 3) of the centre-line point at `fraction`
    of the whole length (static)."""
    i, local = locate_piece(bounds, fraction)
    r, C = piece_frames(pieces, q_f)
    u, A_p = pieces[i].marker_frame(split_coords(pieces, q_f)[i], local)
    return r[i] + C[i] @ u, C[i] @ A_p


def centre_line(pieces: tuple[Beam, ...], q_f, per_element: int):
    """Body-frame centre-line points (P, 3), root to tip, as one beam's: each piece's line
    without its tip, which is the next piece's root, then the last tip."""
    r, C = piece_frames(pieces, q_f)
    lines = []
    for i, (p, q) in enumerate(zip(pieces, split_coords(pieces, q_f))):
        lines.append(r[None, i] + p.centerline(q, per_element) @ C[i].T)
    return jnp.concatenate([ln[:-1] for ln in lines[:-1]] + [lines[-1]])
