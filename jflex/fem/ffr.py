"""Floating-frame-of-reference algebra shared by all bodies (paper eqs. 2.22-2.31).

A body's configuration is ``(R, A, q_f)``: frame origin R (global), rotation A (body to
global) and elastic coordinates q_f. Its velocity is the quasi-velocity
``v = [R_dot (global, 3), omega (body frame, 3), q_f_dot (nf)]``. A material point has the
body-frame position ``u(q_f)`` and the global position ``r = R + A u``, so that
``r_dot = L v`` with ``L = [I, -A skew(u), A N]`` and ``N = du/dq_f``.

The body terms are sums over mass points (quadrature points of a beam) with masses ``w``:

    M   = sum_p w_p L_p^T L_p
    Q_v = -sum_p w_p L_p^T (dL_p/dt v)        (quadratic velocity vector)
    Q_g = sum_p w_p L_p^T g                   (gravity)
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._math import mm, skew


class BodyInertia(eqx.Module):
    """Mass integrals of a body at one elastic state (all in the body frame).

    **Fields:** `mass` [kg]; `first_moment` S = sum w u [kg m] (3,); `inertia` J = sum w
    (|u|^2 I - u u^T) about the frame origin [kg m^2] (3, 3); `Nbar` = sum w N (3, nf);
    `M_tf` = sum w skew(u) N (3, nf); `M_ff` = sum w N^T N (nf, nf).
    """

    mass: Float[Array, ""]
    first_moment: Float[Array, "3"]
    inertia: Float[Array, "3 3"]
    Nbar: Float[Array, "3 nf"]
    M_tf: Float[Array, "3 nf"]
    M_ff: Float[Array, "nf nf"]


def inertia_from_points(
    u: Float[Array, "P 3"], N: Float[Array, "P 3 nf"], w: Float[Array, " P"]
) -> BodyInertia:
    """Mass integrals of a cloud of mass points at positions `u` with Jacobians `N`."""
    mass = jnp.sum(w)
    S = jnp.einsum("p,pi->i", w, u)
    uu = jnp.einsum("p,pi,pj->ij", w, u, u)
    J = jnp.trace(uu) * jnp.eye(3) - uu
    Nbar = jnp.einsum("p,pia->ia", w, N)
    # skew(u) N = u x N(:, a) column-wise
    uxN = jnp.cross(u[:, :, None], N, axisa=1, axisb=1, axisc=1)
    M_tf = jnp.einsum("p,pia->ia", w, uxN)
    M_ff = jnp.einsum("p,pia,pib->ab", w, N, N)
    return BodyInertia(mass, S, J, Nbar, M_tf, M_ff)


def mass_matrix(A: Float[Array, "3 3"], inertia: BodyInertia) -> Float[Array, "n n"]:
    """Body mass matrix in the quasi-velocities ``[R_dot, omega, q_f_dot]`` (paper 2.22)."""
    m, S = inertia.mass, inertia.first_moment
    nf = inertia.M_ff.shape[0]
    M_rr = m * jnp.eye(3)
    M_rt = -mm(A, skew(S))
    M_rf = mm(A, inertia.Nbar)
    top = jnp.concatenate([M_rr, M_rt, M_rf], axis=1)
    mid = jnp.concatenate([M_rt.T, inertia.inertia, inertia.M_tf], axis=1)
    bot = jnp.concatenate([M_rf.T, inertia.M_tf.T, inertia.M_ff], axis=1)
    M = jnp.concatenate([top, mid, bot], axis=0)
    del nf
    return 0.5 * (M + M.T)


def quadratic_velocity_from_points(
    A: Float[Array, "3 3"],
    omega: Float[Array, "3"],
    u: Float[Array, "P 3"],
    N: Float[Array, "P 3 nf"],
    udot: Float[Array, "P 3"],
    uddot0: Float[Array, "P 3"],
    w: Float[Array, " P"],
) -> Float[Array, " n"]:
    """Quadratic velocity vector ``Q_v`` (paper 2.26) from mass points.

    `udot` = N q_f_dot and `uddot0` = d^2u/dq_f^2 [q_f_dot, q_f_dot] (the foreshortening's
    second-order term) are body-frame point velocities/accelerations at q_f_ddot = 0.
    """
    om = jnp.broadcast_to(omega, u.shape)
    b = jnp.cross(om, jnp.cross(om, u)) + 2.0 * jnp.cross(om, udot) + uddot0
    Qr = -mm(A, jnp.einsum("p,pi->i", w, b))
    Qt = -jnp.einsum("p,pi->i", w, jnp.cross(u, b))
    Qf = -jnp.einsum("p,pia,pi->a", w, N, b)
    return jnp.concatenate([Qr, Qt, Qf])


def gravity_force(
    A: Float[Array, "3 3"], g: Float[Array, "3"], inertia: BodyInertia
) -> Float[Array, " n"]:
    """Generalized gravity ``Q_g`` (paper 2.28) for the global gravity vector `g` [m/s^2]."""
    gb = mm(A.T, g)
    return jnp.concatenate(
        [inertia.mass * g, jnp.cross(inertia.first_moment, gb), mm(inertia.Nbar.T, gb)]
    )


def point_force(
    A: Float[Array, "3 3"],
    force: Float[Array, "3"],
    u_p: Float[Array, "3"],
    N_p: Float[Array, "3 nf"],
) -> Float[Array, " n"]:
    """Generalized force ``Q_e`` (paper 2.31) of a global force at body-frame point `u_p`."""
    fb = mm(A.T, force)
    return jnp.concatenate([force, jnp.cross(u_p, fb), mm(N_p.T, fb)])
