"""Reference conditions: which nodal coordinates are removed to fix the body frame."""

from __future__ import annotations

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
