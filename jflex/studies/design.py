"""Design optimisation: smooth peaks of a trajectory, a mass budget built into the design
variables, and a gradient-based minimiser (BFGS on the host over one compiled
value-and-gradient program, forward-mode gradients; or any optimistix minimiser).

Smooth peak: the peak ``max_i |x_i|`` of a saved trajectory is not differentiable where
the maximum switches between save times; :func:`smooth_peak` is the p-mean
``(mean_i |x_i|^p)^(1/p)``, smooth for even p (and for |x| > 0 otherwise), within
``N^(-1/p) max |x| <= peak_p <= max |x|`` (p = 8 and N = 41 save times: within a factor
0.63..1 of the peak, ordered like it for similar shapes). Higher p is closer to the peak
and less smooth.

Mass budget: :func:`budget_areas` maps unconstrained variables z (one per element) to
areas whose total mass equals the budget exactly (a softmax share of it), so the
constrained problem becomes an unconstrained one.

:func:`stepped_spin_up_beam` is the worked example: the spin-up beam of paper 4.1 with a
square solid section per element (side from its area), to be stiffened where it pays.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float, PyTree

from .. import mbs
from .._results import SimulationError
from ..fem import Beam, BeamSection
from .bfgs import bfgs
from .gradients import host_value_and_jacfwd


def smooth_peak(x: Float[Array, "..."], p: float = 8.0) -> Float[Array, ""]:
    """``(mean |x|^p)^(1/p)``: a smooth stand-in for ``max |x|`` (module docstring)."""
    x = jnp.ravel(x)
    scale = jax.lax.stop_gradient(jnp.max(jnp.abs(x)))  # no overflow for any magnitude
    scale = jnp.where(scale > 0, scale, 1.0)
    return scale * jnp.mean(jnp.abs(x / scale) ** p) ** (1.0 / p)


def budget_areas(
    z: Float[Array, " ne"], mass: ArrayLike, density: ArrayLike, lengths: Float[ArrayLike, " ne"]
) -> Float[Array, " ne"]:
    """Element areas [m^2] with ``sum(density * area * length) == mass`` for any z:
    element e gets the share ``softmax(z)_e`` of the mass budget."""
    share = jax.nn.softmax(z)
    return share * mass / (density * jnp.asarray(lengths, dtype=float))


def stepped_spin_up_beam(
    areas: Float[ArrayLike, " ne"],
    *,
    length: ArrayLike = 3.0,
    density: ArrayLike = 3000.0,
    youngs_modulus: ArrayLike = 7e10,
    shear_modulus: ArrayLike = 2.7e10,
    omega_s: ArrayLike = 6.0,
    T_s: ArrayLike = 15.0,
    formulation: str = "nonlinear",
) -> mbs.Model:
    """The spin-up beam (hub about +Z by paper eq. 4.1) with one square solid section per
    element: side ``sqrt(A_e)``, ``I = A_e^2 / 12`` (both planes), ``J = 0.141 A_e^2``;
    equal elements, as many as `areas`."""
    areas = jnp.asarray(areas, dtype=float)
    ne = int(areas.shape[0])
    sections = [
        BeamSection(
            E=youngs_modulus,
            G=shear_modulus,
            rho=density,
            A=areas[e],
            Iy=areas[e] ** 2 / 12.0,
            J=0.1406 * areas[e] ** 2,
        )
        for e in range(ne)
    ]
    beam = Beam(length, sections, ne, formulation=formulation)
    bodies = [mbs.RigidBody("hub", mass=0.0), mbs.FlexibleBody("beam", beam)]
    joints = [
        mbs.Revolute("hub", "ground", "hub", axis=(0, 0, 1), driver=mbs.SpinUp(omega_s, T_s)),
        mbs.Fixed("clamp", "hub", "beam"),
    ]
    return mbs.Model(bodies, joints)


class Optimum(eqx.Module):
    """Result of :func:`minimize`: `x` (the optimum), `value` (objective there), `steps`,
    `ok` (converged)."""

    x: PyTree
    value: Float[Array, ""]
    steps: Array
    ok: Array


def minimize(
    objective: Callable[[PyTree], Float[Array, ""]],
    x0: PyTree,
    *,
    solver: optx.AbstractMinimiser | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_steps: int = 50,
    progress: bool = False,
    throw: bool = True,
) -> Optimum:
    """Minimise a scalar objective from `x0` (a pytree of arrays), gradients by forward mode
    (build the simulation with ``mode="forward"``).

    **Arguments:**
    - `objective`: x -> scalar; it is traced (``jax.jacfwd``).
    - `solver`: None (default): BFGS on the host (:mod:`jflex.studies.bfgs`), one
      compiled value-and-gradient program for every evaluation, so the simulation's
      derivative compiles once; or an optimistix minimiser, run traced (it can be jitted
      or vmapped itself; its own tolerances: `rtol`, `atol`, `progress` do not apply).
    - `rtol`, `atol`: converged when an accepted step moves every variable by less than
      ``atol + rtol |x|`` and the objective by less than ``atol + rtol |f|``.
    - `max_steps`: evaluations after the first (line-search trials count).
    - `progress`: print each step's objective and size to stderr.
    - `throw`: raise RuntimeError when it does not converge (else ``ok`` is False).

    Raises ValueError before iterating when the objective or its gradient at `x0` is not
    finite.
    """
    if solver is not None:
        sol = optx.minimise(
            lambda x, args: objective(x),
            solver,
            x0,
            max_steps=max_steps,
            throw=throw,
            options={"autodiff_mode": "fwd"},
        )
        return Optimum(
            x=sol.value,
            value=objective(sol.value),
            steps=sol.stats["num_steps"],
            ok=sol.result == optx.RESULTS.successful,
        )
    x0 = jax.tree.map(lambda a: jnp.asarray(a, dtype=float), x0)
    x0flat, unravel = jax.flatten_util.ravel_pytree(x0)

    res = bfgs(
        host_value_and_jacfwd(objective, unravel),
        np.asarray(x0flat),
        failures=(SimulationError,),
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        progress=progress,
    )
    if throw and not res.converged:
        raise RuntimeError(
            f"jflex.studies.minimize: {res.message} (objective {res.f:.8g}); raise "
            "max_steps, start elsewhere, or pass throw=False"
        )
    return Optimum(
        x=unravel(jnp.asarray(res.x)),
        value=jnp.asarray(res.f),
        steps=jnp.asarray(res.steps),
        ok=jnp.asarray(res.converged),
    )
