"""The beam's mass points as quadratics in their element's coordinates (precomputed).

The body-frame position of a mass point p of element e (:func:`jflex.fem.kinematics.
point_position`) is exactly quadratic in the element's nodal coordinates d (12,):

    u_p(d) = X_p + L_p d + e_x (us0_e - 1/2 d^T G_g d)

with X_p the undeformed position, L_p (3, 12) the linear map (centre line, twist and, for
the Rayleigh beam, the sections' tilt), G_g (12, 12) the foreshortening inside the element
up to the point's Gauss abscissa g and us0_e the foreshortening accumulated before the
element, ``-1/2 sum_{e' < e} d_e'^T G_e' d_e'`` with G_e the whole element's. The matrices
depend on the lengths and sections only: built once (before a time loop) they turn each
use of the kinematics into a few contractions instead of tracing the shape functions and
their quadrature again. The element stiffness matrices (the Hessians of the element
strain energies) are built the same way.

Each matrix is a sum of NumPy constants (the shape functions' polynomial rows integrated
by Gauss quadrature once, :func:`jflex.fem.shape.static_rows`) times powers of the element
length and the section's values, so building them traces a handful of operations however
the beam is refined. The tests check them against the Hessians of the kinematics and of
the strain energy by autodiff.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import kinematics
from .quadrature import gauss_legendre
from .shape import static_rows

if TYPE_CHECKING:
    from .beam import Beam

__all__ = [
    "BENDING",
    "PointOperators",
    "element_shortening",
    "element_stiffness",
    "point_operators",
]


# an element's bending coordinates (v, theta_z, then w, theta_y, of both nodes): the
# foreshortening (v'^2 + w'^2) / 2 depends on these alone
BENDING = np.array([1, 5, 7, 11, 2, 4, 8, 10])


class PointOperators(eqx.Module):
    """Per element e, Gauss point g and section point s (mass point p = (g, s), in the
    order of :meth:`jflex.fem.Beam.points`): see the module docstring.

    - `positions`: X_p [m] (ne, P, 3).
    - `linear`: L_p (ne, P, 3, 12).
    - `shortening`: G_g [1/m] (ne, ng, 12, 12), foreshortening from the element's start
      to its Gauss point g.
    - `element_shortening`: G_e [1/m] (ne, 12, 12), over the whole element.
    - `masses`: point masses [kg] (ne, P).
    - `bending_shortening`, `bending_element_shortening`: G_g and G_e on the bending
      coordinates :data:`BENDING` only (ne, ng, 8, 8) and (ne, 8, 8), the only ones the
      foreshortening depends on (the rest of G is zero).
    """

    positions: Float[Array, "ne P 3"]
    linear: Float[Array, "ne P 3 12"]
    shortening: Float[Array, "ne ng 12 12"]
    element_shortening: Float[Array, "ne 12 12"]
    masses: Float[Array, "ne P"]
    bending_shortening: Float[Array, "ne ng 8 8"]
    bending_element_shortening: Float[Array, "ne 8 8"]


def _gram(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """sum_n w_n (a_n + l b_n)^T (a_n + l b_n) as its coefficients of 1, l, l^2: (3, 12, 12)
    for rows a, b (n, 12)."""
    ab = np.einsum("n,na,nb->ab", w, a, b)
    return np.stack(
        [np.einsum("n,na,nb->ab", w, a, a), ab + ab.T, np.einsum("n,na,nb->ab", w, b, b)]
    )


def _in_length(coeffs: np.ndarray, l, power):
    """``l^power (c0 + l c1 + l^2 c2)`` for coefficient matrices (3, 12, 12) and lengths
    l (ne,): (ne, 12, 12)."""
    powers = jnp.stack([l**power, l ** (power + 1), l ** (power + 2)], axis=1)  # (ne, 3)
    return jnp.einsum("ek,kab->eab", powers, jnp.asarray(coeffs))


# axial u0 (row 0) and twist phi (row 3) enter by their slopes, v0 and w0 (rows 1, 2) by
# their curvatures: (row, derivative order, the section's stiffness)
_STRAIN_TERMS = (
    (0, 1, lambda s: s.E * s.A),
    (3, 1, lambda s: s.G * s.J),
    (1, 2, lambda s: s.E * s.Iz),
    (2, 2, lambda s: s.E * s.Iy),
)


def element_stiffness(beam: Beam) -> Float[Array, "ne 12 12"]:
    """Element stiffness matrices: ``K_e = l int_0^1 (EA S0'^T S0' + GJ phi'^T phi' + EIz
    v''^T v'' + EIy w''^T w'') dxi`` (the Hessians of the strain energy of paper 2.32, by
    the same Gauss rule as :meth:`jflex.fem.Beam.strain_energy`)."""
    xg, wg = gauss_legendre(max(2, beam.quadrature_order))
    l, secs = beam.element_lengths(), beam.element_sections()
    K = 0.0
    for row, order, stiffness in _STRAIN_TERMS:
        a, b = static_rows(xg, order)
        # l (a + l b)^T (a + l b) / l^(2 order): the x-derivative's Gram matrix times dx = l dxi
        K = K + stiffness(secs)[:, None, None] * _in_length(
            _gram(a[:, row], b[:, row], wg), l, 1 - 2 * order
        )
    return K


def _shortening_matrices(xi: np.ndarray, l) -> Float[Array, "ne n 12 12"]:
    """G at the local coordinates xi (n,): the foreshortening from the element's start to
    xi is -1/2 d^T G d, ``G = l xi int_0^1 (v'^T v' + w'^T w')(xi s) ds`` (3-point rule in s,
    exact)."""
    s, w = gauss_legendre(3)
    out = []
    for x in np.asarray(xi, dtype=float):
        a, b = static_rows(x * s, 1)
        coeffs = x * sum(_gram(a[:, r], b[:, r], w) for r in (1, 2))
        out.append(_in_length(coeffs, l, -1))
    return jnp.stack(out, axis=1)


def element_shortening(beam: Beam) -> Float[Array, "ne 12 12"]:
    """G_e (ne, 12, 12) of every element: its foreshortening is -1/2 d^T G_e d."""
    return _shortening_matrices(np.ones(1), beam.element_lengths())[:, 0]


def point_operators(beam: Beam) -> PointOperators:
    """The :class:`PointOperators` of `beam` at its lengths and sections (differentiable in
    both)."""
    xg, _ = gauss_legendre(beam.quadrature_order)
    l, x0 = beam.element_lengths(), beam.element_starts()
    yz, _ = jax.vmap(kinematics.section_points)(beam.element_sections())  # (ne, ns, 2)
    y, z = yz[..., 0][:, None, :, None], yz[..., 1][:, None, :, None]  # (ne, 1, ns, 1)
    a0, b0 = (jnp.asarray(r)[None] for r in static_rows(xg, 0))  # (1, ng, 4, 12)
    a1, b1 = (jnp.asarray(r)[None] for r in static_rows(xg, 1))
    lb = l[:, None, None, None]
    S0 = (a0 + lb * b0)[:, :, None]  # (ne, ng, 1, 4, 12)
    S1 = ((a1 + lb * b1) / lb)[:, :, None]
    tilt = y * S1[..., 1, :] + z * S1[..., 2, :] if beam.rotary_inertia else 0.0
    rows = (
        S0[..., 0, :] - tilt,
        S0[..., 1, :] - z * S0[..., 3, :],
        S0[..., 2, :] + y * S0[..., 3, :],
    )
    L = jnp.stack(jnp.broadcast_arrays(*rows), axis=-2)  # (ne, ng, ns, 3, 12)
    ne, ng, ns = beam.n_elements, xg.size, yz.shape[1]
    x = x0[:, None, None] + l[:, None, None] * jnp.asarray(xg)[None, :, None]
    X = jnp.stack(jnp.broadcast_arrays(x, y[..., 0], z[..., 0]), axis=-1)  # (ne, ng, ns, 3)
    G = _shortening_matrices(xg, l)
    Ge = element_shortening(beam)
    masses = beam.point_masses().reshape(ne, -1)
    b = BENDING
    return PointOperators(
        X.reshape(ne, ng * ns, 3),
        L.reshape(ne, ng * ns, 3, 12),
        G,
        Ge,
        masses,
        G[:, :, b[:, None], b[None, :]],
        Ge[:, b[:, None], b[None, :]],
    )
