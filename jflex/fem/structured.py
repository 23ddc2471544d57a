"""A beam's body terms from element-level sums, without the dense point Jacobian.

The point Jacobian ``N_p = du_p/dq_f`` (3, nf) of a mass point p in element e has only two
parts (see :mod:`jflex.fem.beam`):

    N_p = Nloc_p E_e + e_x C_e^T,      C_e = sum_{e' < e} E_e'^T sigma_e'

where ``E_e`` picks the element's 12 nodal coordinates out of q_f, ``Nloc_p`` (3, 12) is the
derivative of u_p by its own element's coordinates (linear part and the foreshortening
inside the element), ``sigma_e' = d(shortening of element e')/d d_e'`` (12,), and C_e (nf,)
is the gradient of the foreshortening accumulated before element e (zero for the linear
formulation). Then every sum over points factors into per-element sums and the prefix
matrix C (ne, nf): e.g. ``M_ff = sum_e E_e^T D_e E_e + B^T C + C^T B + C^T diag(W) C`` with
``D_e = sum_p w_p Nloc_p^T Nloc_p``, ``B_e = E_e^T sum_p w_p Nloc_p[x]``, ``W_e = sum_p w_p``.
This is the same sum as :func:`jflex.fem.ffr.inertia_from_points` on the dense (P, 3, nf)
Jacobian, reordered (equal to round-off, tested), at O(ne nf^2) instead of O(P nf^2) work
with a program whose size does not depend on nf.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._math import mm, skew
from .ffr import BodyInertia
from .operators import BENDING
from .reference import spread, take
from .shape import N_ELEM_DOF, N_NODE_DOF

if TYPE_CHECKING:
    from .beam import Beam

_EX = np.array([1.0, 0.0, 0.0])


def _node_sums(v):
    """Element vectors (..., ne, 12) summed at their nodes: (..., nn * 6), node by node.
    Element e holds nodes e and e + 1, so the sum is two shifted pads (which XLA fuses,
    where a scatter-add, and its transpose's gather, are kernels of their own)."""
    lead = [(0, 0)] * (v.ndim - 2)
    half = N_ELEM_DOF // 2
    first = jnp.pad(v[..., :half], lead + [(0, 1), (0, 0)])  # element e's first node: e
    second = jnp.pad(v[..., half:], lead + [(1, 0), (0, 0)])  # its second node: e + 1
    return (first + second).reshape(v.shape[:-2] + (-1,))


def scatter(beam: Beam, v):
    """Sum element vectors (..., ne, 12) into the elastic coordinates: (..., nf)."""
    return take(_node_sums(v), beam.kept)


def _rows(beam: Beam, v):
    """Element vectors (ne, 12) as rows of an (ne, nf) matrix (row e = E_e^T v_e)."""
    ne, half = beam.n_elements, N_ELEM_DOF // 2

    def block_diagonal(x):  # (ne, 6) -> (ne, ne * 6): x_e in columns 6e..6e+5 of row e
        wide = jnp.pad(x, [(0, 0), (0, ne * half)]).reshape(-1)[: ne * ne * half]
        return wide.reshape(ne, ne * half)

    first = jnp.pad(block_diagonal(v[:, :half]), [(0, 0), (0, half)])
    second = jnp.pad(block_diagonal(v[:, half:]), [(0, 0), (half, 0)])
    return take(first + second, beam.kept)


def _scatter_blocks(beam: Beam, D):
    """Sum element matrices (ne, 12, 12) into an (nf, nf) matrix."""
    idx, nf = beam.element_map, beam.n_coords
    full = jnp.zeros((nf + 1, nf + 1), dtype=D.dtype)
    return full.at[idx[:, :, None], idx[:, None, :]].add(D)[:nf, :nf]


class _LocalJacobian(NamedTuple):
    """``Nloc_p = L_p - e_x (G_g d)^T`` (3, 12) of every mass point, kept factored: the
    linear maps L (ne, Pe, 3, 12) and the foreshortening rows ``G_g d`` (ne, ng, 12), None
    for the linear formulation. Products with it never form the (ne, Pe, 3, 12) array."""

    L: Array
    Gd: Array | None

    def full(self) -> Array:
        if self.Gd is None:
            return self.L
        per_point = jnp.repeat(self.Gd, self.L.shape[1] // self.Gd.shape[1], axis=1)
        return self.L.at[..., 0, :].add(-per_point)

    def transpose(self, y: Array) -> Array:
        """sum_p Nloc_p^T y_p (ne, 12) for point vectors y (ne, Pe, 3)."""
        ne, pe, dim, na = self.L.shape  # one (1, 3 Pe) x (3 Pe, 12) product per element,
        # on L as stored (an einsum over (p, i) let XLA copy L into another order each time)
        k = pe * dim
        out = jnp.einsum("ek,eka->ea", y.reshape(ne, k), self.L.reshape(ne, k, na))
        if self.Gd is None:
            return out
        ne, ng = self.Gd.shape[:2]
        yx = jnp.sum(y[..., 0].reshape(ne, ng, -1), axis=2)  # (ne, ng)
        return out - jnp.einsum("ega,eg->ea", self.Gd, yx)


def _point_data(beam: Beam, q_f, q_f_dot, q_f_ddot=None):
    """Per element and mass point: u, the local Jacobian Nloc (:class:`_LocalJacobian`),
    the local parts of udot and uddot0, weights; plus per element sigma, and ``N_p
    q_f_ddot`` where `q_f_ddot` is given (else None).

    Shapes (ne, Pe, ...), Pe = Gauss points x section points. From the precomputed
    quadratics of :mod:`jflex.fem.operators`: ``u = X + L d + e_x us``, ``Nloc = L - e_x
    (G_g d)^T``, with the foreshortening ``us``, its rate and its second-order rate
    ``-dd^T G dd`` accumulated before the element and inside it. Each product with an
    operator is one batched matrix-vector product (XLA's CPU batched products of a few
    columns measured slower than as many of those), the foreshortening's on the bending
    coordinates alone, and the sums over the elements before each one are one product
    with a constant triangular matrix for all four quantities.
    """
    ops = beam.operators()
    L = ops.linear
    ne, n_points = ops.masses.shape
    vectors = (q_f, q_f_dot) if q_f_ddot is None else (q_f, q_f_dot, q_f_ddot)
    rows = _element_rows(beam, *vectors)  # (k, ne, 12)
    apply = lambda x: jnp.einsum("epia,ea->epi", L, x)
    u, ud = ops.positions + apply(rows[0]), apply(rows[1])
    acc = None if q_f_ddot is None else apply(rows[2])
    udd = jnp.zeros_like(u)
    if beam.formulation != "nonlinear":
        return u, _LocalJacobian(L, None), ud, udd, ops.masses, jnp.zeros((ne, N_ELEM_DOF)), acc
    # the foreshortening (x component) of u, its rate, its second-order rate and of
    # N_p q_f_ddot: within the element up to the Gauss point, plus before the element
    ng = ops.shortening.shape[1]
    G, Ge = ops.bending_shortening, ops.bending_element_shortening  # (ne, [ng,] 8, 8)
    # the bending coordinates by a product (a gather's transpose, in reverse mode, is a
    # scatter, which XLA's CPU code runs as a loop of a few kernels per coordinate)
    bent = _picked(rows)
    d, dd = bent[0], bent[1]
    G_d = jnp.einsum("egab,eb->ega", G, d)  # (ne, ng, 8)
    G_dd = jnp.einsum("egab,eb->ega", G, dd)
    Ge_d = jnp.einsum("eab,eb->ea", Ge, d)  # (ne, 8)
    Ge_dd = jnp.einsum("eab,eb->ea", Ge, dd)

    def forms(g_d, g_dd, x, xd, x2):
        parts = [-0.5 * jnp.sum(x * g_d, axis=-1), -jnp.sum(xd * g_d, axis=-1)]
        parts.append(-jnp.sum(xd * g_dd, axis=-1))
        if x2 is not None:
            parts.append(-jnp.sum(x2 * g_d, axis=-1))
        return jnp.stack(parts, axis=-1)

    d2 = None if q_f_ddot is None else bent[2]
    whole = forms(Ge_d, Ge_dd, d, dd, d2)  # (ne, 3 or 4)
    inside = forms(G_d, G_dd, d[:, None], dd[:, None], None if d2 is None else d2[:, None])
    x_part = jnp.repeat(inside + _before(whole)[:, None, :], n_points // ng, axis=1)
    u = u.at[..., 0].add(x_part[..., 0])
    ud = ud.at[..., 0].add(x_part[..., 1])
    udd = udd.at[..., 0].set(x_part[..., 2])
    if acc is not None:
        acc = acc.at[..., 0].add(x_part[..., 3])
    sigma = -_widen(Ge_d)  # d(shortening of the element) / d d_e
    return u, _LocalJacobian(L, _widen(G_d)), ud, udd, ops.masses, sigma, acc


def _prefix(beam: Beam, sigma):
    """C (ne, nf): row e = gradient of the foreshortening accumulated before element e."""
    S = _rows(beam, sigma)
    return jnp.cumsum(S, axis=0) - S


def inertia(beam: Beam, q_f: Float[Array, " nf"]) -> BodyInertia:
    """:meth:`jflex.fem.Beam.inertia` by element-level sums (module docstring)."""
    return terms(beam, q_f, jnp.zeros_like(q_f), jnp.zeros(3))[0]


def terms(
    beam: Beam, q_f: Float[Array, " nf"], q_f_dot: Float[Array, " nf"], omega: Float[Array, "3"]
) -> tuple[BodyInertia, Float[Array, " n"]]:
    """Mass integrals and the body-frame quadratic velocity vector at (q_f, q_f_dot, omega).

    Returns ``(inertia, Q_v_body)`` where ``Q_v_body = [sum w b (3), sum w u x b (3),
    sum w N^T b (nf)]`` with ``b = omega x (omega x u) + 2 omega x udot + uddot0``; see
    :func:`quadratic_velocity`.
    """
    u, jac, ud, udd, w, sigma, _ = _point_data(beam, q_f, q_f_dot)
    Nloc = jac.full()
    nonlinear = beam.formulation == "nonlinear"
    mass = jnp.sum(w)
    S = jnp.einsum("ep,epi->i", w, u)
    uu = jnp.einsum("ep,epi,epj->ij", w, u, u)
    J = jnp.trace(uu) * jnp.eye(3) - uu
    # skew(u) Nloc column-wise
    uxN = jnp.cross(u[..., :, None], Nloc, axisa=2, axisb=2, axisc=2)
    Nbar = scatter(beam, jnp.einsum("ep,epia->iea", w, Nloc))
    M_tf = scatter(beam, jnp.einsum("ep,epia->iea", w, uxN))
    M_ff = _scatter_blocks(beam, jnp.einsum("ep,epia,epib->eab", w, Nloc, Nloc))

    om = jnp.broadcast_to(omega, u.shape)
    b = jnp.cross(om, jnp.cross(om, u)) + 2.0 * jnp.cross(om, ud) + udd
    Qr = jnp.einsum("ep,epi->i", w, b)
    Qt = jnp.einsum("ep,epi->i", w, jnp.cross(u, b))
    Qf = scatter(beam, jnp.einsum("ep,epia,epi->ea", w, Nloc, b))

    if nonlinear:
        C = _prefix(beam, sigma)  # (ne, nf)
        W = jnp.sum(w, axis=1)  # element masses
        Nbar = Nbar + jnp.outer(_EX, W @ C)
        A = jnp.einsum("ep,epi->ei", w, jnp.cross(u, jnp.broadcast_to(_EX, u.shape)))
        M_tf = M_tf + A.T @ C
        B = _rows(beam, jnp.einsum("ep,epa->ea", w, Nloc[:, :, 0, :]))
        cross = B.T @ C
        M_ff = M_ff + cross + cross.T + C.T @ (W[:, None] * C)
        Qf = Qf + C.T @ jnp.einsum("ep,ep->e", w, b[..., 0])
    inert = BodyInertia(mass, S, J, Nbar, M_tf, 0.5 * (M_ff + M_ff.T))
    return inert, jnp.concatenate([Qr, Qt, Qf])


# the exclusive prefix sums over a beam's elements as one product with a constant matrix
# up to this many elements (a cumsum is several reduce-window kernels on CPU; measured at
# 50 elements; a 256 x 256 product is 65k multiply-adds a column)
_PREFIX_BY_PRODUCT = 256


def _before(x):
    """``sum_{e' < e} x_e'`` along axis 0 of x (ne, ...)."""
    ne = x.shape[0]
    if ne > _PREFIX_BY_PRODUCT:
        return jnp.cumsum(x, axis=0) - x
    lower = jnp.asarray(np.tril(np.ones((ne, ne)), -1), dtype=x.dtype)
    return jnp.tensordot(lower, x, axes=1)


def _after(x):
    """``sum_{e' > e} x_e'`` along axis 0 of x (ne, ...)."""
    ne = x.shape[0]
    if ne > _PREFIX_BY_PRODUCT:
        return jnp.sum(x, axis=0, keepdims=True) - jnp.cumsum(x, axis=0)
    upper = jnp.asarray(np.triu(np.ones((ne, ne)), 1), dtype=x.dtype)
    return jnp.tensordot(upper, x, axes=1)


# the bending coordinates' rows of the (12,) element identity: rows @ x picks them from an
# element vector, x @ rows places a vector on them into the 12 coordinates (products with
# a constant 0/1 matrix, which XLA's CPU code runs as one or two kernels, where slices and
# zeros, or a gather's transpose, were a few per coordinate; exact at the highest
# precision, which keeps accelerators' float32 products from rounding them; a NaN or inf
# anywhere in the element vector spreads to all its bending coordinates)
_BENDING_ROWS = np.eye(N_ELEM_DOF)[np.asarray(BENDING)]  # (8, 12)


def _widen(x):
    """Vectors on the bending coordinates (..., 8) as element vectors (..., 12), zero on
    the others."""
    rows = jnp.asarray(_BENDING_ROWS, dtype=x.dtype)
    return jnp.einsum("...a,ai->...i", x, rows, precision=jax.lax.Precision.HIGHEST)


def _picked(x):
    """The bending coordinates (..., 8) of element vectors (..., 12)."""
    rows = jnp.asarray(_BENDING_ROWS, dtype=x.dtype)
    return jnp.einsum("...i,ai->...a", x, rows, precision=jax.lax.Precision.HIGHEST)


def _element_rows(beam: Beam, *vectors):
    """Element coordinates of several vectors (nf,) at once: (k, ne, 12)."""
    q_n = spread(jnp.stack(vectors), beam.kept, N_NODE_DOF * beam.n_nodes)
    q_n = q_n.reshape(len(vectors), beam.n_nodes, N_NODE_DOF)
    return jnp.concatenate([q_n[:, :-1], q_n[:, 1:]], axis=2)


def inertial_force(
    beam: Beam,
    A: Float[Array, "3 3"],
    v: Float[Array, " n"],
    v_dot: Float[Array, " n"],
    q_f: Float[Array, " nf"],
    gravity: Float[Array, "3"],
) -> tuple[Float[Array, " n"], Float[Array, " nf"]]:
    """``M_b v_dot - Q_v - Q_g`` (6 + nf,) and ``M_ff q_f_dot`` (nf,), matrix-free.

    By d'Alembert over the mass points, ``sum_p w_p L_p^T (r_ddot_p - g)`` with the body-
    frame point acceleration ``A^T R_ddot + alpha x u + omega x (omega x u) + 2 omega x
    udot + uddot`` (uddot = N q_f_ddot plus the foreshortening's second-order rate), for
    the quasi-velocity v = [R_dot, omega, q_f_dot] and its rate v_dot = [R_ddot, alpha,
    q_f_ddot]. The same sums as :func:`terms` (equal to round-off, tested) at O(nf) work
    (the prefix sums as triangular products are O(ne^2), a small part up to
    `_PREFIX_BY_PRODUCT` elements): no (nf, nf) matrix is formed, which is what a residual
    evaluated at every Newton iteration needs. The sums over the elements after each one
    are one product with a constant triangular matrix for both point sums
    (:func:`_point_data` for the rest)."""
    omega = v[3:6]
    R_ddot, alpha = v_dot[:3], v_dot[3:6]
    u, jac, ud, udd, w, sigma, acc = _point_data(beam, q_f, v[6:], v_dot[6:])
    # alpha x u + omega x (omega x u) + 2 omega x udot as 3 x 3 maps of the points, term by
    # term (one fused kernel; a cross product of point arrays is a concatenation of its own)
    W = skew(omega)
    rate, coriolis = skew(alpha) + mm(W, W), 2.0 * W
    a = mm(A.T, R_ddot - gravity)[None, None, :] + udd + acc
    for j in range(3):
        a = a + u[..., j : j + 1] * rate[None, None, :, j]
        a = a + ud[..., j : j + 1] * coriolis[None, None, :, j]
    wa = w[..., None] * a
    f_r = mm(A, jnp.sum(wa, axis=(0, 1)))
    f_t = jnp.sum(jnp.cross(u, wa), axis=(0, 1))
    # sum_p N_p^T y_p for y = w a (the force) and y = w u_dot (M_ff q_f_dot): the local
    # Jacobian's sums, plus C^T z (z_e = sum_p y_p[x]) as sigma_e sum_{e' > e} z_e'
    wud = w[..., None] * ud
    F = [jac.transpose(wa), jac.transpose(wud)]
    if beam.formulation == "nonlinear":
        z = jnp.stack([jnp.sum(wa[..., 0], axis=1), jnp.sum(wud[..., 0], axis=1)], axis=1)
        after = _after(z)  # (ne, 2)
        F = [F[0] + sigma * after[:, :1], F[1] + sigma * after[:, 1:]]
    return jnp.concatenate([f_r, f_t, scatter(beam, F[0])]), scatter(beam, F[1])


def quadratic_velocity(A: Float[Array, "3 3"], qv_body: Float[Array, " n"]) -> Float[Array, " n"]:
    """Q_v (paper 2.26) from :func:`terms`' body-frame sums: ``-[A sum w b, sum w u x b,
    sum w N^T b]``."""
    return -jnp.concatenate([mm(A, qv_body[:3]), qv_body[3:]])
