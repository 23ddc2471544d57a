"""Run monitors: how far each flexible body is from the range where its model holds
(deformation, neglected stiffening), and the RESULTS code of a state."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._results import RESULTS
from .model import Model


def deformation_ratios(model: Model, q: Float[Array, " n"]) -> Float[Array, " nb"]:
    """:meth:`~jflex.mbs.AbstractBody.deformation_ratio` of each flexible body (for a beam:
    its largest nodal elastic translation / length)."""
    out = [
        b.deformation_ratio(q[a:e])
        for b, (a, e) in zip(model.bodies, model.topology.elastic_slices)
        if b.is_flexible
    ]
    return jnp.stack(out) if out else jnp.zeros(0)


def stiffening_ratios(model: Model, q: Float[Array, " n"]) -> Float[Array, " nb"]:
    """:meth:`~jflex.mbs.AbstractBody.stiffening_ratio` of each flexible body (for a beam
    with the linear formulation :meth:`jflex.fem.Beam.stiffening_ratio`; 0 for nonlinear
    beams)."""
    out = [
        b.stiffening_ratio(q[a:e])
        for b, (a, e) in zip(model.bodies, model.topology.elastic_slices)
        if b.is_flexible
    ]
    return jnp.stack(out) if out else jnp.zeros(0)


def monitor_code(model, y, limit, stiff_limit):
    """RESULTS code of the monitors for a state y (successful when acceptable)."""
    n = model.n_coords
    code = jnp.asarray(RESULTS.successful._value, dtype=jnp.int32)
    r = stiffening_ratios(model, y[:n])
    if stiff_limit is not None and r.size:
        code = jnp.where(jnp.any(r > stiff_limit), RESULTS.stiffening_limit._value, code)
    r = deformation_ratios(model, y[:n])
    if limit is not None and r.size:
        code = jnp.where(jnp.any(r > limit), RESULTS.deformation_limit._value, code)
    code = jnp.where(jnp.all(jnp.isfinite(y)), code, RESULTS.non_finite._value)
    return code.astype(jnp.int32)
