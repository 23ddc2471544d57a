"""Parameter identification: least-squares fit of a simulation to measured trajectories
with exact Jacobians, and the linearised uncertainty of the estimate.

Positive physical parameters are fitted in logarithmic coordinates ``p = p_ref exp(z)``
(``z = 0`` at the reference): the fit is scale-free (E ~ 1e11 next to a damping of 1e-3)
and the parameters stay positive. The residuals' Jacobian is forward-mode
(``jax.jacfwd``), so the simulation must be built with ``mode="forward"``
(:func:`jflex.studies.trajectory`).

By default the Levenberg-Marquardt iteration runs on the host
(:mod:`jflex.studies.levenberg_marquardt`) and every evaluation is one compiled program,
residuals and Jacobian together, which also gives the covariance: the simulation's
Jacobian compiles once. An optimistix solver (``solver=``) runs the whole fit traced
instead (it can be jitted or vmapped itself), at the price of compiling the Jacobian
into its loop and again for the covariance.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float, PyTree

from .._results import SimulationError
from .gradients import host_value_and_jacfwd
from .levenberg_marquardt import levenberg_marquardt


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
    rtol: float = 1e-5,
    atol: float = 1e-5,
    max_steps: int = 50,
    progress: bool = False,
    throw: bool = True,
) -> Fit:
    """Minimise ``|residuals(p)|^2`` over positive parameters, starting from `p_ref`.

    **Arguments:**
    - `residuals`: parameters (pytree of positive scalars) -> residual vector (N,), e.g.
      ``(simulated - measured) / noise``; it is traced (``jax.jacfwd``).
    - `p_ref`: the start (and the scale of the log coordinates).
    - `solver`: None (default): Levenberg-Marquardt on the host, one compiled program for
      every evaluation (module docstring); or an optimistix least-squares solver, run
      traced (its own tolerances; `rtol`, `atol` and `progress` then do not apply).
    - `rtol`, `atol`: converged when an accepted step changes every log coordinate by less
      than ``atol + rtol |z|`` and every residual by less than ``atol + rtol |r|``:
      parameters to 1e-5 relative, far below any standard error, and above the noise of
      adaptive integration in the residuals (tighter, it may never stop).
    - `max_steps`: residual evaluations after the first.
    - `progress`: print each step's cost and damping to stderr.
    - `throw`: raise RuntimeError when the fit does not converge (else ``ok`` is False).

    Raises ValueError before iterating when `p_ref` holds a value that is not positive
    and finite, or when the residuals at `p_ref` are not finite.
    """
    p_ref = jax.tree.map(lambda x: jnp.asarray(x, dtype=float), p_ref)
    _check_start(p_ref)
    z0 = jax.tree.map(jnp.zeros_like, p_ref)
    z0flat, unravel = jax.flatten_util.ravel_pytree(z0)

    def to_params(z):
        return jax.tree.map(lambda r, zi: r * jnp.exp(zi), p_ref, z)

    def fn(z, args):
        return residuals(to_params(z))

    if solver is None:
        lm = levenberg_marquardt(
            host_value_and_jacfwd(lambda z: fn(z, None), unravel),
            np.asarray(z0flat),
            failures=(SimulationError,),
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            progress=progress,
        )
        if throw and not lm.converged:
            raise RuntimeError(
                f"jflex.studies.fit: {lm.message} (cost {0.5 * float(lm.r @ lm.r):.6g}); "
                "raise max_steps, start nearer, or pass throw=False"
            )
        z = unravel(jnp.asarray(lm.z))
        se = jnp.asarray(_standard_errors(lm.r, lm.J))
        cost, steps, ok = 0.5 * float(lm.r @ lm.r), lm.steps, lm.converged
    else:  # traced throughout: jnp only
        sol = optx.least_squares(
            fn, solver, z0, max_steps=max_steps, throw=throw, options={"jac": "fwd"}
        )
        z = sol.value
        r = fn(z, None)
        zflat, _ = jax.flatten_util.ravel_pytree(z)
        J = jax.jacfwd(lambda zf: fn(unravel(zf), None))(zflat)
        dof = max(r.size - zflat.size, 1)
        se = jnp.sqrt(jnp.diag(jnp.sum(r**2) / dof * jnp.linalg.inv(J.T @ J)))
        cost, steps, ok = (
            0.5 * jnp.sum(r**2),
            sol.stats["num_steps"],
            sol.result == optx.RESULTS.successful,
        )
    pflat, _ = jax.flatten_util.ravel_pytree(to_params(z))
    return Fit(
        params=to_params(z),
        std=unravel(pflat * se),  # d p = p d z
        cost=jnp.asarray(cost),
        steps=jnp.asarray(steps),
        ok=jnp.asarray(ok),
    )


def _standard_errors(r, J):
    """sqrt(diag(s^2 (J^T J)^-1)) with s^2 = |r|^2 / (N - k), numpy; inf for a parameter
    the data do not determine (a singular J^T J)."""
    dof = max(r.size - J.shape[1], 1)
    try:
        cov = float(r @ r) / dof * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.full(J.shape[1], np.inf)
    return np.sqrt(np.where(np.diag(cov) > 0, np.diag(cov), np.inf))


def _check_start(p_ref):
    for path, x in jax.tree_util.tree_leaves_with_path(p_ref):
        if isinstance(x, jax.core.Tracer):
            continue  # under the caller's jit (an optimistix solver): no values to check
        x = np.asarray(x)
        if not np.all(np.isfinite(x) & (x > 0)):
            name = jax.tree_util.keystr(path)
            raise ValueError(
                f"jflex.studies.fit: p_ref{name} = {x} must be positive and finite "
                "(the fit is in log coordinates)"
            )
