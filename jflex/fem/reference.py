"""Reference conditions: which nodal coordinates are removed to fix the body frame."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .shape import N_NODE_DOF

REFERENCE_CONDITIONS = ("clamped-free", "pinned-pinned")


def kept_dofs(reference: str, n_elements: int) -> np.ndarray:
    """Indices of the nodal coordinates kept as elastic coordinates (the columns of B2).

    - ``"clamped-free"``: all 6 coordinates of the root node removed (cantilever frame).
    - ``"pinned-pinned"``: chord frame: u, v, w and theta_x removed at the root, v and w at
      the tip node; the frame's x-axis follows the chord.
    """
    n = N_NODE_DOF * (n_elements + 1)
    if reference == "clamped-free":
        removed = list(range(6))
    elif reference == "pinned-pinned":
        tip = N_NODE_DOF * n_elements
        removed = [0, 1, 2, 3, tip + 1, tip + 2]
    else:
        raise ValueError(
            f"unknown reference condition {reference!r}; choose one of {REFERENCE_CONDITIONS}"
        )
    return np.setdiff1d(np.arange(n), removed)


def _runs(index: np.ndarray) -> list[tuple[int, int]]:
    """The maximal runs [a, b) of consecutive integers in a sorted, unique index array."""
    idx = np.asarray(index, dtype=int)
    if idx.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx) != 1) + 1
    return [(int(r[0]), int(r[-1]) + 1) for r in np.split(idx, cuts)]


def take(x, index: np.ndarray):
    """``x[..., index]`` for a sorted, unique, fixed index array (``B2^T x`` for the kept
    coordinates), as slices of its runs: XLA fuses slices with their neighbours, where a
    gather (and its transpose, a scatter) is a kernel of its own."""
    parts = [x[..., a:b] for a, b in _runs(index)]
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=-1)


def spread(v, index: np.ndarray, size: int):
    """The (..., size) array with ``v[..., i]`` at ``index[i]`` and zeros elsewhere, for a
    sorted, unique, fixed index array (``B2 v`` for the kept coordinates); the inverse of
    :func:`take`, as slices of `v` and zero blocks."""
    parts, at, k = [], 0, 0
    for a, b in _runs(index):
        if a > at:
            parts.append(jnp.zeros(v.shape[:-1] + (a - at,), dtype=v.dtype))
        parts.append(v[..., k : k + b - a])
        k, at = k + b - a, b
    if size > at:
        parts.append(jnp.zeros(v.shape[:-1] + (size - at,), dtype=v.dtype))
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=-1)
