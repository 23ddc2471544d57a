"""Point kinematics of one element of the FFR 3D Rayleigh beam (pure functions).

An element of length l [m] starts at x0 [m] along the undeformed centre line and has the
12 nodal coordinates d = (u, v, w, phi, w', v') of its two nodes (see
:mod:`jflex.fem.shape`). A material point at the local coordinate xi in [0, 1] and the
section offset (y, z) [m] moves to the body-frame position u_G of paper eq. 2.8 (see
:mod:`jflex.fem.beam`). :class:`jflex.fem.Beam` vmaps these over elements and points;
the body terms use their quadratics in d, built once (:mod:`jflex.fem.operators`, checked
against these functions in the tests).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._math import mm
from .quadrature import gauss_legendre
from .section import BeamSection
from .shape import centerline_derivatives

__all__ = ["N_SECTION_POINTS", "partial_shortening", "point_position", "section_points"]

# the points of the section rule (:func:`section_points`)
N_SECTION_POINTS = 3

# inner rule for the partial foreshortening integral: integrand degree 4 -> 3 points exact
_INNER_XI, _INNER_W = gauss_legendre(3)


def partial_shortening(
    d: Float[Array, "12"], l: Float[ArrayLike, ""], xi: Float[ArrayLike, ""]
) -> Float[Array, ""]:
    """Foreshortening -1/2 int_0^xi (v0'^2 + w0'^2) l ds [m] inside one element of length
    `l` [m] with nodal coordinates `d` (12,), up to the local coordinate `xi` in [0, 1]
    (exact: 3-point rule)."""

    def integrand(s):
        _, S1, _ = centerline_derivatives(s, l)
        dv, dw = mm(S1[1], d), mm(S1[2], d)
        return dv**2 + dw**2

    if isinstance(xi, float | int | np.floating):  # a fixed point: rows from constants
        _, S1, _ = centerline_derivatives(xi * _INNER_XI, l)
        vals = mm(S1[:, 1], d) ** 2 + mm(S1[:, 2], d) ** 2
    else:
        vals = jax.vmap(integrand)(xi * _INNER_XI)
    return -0.5 * l * xi * jnp.sum(_INNER_W * vals)


def section_points(section: BeamSection) -> tuple[Float[Array, "3 2"], Float[Array, "3"]]:
    """Offsets (y, z) [m] (3, 2) and area fractions (3,) of the section rule: the points
    (a cos t, b sin t) at t = 0, 2 pi / 3, 4 pi / 3 with a = sqrt(2 Iz / A), b = sqrt(2 Iy
    / A), a third each. It integrates 1, y, z, y^2, z^2 and yz over the section exactly
    (A, 0, 0, Iz, Iy, 0 on the principal axes), which is all a point's position, affine
    in (y, z), puts into the inertia terms (quadratic in it); three points are the fewest
    that do, and every mass-point sum costs in proportion to them. Its cubic moments are
    not the section's, nor are the single points physical: only those sums are."""
    a = jnp.sqrt(2.0 * section.Iz / section.A)
    b = jnp.sqrt(2.0 * section.Iy / section.A)
    z = jnp.zeros_like(a)
    s = 0.5 * np.sqrt(3.0)
    yz = jnp.stack([jnp.stack([a, z]), jnp.stack([-0.5 * a, s * b]), jnp.stack([-0.5 * a, -s * b])])
    return yz, jnp.full(N_SECTION_POINTS, 1.0 / N_SECTION_POINTS)


def point_position(
    d: Float[Array, "12"],
    l: Float[ArrayLike, ""],
    x0: Float[ArrayLike, ""],
    us0: Float[ArrayLike, ""],
    xi: Float[ArrayLike, ""],
    y: Float[ArrayLike, ""],
    z: Float[ArrayLike, ""],
    *,
    nonlinear: bool,
    rotary_inertia: bool,
) -> Float[Array, "3"]:
    """Body-frame position u_G [m] (3,) of the material point at the local coordinate `xi`
    and section offset (`y`, `z`) [m] of an element of length `l` [m] starting at `x0` [m],
    with nodal coordinates `d` (12,) and the foreshortening `us0` [m] accumulated before the
    element. `nonlinear` (static) adds the foreshortening; `rotary_inertia` (static) keeps
    the sections' elastic rotation in the axial field (False: Euler-Bernoulli)."""
    S0, S1, _ = centerline_derivatives(xi, l)
    u0, v0, w0, ph = mm(S0, d)
    dv, dw = mm(S1[1], d), mm(S1[2], d)
    if nonlinear:
        us = us0 + partial_shortening(d, l, xi)
    else:
        us = 0.0
    x = x0 + xi * l
    # Euler-Bernoulli drops the sections' elastic rotation from the axial field (no
    # rotary inertia of bending); torsional and rigid-body inertia of the section stay.
    tilt = (y * dv + z * dw) if rotary_inertia else 0.0
    return jnp.stack([x + u0 - tilt + us, y + v0 - z * ph, z + w0 + y * ph])
