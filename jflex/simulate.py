"""The one entry point: :func:`simulate` integrates a model in time on diffrax."""

from __future__ import annotations

import math
import numbers
import os

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from ._cache import no_runtime_checks_in_trace
from ._results import RESULTS, SimulationError
from .mbs import assemble, constraints
from .mbs.model import Model
from .mbs.monitors import deformation_ratios, monitor_code, stiffening_ratios
from .solution import Solution
from .solvers import generalized_alpha
from .solvers.generalized_alpha import GeneralizedAlpha
from .solvers.ode import AbstractODESolver, Explicit, Implicit

_DIFFRAX_TO_JFLEX = {
    "successful": RESULTS.successful,
    "max_steps_reached": RESULTS.max_steps_reached,
    "dt_min_reached": RESULTS.step_size_collapsed,
    "max_steps_rejected": RESULTS.step_size_collapsed,
    "nonfinite": RESULTS.non_finite,  # from _StopWhenNonFinite
}

# a rejected step of at most this fraction of its segment whose candidate state is NaN or
# infinite ends the run as non_finite (see _StopWhenNonFinite)
_NON_FINITE_STEP = 1e-10


class _StopWhenNonFinite(diffrax.AbstractAdaptiveStepSizeController):
    """The solver's step-size controller, unchanged, except that a rejected step of at
    most `h_min` whose candidate state is NaN or infinite ends the run (diffrax's
    ``nonfinite`` result, jflex's non_finite).

    Without it, a vector field that turns NaN (a NaN parameter, a force law that breaks)
    makes the controller reject every step and shrink it toward the time where the NaN
    starts, until `max_steps`: the accepted states stay finite, so the non_finite event
    never fires. A NaN candidate over a large step can be an overshoot (a root find that
    diverged, a force law evaluated out of range) that a smaller step cures; at
    1e-10 of the segment it is not."""

    inner: diffrax.AbstractAdaptiveStepSizeController
    h_min: Array

    @property
    def rtol(self):
        return self.inner.rtol

    @property
    def atol(self):
        return self.inner.atol

    @property
    def norm(self):
        return self.inner.norm

    def wrap(self, direction):
        return _StopWhenNonFinite(self.inner.wrap(direction), self.h_min)

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        return self.inner.init(terms, t0, t1, y0, dt0, args, func, error_order)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, state):
        out = self.inner.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, state
        )
        keep, result = out[0], out[5]
        bad = jnp.logical_not(jnp.all(jnp.isfinite(y1_candidate)))
        stop = jnp.logical_not(keep) & bad & (jnp.abs(t1 - t0) <= self.h_min)
        result = diffrax.RESULTS.where(stop, diffrax.RESULTS.nonfinite, result)
        return (*out[:5], result)


@eqx.filter_jit  # traced once, reused by every stage, the Jacobian and the event check
def _vector_field(t, y, args):
    model, stab = args
    n = model.n_coords
    q, qd = y[:n], y[n:]
    if model.n_constraints:
        qdd, _ = constraints.constrained_accelerations(model, q, qd, t, stab.alpha, stab.beta)
    else:
        qdd = assemble.accelerations(model, q, qd, t)
    return jnp.concatenate([qd, qdd])


@eqx.filter_jit
def _integrate_generalized_alpha(model, y0, ts, bounds, method, max_steps, limit, stiff_limit):
    return generalized_alpha.integrate(
        model,
        y0,
        ts,
        bounds,
        method,
        max_steps,
        lambda q, y: monitor_code(model, y, limit, stiff_limit),
    )


@eqx.filter_jit
def _integrate(
    model, y0, ts, bounds, solver, max_steps, limit, stiff_limit, progress, dt0, adjoint, stab
):
    """Integrate over the segments between `bounds` (driver rate jumps) with one compiled
    diffeqsolve, scanned over the segments."""
    model = model.with_constants()
    n, n_seg, n_ts = model.n_coords, bounds.shape[0] - 1, ts.shape[0]

    def non_finite(t, y, args, **kwargs):
        return jnp.logical_not(jnp.all(jnp.isfinite(y)))

    def too_deformed(t, y, args, **kwargs):
        r = deformation_ratios(model, y[:n])
        return jnp.any(r > limit) if (limit is not None and r.size) else False

    def unstiffened(t, y, args, **kwargs):
        r = stiffening_ratios(model, y[:n])
        return jnp.any(r > stiff_limit) if (stiff_limit is not None and r.size) else False

    event = diffrax.Event((non_finite, too_deformed, unstiffened))
    meter = diffrax.TqdmProgressMeter() if progress else diffrax.NoProgressMeter()

    def segment(carry, k):
        y_in, result, t_end, ys_out, stats = carry
        ta, tb = bounds[k], bounds[k + 1]
        # no rate jump (one segment): don't compile the momentum jump
        y = (
            jnp.where(k > 0, constraints.momentum_jump(model, y_in, ta), y_in)
            if n_seg > 1
            else y_in
        )
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_vector_field),
            solver.diffrax_solver(),
            ta,
            tb,
            dt0,
            y,
            args=(model, stab),
            saveat=diffrax.SaveAt(ts=jnp.clip(ts, ta, tb), t1=True),
            stepsize_controller=_StopWhenNonFinite(
                solver.controller(), _NON_FINITE_STEP * (tb - ta)
            ),
            max_steps=max_steps,
            event=event,
            throw=False,
            progress_meter=meter,
            adjoint=adjoint,
        )
        code = jnp.asarray(RESULTS.internal_error._value, dtype=jnp.int32)
        for name, res in _DIFFRAX_TO_JFLEX.items():
            code = jnp.where(sol.result == getattr(diffrax.RESULTS, name), res._value, code)
        nan_hit, deform_hit, stiff_hit = sol.event_mask
        code = jnp.where(stiff_hit, RESULTS.stiffening_limit._value, code)
        code = jnp.where(deform_hit, RESULTS.deformation_limit._value, code)
        code = jnp.where(nan_hit, RESULTS.non_finite._value, code)
        # diffrax puts the final (t1 or event) state right after the last valid ts-save
        last = jnp.sum(jnp.isfinite(sol.ts)) - 1
        valid = jnp.arange(n_ts) < last
        in_seg = (ts >= ta) & ((ts < tb) | (k == n_seg - 1))
        seg_ok = result == RESULTS.successful._value
        take = (in_seg & valid & seg_ok)[:, None]
        ys_out = jnp.where(take, sol.ys[:n_ts], ys_out)
        result = jnp.where(seg_ok, code, result)
        t_end = jnp.where(seg_ok, sol.ts[last], t_end)
        stats = {key: stats[key] + sol.stats[key] for key in stats}
        # after a failure, carry the state where it stopped (reported as q_end, qd_end)
        y_out = jnp.where(seg_ok, sol.ys[last], y_in)
        return (y_out, result, t_end, ys_out, stats), None

    zero = jnp.zeros((), dtype=jnp.int64 if jax.config.jax_enable_x64 else jnp.int32)
    stats = {"num_steps": zero, "num_accepted_steps": zero, "num_rejected_steps": zero}
    carry = (
        y0,
        jnp.asarray(RESULTS.successful._value, dtype=jnp.int32),
        bounds[0],
        jnp.full((n_ts, 2 * n), jnp.inf),
        stats,
    )
    with no_runtime_checks_in_trace():  # diffrax's host callbacks would bar the disk cache
        (y_end, result, t_end, ys, stats), _ = jax.lax.scan(segment, carry, jnp.arange(n_seg))
    return ys, y_end, result, t_end, stats


def _real(name, value) -> float:
    """A finite real argument of `simulate` as a float (ValueError naming it otherwise)."""
    try:
        if isinstance(value, (str, bytes)):
            raise TypeError
        v = float(value)
    except (TypeError, ValueError, jax.errors.ConcretizationTypeError):
        raise ValueError(f"simulate: {name} must be a real number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v):
        raise ValueError(f"simulate: {name} must be a finite real number, got {value!r}")
    return v


def _count(name, value) -> int:
    """A positive integer argument of `simulate` (ValueError naming it otherwise)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"simulate: {name} must be a positive int, got {value!r}")
    return int(value)


def _non_finite(v):
    """The first index where a concrete array is not finite (None: finite, or traced)."""
    try:
        a = np.asarray(v)
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return None
    bad = np.flatnonzero(~np.isfinite(a))
    return (int(bad[0]), a.ravel()[bad[0]].item()) if bad.size else None


# a run may take at most this fraction of the machine's physical memory
MEMORY_FRACTION = 0.5
# the implicit (diffrax) route's Newton Jacobian is a jacfwd of the vector field over its
# 2n states, whose working set grows with the cube of the state count: measured peak 2.7 GB
# at 480 states, 13.5 GB at 960, one 24.8 TB buffer at 12 000 (the spin-up beam with 40, 80
# and 1000 elements; jax 0.10.2, CPU)
IMPLICIT_JACOBIAN_BYTES_PER_STATE_CUBED = 14.4


def _physical_memory() -> int | None:
    """Bytes of physical memory of this machine (None where the OS does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def _gib(b) -> str:
    return f"{b / 2**30:.3g} GiB"


def check_memory(n_ts, n, m, solver, max_steps, *, batch: int = 1, extra: tuple = ()):
    """ValueError before a run whose arrays would take more than MEMORY_FRACTION of the
    machine's memory: the saved trajectory (n_ts x 2n float64, and about two working
    copies of it: the integrator's save buffer and the Solution's q, qd), plus the
    generalized-alpha loop's reverse-mode checkpoints (`generalized_alpha.memory_bytes`)
    and the implicit route's Newton Jacobian; times `batch` (the members of one vmapped
    run), plus `extra` = (bytes, what) held beside it. simulate itself cannot see a
    jax.vmap batch: a batched study calls this with its size (e.g. `jflex.sweep`)."""
    total = _physical_memory()
    if not total:
        return
    traj = n_ts * 2 * n * 8
    parts = [f"saved trajectory {n_ts} save times x {2 * n} states x 8 bytes x 3 copies"]
    need = 3 * traj
    if isinstance(solver, Implicit):
        jac = IMPLICIT_JACOBIAN_BYTES_PER_STATE_CUBED * (2 * n) ** 3
        parts.append(f"the implicit solver's Newton Jacobian over {2 * n} states {_gib(jac)}")
        need += jac
    if isinstance(solver, GeneralizedAlpha):
        ckpt = generalized_alpha.memory_bytes(solver, n, m, max_steps)
        if ckpt:
            parts.append(f"generalized-alpha reverse-mode checkpoints {_gib(ckpt)}")
        need += ckpt
    if batch > 1:
        need *= batch
        parts = [f"{batch} members x ({'; '.join(parts)})"]
    if extra:
        need += extra[0]
        parts.append(f"{extra[1]} {_gib(extra[0])}")
    if need > MEMORY_FRACTION * total:
        raise ValueError(
            f"simulate: the run would allocate about {_gib(need)} ({'; '.join(parts)}), "
            f"more than {MEMORY_FRACTION:g} of this machine's {_gib(total)} of memory: save "
            "fewer times (n_save, or fewer ts: with save times spaced by a fixed step, a "
            "shorter t1), or use fewer beam elements"
            + (", or fewer `checkpoints`" if isinstance(solver, GeneralizedAlpha) else "")
            + (
                ", or solvers.GeneralizedAlpha (its memory grows linearly with the elements)"
                if isinstance(solver, Implicit)
                else ""
            )
        )


def simulate(
    model: Model,
    t1: float,
    *,
    t0: float = 0.0,
    y0: tuple[ArrayLike, ArrayLike] | None = None,
    ts: ArrayLike | None = None,
    n_save: int = 201,
    solver: AbstractODESolver | None = None,
    max_steps: int = 100_000,
    deformation_limit: float | None = 0.5,
    stiffening_limit: float | None = 0.05,
    dt0: float | None = None,
    adjoint: diffrax.AbstractAdjoint | None = None,
    progress: bool = False,
    throw: bool = True,
) -> Solution:
    """Integrate the model's equations of motion from `t0` to `t1` [s].

    **Arguments:**
    - `model`: a :class:`jflex.Model`.
    - `t1`, `t0`: end and start time [s].
    - `y0`: initial `(q, qd)`; default the joints' q0/qd0 with undeformed, resting beams
      (use :func:`jflex.static_equilibrium` to start at rest under load).
    - `ts`: save times (sorted, within [t0, t1]); default `n_save` equally spaced times.
    - `solver`: :class:`jflex.solvers.Implicit` (default when the model has beams),
      :class:`jflex.solvers.Explicit`, or :class:`jflex.solvers.GeneralizedAlpha`. Closed
      loops run in the index-1 form with Baumgarte stabilisation on the first two and in
      the index-3 form on the last.
    - `max_steps`: step budget of each integration segment (generalized-alpha: of the
      whole run; with fixed steps known before the run, the loop takes the run's own
      step count, rounded up by at most 1/8, when that is smaller).
    - `deformation_limit`: stop when a beam's largest nodal translation exceeds this
      fraction of its length (the FFR beam's small-deformation range); None disables.
    - `stiffening_limit`: stop when a beam with the linear formulation reaches this ratio
      of neglected geometric-stiffening energy to bending energy
      (:meth:`jflex.fem.Beam.stiffening_ratio`): beyond it the linear formulation is
      invalid (the spin-up beam of paper 4.1 gets there at about 4 s); None disables.
    - `dt0`: initial step [s] (default: chosen by the controller).
    - `adjoint`: a diffrax adjoint for gradients (default: RecursiveCheckpointAdjoint).
    - `progress`: show a progress bar.
    - `throw`: raise :class:`jflex.SimulationError` on failure (saying when and why);
      with False, inspect `Solution.result` (saved values after a failure are inf). Under
      `jax.vmap`, use throw=False.

    **Returns:** a :class:`jflex.Solution`.

    Driver rate jumps (e.g. :class:`jflex.mbs.RateSteps` without smoothing) split the run:
    at each jump the generalized momentum is conserved, which is the exact response to the
    impulsive start (for closed loops, with the velocity projected onto the constraints).

    A closed-loop model's initial state is first made consistent (positions, then
    velocities, by :func:`jflex.mbs.constraints.assemble_state`), and its constraints are
    checked for redundancy: either raises ValueError naming the joint at fault.
    """
    if not isinstance(model, Model):
        raise ValueError(f"simulate: expected a jflex Model, got {type(model).__name__}")
    if solver is None:
        solver = Implicit() if model.flexible_bodies() else Explicit()
    if not isinstance(solver, (GeneralizedAlpha, AbstractODESolver)):
        raise ValueError(
            "simulate: solver must be jflex.solvers.Implicit, Explicit or GeneralizedAlpha, "
            f"got {type(solver).__name__}"
        )
    t0f, t1f = _real("t0", t0), _real("t1", t1)
    if not t1f > t0f:
        raise ValueError(f"simulate: t1 = {t1f} must be greater than t0 = {t0f}")
    max_steps = _count("max_steps", max_steps)
    for name, lim in (
        ("deformation_limit", deformation_limit),
        ("stiffening_limit", stiffening_limit),
    ):
        if lim is not None and not _real(name, lim) > 0.0:
            raise ValueError(f"simulate: {name} must be positive (or None), got {lim!r}")
    if dt0 is not None and not _real("dt0", dt0) > 0.0:
        raise ValueError(f"simulate: dt0 must be positive (or None), got {dt0!r}")
    n, m = model.n_coords, model.n_constraints
    if ts is None:
        n_save = _count("n_save", n_save)
        check_memory(n_save, n, m, None, 0)  # before the save times themselves
        ts_np = np.linspace(t0f, t1f, n_save)
    else:
        ts_np = np.asarray(ts, dtype=float)
        if ts_np.ndim != 1 or ts_np.size == 0 or not np.all(np.isfinite(ts_np)):
            raise ValueError(
                f"simulate: ts must be a non-empty 1-d array of finite times, got shape "
                f"{ts_np.shape}" + ("" if np.all(np.isfinite(ts_np)) else " with NaN or inf")
            )
    if np.any(np.diff(ts_np) < 0) or ts_np[0] < t0f or ts_np[-1] > t1f:
        raise ValueError("simulate: ts must be a sorted 1-d array of times within [t0, t1]")
    jumps = [t for t in model.jump_times() if t0f < t < t1f]
    if y0 is None:
        y0 = model.initial_state()
    try:
        q0, qd0 = (jnp.asarray(v, dtype=float) for v in y0)
    except (TypeError, ValueError):
        raise ValueError(f"simulate: y0 must be a pair (q, qd) of arrays, got {y0!r}") from None
    if q0.shape != (n,) or qd0.shape != (n,):
        raise ValueError(
            f"simulate: y0 must be two arrays of shape ({n},), got {q0.shape}, {qd0.shape}"
        )
    for name, v in (("q", q0), ("qd", qd0)):
        bad = _non_finite(v)
        if bad is not None:
            raise ValueError(f"simulate: y0's {name}[{bad[0]}] is {bad[1]}: must be finite")
    if model.n_constraints:
        q0, qd0 = constraints.assemble_state(model, q0, qd0, t0f)
        constraints.check_constraints(model, q0, t0f)
    bounds = jnp.asarray([t0f, *jumps, t1f])
    if isinstance(solver, GeneralizedAlpha):
        # a fixed-step run's loop is sized to its steps (+ 2 for round-off in the replay),
        # rounded up to one of 8 sizes per octave (at most 1/8 more): nearby step sizes
        # and end times share a compilation
        known = generalized_alpha.fixed_step_iterations(
            solver, t0f, t1f, ts_np, jumps, model.n_constraints == 0
        )
        budget = max_steps
        if known is not None:
            q = 1 << max(0, (known + 2).bit_length() - 4)
            budget = min(budget, -(-(known + 2) // q) * q)
        check_memory(ts_np.size, n, m, solver, budget)
        ys, y_end, result, t_end, stats = _integrate_generalized_alpha(
            model,
            jnp.concatenate([q0, qd0]),
            jnp.asarray(ts_np),
            bounds,
            solver,
            budget,
            deformation_limit,
            stiffening_limit,
        )
    else:
        check_memory(ts_np.size, n, m, solver, 0)
        adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
        ys, y_end, result, t_end, stats = _integrate(
            model,
            jnp.concatenate([q0, qd0]),
            jnp.asarray(ts_np),
            bounds,
            solver,
            max_steps,
            deformation_limit,
            stiffening_limit,
            bool(progress),
            dt0,
            adjoint,
            solver.baumgarte,
        )
    sol = Solution(
        ts=jnp.asarray(ts_np),
        q=ys[:, :n],
        qd=ys[:, n:],
        q_end=y_end[:n],
        qd_end=y_end[n:],
        result=result,
        t_end=t_end,
        stats=stats,
        model=model,
        limits=(deformation_limit, stiffening_limit),
    )
    if throw:
        try:
            msg = sol.failure_message()
        except (TypeError, jax.errors.ConcretizationTypeError):
            msg = None  # traced (under jit/vmap/grad): inspect sol.result instead
        if msg:
            raise SimulationError(msg)
    return sol
