"""A reduced flexible body: one floating frame and a few modal coordinates.

The body's elastic coordinates are modal amplitudes eta (m,) of a basis T of a
:class:`jflex.fem.Beam`'s coordinates, ``q_f = T eta`` (:mod:`jflex.fem.reduction`:
free-interface normal modes or Craig-Bampton). Its mass terms come from the inertia
invariants of the beam's mass points (:mod:`jflex.fem.invariants`): the nodal beam's terms
projected onto the basis exactly, the foreshortening (geometric stiffening) included when
the beam is ``"nonlinear"``, at a cost set by m and not by the element count. Its stiffness
is ``T^T K_f T`` and its Rayleigh damping the beam's, projected. Markers, outputs and drawing
evaluate the beam at ``q_f = T eta``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..fem import ffr, invariants, reduction, structured
from ..fem.beam import Beam
from ..fem.shape import N_NODE_DOF
from .body import AbstractBody, FlexibleBody, beam_point_fraction, centre_line_deflection

_DOF = ("u", "v", "w", "theta_x", "theta_y", "theta_z")


def _mode_selection(modes, who: str) -> tuple[int, ...]:
    """Mode numbers (1-based, static) from an int n (the n lowest) or a sequence of them."""
    if isinstance(modes, bool):
        raise ValueError(f"{who} modes must be a count or a sequence of mode numbers")
    if isinstance(modes, int | np.integer):
        if modes < 1:
            raise ValueError(f"{who} modes must be >= 1, got {modes}")
        return tuple(range(1, int(modes) + 1))
    try:
        sel = tuple(int(k) for k in modes)
    except TypeError:
        raise ValueError(
            f"{who} modes must be a count or a sequence of mode numbers, got {modes!r}"
        ) from None
    if not sel or len(set(sel)) != len(sel) or min(sel) < 1:
        raise ValueError(f"{who} modes must be distinct mode numbers >= 1, got {modes!r}")
    return tuple(sorted(sel))


class ModalBody(AbstractBody):
    """A :class:`jflex.fem.Beam` reduced to a few modes on one floating frame.

    **Arguments:**
    - `name`; `beam` (the nodal beam it reduces; its frame and reference condition are the
      body's).
    - `modes`: how many of the lowest modes (int), or which (a sequence of mode numbers,
      1 = the lowest; e.g. the in-plane bending modes of a planar problem). Craig-Bampton:
      the fixed-interface modes, to which the interface's constraint modes are added.
    - `method`: ``"free"`` (the beam's normal modes under its reference condition) or
      ``"craig-bampton"``.
    - `interface`: Craig-Bampton's interface, marker names whose points are beam nodes
      (all their elastic coordinates become constraint modes).
    - `markers` (x [m]) and `fractions` (x / L) as for :class:`jflex.mbs.FlexibleBody`;
      ``"root"`` and ``"tip"`` always exist.

    The coordinates are the modal amplitudes (mass-normalised modes: eta [m sqrt(kg)]), for
    Craig-Bampton followed by the interface coordinates (the beam's nodal values there).
    Every value stays an array: gradients reach the beam's parameters through the
    eigenvectors (modes with distinct frequencies).
    """

    name: str = eqx.field(static=True)
    beam: Beam
    basis: Float[Array, "nf m"]
    invariants: invariants.ModalInvariants
    stiffness: Float[Array, "m m"]
    marker_fractions: dict[str, float] = eqx.field(static=True)
    coordinate_names: tuple[str, ...] = eqx.field(static=True)

    def __init__(
        self,
        name: str,
        beam: Beam,
        modes: int | Sequence[int],
        *,
        method: str = "free",
        interface: Sequence[str] = (),
        markers: Mapping[str, float] | None = None,
        fractions: Mapping[str, float] | None = None,
    ):
        who = f"modal body {name!r}:"
        if not isinstance(beam, Beam):
            raise ValueError(f"{who} beam must be a jflex.fem.Beam")
        if method not in reduction.METHODS:
            raise ValueError(f"{who} unknown method {method!r}; choose one of {reduction.METHODS}")
        sel = _mode_selection(modes, who)
        # the markers as FlexibleBody places them (same checks, same messages)
        self.marker_fractions = FlexibleBody(
            name, beam, markers, fractions=fractions
        ).marker_fractions
        if method == "free":
            if interface:
                raise ValueError(f"{who} an interface is for method='craig-bampton'")
            available = beam.n_coords
            cb = ()
        else:
            if not interface:
                raise ValueError(f"{who} method='craig-bampton' needs interface=(marker names)")
            cb = self._interface_coordinates(beam, interface, self.marker_fractions, who)
            available = beam.n_coords - len(cb)
        if max(sel) > available:
            raise ValueError(
                f"{who} mode {max(sel)} asked for, but the beam's {beam.n_coords} coordinates "
                f"have {available} {'fixed-interface ' if cb else ''}modes"
            )
        beam, T, self.invariants = _reduce(beam, sel, cb, available)
        self.name = name
        self.beam = beam
        self.basis = T
        K_r = T.T @ beam.stiffness() @ T
        self.stiffness = 0.5 * (K_r + K_r.T)
        dof_name = lambda k: f"node{k // N_NODE_DOF}.{_DOF[k % N_NODE_DOF]}"
        kept = np.asarray(beam.kept)
        self.coordinate_names = tuple(f"mode{k}" for k in sel) + tuple(
            dof_name(int(kept[c])) for c in cb
        )

    @staticmethod
    def _interface_coordinates(beam: Beam, interface, fractions, who) -> tuple[int, ...]:
        """The elastic coordinates (indices into q_f, static) of the interface markers'
        nodes."""
        bounds = np.concatenate([[0.0], np.cumsum(beam.element_fractions)])
        kept = np.asarray(beam.kept)
        out = []
        for marker in interface:
            if marker not in fractions:
                raise ValueError(f"{who} interface marker {marker!r} is not one of its markers")
            node = int(np.argmin(abs(bounds - fractions[marker])))
            if abs(bounds[node] - fractions[marker]) > 1e-9:
                raise ValueError(
                    f"{who} interface marker {marker!r} (x = {fractions[marker]:g} L) is not "
                    "at a node of the beam"
                )
            out += [i for i, k in enumerate(kept) if k // N_NODE_DOF == node]
        if not out:
            raise ValueError(f"{who} the interface {tuple(interface)} has no elastic coordinates")
        return tuple(sorted(set(out)))

    # ---------------------------------------------------------------- FFR terms
    @property
    def n_coords(self) -> int:
        return len(self.coordinate_names)

    def coordinates_of(self, eta: Float[Array, " m"]) -> Float[Array, " nf"]:
        """The beam's nodal elastic coordinates ``q_f = T eta`` (nf,)."""
        return self.basis @ eta

    def inertia(self, q_f):
        return self.invariants.inertia(q_f)

    def terms(self, A, omega, q_f, q_f_dot, gravity):
        inert, sums = self.invariants.inertia_and_velocity_terms(omega, q_f, q_f_dot)
        qv = structured.quadratic_velocity(A, sums)
        K = self.stiffness
        elastic = -K @ q_f - (
            self.beam.damping_mass * (inert.M_ff @ q_f_dot)
            + self.beam.damping_stiffness * (K @ q_f_dot)
        )
        Q = qv + ffr.gravity_force(A, gravity, inert) + jnp.concatenate([jnp.zeros(6), elastic])
        return ffr.mass_matrix(A, inert), Q

    def applied_forces(self, A, omega, q_f, q_f_dot, gravity):
        return self.terms(A, omega, q_f, q_f_dot, gravity)[1]

    def dynamic_force(self, A, v, v_dot, q_f, gravity):
        M, Q = self.terms(A, v[3:6], q_f, v[6:], gravity)
        return M @ v_dot - Q

    def with_constants(self):
        return self  # the invariants and the reduced stiffness are built once, in __init__

    def strain_energy(self, q_f):
        return 0.5 * q_f @ self.stiffness @ q_f

    def mode_report(self) -> reduction.ModeReport:
        """Frequencies and effective masses of the reduced body's normal modes (its frame
        held by the beam's reference condition)."""
        inert = self.inertia(jnp.zeros(self.n_coords))
        return reduction.mode_report(inert.M_ff, self.stiffness, inert.Nbar, inert.mass)

    # ---------------------------------------------------------------- markers
    def marker_names(self):
        return tuple(self.marker_fractions)

    def marker_frame(self, q_f, marker):
        if marker is None:
            return jnp.zeros(3), jnp.eye(3)
        return self.beam.marker_frame(self.coordinates_of(q_f), self.marker_fractions[marker])

    def marker_is_body_fixed(self, marker):
        return marker is None

    def marker_force(self, A, force, q_f, marker):
        frac = 0.0 if marker is None else self.marker_fractions[marker]
        position = lambda eta: self.beam.displacement_at(self.coordinates_of(eta), frac)
        N_p = jax.jacfwd(position)(q_f)
        return ffr.point_force(A, jnp.asarray(force, dtype=float), position(q_f), N_p)

    # ---------------------------------------------------------------- monitors and outputs
    @property
    def is_flexible(self) -> bool:
        return True

    def elastic_coordinate_names(self):
        return self.coordinate_names

    def deformation_ratio(self, q_f):
        """Largest nodal elastic translation of the beam / its length."""
        tr = self.beam.nodal(self.coordinates_of(q_f))[:, :3]
        return jnp.max(jnp.linalg.norm(tr, axis=1)) / self.beam.length

    def stiffening_ratio(self, q_f):
        """The beam's (:meth:`jflex.fem.Beam.stiffening_ratio`) for the linear formulation;
        0 for the nonlinear one, whose invariants include the stiffening."""
        if self.beam.formulation != "linear":
            return jnp.zeros(())
        return self.beam.stiffening_ratio(self.coordinates_of(q_f))

    def deformation_advice(self):
        if self.beam.formulation == "linear":
            return " The linear formulation lacks geometric stiffening: try 'nonlinear'."
        return ""

    def elastic_nodes(self):
        return np.zeros(self.n_coords, dtype=int)  # the modes couple with one another

    def marker_nodes(self, marker):
        return (0,)

    def frame_nodes(self):
        return ()

    def one_frame_deflection(self, q_f):
        return None  # the frames advice is for nodal beams (FlexibleBody)

    def point_fraction(self, x):
        return beam_point_fraction(self.beam, x)

    def elastic_displacement(self, q_f, fraction):
        u = self.beam.displacement_at(self.coordinates_of(q_f), fraction)
        return u - jnp.stack([fraction * self.beam.length, jnp.zeros(()), jnp.zeros(())])

    def centre_line(self, q_f, per_element):
        return self.beam.centerline(self.coordinates_of(q_f), per_element)

    def centre_line_deflection(self, q_f, per_element):
        return centre_line_deflection(self.beam, self.centre_line(q_f, per_element), per_element)


def _beam_invariants(beam: Beam, T: Float[Array, "nf m"]) -> invariants.ModalInvariants:
    """The invariants of the beam's quadrature mass points in the coordinates eta of T.

    The points' positions are exactly quadratic in q_f (the foreshortening), so their
    value X, modes Psi and quadratic term H follow from the positions at a few states by
    polarisation, in one vmapped evaluation: ``f(0)``, ``f(+-s_a e_a)`` and
    ``f(s_a e_a + s_b e_b)``, each mode scaled so that its largest coordinate is the beam's
    length (differences of O(L) positions: round-off ~1e-15 relative)."""
    m = T.shape[1]
    quadratic = beam.formulation == "nonlinear"
    s = beam.length / jnp.max(jnp.abs(T), axis=0)  # (m,)
    E = jnp.diag(s)
    a, b = np.triu_indices(m, 1)
    states = [jnp.zeros((1, m), dtype=T.dtype), E, -E]
    if quadratic:
        states.append(E[a] + E[b])
    f = jax.vmap(lambda eta: beam.points(T @ eta))(jnp.concatenate(states))  # (S, P, 3)
    X, plus, minus = f[0], f[1 : m + 1], f[m + 1 : 2 * m + 1]
    Psi = jnp.moveaxis((plus - minus) / (2.0 * s[:, None, None]), 0, -1)  # (P, 3, m)
    H = None
    if quadratic:
        diag = (plus[..., 0] + minus[..., 0] - 2.0 * X[None, :, 0]) / (s**2)[:, None]  # (m, P)
        pair = f[2 * m + 1 :, :, 0] - plus[a, :, 0] - plus[b, :, 0] + X[None, :, 0]
        H = jnp.zeros((m, m) + X.shape[:1], dtype=T.dtype)
        H = H.at[np.arange(m), np.arange(m)].set(diag)
        H = H.at[a, b].set(pair / (s[a] * s[b])[:, None])
        H = H.at[b, a].set(pair / (s[a] * s[b])[:, None])
        H = jnp.moveaxis(H, -1, 0)  # (P, m, m)
    g = invariants.features(X, Psi, H)
    return invariants.ModalInvariants(invariants.gram(g, beam.point_masses()), m, quadratic)


@eqx.filter_jit
def _reduce(beam: Beam, sel: tuple[int, ...], interface: tuple[int, ...], available: int):
    """The beam with its stiffness kept, the basis (nf, m) of the selected mode numbers
    (and the interface's constraint modes) and the invariants in its coordinates: one
    compiled program."""
    beam = beam.with_stiffness()
    # M_ff at rest, sum w N^T N over the mass points (the structured sums of Beam.inertia
    # give the same to round-off, in a program that takes longer to compile)
    N = jax.jacfwd(beam.points)(jnp.zeros(beam.n_coords))
    M = jnp.einsum("p,pia,pib->ab", beam.point_masses(), N, N)
    K = beam.stiffness()
    idx = np.asarray(sel) - 1
    if not interface:
        T = reduction.free_interface_basis(M, K, available)[:, idx]
    else:
        n = max(sel)
        T = reduction.craig_bampton_basis(M, K, interface, n)
        T = T[:, np.concatenate([idx, n + np.arange(len(interface))])]
    return beam, T, _beam_invariants(beam, T)
