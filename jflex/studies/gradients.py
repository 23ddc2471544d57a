"""Differentiable trajectories: a model built from a parameter pytree, simulated, reduced
to the outputs a study needs, as one jitted function of the parameters.

Adjoints (how diffrax differentiates the integration):

- ``mode="reverse"`` (default; for :func:`jax.grad`, :func:`jax.jacrev`, least squares
  with many residuals): :class:`diffrax.RecursiveCheckpointAdjoint`, which differentiates
  the solver's steps themselves ("discretise then optimise": the gradient of exactly the
  numbers the forward run computed, to round-off). It stores `checkpoints` copies of the
  solver state (default ``O(sqrt(2 max_steps))``, about 450 for the default 100 000 steps:
  ``checkpoints x (a few x 2n)`` floats, kilobytes to megabytes for jflex models) and
  recomputes the steps between them on the backward pass: memory grows like
  ``sqrt(steps)``, time like a few forward runs. It cannot be forward-differentiated.
- ``mode="forward"`` (for :func:`jax.jacfwd`, :func:`jax.jvp`; best with few parameters
  and many outputs): :class:`diffrax.ForwardMode`, which carries the tangents along the
  forward run (memory: one tangent per parameter, no checkpoints).

Both go through the driver segments (``lax.scan`` in :func:`jflex.simulate`), the
impulsive momentum jumps between them and the failure monitors (events: their boolean
conditions have no gradient; a run that stops early has the gradient of the shorter run).
:func:`adjoint_for` is the one place that maps a mode to an adjoint: a solver route that
is not a diffrax integration needs its own entry there.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any, Literal

import diffrax
import equinox as eqx
import jax
import numpy as np
from jaxtyping import ArrayLike, PyTree

from .._results import RESULTS
from ..mbs.model import Model
from ..simulate import simulate
from ..solution import Solution
from ..solvers.ode import AbstractODESolver

_MESSAGES = tuple(
    f"jflex study: the simulation failed: {RESULTS._index_to_message[i]}"
    for i in range(len(RESULTS._index_to_message))
)


def adjoint_for(
    mode: Literal["reverse", "forward"], checkpoints: int | None = None
) -> diffrax.AbstractAdjoint:
    """The diffrax adjoint of a differentiation mode (see the module docstring)."""
    if mode == "reverse":
        return diffrax.RecursiveCheckpointAdjoint(checkpoints=checkpoints)
    if mode == "forward":
        return diffrax.ForwardMode()
    raise ValueError(f"mode must be 'reverse' or 'forward', got {mode!r}")


def parametrize(builder: Callable[..., Model], **fixed) -> Callable[[dict], Model]:
    """``build(params) = builder(**fixed, **params)``: a model from a dict of parameters.

    `builder` is a model function with keyword parameters (e.g.
    :func:`jflex.examples.spin_up_beam`); `fixed` holds structure (element counts,
    formulation) and the values kept constant. A parameter name that is not a keyword of
    `builder` raises ``ValueError`` at once.
    """
    names = set(inspect.signature(builder).parameters)
    for k in fixed:
        if k not in names:
            raise ValueError(f"{builder.__name__} has no parameter {k!r}")

    def build(params: dict) -> Model:
        for k in params:
            if k not in names:
                raise ValueError(
                    f"{builder.__name__} has no parameter {k!r} (parameters: {sorted(names)})"
                )
            if k in fixed:
                raise ValueError(f"parameter {k!r} is both fixed and free")
        return builder(**fixed, **params)

    build.__name__ = f"build_{builder.__name__}"
    return build


def check_result(out: PyTree, result) -> PyTree:
    """`out` unchanged if `result` is successful; otherwise a runtime error (also under jit,
    vmap and grad) naming the failure."""
    bad = result != RESULTS.successful._value
    return jax.tree.map(
        lambda x: eqx.branched_error_if(x, bad, result, _MESSAGES) if eqx.is_array(x) else x, out
    )


def trajectory(
    build: Callable[[Any], Model],
    output: Callable[[Solution], PyTree],
    t1: float,
    *,
    ts: ArrayLike | None = None,
    n_save: int = 201,
    initial_state: Callable[[Model, Any], tuple] | None = None,
    solver: AbstractODESolver | None = None,
    mode: Literal["reverse", "forward"] = "reverse",
    checkpoints: int | None = None,
    max_steps: int = 100_000,
    deformation_limit: float | None = 0.5,
    stiffening_limit: float | None = 0.05,
    throw: bool = True,
) -> Callable[[Any], PyTree]:
    """A jitted function ``f(params) -> output(simulate(build(params), t1, ...))``.

    **Arguments:**
    - `build`: parameters (any pytree of arrays) -> :class:`jflex.Model`, e.g.
      :func:`parametrize`. Called under tracing: it must not turn parameters into Python
      numbers.
    - `output`: :class:`jflex.Solution` -> arrays (e.g. ``lambda s:
      s.tip_deflection("beam")[:, 1]``).
    - `t1`, `ts`, `n_save`, `solver`, `max_steps`, `deformation_limit`,
      `stiffening_limit`: as :func:`jflex.simulate`.
    - `initial_state`: (model, params) -> (q, qd) (e.g. ``lambda m, p:
      jflex.static_equilibrium(m)``, or a state that is itself a parameter); default the
      model's resting initial state.
    - `mode`, `checkpoints`: the adjoint (module docstring): "reverse" for ``jax.grad``
      / ``jax.jacrev``, "forward" for ``jax.jacfwd``.
    - `throw`: a failed run raises at run time (under jit, vmap and grad too); with
      False, `f` returns ``(output, result)`` and failed runs' outputs hold inf.

    Parameter values are traced: new values (and ``jax.vmap`` batches of them) reuse one
    compilation; a new structure (element count, save times) compiles anew.
    """
    adjoint = adjoint_for(mode, checkpoints)
    ts = None if ts is None else np.asarray(ts, dtype=float)
    sim_kw = dict(
        ts=ts,
        n_save=n_save,
        solver=solver,
        max_steps=max_steps,
        deformation_limit=deformation_limit,
        stiffening_limit=stiffening_limit,
        adjoint=adjoint,
        throw=False,
    )

    @eqx.filter_jit
    def f(params):
        model = build(params)
        y0 = None if initial_state is None else initial_state(model, params)
        sol = simulate(model, t1, y0=y0, **sim_kw)
        out = output(sol)
        return check_result(out, sol.result) if throw else (out, sol.result)

    return f
