"""Differentiable trajectories: a model built from a parameter pytree, simulated, reduced
to the outputs a study needs, as one jitted function of the parameters.

Derivatives: one `mode` (:func:`jflex.simulate`'s), carried out by each integrator:

- ``mode="reverse"`` (default; for :func:`jax.grad`, :func:`jax.jacrev`, least squares
  with many residuals): the solver's own steps are differentiated ("discretise then
  optimise": the gradient of the numbers the forward run computed, to round-off through
  diffrax and to about Newton's tolerance through generalized-alpha, whose transposed
  solves are refined from Newton's matrix (to round-off with its
  ``derivative_solve="exact"``)).
  diffrax's :class:`diffrax.RecursiveCheckpointAdjoint` and generalized-alpha's
  checkpointed loop store `checkpoints` copies of the solver state (default
  ``O(sqrt(2 max_steps))``, about 450 for the default 100 000 steps, or, generalized-alpha,
  every step within a memory budget) and recompute the steps between them on the backward
  pass: memory grows like ``sqrt(steps)``, time like a few forward runs. It cannot be
  forward-differentiated.
- ``mode="forward"`` (for :func:`jax.jacfwd`, :func:`jax.jvp`; best with few parameters
  and many outputs): the tangents are carried along the forward run
  (:class:`diffrax.ForwardMode`, generalized-alpha's plain loop; memory: one tangent per
  parameter, no checkpoints).

Both go through the driver segments, the impulsive momentum jumps between them and the
failure monitors (their boolean conditions have no gradient; a run that stops early has
the gradient of the shorter run).
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import logging
from collections.abc import Callable
from typing import Any, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, PyTree

from .._results import RESULTS, SimulationError, result_message, result_name
from ..mbs.model import Model
from ..simulate import simulate
from ..solution import Solution
from ..solvers.integrator import AbstractIntegrator, check_mode
from ..solvers.registry import check_solver, default_solver

_MESSAGES = tuple(
    f"jflex study: the simulation failed: {RESULTS._index_to_message[i]}"
    for i in range(len(RESULTS._index_to_message))
)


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
    """`out` unchanged if `result` is successful; otherwise an equinox runtime error (also
    under jit, vmap and grad) naming the failure (without time or member: `trajectory`
    says both)."""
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
    solver: AbstractIntegrator | None = None,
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
    - `mode`: the derivative (module docstring): "reverse" for ``jax.grad`` /
      ``jax.jacrev``, "forward" for ``jax.jacfwd``; `checkpoints`: reverse mode's stored
      states, set on the solver (None: the solver's own).
    - `throw`: a failed run raises :class:`jflex.SimulationError` saying why and at what
      simulated time; under ``jax.vmap(f)`` (checked on the host for the whole batch) it
      names the members that failed, and under ``jax.grad`` it raises the same way.
      Under the caller's ``jax.jit`` the check runs inside the compiled program and JAX's
      runtime error carries the same message (call the program inside
      :func:`simulation_failures_raised` to get the SimulationError itself). With False, `f` returns ``(output,
      result)``; a failed run's outputs hold inf where they would be NaN (its saved values
      after the failure are inf) and their derivatives in the parameters are NaN (also as
      a member of a vmapped batch; the other members' are unchanged), so a loss over a
      failed run never has a plausible gradient.

    Parameter values are traced: new values (and ``jax.vmap`` batches of them) reuse one
    compilation; a new structure (element count, save times) compiles anew.
    """
    check_mode("trajectory", mode)
    if solver is not None:
        check_solver("trajectory", solver)
    ts = None if ts is None else np.asarray(ts, dtype=float)
    sim_kw = dict(
        ts=ts,
        n_save=n_save,
        max_steps=max_steps,
        deformation_limit=deformation_limit,
        stiffening_limit=stiffening_limit,
        mode=mode,
        throw=False,
    )

    def solver_for(model):
        s = default_solver(model) if solver is None else solver
        return s if checkpoints is None else dataclasses.replace(s, checkpoints=checkpoints)

    @eqx.filter_jit
    def run(params):
        model = build(params)
        y0 = None if initial_state is None else initial_state(model, params)
        sol = simulate(model, t1, y0=y0, solver=solver_for(model), **sim_kw)
        return output(sol), sol.result, sol.t_end

    def f(params):
        if not throw:
            out, result, _ = run(params)
            return _mark_failed(out, result, params), result
        with simulation_failures_raised():
            out, result, t_end = run(params)
            try:  # called with values: check them here
                codes, times = np.asarray(result), np.asarray(t_end)
            except (jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
                return _check_on_host(out, result, t_end)  # traced: check when it runs
        msg = failure_message(codes, times)
        if msg:
            raise SimulationError(msg)
        return out

    f.__name__ = f"trajectory_{getattr(output, '__name__', 'output')}"
    return f


class _NoCallbackFailureLog(logging.Filter):
    def filter(self, record):
        return not (
            record.name == "jax._src.callback" and record.getMessage() == "jax.pure_callback failed"
        )


@contextlib.contextmanager
def _quiet_callback_log():
    """Without JAX's log of the host check's exception (it is re-raised, short)."""
    logger, filt = logging.getLogger("jax._src.callback"), _NoCallbackFailureLog()
    logger.addFilter(filt)
    try:
        yield
    finally:
        logger.removeFilter(filt)


_LAST_FAILURE: list[str | None] = [None]  # the host check's message, for `f` to re-raise


def host_value_and_jacfwd(fn: Callable[[Any], Any], unravel: Callable[[Any], Any]):
    """For the host-side loops of :func:`jflex.studies.fit` and
    :func:`jflex.studies.minimize`: ``x (k,) -> (fn(unravel(x)), its forward-mode
    Jacobian (..., k))`` as numpy arrays, by one jitted program (the value comes with the
    Jacobian's tangents). A failed :func:`trajectory` run inside raises
    :class:`jflex.SimulationError` (:func:`simulation_failures_raised`)."""

    @jax.jit
    def both(x):
        jac, value = jax.jacfwd(lambda x_: (fn(unravel(x_)),) * 2, has_aux=True)(x)
        return value, jac

    def evaluate(x):
        with simulation_failures_raised():
            return jax.device_get(both(x))

    return evaluate


@contextlib.contextmanager
def simulation_failures_raised():
    """Around a call of a compiled program that contains :func:`trajectory` functions
    (traced into it): the runtime error that a failed run's host check raises inside the
    program comes out as :class:`jflex.SimulationError` with its message; any other error
    passes unchanged."""
    _LAST_FAILURE[0] = None
    try:
        with _quiet_callback_log():
            yield
    except Exception as e:  # JAX wraps the callback's exception (its type varies by jaxlib)
        msg, _LAST_FAILURE[0] = _LAST_FAILURE[0], None
        if msg is None or isinstance(e, SimulationError):
            raise
        raise SimulationError(msg) from None


def failure_message(result, t_end) -> str:
    """What :class:`jflex.SimulationError` says about a run, or a batch of runs (arrays of
    result codes and end times of the same shape): empty when every run succeeded;
    otherwise which members failed, when and why."""
    result, t_end = np.asarray(result), np.broadcast_to(np.asarray(t_end), np.shape(result))
    failed = result != RESULTS.successful._value
    if not np.any(failed):
        return ""
    bad = np.argwhere(failed)
    if result.ndim == 0:
        code = int(result)
        return (
            f"jflex study: the simulation failed at t = {float(t_end):.4g} s "
            f"({result_name(code)}): {result_message(code)}"
        )
    index = lambda ix: str(int(ix[0])) if len(ix) == 1 else str(tuple(int(i) for i in ix))
    shown = [
        f"member {index(ix)} at t = {float(t_end[tuple(ix)]):.4g} s "
        f"({result_name(int(result[tuple(ix)]))})"
        for ix in bad[:_SHOWN]
    ]
    more = f" and {len(bad) - _SHOWN} more" if len(bad) > _SHOWN else ""
    codes = sorted({int(result[tuple(ix)]) for ix in bad})
    why = " ".join(f"{result_name(c)}: {result_message(c)}" for c in codes)
    return (
        f"jflex study: {len(bad)} of {result.size} members failed: {', '.join(shown)}{more}. " + why
    )


_SHOWN = 5  # members named in a batch's failure message


def _host_check(result, t_end):
    msg = failure_message(result, t_end)
    if msg:
        _LAST_FAILURE[0] = msg
        raise SimulationError(msg)
    return np.zeros(np.shape(result), dtype=np.int32)


def _check_on_host(out, result, t_end):
    """`out`, after a host callback has checked (result, t_end): it raises
    :class:`jflex.SimulationError` when a run failed. Under ``jax.vmap`` the callback sees
    the whole batch at once (``vmap_method="expand_dims"``), so it names the members."""
    result, t_end = jax.lax.stop_gradient((result, t_end))
    token = jax.pure_callback(
        _host_check,
        jax.ShapeDtypeStruct(jnp.shape(result), jnp.int32),
        result,
        t_end,
        vmap_method="expand_dims",
    )
    # the outputs depend on the callback, so it is not pruned (a select: values unchanged)
    ok = token == 0
    return jax.tree.map(lambda x: jnp.where(ok, x, jnp.nan) if eqx.is_inexact_array(x) else x, out)


@eqx.filter_custom_jvp
def _failed_outputs(out, failed, params):
    return jax.tree.map(
        lambda x: jnp.where(failed & jnp.isnan(x), jnp.inf, x) if eqx.is_inexact_array(x) else x,
        out,
    )


@_failed_outputs.def_jvp
def _failed_outputs_jvp(primals, tangents):
    # A failed run's outputs get a NaN derivative in every parameter, added here rather than
    # sent into the run: the cotangent that flows back into a failed run is exactly zero
    # (a NaN or inf one would stop diffrax's linear solves with an error). A successful
    # run's derivative is its own plus 0 (unchanged, bar the sign of a zero).
    out, failed, params = primals
    t_out, _, t_params = tangents
    poison = jnp.where(failed, jnp.nan, 0.0)
    s = sum((jnp.sum(t) for t in jax.tree.leaves(t_params)), jnp.zeros(()))

    def tangent(x, tx):
        if not eqx.is_inexact_array(x):
            return None
        tx = jnp.zeros_like(x) if tx is None else tx
        return jnp.where(failed, 0.0, tx) + poison * s

    t = jax.tree.map(tangent, out, t_out, is_leaf=lambda v: v is None)
    return _failed_outputs(out, failed, params), t


def _mark_failed(out, result, params):
    """Outputs of a run with throw=False: a failed run's NaN outputs are inf (as its saved
    values after the failure) and their derivatives in `params` NaN, so that neither a
    loss nor its gradient look valid (a finite loss over the part before the failure
    still has a NaN gradient)."""
    return _failed_outputs(out, result != RESULTS.successful._value, params)
