"""External finite-element data for a reduced body: nodes, mass, stiffness, node sets.

An :class:`FEModel` is a linear elastic FE model with three translational coordinates per
node, in node-major order ``[u1x, u1y, u1z, u2x, ...]``, in the body frame: the node
coordinates X (n, 3) [m], the mass matrix M and stiffness K (3n, 3n) [kg, N/m], named node
sets (interfaces, the clamped set that fixes the body frame), and optionally the geometric
stiffness of the six unit centrifugal load cases (below). Matrices are held dense (models up
to a few thousand coordinates) as jnp arrays: gradients reach them.

The mass matrix must be ``M_s (x) I_3`` (the same scalar matrix for x, y and z, as the
consistent and lumped mass matrices of solid elements are): the body's inertia invariants
are then ``g^T M_s g`` of the nodes' features (:mod:`jflex.fem.invariants`), exactly.

**Geometric stiffness.** A body turning at omega (body frame) carries the centrifugal body
force ``f = rho (|omega|^2 x - (omega . x) omega)``, quadratic in omega: ``f = sum_c w_c
f_c`` with ``w = (wx^2, wy^2, wz^2, wx wy, wx wz, wy wz)`` and the unit cases
``f_xx = rho (x - x_x e_x)`` (and y, z alike), ``f_xy = -rho (x_x e_y + x_y e_x)`` (and
xz, yz alike). `geometric_stiffness` (6, 3n, 3n) holds the FE geometric stiffness of the
stress of each unit case (the body clamped at its reference set), in that order; the
reduced body adds ``sum_c w_c(omega) T^T K_G,c T`` to its stiffness (stress stiffening by
unit loads).

Readers: :func:`read_matrix_market` (scipy.io) and :func:`read_abaqus_matrix` (Abaqus
``*MATRIX GENERATE`` output in its default matrix-input format); Nastran's OP4 and bulk
data in :mod:`jflex.fem.nastran`.

The centrifugal load is taken about the frame's origin for the frame's angular velocity:
the loads of the origin's own acceleration (a hub radius), of the angular acceleration,
of gravity and of the joints do not stiffen the body (put the frame's origin on the spin
axis, as the solid-link example does).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._checks import check_value

CENTRIFUGAL_CASES = ("xx", "yy", "zz", "xy", "xz", "yz")


def centrifugal_weights(omega: Float[Array, "3"]) -> Float[Array, "6"]:
    """The weights w_c(omega) of the unit centrifugal cases (module docstring)."""
    wx, wy, wz = omega[0], omega[1], omega[2]
    return jnp.stack([wx * wx, wy * wy, wz * wz, wx * wy, wx * wz, wy * wz])


def centrifugal_unit_loads(
    x: Float[ArrayLike, "n 3"], rho: Float[ArrayLike, " n"] | float = 1.0
) -> np.ndarray:
    """The unit centrifugal body forces f_c(x) (6, n, 3) per unit density at points x
    (module docstring), times `rho`: to assemble the load vectors of the six cases."""
    x = np.asarray(x, dtype=float)
    e = np.eye(3)
    out = np.zeros((6, x.shape[0], 3))
    for c, i in enumerate(range(3)):  # xx, yy, zz
        out[c] = x - x[:, i : i + 1] * e[i]
    for c, (i, j) in enumerate(((0, 1), (0, 2), (1, 2)), start=3):
        out[c] = -(x[:, i : i + 1] * e[j] + x[:, j : j + 1] * e[i])
    return out * np.asarray(rho, dtype=float).reshape(-1, 1)


class FEModel(eqx.Module):
    """A linear FE model of translational nodes (module docstring).

    **Arguments:** `nodes` (n, 3) [m] in the body frame; `mass`, `stiffness` (3n, 3n);
    `node_sets`: name -> node indices (0-based); `clamped`: the name of the node set held
    fixed in the body frame (its reference condition: the body frame moves with it);
    `geometric_stiffness` (6, 3n, 3n) or None.
    """

    nodes: Float[Array, "n 3"]
    mass: Float[Array, "N N"]
    stiffness: Float[Array, "N N"]
    geometric_stiffness: Float[Array, "6 N N"] | None
    node_sets: dict[str, tuple[int, ...]] = eqx.field(static=True)
    clamped: str = eqx.field(static=True)

    def __init__(
        self,
        nodes: Float[ArrayLike, "n 3"],
        mass: Float[ArrayLike, "N N"],
        stiffness: Float[ArrayLike, "N N"],
        node_sets: Mapping[str, Sequence[int]],
        clamped: str,
        geometric_stiffness: Float[ArrayLike, "6 N N"] | None = None,
    ):
        who = "FEModel:"
        check_value(who, "nodes", nodes, shape=None)
        X = jnp.asarray(nodes, dtype=float)
        if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] < 2:
            raise ValueError(f"{who} nodes must be (n, 3) with n >= 2, got {X.shape}")
        n = 3 * X.shape[0]
        for name, val in (("mass", mass), ("stiffness", stiffness)):
            check_value(who, name, val, shape=(n, n))
        if geometric_stiffness is not None:
            check_value(who, "geometric_stiffness", geometric_stiffness, shape=(6, n, n))
        sets = {}
        for k, idx in node_sets.items():
            idx = tuple(int(i) for i in np.asarray(idx).reshape(-1))
            if not idx or min(idx) < 0 or max(idx) >= X.shape[0]:
                raise ValueError(f"{who} node set {k!r} must list node indices 0..{X.shape[0] - 1}")
            sets[k] = idx
        if clamped not in sets:
            raise ValueError(f"{who} clamped set {clamped!r} is not one of {sorted(sets)}")
        self.nodes = X
        self.mass = jnp.asarray(mass, dtype=float)
        self.stiffness = jnp.asarray(stiffness, dtype=float)
        self.geometric_stiffness = (
            None if geometric_stiffness is None else jnp.asarray(geometric_stiffness, dtype=float)
        )
        self.node_sets = sets
        self.clamped = clamped
        _check_kronecker_mass(self.mass, who)

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    def scalar_mass(self) -> Float[Array, "n n"]:
        """M_s (n, n) with ``M = M_s (x) I_3``."""
        return self.mass[0::3, 0::3]

    def set_coordinates(self, name: str) -> np.ndarray:
        """The coordinates (static, (3 k,)) of the nodes of a node set."""
        nodes = np.asarray(self.node_sets[name])
        return (3 * nodes[:, None] + np.arange(3)[None, :]).reshape(-1)

    def free_coordinates(self) -> np.ndarray:
        """The coordinates (static) not in the clamped set: the body's elastic ones."""
        return np.setdiff1d(np.arange(3 * self.n_nodes), self.set_coordinates(self.clamped))


def _check_kronecker_mass(M, who: str) -> None:
    """Raise unless a concrete M is M_s (x) I_3 (to 1e-10 of its largest entry)."""
    try:
        Mn = np.asarray(M)
    except Exception:  # traced: checked where it is concrete
        return
    Ms = Mn[0::3, 0::3]
    scale = max(np.abs(Mn).max(), 1e-300)
    expected = np.kron(Ms, np.eye(3))
    if np.abs(Mn - expected).max() > 1e-10 * scale:
        raise ValueError(
            f"{who} the mass matrix must be M_s (x) I_3 (three translational coordinates a "
            "node, node-major, the same scalar mass matrix in x, y and z), as solid "
            "elements' mass matrices are"
        )


def read_matrix_market(path: str | Path) -> np.ndarray:
    """A matrix (dense numpy) from a Matrix Market file (scipy.io.mmread; symmetric
    storage expanded)."""
    import scipy.io

    A = scipy.io.mmread(str(path))
    return np.asarray(A.toarray() if hasattr(A, "toarray") else A, dtype=float)


def read_abaqus_matrix(
    path: str | Path, n_nodes: int, labels: Sequence[int] | None = None
) -> np.ndarray:
    """A matrix (3 n_nodes, 3 n_nodes) from Abaqus ``*MATRIX GENERATE`` output in its
    default format (``FORMAT=MATRIX INPUT``): lines ``row node, row dof, column node,
    column dof, value`` with Abaqus node labels and dofs 1-3 (the translations), one
    triangle of a symmetric matrix or both; a value given twice must agree. `labels`: the
    Abaqus label of each of the model's nodes, in its order (default 1..n_nodes)."""
    labels = list(range(1, n_nodes + 1)) if labels is None else [int(k) for k in labels]
    if len(labels) != n_nodes or len(set(labels)) != n_nodes:
        raise ValueError(f"{path}: labels must be {n_nodes} distinct node labels")
    index = {k: i for i, k in enumerate(labels)}
    A = np.zeros((3 * n_nodes, 3 * n_nodes))
    for lineno, line in enumerate(Path(path).read_text().splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("*"):
            continue
        try:
            rn, rd, cn, cd, v = (s.strip() for s in line.split(","))
            rn, rd, cn, cd, v = int(rn), int(rd), int(cn), int(cd), float(v)
        except ValueError:
            raise ValueError(
                f"{path}:{lineno}: expected 'row node, row dof, column node, column dof, "
                f"value', got {line!r}"
            ) from None
        if rn not in index or cn not in index or not (1 <= rd <= 3 and 1 <= cd <= 3):
            raise ValueError(f"{path}:{lineno}: node or dof out of range in {line!r}")
        r, c = 3 * index[rn] + rd - 1, 3 * index[cn] + cd - 1
        for i, j in ((r, c), (c, r)):
            if A[i, j] != 0.0 and not np.isclose(A[i, j], v, rtol=1e-12, atol=0.0):
                raise ValueError(f"{path}:{lineno}: entry ({i}, {j}) given twice, differently")
            A[i, j] = v
    return A
