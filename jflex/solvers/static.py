"""Static equilibrium: Q*(q, 0, t) = 0, with C(q, t) = 0 and the cut joints' multipliers
for closed loops, by the Newton of the implicit integrators (:mod:`jflex.solvers.newton`)
on the matrix-free residual of the time loop, in one compiled program; differentiable by
the implicit-function theorem."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._results import SimulationError
from ..mbs import assemble, constraints
from ..mbs.model import Model
from .newton import newton


def _forces_at_rest(y, model, t):
    """Residual of equilibrium at rest, y = (q (n,), lambda (m,)) -> (n + m,): the
    generalized force ``Q*(q, 0, t) - C_q^T lambda`` [N, N m] (the sign of the equations of
    motion, ``M q_ddot + C_q^T lambda = Q``) and the cut joints' ``C(q, t)``: the time
    loop's residual at q_dot = q_ddot = 0 (no mass matrix, no solve)."""
    n = model.n_coords
    q, lam = y[:n], y[n:]
    zero = jnp.zeros_like(q)
    force = -assemble.dynamic_residual(model, q, zero, zero, t)
    if model.n_constraints == 0:
        return force
    C, vjp = jax.vjp(lambda q_: constraints.constraint_residual(model, q_, t), q)
    return jnp.concatenate([force - vjp(lam)[0], C])


@eqx.filter_custom_jvp
def _root(model, t, y0, *, atol, rtol, max_steps):
    """(y, converged): Newton from y0 on values (no gradients), the matrix built by
    forward differences in the loop (one residual copy in the program)."""
    # values only (Newton runs without gradients); functions in the model pass unchanged
    model, t, y0 = jax.tree.map(
        lambda x: jax.lax.stop_gradient(x) if eqx.is_inexact_array(x) else x, (model, t, y0)
    )
    nan = jnp.full((y0.size, y0.size), jnp.nan, dtype=y0.dtype)
    y, _, ok, _, _, _, _ = newton(
        lambda y_: _forces_at_rest(y_, model, t),
        y0,
        nan,
        atol=atol,
        rtol=rtol,
        max_steps=max_steps,
        stop_by_rate=False,
    )
    return y, ok


@_root.def_jvp
def _root_jvp(primals, tangents, *, atol, rtol, max_steps):
    """Implicit-function theorem at the root: dy = -J^-1 (dF/dp dp), J exact (jacfwd)."""
    model, t, y0 = primals
    dmodel, dt, _ = tangents
    y, ok = _root(model, t, y0, atol=atol, rtol=rtol, max_steps=max_steps)
    J = jax.jacfwd(lambda y_: _forces_at_rest(y_, model, t))(y)
    _, dF = eqx.filter_jvp(lambda m_, t_: _forces_at_rest(y, m_, t_), (model, t), (dmodel, dt))
    if dF is None:  # no tangent reaches the residual (e.g. only the guess y0 has one)
        return (y, ok), (jnp.zeros_like(y), None)
    return (y, ok), (-jnp.linalg.solve(J, dF), None)


@eqx.filter_jit
def _solve(model, t, y0, atol, rtol, max_steps):
    """Module-level, so that a new model of the same structure reuses the program."""
    return _root(model, t, y0, atol=atol, rtol=rtol, max_steps=max_steps)


def static_equilibrium(
    model: Model,
    t: float = 0.0,
    q_guess: Float[Array, " n"] | None = None,
    *,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    max_steps: int = 50,
    throw: bool = True,
) -> tuple[Float[Array, " n"], Float[Array, " n"]]:
    """Coordinates at rest under the loads at time `t` (prescribed joints at their t-values;
    a closed loop closed, its cut joints' reactions solved with it).

    Newton stops once its correction of every coordinate is below ``atol + rtol |q|``
    (and, for the multipliers, ``atol + rtol |lambda|`` [N, N m]).

    **Returns:** `(q, qd)` with qd = 0, ready as `y0` for :func:`jflex.simulate`.

    **Raises:** :class:`jflex.SimulationError` if Newton does not converge (e.g. a free joint
    with nothing to hold it, or a load beyond the beam's range).
    """
    q0 = model.initial_state()[0] if q_guess is None else jnp.asarray(q_guess, dtype=float)
    zero = jnp.zeros_like(q0)
    y0 = jnp.concatenate([q0, jnp.zeros(model.n_constraints, dtype=q0.dtype)])
    tt = jnp.asarray(t, dtype=float)
    if y0.size == 0:  # nothing free: the state is the equilibrium
        return q0, zero
    y, ok = _solve(model, tt, y0, float(atol), float(rtol), int(max_steps))
    q = y[: model.n_coords]
    try:
        ok = bool(ok)
    except Exception:  # traced: leave the check to the caller
        return q, zero
    if throw and not ok:
        why = (
            f"Newton took the maximum number of steps ({max_steps}) without converging"
            if bool(jnp.all(jnp.isfinite(y)))
            else "Newton's matrix is singular or the forces are not finite"
        )
        raise SimulationError(
            f"static equilibrium at t = {t} s did not converge: {why}. Is every free "
            "coordinate held by a joint, spring or the elasticity of a beam?"
        )
    return q, zero
