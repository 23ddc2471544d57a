"""The structure of the Newton matrix of a model's step residual, for grouped differences.

The residual of an implicit step in x = (q_ddot, lambda) has the Jacobian of the mass,
damping and stiffness terms. Within a flexible body a coordinate couples only with those of
its own and the neighbouring nodes (:meth:`jflex.mbs.AbstractBody.elastic_nodes`); the
rest of the model is a border: the tree-joint coordinates, the coordinates at the nodes
where joints, cut joints and loads attach and those that carry a body's inner floating
frames (their rows gather the forces of whole subtrees, their columns move whole subtrees), and the constraint rows and multipliers. So the
columns of interior coordinates whose nodes are three or more apart (or in different
bodies) never share a non-border row: one residual evaluation, perturbed along all of
them at once, gives all those columns ("colouring", Curtis, Powell & Reid 1974); each
border column gets a colour of its own, and the border rows come from vector-Jacobian
products. A beam of any length then needs about 18 + (border) evaluations instead of one
per coordinate.

The foreshortening couples a beam's axial coordinates with all the slopes before them, at
first order in the slopes: a grouped matrix leaves that out, which only makes Newton's
iteration matrix approximate (Newton tests its convergence and refreshes a matrix that
contracts slowly; the derivatives of a run use exact products at the root).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..mbs.marker import parse_marker
from ..mbs.model import GROUND, Model

# colouring pays where it evaluates the residual at most this fraction of N times
_WORTH = 0.5


@dataclasses.dataclass(frozen=True, eq=False)
class Coloring:
    """Static colouring of an N x N Newton matrix (N = n coordinates + m constraints).

    **Fields:** `colors` (N,): the colour of every column; `n_colors`; `body` (N,): the
    body of an interior coordinate (-1 on the border); `node` (N,): its node;
    `border_rows`: the rows computed by vector-Jacobian products."""

    colors: np.ndarray
    n_colors: int
    body: np.ndarray
    node: np.ndarray
    border_rows: np.ndarray


def _attachments(model: Model) -> list[set[int]]:
    """Per body, the nodes where a joint, a cut joint or a load attaches, and those that
    move a floating frame inside the body (:meth:`jflex.mbs.AbstractBody.frame_nodes`)."""
    names = model.topology.body_names
    nodes: list[set[int]] = [set(b.frame_nodes()) for b in model.bodies]
    refs = [r for j in model.joints + model.cut_joints for r in (j.parent, j.child)]
    refs += [ld.marker for ld in model.loads]
    for ref in refs:
        body, marker = parse_marker(ref)
        if body == GROUND:
            continue
        i = names.index(body)
        nodes[i].update(model.bodies[i].marker_nodes(marker))
    return nodes


def coloring(model: Model, force: bool = False) -> Coloring | None:
    """The colouring of `model`'s Newton matrix, or None where it would not save at least
    half of the N column evaluations (then the matrix is built column by column), unless
    `force`."""
    top = model.topology
    n, m = model.n_coords, model.n_constraints
    N = n + m
    body = np.full(N, -1)
    node = np.zeros(N, dtype=int)
    slot = np.zeros(N, dtype=int)
    for i, (b, (a, e), attach) in enumerate(
        zip(model.bodies, top.elastic_slices, _attachments(model))
    ):
        nodes = np.asarray(b.elastic_nodes(), dtype=int)
        if nodes.size != e - a:
            raise ValueError(
                f"body {b.name!r}: elastic_nodes() has {nodes.size} entries for {e - a} "
                "elastic coordinates"
            )
        for k, nd in enumerate(nodes):
            if int(nd) in attach:
                continue
            body[a + k], node[a + k] = i, nd
            slot[a + k] = int(np.sum(nodes[:k] == nd))
    interior = body >= 0
    n_slots = int(slot[interior].max()) + 1 if interior.any() else 0
    colors = np.zeros(N, dtype=int)
    colors[interior] = (node[interior] % 3) * n_slots + slot[interior]
    n_interior = 3 * n_slots
    border = np.flatnonzero(~interior)
    colors[border] = n_interior + np.arange(border.size)
    n_colors = n_interior + border.size
    border_rows = border
    # a vector-Jacobian product costs about two residual evaluations
    if not force and n_colors + 2 * border_rows.size > _WORTH * N:
        return None
    return Coloring(colors, int(n_colors), body, node, border_rows)
