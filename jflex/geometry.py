"""Deformed geometry over time for animations and VTK export: the centre lines of the
flexible bodies (:meth:`jflex.mbs.AbstractBody.centre_line`) in the global frame and the
frames of the rigid bodies, from saved generalized coordinates.

:func:`centerline_fractions` says where each beam is sampled; :func:`frames` evaluates all
bodies at all saved times (jitted, vmapped over time).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .fem.beam import Beam
from .mbs import assemble
from .mbs.model import Model

__all__ = ["Frames", "centerline_fractions", "frames", "solution_frames"]


class Frames(eqx.Module):
    """Geometry of a model at T saved times.

    **Fields:**
    - `ts` (T,) [s].
    - `beams`: flexible body name -> (T, P, 3) global positions [m] of the P centre-line
      samples (root to tip; for a beam at :func:`centerline_fractions`).
    - `deflection`: flexible body name -> (T, P) magnitude [m] of the elastic displacement
      of each sample (for a beam u_G(x) - (x, 0, 0), body frame; unscaled).
    - `bodies`: rigid body name -> (T, 3) global origin [m].
    - `axes`: rigid body name -> (T, 3, 3) global axes (columns).
    """

    ts: Float[Array, " T"]
    beams: dict[str, Float[Array, "T P 3"]]
    deflection: dict[str, Float[Array, "T P"]]
    bodies: dict[str, Float[Array, "T 3"]]
    axes: dict[str, Float[Array, "T 3 3"]]


def centerline_fractions(beam: Beam, per_element: int = 8) -> np.ndarray:
    """Sample positions x / L of a beam's centre line
    (:meth:`jflex.fem.Beam.centerline_fractions`): `per_element` equal steps in every
    element, plus the tip (``per_element * n_elements + 1`` points, root first)."""
    return beam.centerline_fractions(per_element)


@eqx.filter_jit
def _frames(model: Model, ts, q, scale, per_element: int):
    mask = np.zeros(model.n_coords, dtype=bool)
    for a, e in model.topology.elastic_slices:
        mask[a:e] = True
    mask = jnp.asarray(mask)

    def at(t, qi):
        # drawn: the elastic coordinates magnified (bodies carried by a beam follow it)
        poses = assemble.body_poses(model, jnp.where(mask, scale * qi, qi), t)
        beams, defl, bodies, axes = {}, {}, {}, {}
        for b, (R, A, qs), (a, e) in zip(model.bodies, poses, model.topology.elastic_slices):
            if b.is_flexible:
                beams[b.name] = R[None, :] + b.centre_line(qs, per_element) @ A.T
                defl[b.name] = b.centre_line_deflection(qi[a:e], per_element)
            else:
                bodies[b.name], axes[b.name] = R, A
        return beams, defl, bodies, axes

    return jax.vmap(at)(ts, q)


def frames(
    model: Model,
    ts: Float[ArrayLike, " T"],
    q: Float[ArrayLike, "T n"],
    *,
    scale: float = 1.0,
    per_element: int = 8,
) -> Frames:
    """Global geometry of every body at the saved times.

    **Arguments:** `model`; `ts` (T,) [s]; `q` (T, n) generalized coordinates; `scale`
    multiplies the elastic coordinates of the drawn geometry (1: the true shape; joint
    coordinates are never scaled, and bodies carried by a beam follow its magnified tip);
    `deflection` stays unscaled; `per_element` centre-line samples per beam element.

    **Returns:** :class:`Frames`. Rows of `q` that are not finite (after a failed run) give
    non-finite geometry.
    """
    ts = jnp.asarray(ts, dtype=float)
    q = jnp.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape != (ts.shape[0], model.n_coords):
        raise ValueError(f"frames: q must be ({ts.shape[0]}, {model.n_coords}), got {q.shape}")
    beams, defl, bodies, axes = _frames(
        model, ts, q, jnp.asarray(scale, dtype=float), int(per_element)
    )
    return Frames(ts=ts, beams=beams, deflection=defl, bodies=bodies, axes=axes)


def solution_frames(sol, n_rows: int | None = None, **kw) -> Frames:
    """:func:`frames` of a :class:`jflex.Solution` (its first `n_rows` saved rows, default
    all); keywords as for :func:`frames`."""
    n = sol.ts.shape[0] if n_rows is None else int(n_rows)
    return frames(sol.model, sol.ts[:n], sol.q[:n], **kw)
