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

import abc
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._math import mm
from ..fem import fe_model, ffr, invariants, reduction, structured
from ..fem.beam import Beam
from ..fem.shape import N_NODE_DOF
from .body import AbstractBody, FlexibleBody, beam_point_fraction, centre_line_deflection

_DOF = ("u", "v", "w", "theta_x", "theta_y", "theta_z")


def _mode_selection(modes, who: str) -> tuple[int, ...]:
    """Mode numbers (1-based, static) from an int n (the n lowest) or a sequence of them."""
    if isinstance(modes, bool | str):
        raise ValueError(
            f"{who} modes must be a count or a sequence of mode numbers, got {modes!r}"
        )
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


class AbstractModalBody(AbstractBody):
    """A body of a few modal coordinates eta on one floating frame: what every reduced
    body shares. Its mass terms come from its inertia invariants, its elastic force is
    ``(K_r + sum_c w_c(omega) G_c) eta`` (the reduced stiffness plus the stress stiffening
    of the unit centrifugal cases, :mod:`jflex.fem.fe_model`, where it has them) and its
    damping ``a M_ff eta_dot + b K_r eta_dot`` (Rayleigh)."""

    invariants: eqx.AbstractVar[invariants.ModalInvariants]
    stiffness: eqx.AbstractVar[Float[Array, "m m"]]
    geometric_stiffness: eqx.AbstractVar[Float[Array, "6 m m"] | None]
    monitor_stiffness: eqx.AbstractVar[Float[Array, "6 m m"] | None]
    monitor_axial: eqx.AbstractVar[Float[Array, "m m"] | None]
    damping_mass: eqx.AbstractVar[Float[Array, ""]]
    damping_stiffness: eqx.AbstractVar[Float[Array, ""]]
    coordinate_names: eqx.AbstractVar[tuple[str, ...]]
    method: eqx.AbstractVar[str]

    @abc.abstractmethod
    def marker_position(self, q_f: Float[Array, " m"], marker: str | None) -> Float[Array, "3"]:
        """Body-frame position [m] (3,) of a marker's origin (None: the body frame)."""

    @property
    def n_coords(self) -> int:
        return len(self.coordinate_names)

    def inertia(self, q_f):
        return self.invariants.inertia(q_f)

    def elastic_stiffness(self, omega: Float[Array, "3"]) -> Float[Array, "m m"]:
        """``K_r + sum_c w_c(omega) G_c`` (m, m) at the body's angular velocity omega
        [rad/s] (body frame)."""
        if self.geometric_stiffness is None:
            return self.stiffness
        w = fe_model.centrifugal_weights(omega)
        return self.stiffness + jnp.einsum("c,cab->ab", w, self.geometric_stiffness)

    @property
    def stiffening_needs_spin(self) -> bool:
        return self.monitor_stiffness is not None

    def spin_stiffening_ratio(
        self, q_f: Float[Array, " m"], omega: Float[Array, "3"], force: Float[Array, "3"]
    ) -> Float[Array, ""]:
        """``|eta^T G eta| / (eta^T K_r eta)``, the stiffening energy the body leaves out
        relative to its elastic energy, with ``G = sum_c w_c(omega) G_c`` (the
        `monitor_stiffness` of the unit centrifugal cases about the frame's origin) plus,
        where the body has it (`monitor_axial`, a beam), ``force_x`` times the geometric
        stiffness of a unit axial specific force (gravity, a hub radius). For a state in
        one mode: the relative rise of that mode's squared frequency it misses (a
        Southwell coefficient times Omega^2 / omega_k^2). 0 without a monitor stiffness,
        and at eta = 0."""
        if self.monitor_stiffness is None:
            return jnp.zeros((), dtype=q_f.dtype)
        G = jnp.einsum("c,cab->ab", fe_model.centrifugal_weights(omega), self.monitor_stiffness)
        if self.monitor_axial is not None:
            G = G + force[0] * self.monitor_axial
        num, den = jnp.abs(q_f @ G @ q_f), q_f @ self.stiffness @ q_f
        return jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), 0.0)

    def terms(self, A, omega, q_f, q_f_dot, gravity):
        inert, sums = self.invariants.inertia_and_velocity_terms(omega, q_f, q_f_dot)
        qv = structured.quadratic_velocity(A, sums)
        elastic = -mm(self.elastic_stiffness(omega), q_f) - (
            self.damping_mass * mm(inert.M_ff, q_f_dot)
            + self.damping_stiffness * mm(self.stiffness, q_f_dot)
        )
        Q = qv + ffr.gravity_force(A, gravity, inert) + jnp.concatenate([jnp.zeros(6), elastic])
        return ffr.mass_matrix(A, inert), Q

    def applied_forces(self, A, omega, q_f, q_f_dot, gravity):
        return self.terms(A, omega, q_f, q_f_dot, gravity)[1]

    def dynamic_force(self, A, v, v_dot, q_f, gravity):
        M, Q = self.terms(A, v[3:6], q_f, v[6:], gravity)
        return mm(M, v_dot) - Q

    def with_constants(self):
        return self  # the invariants and the reduced matrices are built once, in __init__

    def strain_energy(self, q_f):
        return 0.5 * q_f @ self.stiffness @ q_f

    def mode_report(self) -> reduction.ModeReport:
        """Frequencies and effective masses of the reduced body's normal modes at rest
        (its frame held by its reference condition)."""
        return _mode_report(self)

    def marker_is_body_fixed(self, marker):
        return marker is None

    def marker_force(self, A, force, q_f, marker):
        position = lambda eta: self.marker_position(eta, marker)
        N_p = jax.jacfwd(position)(q_f)
        return ffr.point_force(A, jnp.asarray(force, dtype=float), position(q_f), N_p)

    @property
    def is_flexible(self) -> bool:
        return True

    def elastic_coordinate_names(self):
        return self.coordinate_names

    def elastic_nodes(self):
        return np.zeros(self.n_coords, dtype=int)  # the modes couple with one another

    def marker_nodes(self, marker):
        return (0,)

    def frame_nodes(self):
        return ()

    def one_frame_deflection(self, q_f):
        return None  # the frames advice is for nodal beams (FlexibleBody)


@eqx.filter_jit
def _mode_report(body: AbstractModalBody) -> reduction.ModeReport:
    inert = body.inertia(jnp.zeros(body.n_coords))
    normal = body.method == "free"
    return reduction.mode_report(inert.M_ff, body.stiffness, inert.Nbar, inert.mass, normal=normal)


class ModalBody(AbstractModalBody):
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
    eigenvectors (modes with distinct frequencies within each of the beam's families,
    axial, torsion and the two bending planes, which are solved apart). The basis, the
    invariants and the reduced stiffness are built here, once: a later edit of
    ``body.beam`` does not reach them (build a new body).
    """

    name: str = eqx.field(static=True)
    beam: Beam
    basis: Float[Array, "nf m"]
    invariants: invariants.ModalInvariants
    stiffness: Float[Array, "m m"]
    geometric_stiffness: None
    monitor_stiffness: Float[Array, "6 m m"] | None
    monitor_axial: Float[Array, "m m"] | None
    damping_mass: Float[Array, ""]
    damping_stiffness: Float[Array, ""]
    marker_fractions: dict[str, float] = eqx.field(static=True)
    coordinate_names: tuple[str, ...] = eqx.field(static=True)
    method: str = eqx.field(static=True)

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
        try:
            self.marker_fractions = FlexibleBody(
                name, beam, markers, fractions=fractions
            ).marker_fractions
        except ValueError as e:
            raise ValueError(str(e).replace("flexible body", "modal body")) from None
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
        beam, T, self.invariants, monitor = _reduce(beam, sel, cb, available)
        self.monitor_stiffness, self.monitor_axial = (None, None) if monitor is None else monitor
        self.name = name
        self.method = method
        self.beam = beam
        self.basis = T
        K_r = T.T @ beam.stiffness() @ T
        self.stiffness = 0.5 * (K_r + K_r.T)
        self.geometric_stiffness = None  # the foreshortening is in the invariants
        self.damping_mass, self.damping_stiffness = beam.damping_mass, beam.damping_stiffness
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

    def coordinates_of(self, eta: Float[Array, " m"]) -> Float[Array, " nf"]:
        """The beam's nodal elastic coordinates ``q_f = T eta`` (nf,)."""
        return self.basis @ eta

    # ---------------------------------------------------------------- markers
    def marker_names(self):
        return tuple(self.marker_fractions)

    def marker_frame(self, q_f, marker):
        if marker is None:
            return jnp.zeros(3), jnp.eye(3)
        return self.beam.marker_frame(self.coordinates_of(q_f), self.marker_fractions[marker])

    def marker_position(self, q_f, marker):
        frac = 0.0 if marker is None else self.marker_fractions[marker]
        return self.beam.displacement_at(self.coordinates_of(q_f), frac)

    # ---------------------------------------------------------------- monitors and outputs
    def deformation_ratio(self, q_f):
        """Largest nodal elastic translation of the beam / its length."""
        tr = self.beam.nodal(self.coordinates_of(q_f))[:, :3]
        return jnp.max(jnp.linalg.norm(tr, axis=1)) / self.beam.length

    def stiffening_ratio(self, q_f, omega, force):
        """For the linear formulation the larger of the beam's ratio at ``T eta``
        (:meth:`jflex.fem.Beam.stiffening_ratio`: the axial strain through the slopes) and
        :meth:`spin_stiffening_ratio` (the foreshortening stiffness of the centrifugal field
        and of the specific force `force` along the beam, which it leaves out: a few bending
        modes carry no axial strain); 0 for the nonlinear formulation, whose
        invariants include the stiffening."""
        if self.beam.formulation != "linear":
            return jnp.zeros(())
        return jnp.maximum(
            self.beam.stiffening_ratio(self.coordinates_of(q_f)),
            self.spin_stiffening_ratio(q_f, omega, force),
        )

    def stiffening_advice(self):
        return " Use formulation='nonlinear'."

    def deformation_advice(self):
        if self.beam.formulation == "linear":
            return " The linear formulation lacks geometric stiffening: try 'nonlinear'."
        return ""

    def point_fraction(self, x):
        return beam_point_fraction(self.beam, x)

    def elastic_displacement(self, q_f, fraction):
        u = self.beam.displacement_at(self.coordinates_of(q_f), fraction)
        return u - jnp.stack([fraction * self.beam.length, jnp.zeros(()), jnp.zeros(())])

    def centre_line(self, q_f, per_element):
        return self.beam.centerline(self.coordinates_of(q_f), per_element)

    def centre_line_deflection(self, q_f, per_element):
        return centre_line_deflection(self.beam, self.centre_line(q_f, per_element), per_element)


def _beam_invariants(beam: Beam, T: Float[Array, "nf m"]):
    """The invariants of the beam's quadrature mass points in the coordinates eta of T,
    and for the linear formulation the reduced geometric stiffness that it leaves out, of
    the six unit centrifugal cases and of a unit axial specific force (for its
    stiffening monitor; None for the nonlinear formulation, whose invariants include it).

    The points' positions are exactly quadratic in q_f (the foreshortening), so their
    value X, modes Psi and quadratic term H follow from the positions at a few states by
    polarisation, in one vmapped evaluation: ``f(0)``, ``f(+-s_a e_a)`` and
    ``f(s_a e_a + s_b e_b)``, each mode scaled so that its largest coordinate is the beam's
    length (differences of O(L) positions: round-off ~1e-15 relative).

    The stiffening the linear formulation leaves out is that of the foreshortening under
    the body forces: for a specific force field b(X) the potential ``-sum_p m_p b(X_p) .
    r_p`` has the part ``-sum_p m_p b_x(X_p) 1/2 eta^T H_p eta`` in ``H``, whose Hessian
    is the geometric stiffness. The centrifugal field ``b = |omega|^2 X - (omega . X)
    omega = sum_c w_c(omega) f_c(X)`` has x components ``(0, X_x, X_x, -X_y, -X_z, 0)`` in
    the six unit cases (:mod:`jflex.fem.fe_model`): G_c; a uniform axial force b_x = 1
    gives ``-sum_p m_p H_p``. Returns (invariants, (G_c (6, m, m), axial (m, m)) or
    None)."""
    m = T.shape[1]
    quadratic = beam.formulation == "nonlinear"
    # any scale gives the same polynomial (exactly quadratic): not differentiated
    s = jax.lax.stop_gradient(beam.length / jnp.max(jnp.abs(T), axis=0))  # (m,)
    E = jnp.diag(s)
    a, b = np.triu_indices(m, 1)
    states = [jnp.zeros((1, m), dtype=T.dtype), E, -E, E[a] + E[b]]
    # the nonlinear formulation's points for H (the linear one's have none): X and Psi are
    # the same (the foreshortening is quadratic), H is in the invariants or the monitor's
    nonlinear = beam if quadratic else beam.with_formulation("nonlinear")
    f = jax.vmap(lambda eta: nonlinear.points(T @ eta))(jnp.concatenate(states))  # (S, P, 3)
    X, plus, minus = f[0], f[1 : m + 1], f[m + 1 : 2 * m + 1]
    Psi = jnp.moveaxis((plus - minus) / (2.0 * s[:, None, None]), 0, -1)  # (P, 3, m)
    diag = (plus[..., 0] + minus[..., 0] - 2.0 * X[None, :, 0]) / (s**2)[:, None]  # (m, P)
    pair = f[2 * m + 1 :, :, 0] - plus[a, :, 0] - plus[b, :, 0] + X[None, :, 0]
    H = jnp.zeros((m, m) + X.shape[:1], dtype=T.dtype)
    H = H.at[np.arange(m), np.arange(m)].set(diag)
    H = H.at[a, b].set(pair / (s[a] * s[b])[:, None])
    H = H.at[b, a].set(pair / (s[a] * s[b])[:, None])
    H = jnp.moveaxis(H, -1, 0)  # (P, m, m)
    mp = beam.point_masses()
    g = invariants.features(X, Psi, H if quadratic else None)
    inv = invariants.ModalInvariants(invariants.gram(g, mp), m, quadratic)
    if quadratic:
        return inv, None
    zero = jnp.zeros_like(X[:, 0])
    fx = jnp.stack([zero, X[:, 0], X[:, 0], -X[:, 1], -X[:, 2], zero])  # (6, P)
    G = -jnp.einsum("cp,p,pab->cab", fx, mp, H)
    axial = -jnp.einsum("p,pab->ab", mp, H)
    return inv, (0.5 * (G + jnp.swapaxes(G, 1, 2)), 0.5 * (axial + axial.T))


@eqx.filter_jit
def _reduce(beam: Beam, sel: tuple[int, ...], interface: tuple[int, ...], available: int):
    """The beam with its stiffness kept, the basis (nf, m) of the selected mode numbers
    (and the interface's constraint modes), the invariants in its coordinates and the
    linear formulation's monitor stiffness (:func:`_beam_invariants`): one compiled
    program."""
    beam = beam.with_stiffness()
    M = beam.inertia(jnp.zeros(beam.n_coords)).M_ff  # element-level sums: O(ne nf) memory
    K = beam.stiffness()
    idx = np.asarray(sel) - 1
    families = _families(beam)
    if not interface:
        T = reduction.free_interface_basis(M, K, available, families)[:, idx]
    else:
        n = max(sel)
        T = reduction.craig_bampton_basis(M, K, interface, n, families)
        T = T[:, np.concatenate([idx, n + np.arange(len(interface))])]
    return beam, T, *_beam_invariants(beam, T)


def _families(beam: Beam) -> np.ndarray:
    """The decoupled family (static, (nf,)) of each elastic coordinate of a straight beam
    at rest: axial (u), torsion (theta_x), bending in y (v, theta_z), bending in z
    (w, theta_y). Its section rule's moments y, z and yz vanish (exactly, in floating
    point too), so M_ff and K_f have no terms between families (tested): solving each
    family's eigenproblem apart gives modes of one family each, also where two families
    share a frequency (a square section's two bending planes), where one eigenproblem
    would mix them arbitrarily."""
    family_of_dof = np.array([0, 2, 3, 1, 3, 2])  # u, v, w, theta_x, theta_y, theta_z
    return family_of_dof[np.asarray(beam.kept) % N_NODE_DOF]
