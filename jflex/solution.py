"""The result of :func:`jflex.simulate`: saved states with physical accessors."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ._results import RESULTS, result_message
from .mbs import assemble, constraints, reactions
from .mbs.model import Model


class Solution(eqx.Module):
    """Saved trajectory of a simulation.

    **Fields:** `ts` (T,) [s]; `q`, `qd` (T, n) generalized coordinates and rates; `result`
    a :class:`jflex.RESULTS` code (int); `t_end` time reached [s]; `stats` solver counters
    (steps, accepted, rejected; generalized-alpha also counts its residual evaluations,
    ``num_residual_evaluations``, and its fixed steps repeated at half the step,
    ``num_halved_steps``); `q_end`, `qd_end` the state at `t_end` (where a failed
    run stopped); `model` the simulated model; `limits` the (deformation, stiffening)
    limits it ran with.
    """

    ts: Float[Array, " T"]
    q: Float[Array, "T n"]
    qd: Float[Array, "T n"]
    q_end: Float[Array, " n"]
    qd_end: Float[Array, " n"]
    result: Int[Array, ""]
    t_end: Float[Array, ""]
    stats: dict
    model: Model
    limits: tuple = eqx.field(static=True, default=(None, None))

    @property
    def ok(self) -> bool:
        return int(self.result) == RESULTS.successful._value

    @property
    def message(self) -> str:
        return result_message(self.result)

    def failure_message(self) -> str:
        """Empty for a successful run; otherwise what :class:`jflex.SimulationError` says:
        when the run stopped and why, naming the beam at fault for the monitors."""
        code = int(self.result)
        if code == RESULTS.successful._value:
            return ""
        msg = result_message(code)
        model, (d_lim, s_lim) = self.model, self.limits
        detail = ""
        if code in (RESULTS.deformation_limit._value, RESULTS.stiffening_limit._value):
            from .mbs.monitors import deformation_ratios, stiffening_ratios

            names = model.flexible_bodies()
            if code == RESULTS.deformation_limit._value:
                r, what = (
                    deformation_ratios(model, self.q_end),
                    f"deflection / length {{:.3g}} > {d_lim:g}",
                )
            else:
                r, what = (
                    stiffening_ratios(model, self.q_end, self.qd_end, self.t_end),
                    f"stiffening ratio {{:.3g}} > {s_lim:g}",
                )
            worst = int(jnp.argmax(r))
            detail = f" Beam {names[worst]!r}: {what.format(float(r[worst]))}."
            if code == RESULTS.deformation_limit._value:
                detail += model.body(names[worst]).deformation_advice()
            else:
                detail += model.body(names[worst]).stiffening_advice()
        halved = int(self.stats.get("num_halved_steps", 0))
        if code == RESULTS.newton_failed._value and halved:
            detail = f" {halved} failed steps were repeated at half their size before."
        elif code == RESULTS.max_steps_reached._value and halved:
            detail = (
                f" {halved} failed steps were repeated at half their size (a fixed-step "
                "generalized-alpha run's loop holds its own steps and a quarter more: a "
                "smaller `dt` or adaptive=True takes fewer)."
            )
        return f"simulation failed at t = {float(self.t_end):.4g} s: {msg}{detail}"

    def marker_position(self, marker: str, frame: str | None = None) -> Float[Array, "T 3"]:
        """Position [m] of a marker ("body" or "body.marker") over time, in global axes or,
        with `frame` = another marker, relative to that frame and in its axes."""
        return _marker_positions(self.model, self.ts, self.q, marker, frame)

    def marker_positions(self, *markers: str) -> tuple[Float[Array, "T 3"], ...]:
        """Global positions [m] of several markers over time, as :meth:`marker_position`
        gives each, from one compiled program."""
        return _marker_positions_many(self.model, self.ts, self.q, tuple(markers))

    def marker_orientation(self, marker: str) -> Float[Array, "T 3 3"]:
        """Global axes (3, 3) of a marker over time."""
        return _marker_orientations(self.model, self.ts, self.q, marker)

    def tip_deflection(self, body: str, x: float | None = None) -> Float[Array, "T 3"]:
        """Elastic displacement [m] (T, 3) of the point x [m] (default the tip) of a flexible
        body in its body frame (:meth:`jflex.mbs.AbstractBody.elastic_displacement`; for a
        beam u_G(x) - (x, 0, 0), foreshortening included)."""
        b = self.model.body(body)
        if not b.is_flexible:
            raise ValueError(f"body {body!r} is not a beam")
        frac = b.point_fraction(x)
        return _tip_deflections(self.model, self.q, body, frac)

    def multipliers(self) -> Float[Array, "T m"]:
        """Lagrange multipliers of the loop constraints over time (index-1 solve at each
        saved state; sign: M q'' + C_q^T lambda = Q)."""
        return _accelerations(self.model, self.ts, self.q, self.qd)[1]

    def constraint_drift(self) -> Float[Array, "T 2"]:
        """Largest |C| [m or -] and |dC/dt| [m/s or 1/s] of the loop constraints over time
        (zeros for an open tree)."""
        return _drift(self.model, self.ts, self.q, self.qd)

    def joint_reaction(self, joint: str, frame: str = "joint") -> Float[Array, "T 6"]:
        """Wrench the parent side applies on the child side of `joint` over time: force
        (3,) [N] and moment about the child marker origin (3,) [N m], in the child marker's
        axes (`frame="joint"`) or in global axes (`frame="global"`). For a driven joint the
        component along its axis is the driving force or torque; for a cut joint it comes
        from the multipliers."""
        if frame not in ("joint", "global"):
            raise ValueError(f"frame must be 'joint' or 'global', got {frame!r}")
        model = self.model
        model.joint(joint)  # raises with a suggestion for an unknown name
        tree = [j.name for j in model.joints]
        if joint in tree:
            R, A = _tree_reactions(model, self.ts, self.q, self.qd)
            k = tree.index(joint)
            R, A = R[:, k], A[:, k]
        else:
            k = [j.name for j in model.cut_joints].index(joint)
            Rg, A = _cut_reactions(model, self.ts, self.q, self.qd)
            Rg, A = Rg[:, k], A[:, k]
            if frame == "global":
                return Rg
            R = jnp.concatenate(
                [jnp.einsum("tji,tj->ti", A, Rg[:, :3]), jnp.einsum("tji,tj->ti", A, Rg[:, 3:])],
                axis=1,
            )
            return R
        if frame == "joint":
            return R
        return jnp.concatenate(
            [jnp.einsum("tij,tj->ti", A, R[:, :3]), jnp.einsum("tij,tj->ti", A, R[:, 3:])], axis=1
        )

    def kinetic_energy(self) -> Float[Array, " T"]:
        """Kinetic energy [J] of the absolute motion over time."""
        return _energies(self.model, self.ts, self.q, self.qd)[0]

    def strain_energy(self) -> Float[Array, " T"]:
        """Strain energy [J] of the beams and joint springs over time."""
        return _energies(self.model, self.ts, self.q, self.qd)[1]

    def potential_energy(self) -> Float[Array, " T"]:
        """Gravity potential plus strain energy [J]."""
        _, U, V = _energies(self.model, self.ts, self.q, self.qd)
        return U + V

    def total_energy(self) -> Float[Array, " T"]:
        """Kinetic + strain + gravity energy [J] (constant for a conservative model)."""
        T, U, V = _energies(self.model, self.ts, self.q, self.qd)
        return T + U + V


# jitted accessors: module-level, so repeated calls reuse their compilation


@eqx.filter_jit
def _marker_positions(model, ts, q, marker, frame):
    def f(t, qi):
        r, _ = assemble.marker_pose(model, qi, t, marker)
        if frame is None:
            return r
        r0, A0 = assemble.marker_pose(model, qi, t, frame)
        return A0.T @ (r - r0)

    return jax.vmap(f)(ts, q)


@eqx.filter_jit
def _marker_positions_many(model, ts, q, markers):
    def f(t, qi):
        poses = assemble.body_poses(model, qi, t)
        return tuple(assemble.marker_global(model, poses, m)[0] for m in markers)

    return jax.vmap(f)(ts, q)


@eqx.filter_jit
def _marker_orientations(model, ts, q, marker):
    return jax.vmap(lambda t, qi: assemble.marker_pose(model, qi, t, marker)[1])(ts, q)


@eqx.filter_jit
def _tip_deflections(model, q, body, frac):
    b = model.body(body)
    qf = model.elastic_coords(q, body)
    return jax.vmap(lambda qi: b.elastic_displacement(qi, frac))(qf)


@eqx.filter_jit
def _energies(model, ts, q, qd):
    def f(t, qi, qdi):
        return (
            assemble.kinetic_energy(model, qi, qdi, t),
            assemble.strain_energy(model, qi),
            assemble.gravity_energy(model, qi, t),
        )

    return jax.vmap(f)(ts, q, qd)


@eqx.filter_jit
def _accelerations(model, ts, q, qd):
    f = lambda t, qi, qdi: constraints.constrained_accelerations(model, qi, qdi, t)
    return jax.vmap(f)(ts, q, qd)


@eqx.filter_jit
def _drift(model, ts, q, qd):
    def f(t, qi, qdi):
        C = constraints.constraint_residual(model, qi, t)
        Cd = constraints.constraint_velocity(model, qi, qdi, t)
        if C.size == 0:
            return jnp.zeros(2, dtype=qi.dtype)
        return jnp.stack([jnp.max(jnp.abs(C)), jnp.max(jnp.abs(Cd))])

    return jax.vmap(f)(ts, q, qd)


@eqx.filter_jit
def _tree_reactions(model, ts, q, qd):
    def f(t, qi, qdi):
        qdd, lam = constraints.constrained_accelerations(model, qi, qdi, t)
        R = reactions.tree_joint_reactions(model, qi, qdi, qdd, lam, t)
        return R, reactions.tree_joint_frames(model, qi, t)

    return jax.vmap(f)(ts, q, qd)


@eqx.filter_jit
def _cut_reactions(model, ts, q, qd):
    def f(t, qi, qdi):
        _, lam = constraints.constrained_accelerations(model, qi, qdi, t)
        W = constraints.cut_joint_wrenches(model, qi, t, lam)
        return W, constraints.cut_joint_frames(model, qi, t)

    return jax.vmap(f)(ts, q, qd)
