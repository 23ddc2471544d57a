"""Parameter identification: least-squares fit of a simulation to measured trajectories
with exact Jacobians (optimistix), and the linearised uncertainty of the estimate.

Positive physical parameters are fitted in logarithmic coordinates ``p = p_ref exp(z)``
(``z = 0`` at the reference): the fit is scale-free (E ~ 1e11 next to a damping of 1e-3)
and the parameters stay positive. The residuals' Jacobian is forward-mode
(``jax.jacfwd``), so the simulation must be built with ``mode="forward"``
(:func:`jflex.studies.trajectory`).
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Float, PyTree


class Fit(eqx.Module):
    """Result of :func:`fit`: `params` (the pytree of the estimate), `std` (same pytree:
    linearised standard errors, ``s^2 (J^T J)^-1`` with ``s^2 = |r|^2 / (N - k)``),
    `cost` (``|r|^2 / 2``), `steps`, `ok` (the solver converged)."""

    params: PyTree
    std: PyTree
    cost: Float[Array, ""]
    steps: Array
    ok: Array


def fit(
    residuals: Callable[[PyTree], Float[Array, " N"]],
    p_ref: PyTree,
    *,
    solver: optx.AbstractLeastSquaresSolver | None = None,
    max_steps: int = 50,
    throw: bool = True,
) -> Fit:
    """Minimise ``|residuals(p)|^2`` over positive parameters, starting from `p_ref`.

    **Arguments:** `residuals`: parameters (pytree of positive scalars) -> residual vector
    (N,), e.g. ``(simulated - measured) / noise``; `p_ref`: the start (and the scale of the
    log coordinates); `solver`: default ``optx.LevenbergMarquardt(rtol=1e-5, atol=1e-5)``:
    parameters to 1e-5 relative (the log coordinates), far below any standard error, and
    above the noise of adaptive integration in the cost (tighter, it may never stop);
    `max_steps`; `throw`: raise if the solver fails.
    """
    solver = optx.LevenbergMarquardt(rtol=1e-5, atol=1e-5) if solver is None else solver
    p_ref = jax.tree.map(lambda x: jnp.asarray(x, dtype=float), p_ref)
    z0 = jax.tree.map(jnp.zeros_like, p_ref)

    def to_params(z):
        return jax.tree.map(lambda r, zi: r * jnp.exp(zi), p_ref, z)

    def fn(z, args):
        return residuals(to_params(z))

    sol = optx.least_squares(
        fn, solver, z0, max_steps=max_steps, throw=throw, options={"jac": "fwd"}
    )
    z = sol.value
    r = fn(z, None)
    zflat, unravel = jax.flatten_util.ravel_pytree(z)
    J = jax.jacfwd(lambda zf: fn(unravel(zf), None))(zflat)
    dof = max(r.size - zflat.size, 1)
    s2 = jnp.sum(r**2) / dof
    cov = s2 * jnp.linalg.inv(J.T @ J)
    pflat, _ = jax.flatten_util.ravel_pytree(to_params(z))
    std = unravel(pflat * jnp.sqrt(jnp.diag(cov)))  # d p = p d z
    return Fit(
        params=to_params(z),
        std=std,
        cost=0.5 * jnp.sum(r**2),
        steps=sol.stats["num_steps"],
        ok=sol.result == optx.RESULTS.successful,
    )
