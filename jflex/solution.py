"""The result of :func:`jflex.simulate`: saved states with physical accessors."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ._results import RESULTS, result_message
from .mbs import assemble
from .mbs.body import FlexibleBody
from .mbs.model import Model


class Solution(eqx.Module):
    """Saved trajectory of a simulation.

    **Fields:** `ts` (T,) [s]; `q`, `qd` (T, n) generalized coordinates and rates; `result`
    a :class:`jflex.RESULTS` code (int); `t_end` time reached [s]; `stats` solver counters
    (steps, accepted, rejected); `model` the simulated model.
    """

    ts: Float[Array, " T"]
    q: Float[Array, "T n"]
    qd: Float[Array, "T n"]
    result: Int[Array, ""]
    t_end: Float[Array, ""]
    stats: dict
    model: Model

    @property
    def ok(self) -> bool:
        return int(self.result) == RESULTS.successful._value

    @property
    def message(self) -> str:
        return result_message(self.result)

    def _map(self, fn):
        return jax.vmap(fn)(self.ts, self.q, self.qd)

    def marker_position(self, marker: str, frame: str | None = None) -> Float[Array, "T 3"]:
        """Position [m] of a marker ("body" or "body.marker") over time, in global axes or,
        with `frame` = another marker, relative to that frame and in its axes."""

        def f(t, q, qd):
            r, _ = assemble.marker_pose(self.model, q, t, marker)
            if frame is None:
                return r
            r0, A0 = assemble.marker_pose(self.model, q, t, frame)
            return A0.T @ (r - r0)

        return self._map(f)

    def marker_orientation(self, marker: str) -> Float[Array, "T 3 3"]:
        """Global axes (3, 3) of a marker over time."""
        return self._map(lambda t, q, qd: assemble.marker_pose(self.model, q, t, marker)[1])

    def tip_deflection(self, body: str, x: float | None = None) -> Float[Array, "T 3"]:
        """Elastic displacement [m] of the beam's centre-line point x (default the tip) in
        the body frame: u_G(x) - (x, 0, 0), foreshortening included."""
        b = self.model.body(body)
        if not isinstance(b, FlexibleBody):
            raise ValueError(f"body {body!r} is not a beam")
        L = float(b.beam.length)
        frac = 1.0 if x is None else float(x) / L
        b.beam.locate(frac)
        qf = self.model.elastic_coords(self.q, body)
        u = jax.vmap(lambda q: b.beam.displacement_at(q, frac))(qf)
        return u - jnp.array([frac * b.beam.length, 0.0, 0.0])[None, :]

    def kinetic_energy(self) -> Float[Array, " T"]:
        return self._map(lambda t, q, qd: assemble.kinetic_energy(self.model, q, qd, t))

    def strain_energy(self) -> Float[Array, " T"]:
        return self._map(lambda t, q, qd: assemble.strain_energy(self.model, q))

    def potential_energy(self) -> Float[Array, " T"]:
        """Gravity potential plus strain energy [J]."""
        return self._map(
            lambda t, q, qd: (
                assemble.gravity_energy(self.model, q, t) + assemble.strain_energy(self.model, q)
            )
        )

    def total_energy(self) -> Float[Array, " T"]:
        return self.kinetic_energy() + self.potential_energy()
