"""A reduced body from external finite-element data (:class:`jflex.fem.FEModel`).

The FE model's nodes are in the body frame and its clamped node set holds the frame (the
body's reference condition). The elastic coordinates are the amplitudes eta of a basis T
of the free coordinates (normal modes, or Craig-Bampton with interface node sets). The
inertia invariants are ``g^T M_s g`` of the nodes' features ``[1, X_n, vec Psi_n]``
(:mod:`jflex.fem.invariants`; the FE kinetic energy exactly, linear kinematics). The
stiffness is ``T^T K T``, plus the stress stiffening of the unit centrifugal cases
``T^T K_G,c T`` where the model has them. Markers sit at node sets: the set's centroid
and its mean small rotation, the least-squares rotation of the set's displacements.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._checks import check_value
from .._math import rot_123
from ..fem import invariants, reduction
from ..fem.fe_model import FEModel
from .modal import AbstractModalBody, _mode_selection

_AXES = ("x", "y", "z")


class FEModalBody(AbstractModalBody):
    """An :class:`jflex.fem.FEModel` reduced to a few modes on one floating frame.

    **Arguments:**
    - `name`; `model` (its clamped set holds the body frame).
    - `modes`: how many of the lowest modes (int), or which (mode numbers, 1 = lowest).
    - `method`: ``"free"`` (normal modes with the clamped set held) or ``"craig-bampton"``
      with `interface`: node set names whose coordinates get static constraint modes.
    - `markers`: node set names that become markers (default: every set but the clamped
      one, of three or more nodes not on a line), at the set's centroid with its
      least-squares small rotation.
    - `stiffening`: add the model's geometric stiffness of the unit centrifugal cases
      (only if the model has it); False leaves it out (a linear body, as the linear peers'),
      and the run monitors what it leaves out (:meth:`stiffening_ratio`).
    - `damping_mass` [1/s], `damping_stiffness` [s]: Rayleigh damping.
    - `length` [m]: the body's characteristic length for the deformation ratio (default
      the diagonal of the nodes' bounding box).

    Drawn as the line through the body frame's origin and the markers, in their order.
    """

    name: str = eqx.field(static=True)
    invariants: invariants.ModalInvariants
    stiffness: Float[Array, "m m"]
    geometric_stiffness: Float[Array, "6 m m"] | None
    monitor_stiffness: Float[Array, "6 m m"] | None
    monitor_axial: None
    damping_mass: Float[Array, ""]
    damping_stiffness: Float[Array, ""]
    node_modes: Float[Array, "n 3 m"]
    marker_points: dict[str, Float[Array, "3"]]
    marker_modes: dict[str, Float[Array, "3 m"]]
    marker_rotations: dict[str, Float[Array, "3 m"]]
    length: Float[Array, ""]
    coordinate_names: tuple[str, ...] = eqx.field(static=True)
    method: str = eqx.field(static=True)

    def __init__(
        self,
        name: str,
        model: FEModel,
        modes: int | Sequence[int],
        *,
        method: str = "free",
        interface: Sequence[str] = (),
        markers: Sequence[str] | None = None,
        stiffening: bool = True,
        damping_mass: ArrayLike = 0.0,
        damping_stiffness: ArrayLike = 0.0,
        length: ArrayLike | None = None,
    ):
        who = f"FE body {name!r}:"
        if not isinstance(model, FEModel):
            raise ValueError(f"{who} model must be a jflex.fem.FEModel")
        if method not in reduction.METHODS:
            raise ValueError(f"{who} unknown method {method!r}; choose one of {reduction.METHODS}")
        sel = _mode_selection(modes, who)
        for k in (*interface, *(markers or ())):
            if k not in model.node_sets:
                raise ValueError(f"{who} node set {k!r} is not one of {sorted(model.node_sets)}")
            if k == model.clamped:
                raise ValueError(f"{who} node set {k!r} is the clamped one (it holds the frame)")
        clamped = set(model.node_sets[model.clamped])
        for k in interface:
            if clamped & set(model.node_sets[k]):
                raise ValueError(
                    f"{who} interface set {k!r} shares nodes with the clamped set "
                    f"{model.clamped!r} (they have no elastic coordinates)"
                )
        rank = {k: _rotation_rank(model, k) for k in model.node_sets}
        if rank[model.clamped] is not None and rank[model.clamped] < 3:
            raise ValueError(
                f"{who} the clamped set {model.clamped!r} cannot hold the body frame: its "
                "nodes are one point or on one line (the body could turn about it); clamp "
                "at least three nodes not on a line"
            )
        for k in markers or ():
            if rank[k] is not None and rank[k] < 3:
                raise ValueError(
                    f"{who} node set {k!r} is one node or nodes on a line: it has no "
                    "rotation of its own to give a marker (a joint there would fix a "
                    "rotation the set does not have); make a set of three or more nodes "
                    "not on a line"
                )
        if method == "free" and interface:
            raise ValueError(f"{who} an interface is for method='craig-bampton'")
        if method != "free" and not interface:
            raise ValueError(f"{who} method='craig-bampton' needs interface=(node set names)")
        for k, v in (("damping_mass", damping_mass), ("damping_stiffness", damping_stiffness)):
            check_value(who, k, v, "nonnegative")
        if length is not None:
            check_value(who, "length", length, "positive")
        free = model.free_coordinates()
        position = {int(c): i for i, c in enumerate(free)}
        cb = tuple(sorted({position[int(c)] for k in interface for c in model.set_coordinates(k)}))
        available = free.size - len(cb)
        if max(sel) > available:
            raise ValueError(
                f"{who} mode {max(sel)} asked for, but its {free.size} free coordinates have "
                f"{available} {'fixed-interface ' if cb else ''}modes"
            )
        marker_names = (
            tuple(k for k in model.node_sets if k != model.clamped and rank[k] in (3, None))
            if markers is None
            else tuple(markers)
        )
        sets = tuple(model.node_sets[k] for k in marker_names)
        out = _reduce(model, sel, cb, tuple(int(c) for c in free), sets)
        T, self.invariants, self.stiffness, G = out[:4]
        # with stiffening off, the geometric stiffness is the monitor's (what is left out)
        self.geometric_stiffness, self.monitor_stiffness = (G, None) if stiffening else (None, G)
        self.monitor_axial = None  # the unit cases are centrifugal about the origin only
        points, pmodes, rotations, lowest = out[4:]
        try:
            low, high = (float(x) for x in lowest)
        except TypeError:  # traced: checked where the data are concrete
            low, high = 1.0, 1.0
        if not low > 1e-10 * high:
            raise ValueError(
                f"{who} the FE model moves as a rigid body with its clamped set "
                f"{model.clamped!r} held (lowest free frequency ~0): the set does not hold "
                "the body frame, or the model has unconnected parts"
            )
        self.name = name
        self.method = method
        self.node_modes = T.reshape(model.n_nodes, 3, -1)
        self.marker_points = dict(zip(marker_names, points))
        self.marker_modes = dict(zip(marker_names, pmodes))
        self.marker_rotations = dict(zip(marker_names, rotations))
        self.damping_mass = jnp.asarray(damping_mass, dtype=float)
        self.damping_stiffness = jnp.asarray(damping_stiffness, dtype=float)
        if length is None:
            extent = jnp.max(model.nodes, axis=0) - jnp.min(model.nodes, axis=0)
            length = jnp.linalg.norm(extent)
        self.length = jnp.asarray(length, dtype=float)
        self.coordinate_names = tuple(f"mode{k}" for k in sel) + _cb_names(
            model, interface, free, cb
        )

    # ---------------------------------------------------------------- markers
    def marker_names(self):
        return tuple(self.marker_points)

    def marker_position(self, q_f, marker):
        if marker is None:
            return jnp.zeros(3, dtype=q_f.dtype)
        return self.marker_points[marker] + self.marker_modes[marker] @ q_f

    def marker_frame(self, q_f, marker):
        if marker is None:
            return jnp.zeros(3), jnp.eye(3)
        return self.marker_position(q_f, marker), rot_123(self.marker_rotations[marker] @ q_f)

    # ---------------------------------------------------------------- monitors and outputs
    def deformation_ratio(self, q_f):
        """Largest nodal elastic translation / the body's characteristic length."""
        d = jnp.einsum("nim,m->ni", self.node_modes, q_f)
        return jnp.max(jnp.linalg.norm(d, axis=1)) / self.length

    def stiffening_ratio(self, q_f, omega, force):
        """With `stiffening` off, :meth:`spin_stiffening_ratio` of the model's geometric
        stiffness (the centrifugal stress stiffening about the frame's origin that it
        leaves out; the model's unit cases hold no other load); 0 where it is included,
        and for a model without geometric stiffness (there is nothing to measure what it
        leaves out with)."""
        return self.spin_stiffening_ratio(q_f, omega, force)

    def stiffening_advice(self):
        return " Build it with stiffening=True (the model's geometric stiffness)."

    def deformation_advice(self):
        return ""

    def point_fraction(self, x):
        raise ValueError(
            f"body {self.name!r} is an FE body, not a beam: it has no points along a length; "
            "use its markers' positions"
        )

    def elastic_displacement(self, q_f, fraction):
        return jnp.zeros(3, dtype=q_f.dtype)  # point_fraction raises first

    def centre_line(self, q_f, per_element):
        pts = [self.marker_position(q_f, k) for k in self.marker_points]
        return jnp.stack([jnp.zeros(3, dtype=q_f.dtype), *pts])

    def centre_line_deflection(self, q_f, per_element):
        d = [self.marker_modes[k] @ q_f for k in self.marker_points]
        return jnp.linalg.norm(jnp.stack([jnp.zeros(3, dtype=q_f.dtype), *d]), axis=1)


def _rotation_rank(model: FEModel, name: str) -> int | None:
    """How many rotations (0 to 3) the positions of a node set determine: 3 unless its
    nodes are one point (0) or on one line (2); None for traced node coordinates."""
    try:
        X = np.asarray(model.nodes)[np.asarray(model.node_sets[name])]
    except Exception:  # traced
        return None
    r = X - X.mean(axis=0)
    sv = np.linalg.svd(r, compute_uv=False)
    scale = max(float(np.abs(X).max()), 1e-300)
    spread = int(np.sum(sv > 1e-9 * scale))  # 0: a point, 1: a line, >= 2: a plane or more
    return {0: 0, 1: 2}.get(spread, 3)


def _cb_names(model: FEModel, interface, free, cb) -> tuple[str, ...]:
    """Names of the Craig-Bampton interface coordinates, in the basis' order."""
    owner = {}
    for k in interface:
        for n in model.node_sets[k]:
            for a in range(3):
                owner.setdefault(3 * n + a, f"{k}.node{n}.{_AXES[a]}")
    return tuple(owner[int(free[i])] for i in cb)


@eqx.filter_jit
def _reduce(
    model: FEModel,
    sel: tuple[int, ...],
    interface: tuple[int, ...],
    free: tuple[int, ...],
    sets: tuple[tuple[int, ...], ...],
):
    """The basis (3n, m), invariants, reduced stiffness, reduced geometric stiffness (or
    None) and the markers' centroids, modes and rotation modes: one compiled program."""
    free = np.asarray(free)
    M = model.mass[np.ix_(free, free)]
    K = model.stiffness[np.ix_(free, free)]
    idx = np.asarray(sel) - 1
    w2, Phi = reduction.normal_modes(M, K)  # its extremes say whether the frame is held
    if not interface:
        Tf = Phi[:, idx]  # free_interface_basis, from the one eigenproblem
    else:
        n = max(sel)
        Tf = reduction.craig_bampton_basis(M, K, interface, n)
        Tf = Tf[:, np.concatenate([idx, n + np.arange(len(interface))])]
    m = Tf.shape[1]
    T = jnp.zeros((3 * model.n_nodes, m), dtype=Tf.dtype).at[free].set(Tf)
    Kr = Tf.T @ K @ Tf
    G = None
    if model.geometric_stiffness is not None:
        G = jnp.einsum("ia,cij,jb->cab", T, model.geometric_stiffness, T)
        G = 0.5 * (G + jnp.swapaxes(G, 1, 2))
    Psi = T.reshape(model.n_nodes, 3, m)
    g = invariants.features(model.nodes, Psi, None)
    Ms = model.scalar_mass()
    Gram = g.T @ Ms @ g
    inv = invariants.ModalInvariants(0.5 * (Gram + Gram.T), m, False)
    points, pmodes, rotations = [], [], []
    for nodes in sets:
        X, P = model.nodes[np.asarray(nodes)], Psi[np.asarray(nodes)]
        c, Pbar = jnp.mean(X, axis=0), jnp.mean(P, axis=0)
        r = X - c[None, :]
        J = jnp.sum(r * r) * jnp.eye(3) - r.T @ r  # sum |r|^2 I - r r^T
        moment = jnp.sum(
            jnp.cross(r[:, :, None], P - Pbar[None], axisa=1, axisb=1, axisc=1), axis=0
        )
        points.append(c)
        pmodes.append(Pbar)
        rotations.append(jnp.linalg.pinv(J, hermitian=True) @ moment)
    lowest = jax.lax.stop_gradient(jnp.stack([w2[0], w2[-1]]))
    return T, inv, 0.5 * (Kr + Kr.T), G, points, pmodes, rotations, lowest
