"""The FFR 3D Rayleigh beam: kinematics, foreshortening and body-level terms.

Body frame: origin at the beam's root, x along the undeformed centre line, y and z the
principal axes of the sections. A material point (x, y, z) moves to (paper eq. 2.8)

    u_G = (x + u0 - y v0' - z w0' + u_s,  y + v0 - z phi,  z + w0 + y phi)

with the Mayo-Dominguez foreshortening ``u_s(x) = -1/2 int_0^x (v0'^2 + w0'^2) ds``
accumulated over all elements between the root and the point (paper eqs. 2.9-2.12).
Everything is evaluated by Gauss quadrature, vmapped over elements and points: no Python
loop over elements is traced, so compile time does not grow with the element count.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._arrays import as_float
from .._checks import check_value
from .._math import mm, rot_123
from . import ffr, kinematics, operators, structured
from .operators import PointOperators, point_operators
from .quadrature import gauss_legendre
from .reference import kept_dofs, spread
from .section import BeamSection, check_positive
from .shape import N_ELEM_DOF, N_NODE_DOF, centerline_derivatives

FORMULATIONS = ("linear", "nonlinear")


def _gather_padded(v: Array, index: np.ndarray, pad: bool = True) -> Array:
    """``concatenate([v, [0]])[index]`` for a fixed index array (pad=False: ``v[index]``),
    as one gather: the indices are known in range, so none of NumPy indexing's checks."""
    if pad:
        v = jnp.concatenate([v, jnp.zeros(1, dtype=v.dtype)])
    dims = jax.lax.GatherDimensionNumbers(
        offset_dims=(), collapsed_slice_dims=(0,), start_index_map=(0,)
    )
    idx = np.asarray(index, dtype=np.int32)[..., None]
    return jax.lax.gather(v, idx, dims, (1,), mode="promise_in_bounds")


class Beam(eqx.Module):
    """A straight FFR beam of `n_elements` 2-node 3D Rayleigh elements.

    **Arguments:**
    - `length`: L [m] (a JAX scalar: differentiable).
    - `section`: a :class:`BeamSection`, or a sequence of them with `section_of_element`.
    - `n_elements`: number of elements (static).
    - `reference`: reference condition fixing the body frame: ``"clamped-free"`` (root node
      fixed, cantilever frame) or ``"pinned-pinned"`` (chord frame: u, v, w, theta_x zero at
      the root, v, w zero at the tip).
    - `formulation`: ``"nonlinear"`` keeps the foreshortening term (geometric stiffening),
      ``"linear"`` drops it.
    - `rotary_inertia`: True = Rayleigh beam (rotary inertia of the bending sections);
      False = Euler-Bernoulli (no bending rotary inertia; torsional inertia kept). Section
      integrals use a 3-point rule, exact for both (:func:`jflex.fem.kinematics.section_points`).
    - `quadrature_order`: Gauss points per element along x (6 integrates every term exactly).
    - `element_fractions`: element lengths as fractions of L (default uniform; static).
    - `damping_mass`, `damping_stiffness`: Rayleigh damping ``-(a M_ff + b K_f) q_f_dot``.
    """

    length: Float[Array, ""]
    sections: tuple[BeamSection, ...]
    damping_mass: Float[Array, ""]
    damping_stiffness: Float[Array, ""]
    n_elements: int = eqx.field(static=True)
    section_of_element: tuple[int, ...] = eqx.field(static=True)
    element_fractions: tuple[float, ...] = eqx.field(static=True)
    reference: str = eqx.field(static=True)
    formulation: str = eqx.field(static=True)
    rotary_inertia: bool = eqx.field(static=True)
    quadrature_order: int = eqx.field(static=True)
    # K_f and the element matrices computed once (see `with_stiffness`); None: where used
    stiffness_matrix: Float[Array, "nf nf"] | None
    element_stiffness_matrices: Float[Array, "ne 12 12"] | None
    # the mass points' quadratics built once (see `with_constants`); None: where used
    kept_operators: PointOperators | None

    def __init__(
        self,
        length: ArrayLike,
        section: BeamSection | Sequence[BeamSection],
        n_elements: int,
        *,
        reference: Literal["clamped-free", "pinned-pinned"] = "clamped-free",
        formulation: Literal["linear", "nonlinear"] = "nonlinear",
        rotary_inertia: bool = True,
        quadrature_order: int = 6,
        section_of_element: Sequence[int] | None = None,
        element_fractions: Sequence[float] | None = None,
        damping_mass: ArrayLike = 0.0,
        damping_stiffness: ArrayLike = 0.0,
    ):
        if isinstance(n_elements, bool) or not isinstance(n_elements, int | np.integer):
            raise ValueError(f"Beam: n_elements must be an integer >= 1, got {n_elements!r}")
        if n_elements < 1:
            raise ValueError(f"Beam: n_elements must be >= 1, got {n_elements}")
        check_positive("length", length, "Beam:")
        if formulation not in FORMULATIONS:
            raise ValueError(
                f"Beam: unknown formulation {formulation!r}; choose one of {FORMULATIONS}"
            )
        kept_dofs(reference, int(n_elements))  # validates the name
        sections = (section,) if isinstance(section, BeamSection) else tuple(section)
        if not sections or not all(isinstance(s, BeamSection) for s in sections):
            raise ValueError("Beam: section must be a BeamSection or a sequence of them")
        if section_of_element is None:
            if len(sections) not in (1, n_elements):
                raise ValueError(
                    f"Beam: {len(sections)} sections for {n_elements} elements; pass "
                    "section_of_element to say which element uses which section"
                )
            section_of_element = [0] * n_elements if len(sections) == 1 else range(n_elements)
        section_of_element = tuple(int(i) for i in section_of_element)
        if len(section_of_element) != n_elements or not all(
            0 <= i < len(sections) for i in section_of_element
        ):
            raise ValueError(
                f"Beam: section_of_element must list {n_elements} indices into the "
                f"{len(sections)} sections, got {section_of_element}"
            )
        if element_fractions is None:
            element_fractions = [1.0 / n_elements] * n_elements
        fr = np.asarray(element_fractions, dtype=float)
        if fr.shape != (n_elements,) or np.any(fr <= 0) or abs(fr.sum() - 1.0) > 1e-12:
            raise ValueError(
                "Beam: element_fractions must be n_elements positive numbers summing to 1"
            )
        gauss_legendre(quadrature_order)
        for name, val in (("damping_mass", damping_mass), ("damping_stiffness", damping_stiffness)):
            check_value("Beam:", name, val, "nonnegative")
        self.length = as_float(length)
        self.sections = sections
        self.damping_mass = as_float(damping_mass)
        self.damping_stiffness = as_float(damping_stiffness)
        self.n_elements = int(n_elements)
        self.section_of_element = section_of_element
        self.element_fractions = tuple(float(f) for f in fr)
        self.reference = reference
        self.formulation = formulation
        self.rotary_inertia = bool(rotary_inertia)
        self.quadrature_order = int(quadrature_order)
        self.stiffness_matrix = None
        self.element_stiffness_matrices = None
        self.kept_operators = None

    # ------------------------------------------------------------------ layout (static)
    @property
    def n_nodes(self) -> int:
        return self.n_elements + 1

    @property
    def kept(self) -> np.ndarray:
        """Indices of the nodal coordinates kept as elastic coordinates (B2 of paper 2.3)."""
        return kept_dofs(self.reference, self.n_elements)

    @property
    def n_coords(self) -> int:
        """Number of elastic coordinates nf."""
        return int(self.kept.size)

    def locate(self, x_fraction: float) -> tuple[int, float]:
        """Element index and local coordinate xi in [0, 1] of the point at x = fraction * L."""
        f = float(x_fraction)
        if not (0.0 <= f <= 1.0):
            raise ValueError(f"point at {f} L lies outside the beam (0 <= x <= L)")
        bounds = np.concatenate([[0.0], np.cumsum(self.element_fractions)])
        e = int(min(np.searchsorted(bounds, f, side="right") - 1, self.n_elements - 1))
        xi = (f - bounds[e]) / self.element_fractions[e]
        return e, float(min(max(xi, 0.0), 1.0))

    def split(self, k: int) -> tuple["Beam", ...]:
        """The beam cut into k consecutive pieces (static k, 1 <= k <= n_elements), each a
        clamped-free beam of its share of the elements (as even as the count allows): the
        sub-beams of a body carried by k floating frames (:class:`jflex.mbs.FlexibleBody`).

        A piece keeps this beam's sections, formulation, quadrature and damping; its length
        is its share of `length` (traced where `length` is). Matrices kept by
        :meth:`with_constants` are not carried over (a piece builds its own)."""
        n = self.n_elements
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= n:
            raise ValueError(
                f"Beam: frames must be an integer from 1 to the {n} elements, got {k!r}"
            )
        if k > 1 and self.reference != "clamped-free":
            raise ValueError(
                f"Beam: a beam carried by {k} frames must be 'clamped-free' (each piece is "
                f"clamped to the tip frame of the one before), got {self.reference!r}"
            )
        sizes = [n // k + (1 if i < n % k else 0) for i in range(k)]
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        fr = np.asarray(self.element_fractions)
        pieces = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            share = float(fr[a:b].sum())
            local = fr[a:b] / share
            if np.allclose(local, local[0], rtol=1e-12, atol=0.0):
                local = np.full(b - a, 1.0 / (b - a))  # uniform: equal pieces vmap together
            piece = object.__new__(Beam)
            for f in dataclasses.fields(Beam):
                object.__setattr__(piece, f.name, getattr(self, f.name))
            for name, value in (
                ("length", self.length * share),
                ("n_elements", int(b - a)),
                ("section_of_element", self.section_of_element[a:b]),
                ("element_fractions", tuple(float(x) for x in local)),
                ("stiffness_matrix", None),
                ("element_stiffness_matrices", None),
                ("kept_operators", None),
            ):
                object.__setattr__(piece, name, value)
            pieces.append(piece)
        return tuple(pieces)

    # ------------------------------------------------------------------ element data
    def element_lengths(self) -> Float[Array, " ne"]:
        return self.length * jnp.asarray(self.element_fractions)

    def element_starts(self) -> Float[Array, " ne"]:
        fr = np.concatenate([[0.0], np.cumsum(self.element_fractions)[:-1]])
        return self.length * jnp.asarray(fr)

    def element_sections(self) -> BeamSection:
        """The section of every element, stacked: each field has shape (ne,)."""
        ne, idx = self.n_elements, np.asarray(self.section_of_element)
        if len(self.sections) == 1:
            return jax.tree.map(lambda a: jnp.broadcast_to(a, (ne,)), self.sections[0])
        stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *self.sections)
        if len(self.sections) == ne and np.array_equal(idx, np.arange(ne)):
            return stacked
        return jax.tree.map(lambda a: _gather_padded(a, idx, pad=False), stacked)

    @property
    def coordinate_map(self) -> np.ndarray:
        """(n_nodes * 6,) position of each nodal coordinate in q_f; nf for a fixed one (the
        slot of the zero appended by :meth:`nodal`)."""
        pos = np.full(N_NODE_DOF * self.n_nodes, self.n_coords)
        pos[self.kept] = np.arange(self.n_coords)
        return pos

    @property
    def element_map(self) -> np.ndarray:
        """(ne, 12) position of each element's coordinates in q_f (nf: fixed)."""
        idx = N_NODE_DOF * np.arange(self.n_elements)[:, None] + np.arange(N_ELEM_DOF)
        return self.coordinate_map[idx]

    def nodal(self, q_f: Float[Array, " nf"]) -> Float[Array, "nn 6"]:
        """All nodal coordinates ``q_n = B2 q_f`` as (n_nodes, 6)."""
        q_n = spread(q_f, self.kept, N_NODE_DOF * self.n_nodes)
        return q_n.reshape(self.n_nodes, N_NODE_DOF)

    def element_dofs(self, q_f: Float[Array, " nf"]) -> Float[Array, "ne 12"]:
        """The 12 nodal coordinates of every element (ne, 12): nodes e and e + 1 (slices,
        which XLA fuses, where a gather is a kernel of its own)."""
        q_n = self.nodal(q_f)
        return jnp.concatenate([q_n[:-1], q_n[1:]], axis=1)

    def operators(self) -> PointOperators:
        """The mass points' positions as quadratics in the element coordinates
        (:mod:`jflex.fem.operators`): kept by :meth:`with_constants`, else built here."""
        if self.kept_operators is not None:
            return self.kept_operators
        return point_operators(self)

    # ------------------------------------------------------------------ foreshortening
    def element_shortening(self) -> Float[Array, "ne 12 12"]:
        """G_e (ne, 12, 12): each element's foreshortening is -1/2 d^T G_e d (the geometric
        stiffness of a unit axial force; kept by :meth:`with_constants`)."""
        if self.kept_operators is not None:
            return self.kept_operators.element_shortening
        return operators.element_shortening(self)

    def shortening_before(self, q_f: Float[Array, " nf"]) -> Float[Array, " ne"]:
        """Foreshortening accumulated by the elements before each element (paper Fig. 2)."""
        d = self.element_dofs(q_f)
        G = self.element_shortening()
        per_elem = -0.5 * jnp.einsum("ea,eab,eb->e", d, G, d)
        return jnp.cumsum(per_elem) - per_elem

    # ------------------------------------------------------------------ kinematics
    def _point_position(self, d, l, x0, us0, xi, y, z):
        """:func:`jflex.fem.kinematics.point_position` with this beam's formulation."""
        return kinematics.point_position(
            d,
            l,
            x0,
            us0,
            xi,
            y,
            z,
            nonlinear=self.formulation == "nonlinear",
            rotary_inertia=self.rotary_inertia,
        )

    def points(self, q_f: Float[Array, " nf"]) -> Float[Array, "P 3"]:
        """Body-frame positions u_G of all quadrature mass points."""
        xg, _ = gauss_legendre(self.quadrature_order)
        d = self.element_dofs(q_f)
        l, x0 = self.element_lengths(), self.element_starts()
        if self.formulation == "nonlinear":
            us0 = self.shortening_before(q_f)
        else:
            us0 = jnp.zeros(self.n_elements)
        secs = self.element_sections()

        def per_element(de, le, xe, ue, sec):
            yz, _ = kinematics.section_points(sec)

            def per_gauss(xi):
                return jax.vmap(lambda p: self._point_position(de, le, xe, ue, xi, p[0], p[1]))(yz)

            return jax.vmap(per_gauss)(jnp.asarray(xg))

        pts = jax.vmap(per_element)(d, l, x0, us0, secs)  # (ne, ng, ns, 3)
        return pts.reshape(-1, 3)

    def point_masses(self) -> Float[Array, " P"]:
        """Masses [kg] of the quadrature mass points (same order as :meth:`points`)."""
        _, wg = gauss_legendre(self.quadrature_order)
        secs = self.element_sections()
        l = self.element_lengths()

        def per_element(le, sec):
            _, frac = kinematics.section_points(sec)
            return sec.rho * sec.A * le * jnp.outer(jnp.asarray(wg), frac)

        return jax.vmap(per_element)(l, secs).reshape(-1)

    def _centre_point(self, q_f, x_fraction: float):
        """(d, l, S0, S1, x) at the centre-line point x = fraction * L: its element's
        coordinates (12,), length, the shape rows and their slopes (4, 12) there (from
        constants: the point is fixed), and its undeformed x plus the foreshortening."""
        e, xi = self.locate(x_fraction)
        d = self.nodal(q_f)[e : e + 2].reshape(N_ELEM_DOF)
        l = self.element_lengths()[e]
        S0, S1, _ = centerline_derivatives(xi, l)
        x = self.element_starts()[e] + xi * l
        if self.formulation == "nonlinear":
            x = x + kinematics.partial_shortening(d, l, xi)
            if e > 0:
                before = self.element_dofs(q_f)[:e]  # (e, 12)
                G = self.element_shortening()[:e]
                x = x - 0.5 * jnp.einsum("ea,eab,eb->", before, G, before)
        return d, l, S0, S1, x

    def displacement_at(self, q_f: Float[Array, " nf"], x_fraction: float) -> Float[Array, "3"]:
        """Body-frame position u_G of the centre-line point at x = fraction * L: paper 2.8 at
        y = z = 0, ``(x + u0 + u_s, v0, w0)``."""
        d, _, S0, _, x = self._centre_point(q_f, x_fraction)
        return mm(S0[:3], d).at[0].add(x)

    def centerline_fractions(self, per_element: int = 8) -> np.ndarray:
        """Sample positions x / L: `per_element` equal steps in every element, plus the tip
        (``per_element * n_elements + 1`` points, root first)."""
        if per_element < 1:
            raise ValueError(f"per_element must be >= 1, got {per_element}")
        bounds = np.concatenate([[0.0], np.cumsum(self.element_fractions)])
        xi = np.arange(per_element) / per_element
        f = (bounds[:-1, None] + xi[None, :] * np.diff(bounds)[:, None]).reshape(-1)
        return np.append(f, 1.0)

    def centerline(self, q_f: Float[Array, " nf"], per_element: int = 8) -> Float[Array, "P 3"]:
        """Body-frame positions u_G [m] (P, 3) of the centre line at
        :meth:`centerline_fractions` (root to tip)."""
        d = self.element_dofs(q_f)
        l, x0 = self.element_lengths(), self.element_starts()
        if self.formulation == "nonlinear":
            us0 = self.shortening_before(q_f)
        else:
            us0 = jnp.zeros_like(l)
        xi = jnp.asarray(np.arange(per_element) / per_element)

        def element(de, le, x0e, use):
            return jax.vmap(lambda s: self._point_position(de, le, x0e, use, s, 0.0, 0.0))(xi)

        pts = jax.vmap(element)(d, l, x0, us0).reshape(-1, 3)
        tip = self._point_position(d[-1], l[-1], x0[-1], us0[-1], 1.0, 0.0, 0.0)
        return jnp.concatenate([pts, tip[None, :]])

    def rotation_at(self, q_f: Float[Array, " nf"], x_fraction: float) -> Float[Array, "3"]:
        """Small cross-section rotations (theta_x, theta_y, theta_z) = (phi, -w0', v0')."""
        d, _, S0, S1, _ = self._centre_point(q_f, x_fraction)
        return mm(jnp.stack([S0[3], -S1[2], S1[1]]), d)

    def marker_frame(self, q_f: Float[Array, " nf"], x_fraction: float):
        """Position u_P (3,) and rotation A_P (3, 3) of a marker on the centre line, in the
        body frame; A_P from the small rotations by the 1-2-3 sequence (paper 3.7)."""
        d, _, S0, S1, x = self._centre_point(q_f, x_fraction)
        theta = mm(jnp.stack([S0[3], -S1[2], S1[1]]), d)
        return mm(S0[:3], d).at[0].add(x), rot_123(theta)

    # ------------------------------------------------------------------ body terms
    def inertia(self, q_f: Float[Array, " nf"]) -> ffr.BodyInertia:
        """Mass integrals (mass, first moment, inertia tensor, N-integrals, M_ff) at q_f.

        Summed element by element (:mod:`jflex.fem.structured`): the same sums over the mass
        points as :func:`jflex.fem.ffr.inertia_from_points`, without the dense Jacobian."""
        return structured.inertia(self, q_f)

    def mass_matrix(self, A: Float[Array, "3 3"], q_f: Float[Array, " nf"]) -> Float[Array, "n n"]:
        """Body mass matrix (6 + nf, 6 + nf) in ``[R_dot, omega, q_f_dot]`` (paper 2.23)."""
        return ffr.mass_matrix(A, self.inertia(q_f))

    def quadratic_velocity(self, A, omega, q_f, q_f_dot) -> Float[Array, " n"]:
        """Quadratic velocity vector Q_v (6 + nf,) (paper 2.26)."""
        return structured.quadratic_velocity(A, self.terms(omega, q_f, q_f_dot)[1])

    def terms(self, omega, q_f, q_f_dot) -> tuple[ffr.BodyInertia, Float[Array, " n"]]:
        """Mass integrals and the body-frame sums of Q_v in one pass
        (:func:`jflex.fem.structured.terms`)."""
        return structured.terms(self, q_f, q_f_dot, jnp.asarray(omega, dtype=float))

    def inertial_force(
        self, A, v, v_dot, q_f, gravity
    ) -> tuple[Float[Array, " n"], Float[Array, " nf"]]:
        """``M_b v_dot - Q_v - Q_g`` (6 + nf,) and ``M_ff q_f_dot`` (nf,) without forming a
        matrix (:func:`jflex.fem.structured.inertial_force`)."""
        return structured.inertial_force(self, A, v, v_dot, q_f, jnp.asarray(gravity, dtype=float))

    def gravity_force(self, A, g, q_f) -> Float[Array, " n"]:
        """Generalized gravity Q_g (6 + nf,) for the global gravity vector g (paper 2.28)."""
        return ffr.gravity_force(A, jnp.asarray(g, dtype=float), self.inertia(q_f))

    def point_force(self, A, force, q_f, x_fraction: float) -> Float[Array, " n"]:
        """Generalized force (6 + nf,) of a global force [N] at the centre-line point x."""
        u_p = self.displacement_at(q_f, x_fraction)
        N_p = jax.jacfwd(lambda q: self.displacement_at(q, x_fraction))(q_f)
        return ffr.point_force(A, jnp.asarray(force, dtype=float), u_p, N_p)

    # ------------------------------------------------------------------ elasticity
    def _element_strain_energy(self, d, l, sec: BeamSection):
        xg, wg = gauss_legendre(max(2, self.quadrature_order))

        def density(xi):
            _, S1, S2 = centerline_derivatives(xi, l)
            du, dph = S1[0] @ d, S1[3] @ d
            ddv, ddw = S2[1] @ d, S2[2] @ d
            return (
                sec.E * sec.A * du**2
                + sec.E * sec.Iz * ddv**2
                + sec.E * sec.Iy * ddw**2
                + (sec.G * sec.J * dph**2)
            )

        return 0.5 * l * jnp.dot(jnp.asarray(wg), jax.vmap(density)(jnp.asarray(xg)))

    def strain_energy(self, q_f: Float[Array, " nf"]) -> Float[Array, ""]:
        """U = 1/2 int (EA u0'^2 + EIz v0''^2 + EIy w0''^2 + GJ phi'^2) dx [J] (paper 2.32)."""
        d = self.element_dofs(q_f)
        e = jax.vmap(self._element_strain_energy)(
            d, self.element_lengths(), self.element_sections()
        )
        return jnp.sum(e)

    def stiffening_ratio(self, q_f: Float[Array, " nf"]) -> Float[Array, ""]:
        """|1/2 int EA u0' (v0'^2 + w0'^2) dx| / (1/2 int EI (v0''^2 + w0''^2) dx).

        The energy of the axial force acting through the slopes (the geometric stiffening
        that the linear formulation leaves out) relative to the bending energy; it does not
        depend on the deflection's amplitude. Small (< ~0.05) means the linear formulation is
        valid; the nonlinear one captures the effect through the foreshortening term.
        """
        xg, wg = gauss_legendre(max(3, self.quadrature_order))

        def per_element(d, l, sec):
            def density(xi):
                _, S1, S2 = centerline_derivatives(xi, l)
                du, dv, dw = S1[0] @ d, S1[1] @ d, S1[2] @ d
                ddv, ddw = S2[1] @ d, S2[2] @ d
                geo = sec.E * sec.A * du * (dv**2 + dw**2)
                bend = sec.E * sec.Iz * ddv**2 + sec.E * sec.Iy * ddw**2
                return jnp.stack([geo, bend])

            return 0.5 * l * jnp.asarray(wg) @ jax.vmap(density)(jnp.asarray(xg))

        e = jax.vmap(per_element)(
            self.element_dofs(q_f), self.element_lengths(), self.element_sections()
        )
        geo, bend = jnp.sum(e, axis=0)
        return jnp.where(bend > 0, jnp.abs(geo) / jnp.where(bend > 0, bend, 1.0), 0.0)

    def element_stiffness(self) -> Float[Array, "ne 12 12"]:
        """Element stiffness matrices (ne, 12, 12), the Hessians of the element strain
        energies (:func:`jflex.fem.operators.element_stiffness`)."""
        if self.element_stiffness_matrices is not None:
            return self.element_stiffness_matrices
        return operators.element_stiffness(self)

    def stiffness(self) -> Float[Array, "nf nf"]:
        """Constant elastic stiffness K_f (nf, nf) of the elastic coordinates."""
        if self.stiffness_matrix is not None:
            return self.stiffness_matrix
        ke = self.element_stiffness()
        idx = N_NODE_DOF * np.arange(self.n_elements)[:, None] + np.arange(N_ELEM_DOF)[None, :]
        n = N_NODE_DOF * self.n_nodes
        K = jnp.zeros((n, n)).at[idx[:, :, None], idx[:, None, :]].add(ke)
        k = self.kept
        return K[np.ix_(k, k)]

    def elastic_force(self, q_f: Float[Array, " nf"]) -> Float[Array, " nf"]:
        """K_f q_f (nf,) element by element (O(nf); the same as ``stiffness() @ q_f``)."""
        d = self.element_dofs(q_f)
        return structured.scatter(self, jnp.einsum("eab,eb->ea", self.element_stiffness(), d))

    def with_formulation(self, formulation: Literal["linear", "nonlinear"]) -> "Beam":
        """This beam with another formulation (everything else shared)."""
        if formulation not in FORMULATIONS:
            raise ValueError(
                f"Beam: unknown formulation {formulation!r}; choose one of {FORMULATIONS}"
            )
        out = copy.copy(self)
        object.__setattr__(out, "formulation", formulation)  # a static field
        return out

    def with_constants(self) -> "Beam":
        """This beam with K_f, its element matrices and the mass points' quadratics
        (:meth:`operators`) built once and kept: what the integrators call before their
        time loop, so the residual at every step holds none of the shape functions'
        quadrature (see :meth:`with_stiffness`)."""
        kept = self.with_stiffness()
        return eqx.tree_at(
            lambda b: b.kept_operators, kept, point_operators(self), is_leaf=lambda x: x is None
        )

    def with_stiffness(self) -> "Beam":
        """This beam with K_f and its element matrices assembled once and kept
        (:meth:`stiffness` and :meth:`element_stiffness` then return them).

        Part of :meth:`with_constants` (what the integrators call before their time loop):
        reverse mode then maps K_f's cotangent to the section's parameters once instead of
        at every step. A kept matrix does not follow later edits of the section (it is
        built from the values here)."""
        return eqx.tree_at(
            lambda b: (b.stiffness_matrix, b.element_stiffness_matrices),
            self,
            (self.stiffness(), self.element_stiffness()),
            is_leaf=lambda x: x is None,
        )

    def damping(self, q_f: Float[Array, " nf"]) -> Float[Array, "nf nf"]:
        """Rayleigh damping matrix ``a M_ff(q_f) + b K_f``."""
        return (
            self.damping_mass * self.inertia(q_f).M_ff + self.damping_stiffness * self.stiffness()
        )

    def mass(self) -> Float[Array, ""]:
        """Total mass [kg]."""
        return jnp.sum(self.point_masses())
