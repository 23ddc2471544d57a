"""Static equilibrium: Q*(q, 0, t) = 0 by Newton (optimistix), differentiable by the
implicit function theorem."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Float

from .._results import SimulationError
from ..mbs import assemble
from ..mbs.model import Model


def _accelerations(q, model, t):
    """Accelerations at rest: zero at equilibrium."""
    return assemble.accelerations(model, q, jnp.zeros_like(q), t)


@eqx.filter_jit
def _preconditioner(model, q, t):
    """LU factors of the Jacobian J0 of the accelerations at the initial guess (constant);
    of the identity where J0 is singular (Newton then fails as it would without it)."""
    J = jax.jacfwd(_accelerations)(q, model, t)
    d = jnp.abs(jnp.diag(jax.scipy.linalg.lu_factor(J)[0]))
    singular = ~jnp.all(jnp.isfinite(d)) | (
        jnp.min(d, initial=jnp.inf) <= 1e-14 * jnp.max(d, initial=0.0)
    )
    J = jnp.where(singular, jnp.eye(J.shape[0]), J)
    return jax.lax.stop_gradient(jax.scipy.linalg.lu_factor(J))


def _residual(q, args):
    """The accelerations at rest preconditioned by their Jacobian J0 at the initial guess.

    Newton's iterates are affine invariant (the same as for the bare accelerations), but
    optimistix stops only once |residual| < atol, and the round-off floor of the bare
    accelerations (amplified by the small rotary inertia of a beam) lies above atol for a
    cantilever of 4 or more elements. J0^-1 a(q) is in coordinate units, with a floor at
    round-off of q. Module-level so that repeated calls with a new model of the same
    structure reuse the compiled solve."""
    model, t, lu = args
    return jax.scipy.linalg.lu_solve(lu, _accelerations(q, model, t))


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
    """Coordinates at rest under the loads at time `t` (prescribed joints at their t-values).

    **Returns:** `(q, qd)` with qd = 0, ready as `y0` for :func:`jflex.simulate`.

    **Raises:** :class:`jflex.SimulationError` if Newton does not converge (e.g. a free joint
    with nothing to hold it, or a load beyond the beam's range).
    """
    q0 = model.initial_state()[0] if q_guess is None else jnp.asarray(q_guess, dtype=float)
    zero = jnp.zeros_like(q0)
    tt = jnp.asarray(t, dtype=float)

    sol = optx.root_find(
        _residual,
        optx.Newton(rtol=rtol, atol=atol),
        q0,
        args=(model, tt, _preconditioner(model, q0, tt)),
        max_steps=max_steps,
        throw=False,
    )
    ok = sol.result == optx.RESULTS.successful
    try:
        ok = bool(ok)
    except Exception:  # traced: leave the check to the caller
        return sol.value, zero
    if throw and not ok:
        raise SimulationError(
            f"static equilibrium at t = {t} s did not converge in {max_steps} Newton steps: "
            f"{optx.RESULTS[sol.result]}. Is every free coordinate held by a joint, spring "
            "or the elasticity of a beam?"
        )
    return sol.value, zero
