"""While loops whose scalar carries travel packed, one vector per dtype.

XLA CPU gives every loop-carried scalar its own buffer: each is computed by a kernel of
its own at the end of an iteration, and copied on entry to an inner loop (a constant, or
a value still live outside it, cannot be updated in place). Newton's loop and the time
loop carry dozens of counters, flags, times and norms; each costs kernels and copies at a
few tens of nanoseconds each, where a small model's whole step is a few hundred kernels.
Packed into one vector per dtype, the scalar updates fuse into fewer kernels and the
copies are one per dtype (benchmarks/RESULTS.md). The arithmetic is the same (the
spin-up's trajectories are the same bit for bit).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp


class Layout:
    """Where each scalar leaf of a carry goes: its dtype's vector and its index there."""

    def __init__(self, tree):
        leaves, self.treedef = jax.tree.flatten(tree)
        self.slots: list[tuple[str, int] | None] = []
        self.sizes: dict[str, int] = {}
        for x in leaves:
            if jnp.ndim(x) == 0:
                d = jnp.dtype(jnp.result_type(x)).name
                self.slots.append((d, self.sizes.get(d, 0)))
                self.sizes[d] = self.sizes.get(d, 0) + 1
            else:
                self.slots.append(None)

    def pack(self, tree):
        """(the non-scalar leaves, {dtype: vector of the scalar leaves})."""
        leaves = self.treedef.flatten_up_to(tree)
        groups: dict[str, list] = {d: [None] * n for d, n in self.sizes.items()}
        arrays = []
        for x, slot in zip(leaves, self.slots):
            if slot is None:
                arrays.append(x)
                continue
            # as lax.while_loop does, refuse a scalar whose type changed (no silent cast)
            if jnp.ndim(x) != 0 or jnp.dtype(jnp.result_type(x)).name != slot[0]:
                raise TypeError(
                    f"packed while loop: a carried scalar of {slot[0]} came back as "
                    f"{jnp.result_type(x)} of shape {jnp.shape(x)}"
                )
            groups[slot[0]][slot[1]] = jnp.asarray(x)
        return arrays, {d: jnp.stack(v) for d, v in groups.items()}

    def unpack(self, packed, scalars: bool = True):
        """The carry of `packed`; with `scalars` False, None in place of each scalar (for
        a function that only picks array leaves, called on wrapped leaves)."""
        arrays, groups = packed
        it = iter(arrays)
        leaves = [
            next(it) if s is None else (groups[s[0]][s[1]] if scalars else None) for s in self.slots
        ]
        return jax.tree.unflatten(self.treedef, leaves)


def while_loop(
    cond: Callable[[Any], jax.Array],
    body: Callable[[Any], Any],
    init,
    loop: Callable | None = None,
    **loop_kwargs,
):
    """``loop(cond, body, init)`` (default ``jax.lax.while_loop``) with the scalars of the
    carry packed (see the module docstring); `body` returns a carry of the same structure,
    shapes and dtypes (a scalar whose type changed raises TypeError, as in lax). A
    ``buffers`` keyword (equinox's while loop) is given the carry with the packed carry's
    own array leaves and None for its scalars: a buffer must be an array."""
    init = jax.tree.map(jnp.asarray, init)
    layout = Layout(init)
    if "buffers" in loop_kwargs:
        buffers = loop_kwargs["buffers"]

        loop_kwargs["buffers"] = lambda p: buffers(layout.unpack(p, scalars=False))
    out = (loop or jax.lax.while_loop)(
        lambda p: cond(layout.unpack(p)),
        lambda p: layout.pack(body(layout.unpack(p))),
        layout.pack(init),
        **loop_kwargs,
    )
    return layout.unpack(out)
