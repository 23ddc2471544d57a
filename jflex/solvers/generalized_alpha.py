"""Generalized-alpha integration of the index-3 equations of motion (Chung & Hulbert 1993,
in the form of Arnold & Brüls 2007), the default integrator of ADAMS, Chrono and Exudyn.

Each step solves, for the accelerations q_ddot and multipliers lambda at t_{n+1},

    M(q) q_ddot + C_q(q, t)^T lambda - Q(q, q_dot, t) = 0,    C(q, t) / (beta h^2) = 0,

with q = q_n + h q_dot_n + h^2 ((1/2 - beta) a_n + beta a_{n+1}),
q_dot = q_dot_n + h ((1 - gamma) a_n + gamma a_{n+1}) and the acceleration-like variable
(1 - alpha_m) a_{n+1} + alpha_m a_n = (1 - alpha_f) q_ddot_{n+1} + alpha_f q_ddot_n. The
constraint rows are scaled by 1/(beta h^2) so that the Newton matrix stays well conditioned
as h -> 0 (Bottasso, Bauchau & Cardona 2007). Newton reuses its iteration matrix (a
forward-difference Jacobian, built one column per residual evaluation so that the compiled
loop holds one copy of the residual) while it contracts well, and runs without gradients;
the implicit-function theorem at the root gives the derivative, so ``jax.grad`` and
``jax.jacfwd`` work through every step (forward mode solves with the exact ``jax.jacfwd``
Jacobian; reverse mode refines Newton's own matrix with a few residual vjps). (optimistix's
Newton was tried first: its Hairer-style divergence test rejected converging iterations
after the slider-crank's torque cut-off.) The time loop
is ``equinox.internal.while_loop``: checkpointed in mode "reverse" (``jax.grad``), a
plain ``lax.while_loop`` in mode "forward" (``jax.jacfwd``). Each of
its iterations finishes the step whose root the previous iteration solved and then solves
the next one, so the reverse pass, which re-runs an iteration from its checkpoint, takes
the root from the loop state instead of repeating Newton; a fixed-step run whose step is
known before the run sizes the loop to its steps (`fixed_step_iterations`), so that every
step is checkpointed and the reverse pass recomputes none.

The method is second-order accurate; the spectral radius at infinite frequency `rho_inf`
in [0, 1] sets its numerical damping of high-frequency modes (1: none, energy-conserving for
linear systems; 0.8: the usual choice for stiff flexible models).
"""

from __future__ import annotations

import math
import sys

import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np

from .._arrays import as_float
from .._results import RESULTS
from ..mbs import assemble, constraints
from ..mbs.monitors import monitor_code
from . import _packed, newton, sparsity
from ._checks import _values, check_bool, check_choice, check_int, check_real
from .integrator import AbstractIntegrator, check_mode

# memory for the reverse-mode checkpoints of one run: at N = 18 unknowns (3 beam elements)
# a state is ~4 kB, so every step of a few-thousand-step run is kept and the backward pass
# recomputes none; at N = 300 (50 elements, ~0.75 MB a state) equinox's ~sqrt(2 max_steps)
# rule (446 for 100 000 steps) is larger.
_CHECKPOINT_BYTES = 16 * 2**20


def _array(x):
    try:
        return as_float(x)
    except (TypeError, ValueError):
        return x  # not a number: __check_init__ names the field


class GeneralizedAlpha(AbstractIntegrator):
    """Generalized-alpha integrator (index-3 DAE, or ODE for open trees).

    **Arguments:**
    - `rho_inf`: spectral radius at infinite frequency, in [0, 1] (default 0.8).
    - `dt`: the step [s] (fixed steps), or the initial step (adaptive).
    - `adaptive`: control the step with the local error estimate
      ``h^2 (beta - 1/6) (a_{n+1} - a_n)`` of the positions against `rtol`, `atol`.
      Derivatives are those of the steps taken (the step control is not differentiated;
      central differences, which also move the steps, differ at the level of the local
      error).
    - `dt_min`, `dt_max`: bounds of the adaptive step [s]; `dt_min` also bounds the
      halved fixed steps.
    - `halve_failed_steps`: fixed steps: a step whose Newton fails is repeated at half
      the step (again, down to `dt_min`), and the step doubles back toward `dt` after
      `recovery_steps` accepted steps at the reduced step (Exudyn's default `adaptiveStep`,
      with its factors 0.5 and 2 and its 10 steps). A run without failures takes exactly
      the steps of `dt`. The loop has room for the run's own steps and a quarter more
      (`step_budget`).
    - `newton_rtol`, `newton_atol`, `newton_max_steps`: Newton stops when its correction
      of (q_ddot, lambda) is below `newton_atol + newton_rtol |x|` (the residual itself has
      an h-dependent round-off floor through the 1/(beta h^2) scaling, so it is not tested).
      Reverse mode refines its transposed solves to 100 `newton_rtol`, kept within 1e-10
      and 1e-6, which gives the gradient to about `newton_rtol` (`_transposed_solve`).
    - `newton_max_age`: Newton's iteration matrix is rebuilt after at most this many steps
      (as CVODE rebuilds its Jacobian after 50), besides whenever it contracts slowly.
      Reverse mode refines that matrix at every step, and a fresher one needs fewer
      refinements: a limit trades N + 1 residuals per rebuild in the forward run for
      fewer refinements in jax.grad.
    - `newton_rate_steps`: how many steps in a row may stop Newton at its first correction
      where the contraction rate that the same matrix was measured to give in an accepted
      step before, raised to the power 0.8 (:func:`jflex.solvers.newton.newton`), says
      the error left is below the tolerance (with no evaluation at the corrected point;
      Hairer & Wanner, Solving ODEs II, IV.8); then a step measures the rate again from
      two corrections. 0: every step tests its own corrections only.
    - `newton_matrix`: how Newton's iteration matrix is built: "dense" (one residual
      evaluation per column), "grouped" (columns grouped by the model's coupling
      structure, :mod:`jflex.solvers.sparsity`: about 18 evaluations plus the border,
      whatever the element count), "batched" (all columns from one vmapped evaluation of
      the residual at the N displaced points: the same evaluations at a fraction of the
      cost, for a second copy of the residual in the compiled loop) or "auto" (default:
      grouped where that saves half the evaluations or more, e.g. a cantilever of 6
      elements or more; otherwise batched for a model with a beam on several floating
      frames, whose matrix is rebuilt in most steps; otherwise dense).
    - `extrapolate`: start Newton from (q_ddot, lambda) extrapolated linearly from the last
      two steps (True) or from the last step's.
    - `derivative_solve`: how reverse mode solves with the transposed Jacobian at each
      step's root: "refined" (default: Newton's iteration matrix refined by a few residual
      vjps to 100 `newton_rtol`, kept within 1e-10 and 1e-6) or "exact" (the exact
      transposed Jacobian, built from N residual vjps a step).
      Forward mode always uses the exact one.
    - `checkpoints`: reverse mode: how many step states the checkpointed loop keeps (more
      recompute fewer steps and take more memory). None: enough for every step within
      `_CHECKPOINT_BYTES` (16 MB) of states, and at least equinox's ~sqrt(2 max_steps).

    The derivative mode is :func:`jflex.simulate`'s `mode`: "reverse" (the checkpointed
    loop, for ``jax.grad``) or "forward" (a plain loop, for ``jax.jacfwd``).

    Every step ends exactly on the save times and on the driver jumps. The float settings
    are traced values: changing `rho_inf` does not recompile, nor does changing `dt` or the
    end time unless the fixed-step count moves to another loop size (the count rounded up
    to one of 8 sizes per octave, see :func:`jflex.simulate`'s `max_steps`).
    """

    rho_inf: float = eqx.field(default=0.8, converter=_array)
    dt: float = eqx.field(default=1e-3, converter=_array)
    adaptive: bool = eqx.field(static=True, default=False)
    rtol: float = eqx.field(default=1e-5, converter=_array)
    atol: float = eqx.field(default=1e-7, converter=_array)
    dt_min: float = eqx.field(default=1e-9, converter=_array)
    dt_max: float = eqx.field(default=float("inf"), converter=_array)
    halve_failed_steps: bool = eqx.field(static=True, default=True)
    recovery_steps: int = eqx.field(static=True, default=10)
    newton_rtol: float = eqx.field(default=1e-8, converter=_array)
    newton_atol: float = eqx.field(default=1e-8, converter=_array)
    newton_max_steps: int = eqx.field(static=True, default=25)
    newton_max_age: int = eqx.field(static=True, default=100)
    newton_rate_steps: int = eqx.field(static=True, default=4)
    derivative_solve: str = eqx.field(static=True, default="refined")
    checkpoints: int | None = eqx.field(static=True, default=None)
    extrapolate: bool = eqx.field(static=True, default=True)
    newton_matrix: str = eqx.field(static=True, default="auto")

    def __check_init__(self):
        check_real(self, "rho_inf", strict=False, high=1.0)
        check_real(self, "dt")
        check_bool(self, "adaptive")
        check_real(self, "rtol")
        check_real(self, "atol")
        check_real(self, "dt_min")
        check_real(self, "dt_max", inf=True)
        lo, hi = _values(self.dt_min), _values(self.dt_max)
        if lo is not None and hi is not None and not np.all(hi >= lo):
            raise ValueError(f"GeneralizedAlpha: dt_max = {hi[0]:g} must be >= dt_min = {lo[0]:g}")
        check_bool(self, "halve_failed_steps")
        check_int(self, "recovery_steps")
        check_real(self, "newton_rtol", strict=False)
        check_real(self, "newton_atol")
        check_int(self, "newton_max_steps")
        check_int(self, "newton_max_age")
        check_int(self, "newton_rate_steps", low=0)
        check_choice(self, "derivative_solve", ("refined", "exact"))
        check_int(self, "checkpoints", none=True)
        check_bool(self, "extrapolate")
        check_choice(self, "newton_matrix", ("auto", "dense", "grouped", "batched"))

    @property
    def method(self) -> str:
        """A readable summary of the settings."""
        try:
            mode = "adaptive" if self.adaptive else f"h {float(self.dt):g} s"
            return f"generalized-alpha rho_inf {float(self.rho_inf):g}, {mode}"
        except (TypeError, jax.errors.ConcretizationTypeError):
            return "generalized-alpha"

    def checkpoints_for(self, max_steps: int, state) -> int:
        """The checkpoints of a reverse-mode run of at most `max_steps` steps, whose loop
        state (without the saved trajectory) is the pytree `state`."""
        nbytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(state))
        return self._checkpoints(max_steps, nbytes)

    def _checkpoints(self, max_steps: int, nbytes: int) -> int:
        if self.checkpoints is not None:
            return min(int(self.checkpoints), max_steps)
        sqrt_rule = math.floor(-1.5 + math.sqrt(2 * max_steps + 0.25)) + 1
        return max(1, min(max_steps, max(sqrt_rule, _CHECKPOINT_BYTES // max(nbytes, 1))))

    def coefficients(self) -> tuple[float, float, float, float]:
        """(alpha_m, alpha_f, gamma, beta) of Chung & Hulbert for `rho_inf`."""
        r = self.rho_inf
        am = (2.0 * r - 1.0) / (r + 1.0)
        af = r / (r + 1.0)
        gamma = 0.5 + af - am
        beta = 0.25 * (gamma + 0.5) ** 2
        return am, af, gamma, beta

    def step_budget(self, t0, t1, ts, jumps, open_tree, max_steps) -> int:
        """The whole run's loop size: `max_steps`, or, with fixed steps known before the
        run, its own step count (+ 2 for round-off in the replay; with
        `halve_failed_steps`, + a quarter and at least 64 for repeated and halved steps)
        rounded up to one of 8 sizes per octave (at most 1/8 more) when that is smaller:
        nearby step sizes and end times share a compilation."""
        known = fixed_step_iterations(self, t0, t1, ts, jumps, open_tree)
        if known is None:
            return max_steps
        size = known + 2 + (max(64, known // 4) if self.halve_failed_steps else 0)
        q = 1 << max(0, size.bit_length() - 4)
        return min(max_steps, -(-size // q) * q)

    def memory(self, n, m, max_steps, mode="reverse"):
        """The reverse-mode checkpoints of the loop (`memory_bytes`); none in forward mode."""
        ckpt = memory_bytes(self, n, m, max_steps, mode)
        return [(ckpt, "generalized-alpha reverse-mode checkpoints", ", or fewer `checkpoints`")]

    def program(
        self,
        model,
        y0,
        ts,
        bounds,
        *,
        max_steps,
        limits,
        mode="reverse",
        dt0=None,
        adjoint=None,
        progress=False,
    ):
        """See :meth:`AbstractIntegrator.program`: the whole run is one compiled loop.
        `dt0` and `adjoint` are not options of generalized-alpha (its first step is `dt`;
        `mode` picks its derivative) and raise; `progress` prints the simulated time
        reached to stderr (at most ~100 lines)."""
        check_mode("GeneralizedAlpha", mode)
        if dt0 is not None:
            raise ValueError(
                f"GeneralizedAlpha: dt0 is not an option of generalized-alpha (its first "
                f"step is GeneralizedAlpha(dt=...)), got dt0={dt0!r}"
            )
        if adjoint is not None:
            raise ValueError(
                "GeneralizedAlpha: a diffrax adjoint is not an option of generalized-alpha "
                f"(mode='reverse' or 'forward' picks its derivative), got {adjoint!r}"
            )
        return _integrate_jit, (
            model,
            jnp.asarray(y0),
            jnp.asarray(ts),
            jnp.asarray(bounds),
            self,
            max_steps,
            limits[0],
            limits[1],
            mode,
            bool(progress),
        )


def memory_bytes(method: GeneralizedAlpha, n: int, m: int, max_steps: int, mode="reverse") -> int:
    """Bytes of the reverse-mode checkpoints of `integrate`'s loop for n coordinates, m
    constraints and a loop of `max_steps` steps (none in mode "forward"): the checkpoints
    of `checkpoints_for` times the loop state (without the saved trajectory), whose
    largest part is Newton's N x N iteration matrix (N = n + m)."""
    if mode == "forward":
        return 0
    N = n + m
    state = 8 * (N * N + 4 * N + 4 * n + m + 32)  # Jinv, x, x_rate, (q, qd, qdd, a), lam
    return method._checkpoints(max_steps + 1, state) * state


def fixed_step_iterations(method: GeneralizedAlpha, t0, t1, ts, jumps, open_tree):
    """Loop iterations of a fixed-step run from t0 to t1 [s] with save times `ts` and
    driver jumps `jumps` (the steps, plus the h = 0 solves for the consistent accelerations
    at the start and after each jump; `open_tree` does not matter): the time grid of
    `integrate`, replayed in float64. None where it is not known before the run: adaptive
    steps, or a traced `dt` (under jit/vmap/grad).

    A known count lets the loop be sized to the run, so that reverse mode keeps a
    checkpoint of every step (see `integrate`)."""
    if method.adaptive:
        return None
    try:
        h = float(method.dt)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return None
    t0, t1 = float(t0), float(t1)
    if (t1 - t0) / h > 1e7:
        return None
    eps = 1e-12 * max(1.0, abs(t1))
    stops = np.unique(np.concatenate([np.asarray(ts, dtype=float), [t0, *jumps, t1]]))
    t, k, i = t0, 0, 0
    while t < t1 - eps:
        while stops[i] <= t + eps:
            i += 1
        t = float(_step_to(t, h, stops[i], np.where)[1])
        k += 1
    return k + 1 + len(jumps)


def _step_to(t, h, nxt, where):
    """(step, end time) of the step from t with nominal step h toward the next stop nxt:
    the rest of the gap if it is within h (+1e-6), half of it below 2 h (no sliver step),
    h otherwise. `where` is jnp.where in the loop, np.where in `fixed_step_iterations`
    (the same float64 arithmetic)."""
    gap = nxt - t
    h_eff = where(gap <= h * (1.0 + 1e-6), gap, where(gap < 2.0 * h, 0.5 * gap, h))
    return h_eff, where(h_eff == gap, nxt, t + h_eff)


def _kinematics(method: GeneralizedAlpha, qdd, state, h):
    """(q, qd, a) at t_{n+1} from the new accelerations and the state at t_n."""
    am, af, gamma, beta = method.coefficients()
    q_n, qd_n, qdd_n, a_n, _ = state
    a = ((1.0 - af) * qdd + af * qdd_n - am * a_n) / (1.0 - am)
    q = q_n + h * qd_n + h**2 * ((0.5 - beta) * a_n + beta * a)
    qd = qd_n + h * ((1.0 - gamma) * a_n + gamma * a)
    return q, qd, a


@eqx.filter_jit
def _residual(x, p, method: GeneralizedAlpha):
    """Scaled step residual [M q'' + C_q^T lambda - Q; C / (beta h^2)] at x = (q'', lambda).

    At h = 0 (the consistent accelerations at the start and after a driver jump) the
    constraint rows are the acceleration-level ones, d^2/dt^2 C(q(t), t) = C_q q'' + ...:
    the index-1 equations, solved by the same Newton on the same compiled residual."""
    model, state, h, t1 = p
    n, m = model.n_coords, model.n_constraints
    beta = method.coefficients()[3]
    qdd, lam = x[:n], x[n:]
    q, qd, _ = _kinematics(method, qdd, state, h)
    # the body poses and their derivatives along q(s) = q + s qd + s^2/2 qdd, t + s: the
    # accelerations of the dynamic rows and, at h = 0, the constraints' second derivative
    jets = assemble.pose_jets(model, q, qd, qdd, t1)
    r1 = assemble.dynamic_residual(model, q, qd, qdd, t1, jets=jets)
    if m == 0:
        return r1
    C, vjp = jax.vjp(lambda q_: constraints.constraint_residual(model, q_, t1), q)
    h_safe = jnp.where(h > 0, h, 1.0)
    rows = jax.lax.cond(
        h > 0,
        lambda: C / (beta * h_safe**2),
        lambda: constraints.constraint_acceleration(model, jets),
    )
    return jnp.concatenate([r1 + vjp(lam)[0], rows])


def _inner_frames(model) -> bool:
    """Whether a body of `model` carries floating frames inside it (a beam on several
    frames): the pieces' large rotations change Newton's matrix from step to step, so it
    is rebuilt in most steps (benchmarks/RESULTS.md), which the batched build makes cheap."""
    return any(b.frame_nodes() for b in model.bodies)


def _newton(x0, J0inv, p, method, active=True, coloring=None, batched=False, stale=None, rate=None):
    """:func:`jflex.solvers.newton.newton` on the step residual ``_residual(., p, method)``
    with the method's tolerances, from J0inv, rebuilt first where `stale` (None: where it
    is not finite), whose contraction rate was measured as `rate` (None: unknown).
    Returns (x, Jinv, converged, residual evaluations, non-finite start, built, rate)."""
    return newton.newton(
        lambda x_: _residual(x_, p, method),
        x0,
        J0inv,
        atol=method.newton_atol,
        rtol=method.newton_rtol,
        max_steps=method.newton_max_steps,
        active=active,
        coloring=coloring,
        batched=batched,
        stale=stale,
        rate=rate,
    )


# The root's derivative is that of the implicit-function theorem with the exact Jacobian J
# at the root, dx = -J^-1 dF/dp dp, never that of the Newton iterations (Newton runs on
# values without gradients). `_implicit(x, Jinv, p, method)` returns the root x that Newton
# found and carries that derivative: forward mode (the plain loop) as a custom JVP, reverse
# mode (the checkpointed loop) as a custom VJP, p_bar = -(dF/dp)^T J^-T x_bar. The
# transposed solve refines Newton's iteration matrix Jinv (a few matrix-vector products
# and residual vjps a step) instead of building the exact Jacobian (N vjps a step), until
# a correction is below 100 newton_rtol |w| (within 1e-10 and 1e-6); its last vjp, the whole
# one, gives the parameters' cotangents at the iterate that correction verifies: the
# exact Jacobian's gradient to 7e-9 relative on the spin-up at the default, in 2.4 vjps
# a step. The backward step compiles the residual's transpose three times (the x part in
# the corrections' loop and in the exact fallback's columns, which run only where some
# member of a batch needs them, and the whole vjp in the verifying loop; twice with
# derivative_solve "exact", which has no corrections) and no jvp of it; the residual is
# traced once, under eqx.filter_jit, and every transformation reuses that trace (figures:
# benchmarks/bench_first_gradient.py).
# Because the root enters as a value, the backward pass never repeats Newton (see
# `integrate`: each step's root is solved one loop iteration ahead).


def _no_grad(tree):
    return jax.tree.map(lambda x: jax.lax.stop_gradient(x) if eqx.is_inexact_array(x) else x, tree)


@eqx.filter_custom_jvp
def _implicit_jvp(x, Jinv, p, method):
    return x


@_implicit_jvp.def_jvp
def _implicit_jvp_rule(primals, tangents):
    x, Jinv, p, method = primals
    _, _, dp, dmethod = tangents
    # exact Jacobian: under jax.jacfwd the rule is batched over the tangents, where a
    # refinement (as in reverse mode) would run to the slowest of them
    J = jax.jacfwd(lambda x_: _residual(x_, p, method))(x)
    _, dF = eqx.filter_jvp(lambda p_, m_: _residual(x, p_, m_), (p, method), (dp, dmethod))
    return x, -jnp.linalg.solve(J, dF)


@eqx.filter_custom_vjp
def _implicit_vjp(p_method, x, Jinv):
    return x


@_implicit_vjp.def_fwd
def _implicit_vjp_fwd(perturbed, p_method, x, Jinv):
    return x, None


@_implicit_vjp.def_bwd
def _implicit_vjp_bwd(res, x_bar, perturbed, p_method, x, Jinv):
    diff, static = eqx.partition(p_method, perturbed)
    # one linearisation of the residual at the root serves the transposed solve (x part)
    # and the parameters' cotangents (d part), which the solve's last vjp gives; a step
    # without a cotangent (b = 0: a masked step, whose point may be anything) gives zeros
    # without a vjp, not 0 * inf
    _, vjp = jax.vjp(lambda x_, d: _residual(x_, *eqx.combine(d, static)), x, diff)
    zeros = jax.tree.map(jnp.zeros_like, diff)
    _, d_bar, _ = _transposed_solve(vjp, Jinv, x_bar, p_method[1], zeros)
    return jax.tree.map(jnp.negative, d_bar)


def _implicit(x, Jinv, p, method, mode):
    """The root `x` of ``_residual(., p, method) = 0`` (found by `_newton`, whose matrix at
    the root is `Jinv`), differentiable in p by the implicit-function theorem in `mode`
    ("forward" or "reverse"); no derivative flows into x or Jinv."""
    x, Jinv = jax.lax.stop_gradient((x, Jinv))
    if mode == "forward":
        return _implicit_jvp(x, Jinv, p, method)
    return _implicit_vjp((p, method), x, Jinv)


# the solves of the derivatives: refined until a correction is below rtol |w| (max
# norms), rtol = _REFINE_NEWTON_FACTOR newton_rtol kept within _REFINE_RTOL and
# _REFINE_RTOL_MAX (and at least 8 epsilon of the dtype); the corrections by the x part
# alone stop where the error they leave is estimated below that (by the rate of the last
# two, the first by the prior rate _REFINE_PRIOR_RATE); the exact matrix after
# _REFINE_MAX_STEPS vjps without the stop (13 where the corrections took all 12)
_REFINE_NEWTON_FACTOR = 100.0
_REFINE_RTOL = 1e-10
_REFINE_RTOL_MAX = 1e-6
_REFINE_PRIOR_RATE = 3e-3
_REFINE_MAX_STEPS = 12


def _transposed_solve(vjp, Jinv, b, method: GeneralizedAlpha, zeros):
    """(w, rest, applications): w with J^T w = b and the rest of the vjp's cotangents at
    that w, where ``vjp(v) = (J^T v, rest)`` is the residual's vjp at the root (J^T v its
    x part, `rest` the parameters' and state's, of the structure of `zeros`) and `Jinv` ~
    J^-1 is Newton's iteration matrix at the root (possibly stale); `applications` counts
    the vjps.

    Iterative refinement, w <- w + P (b - J^T w) with P = Jinv^T (applied as a product
    of a vector with Jinv: no transposed copy of the N x N matrix), contracts at Newton's
    own rate (I - P J^T has the spectrum of Newton's iteration matrix I - Jinv J,
    transposed), which Newton keeps below 0.25 by refreshing the matrix where two
    corrections measure more (at least every `newton_rate_steps` + 1 steps) and after
    `newton_max_age` steps: a few vjps instead of the N x N matrix. It runs in two loops.
    The first corrects w = P b by the x part of the vjp alone, until the correction, or
    the error it leaves (the correction times r / (1 - r), r the rate of the last two
    corrections, or `_REFINE_PRIOR_RATE` after one), is below rtol |w|: the same stop as
    before the whole vjps came last. The second applies the whole vjp: its x part
    corrects w, and where that correction is below rtol |w| the refinement stops at that
    w, with the `rest` of the same vjp; otherwise it corrects w and goes on. So the
    parameters' cotangents take no vjp of their own, and w is verified: its error is its
    correction to first order (below correction / (1 - ||I - P J^T||) where that norm is
    below 1). The prior rate only sets how the vjps divide between the two loops, never
    the accuracy (3e-3: where the first correction is below 1/3 of rtol |w| / 1e-3, one
    whole vjp likely verifies the next w). On the 3-element spin-up 1220 of 2001 steps
    take two vjps and the rest three (the first correction is 1.4e-4 |w| and the next
    2.8e-7 |w|, medians).

    rtol is 100 `newton_rtol` kept within `_REFINE_RTOL` (1e-10) and `_REFINE_RTOL_MAX`
    (1e-6), and at least 8 epsilon of the dtype. It sets the gradient's accuracy, measured
    on the 3-element spin-up against the exact Jacobian's: 7e-9 relative at the default
    1e-6 (about newton_rtol). Capped at 1e-6, so that a loose newton_rtol does not loosen
    the transposed solve with it: Newton's root is far more accurate than its tolerance.

    If the first loop does not stop within `_REFINE_MAX_STEPS` corrections, or Jinv is
    missing (NaN), or `method.derivative_solve` is "exact", or the second loop reaches
    `_REFINE_MAX_STEPS` vjps in all without verifying (13 where the first loop stopped at
    its 12th correction: 12 + N + 2 vjps at most; a matrix that stops contracting,
    e.g. at a round-off floor above rtol), J^T is built column by column (J^T e_k, N vjps
    of the x part) and solved, and the second loop's next vjp is taken at that w, trusted
    without a check. The build is a loop of at most one pass inside the second loop's
    body, which runs only where it is needed (under jax.vmap, for every member once one
    needs it): the compiled backward step holds the x part twice and the whole vjp once,
    and the loops carry w, `rest` and their scalars, not an N x N matrix. b = 0 gives
    w = 0 and `zeros` without a vjp (a masked step, whose point may be anything)."""
    zero = ~jnp.any(b != 0)
    tol = jnp.clip(_REFINE_NEWTON_FACTOR * method.newton_rtol, _REFINE_RTOL, _REFINE_RTOL_MAX)
    tol = jnp.maximum(tol, 8.0 * jnp.finfo(b.dtype).eps).astype(b.dtype)
    if method.derivative_solve == "exact":
        w, count, build = jnp.zeros_like(b), jnp.asarray(0), ~zero
    else:
        w, count, build = _corrected(vjp, Jinv, b, zero, tol)
    w, rest, count = _verified(vjp, Jinv, b, w, zero, tol, zeros, count, build)
    return jnp.where(zero, 0.0, w), rest, count


def _sizes(corr, w):
    """(max |corr|, max |w|, whether the correction is finite) by one reduction (a NaN or
    infinite iterate makes the correction's size so)."""
    size_corr, size = jnp.max(jnp.abs(jnp.stack([corr, w])), axis=1)
    return size_corr, size, jnp.isfinite(size_corr)


def _corrected(vjp, Jinv, b, zero, rtol):
    """(w, vjps, failed) of :func:`_transposed_solve`'s first loop, from w = Jinv^T b:
    `failed` where Jinv is missing (NaN), or the corrections did not converge (a
    non-finite iterate, or `_REFINE_MAX_STEPS` of them without the stop); none, and no
    vjp, for b = 0. Its scalars travel packed (:mod:`._packed`)."""
    usable = jnp.all(jnp.isfinite(Jinv))

    def body(c):  # a correction by the x part alone, and the error it leaves, estimated
        w = c["w"] + (b - vjp(c["w"])[0]) @ Jinv
        corr, size, finite = _sizes(w - c["w"], w)
        rate = jnp.where(jnp.isfinite(c["prev"]), corr / c["prev"], _REFINE_PRIOR_RATE)
        left = corr * rate / jnp.where(rate < 0.5, 1.0 - rate, 1.0)
        enough = (corr <= rtol * size) | ((rate < 0.5) & (left <= rtol * size))
        stop = enough & finite
        failed = ~stop & (~finite | (c["k"] + 1 >= _REFINE_MAX_STEPS))
        return dict(w=w, k=c["k"] + 1, prev=corr, go=~stop & ~failed, failed=failed)

    carry0 = dict(
        w=b @ Jinv,
        k=jnp.asarray(0),
        prev=jnp.asarray(jnp.inf, b.dtype),
        go=usable & ~zero,
        failed=~usable & ~zero,
    )
    out = _packed.while_loop(lambda c: c["go"], body, carry0)
    return out["w"], out["k"], out["failed"]


def _verified(vjp, Jinv, b, w, zero, rtol, zeros, count, build):
    """(w, rest, vjps) of :func:`_transposed_solve`'s second loop, from w after `count`
    vjps: whole vjps, each verifying its w by its x part's correction Jinv^T (b - J^T w)
    (below rtol |w|: stop, with that vjp's rest) or correcting it. Where `build`, or once
    `_REFINE_MAX_STEPS` vjps went by without the stop (or at a non-finite correction), the
    next pass first solves with the exact J^T (N vjps of the x part) and takes its vjp at
    that w without a check. None, and no vjp, for b = 0."""
    N = b.shape[0]

    def exact(w):
        def column(k, A):
            return A.at[:, k].set(vjp((jnp.arange(N) == k).astype(b.dtype))[0])

        return jnp.linalg.solve(jax.lax.fori_loop(0, N, column, jnp.zeros((N, N), b.dtype)), b)

    def body(c):
        # a loop of at most one pass, not a lax.cond: under jax.vmap a cond would build
        # every member's matrix at every pass
        w = newton._at_most_once(c["build"], exact, c["w"])
        JT_w, rest = vjp(w)
        corr = jnp.where(c["build"], 0.0, (b - JT_w) @ Jinv)
        size_corr, size, finite = _sizes(corr, w)
        done = ((size_corr <= rtol * size) & finite) | c["build"]
        retry = ~done & (~finite | (c["k"] + 1 >= _REFINE_MAX_STEPS))
        k = c["k"] + 1 + jnp.where(c["build"], N, 0)
        w = jnp.where(done, w, w + corr)  # the verified iterate, whose rest it is
        return dict(w=w, rest=rest, k=k, build=retry, go=~done)

    carry0 = dict(w=w, rest=zeros, k=count, build=build, go=~zero)
    out = _packed.while_loop(lambda c: c["go"], body, carry0)
    return out["w"], out["rest"], out["k"]


@eqx.filter_jit
def _integrate_jit(model, y0, ts, bounds, method, max_steps, limit, stiff_limit, mode, progress):
    return integrate(
        model,
        y0,
        ts,
        bounds,
        method,
        max_steps,
        lambda t, y: monitor_code(model, t, y, limit, stiff_limit),
        mode=mode,
        progress=progress,
    )


def _report(t, t0, t1):
    """Print the simulated time reached (the host side of `progress`)."""
    t, t0, t1 = (float(np.max(np.asarray(v))) for v in (t, t0, t1))
    pct = 100.0 * (t - t0) / (t1 - t0)
    print(f"generalized-alpha: t = {t:.4g} s of {t1:.4g} s ({pct:.0f} %)", file=sys.stderr)


_PROGRESS_REPORTS = 100  # at most this many progress lines a run (and one at the end)


def integrate(
    model,
    y0,
    ts,
    bounds,
    method: GeneralizedAlpha,
    max_steps,
    monitors,
    *,
    mode="reverse",
    progress=False,
):
    """Integrate from bounds[0] to bounds[-1], restarting at the interior `bounds`
    (driver jumps) with the generalized momentum conserved. `monitors(t, y) -> code`
    returns a RESULTS code (successful when the state y = (q, qd) is acceptable). `mode`:
    "reverse" (checkpointed loop) or "forward" (plain loop); `progress`: print the
    simulated time each time another 1/100 of the run is done (a host callback, compiled
    in only then; the reverse pass of ``jax.grad``, which replays the steps, prints too).

    Returns (ys (T, 2n) with inf where not reached, y_end (2n,), result, t_end, stats).
    """
    model = model.with_constants()
    n = model.n_coords
    _, _, _, beta = method.coefficients()
    t0, t_final = bounds[0], bounds[-1]
    eps = 1e-12 * jnp.maximum(1.0, jnp.abs(t_final))
    interior = bounds[1:-1]
    # The stops (save times, driver jumps, the end) sorted, with a sentinel, and for each
    # the index of the first later one (beyond eps): the loop carries the index of the
    # next stop and of the next save time instead of searching all of them every step. A
    # step that reaches a stop ends exactly on it (`_step_to`), and none passes one.
    stops = jnp.concatenate([jnp.sort(jnp.concatenate([ts, bounds])), jnp.full(1, jnp.inf)])
    after_stop = jnp.searchsorted(stops, stops + eps, side="right")
    ts_end = jnp.concatenate([ts, jnp.full(1, jnp.inf)])
    after_save = jnp.searchsorted(ts_end, ts_end + eps, side="right")

    # The consistent accelerations (at the start and after a driver jump) come from the
    # step's own Newton solve with h = 0, where the residual is M q'' + C_q^T lambda - Q
    # with the acceleration-level constraint rows (`_residual`): the compiled loop keeps a
    # single copy of the equations of motion, open tree or closed loop.
    # A driver's rate jump restarts with the generalized momentum kept (an impulsive
    # restart); a force's jump (an actuator or load cut-off) only restarts the accelerations.
    rate_jumps = jnp.asarray(model.rate_jump_times(), dtype=y0.dtype)
    groups = (
        None
        if method.newton_matrix in ("dense", "batched")
        else sparsity.coloring(model, force=method.newton_matrix == "grouped")
    )
    batched = method.newton_matrix == "batched" or (
        method.newton_matrix == "auto" and groups is None and _inner_frames(model)
    )

    q0, qd0 = y0[:n], y0[n:]
    qdd0, lam0 = jnp.zeros(n, dtype=y0.dtype), jnp.zeros(model.n_constraints, dtype=y0.dtype)
    y_init = jnp.concatenate([q0, qd0])
    ys0 = jnp.where((ts <= t0 + eps)[:, None], y_init[None, :], jnp.inf)
    izero = jnp.zeros((), dtype=jnp.int64 if jax.config.jax_enable_x64 else jnp.int32)
    success = jnp.asarray(RESULTS.successful._value, dtype=jnp.int32)
    N = n + model.n_constraints
    h0 = jnp.asarray(method.dt, dtype=y0.dtype)
    # Each loop iteration finishes the step solved by the previous one (its root is part
    # of the loop state), then solves the next step's root by Newton, without gradients.
    # The derivative of a step is that of `_implicit` at the stored root, so the reverse
    # pass, which re-runs each iteration from its checkpoint, never repeats Newton: the
    # Newton of the next step only feeds the (unused) primal output. The first iteration
    # has no step to finish (`pending["valid"]` False), so a run of k steps is k + 1
    # iterations.
    pending0 = dict(
        valid=jnp.asarray(False),
        init=jnp.asarray(False),
        h=h0,
        t1=t0 + h0,
        x=jnp.zeros(N, dtype=y0.dtype),
        Jinv=jnp.full((N, N), jnp.nan, dtype=y0.dtype),
        ok=jnp.asarray(False),
        evals=izero,
        built=jnp.asarray(False),
        non_finite=jnp.asarray(False),
        rate=jnp.asarray(jnp.inf, dtype=y0.dtype),
    )
    carry0 = dict(
        t=t0,
        h=h0,
        h_last=h0,  # the step of the last accepted solve
        state=(q0, qd0, qdd0, qdd0, lam0),
        x_rate=jnp.zeros(N, dtype=y0.dtype),
        ys=ys0,
        result=success,
        steps=izero,
        accepted=izero,
        rejected=izero,
        evals=izero,
        init=jnp.asarray(True),
        age=izero,  # steps solved with the current iteration matrix
        rate=jnp.asarray(jnp.inf, dtype=y0.dtype),  # its contraction rate, last measured
        trusted=izero,  # steps in a row solved with no new measurement of that rate
        calm=izero,  # fixed steps: steps accepted since the step was last halved or doubled
        halved=izero,  # fixed steps: failed steps repeated at half the step
        # the first stop and the first save time later than t (beyond eps)
        next_stop=jnp.searchsorted(stops, t0 + eps, side="right").astype(izero.dtype),
        next_save=jnp.searchsorted(ts_end, t0 + eps, side="right").astype(izero.dtype),
        pending=pending0,
    )

    def cond(c):
        return (c["pending"]["valid"] | (c["t"] < t_final - eps)) & (c["result"] == success)

    def start(c, Jinv, reuse):
        """The next step from c: its time, step and root (Newton, no gradients), from the
        matrix Jinv where `reuse`, else from a new one."""
        t, h = c["t"], c["h"]
        nxt = stops[c["next_stop"]]
        h_eff, t1 = _step_to(t, h, nxt, jnp.where)
        init = c["init"]  # an h = 0 solve for the consistent accelerations at t
        h_eff, t1 = jnp.where(init, 0.0, h_eff), jnp.where(init, t, t1)
        active = (t < t_final - eps) & (c["result"] == success)
        # Newton starts from (q_ddot, lambda) extrapolated linearly from the last two steps
        x_n = jnp.concatenate([c["state"][2], c["state"][4]])
        x0 = x_n + h_eff * c["x_rate"]
        p = _no_grad((model, c["state"], h_eff, t1))
        # the rate measured in the step before holds for the same matrix at the same step
        # (an adaptive step's new size changes the contraction)
        same_step = jnp.abs(h_eff - c["h_last"]) <= 1e-9 * c["h_last"]
        trust = reuse & (c["trusted"] < method.newton_rate_steps) & same_step
        rate = jnp.where(trust, c["rate"], jnp.inf)
        x0, Jinv, rate = _no_grad((x0, Jinv, rate))
        x, J_new, ok, evals, bad, built, rate = _newton(
            x0, Jinv, p, _no_grad(method), active, groups, batched, ~reuse, rate
        )
        return dict(
            valid=active,
            init=init,
            h=h_eff,
            t1=t1,
            x=x,
            Jinv=J_new,
            ok=ok,
            evals=evals,
            built=built,
            non_finite=bad,
            rate=rate,
        )

    def finish(c):
        """c after the pending step (accepted or rejected), the matrix, and whether the
        next step may reuse it (a flag, not a matrix of NaN: that would be N^2 numbers
        written and tested every step)."""
        t, h, pd = c["t"], c["h"], c["pending"]
        valid, init, h_eff, t1, ok = pd["valid"], pd["init"], pd["h"], pd["t1"], pd["ok"]
        x = _implicit(pd["x"], pd["Jinv"], (model, c["state"], h_eff, t1), method, mode)
        q, qd, a = _kinematics(method, x[:n], c["state"], h_eff)
        qdd, lam = x[:n], x[n:]
        a = jnp.where(init, qdd, a)
        calm, retry = c["calm"], jnp.asarray(False)
        if method.adaptive:
            # the step control is not differentiated: the derivative is that of the steps
            # taken (the sqrt at a zero error, e.g. the h = 0 solve, would make it NaN)
            err_q = h_eff**2 * jnp.abs(beta - 1.0 / 6.0) * (a - c["state"][3])
            scale = method.atol + method.rtol * jnp.abs(q)
            err = jax.lax.stop_gradient(jnp.sqrt(jnp.mean((err_q / scale) ** 2)))
            err = jnp.where(ok & jnp.isfinite(err), err, jnp.inf)
            accept = err <= 1.0
            factor = jnp.clip(0.9 * jnp.where(err > 0, err, 1e-10) ** (-1.0 / 3.0), 0.2, 2.0)
            factor = jnp.where(ok, factor, 0.25)
            h_next = jnp.where(accept & (h_eff < h) & (factor >= 1.0), h, h_eff * factor)
            h_next = jnp.clip(h_next, method.dt_min, method.dt_max)
            collapsed = (~accept) & (h_eff * factor < method.dt_min)
            failed_code = RESULTS.step_size_collapsed._value
        else:
            accept = ok
            h_next = h
            collapsed = ~ok
            if method.halve_failed_steps:
                # a failed step is repeated at half its size (not a failure of the model:
                # a NaN at Newton's start, nor of the h = 0 solve); after recovery_steps
                # accepted steps at a reduced step, the step doubles back toward dt
                half = 0.5 * h_eff
                retry = ~ok & ~pd["non_finite"] & ~init & (half >= method.dt_min)
                calm = jnp.where(accept & ~init, calm + 1, jnp.where(retry, 0, calm))
                grow = accept & (h < method.dt) & (calm >= method.recovery_steps)
                h_next = jnp.where(retry, half, jnp.where(grow, jnp.minimum(2.0 * h, method.dt), h))
                calm = jnp.where(grow, 0, calm)
                collapsed = ~ok & ~retry
            failed_code = RESULTS.newton_failed._value
        accept = accept & valid
        collapsed = collapsed & valid
        # a jump at t1: restart (a rate jump impulsively), then the next iteration's h = 0
        # solve gives the consistent accelerations
        at_jump = jnp.any(jnp.abs(interior - t1) <= eps) if interior.size else jnp.asarray(False)
        y_new = jnp.concatenate([q, qd])
        at_jump = at_jump & ~init & valid
        if rate_jumps.size:
            at_rate_jump = at_jump & jnp.any(jnp.abs(rate_jumps - t1) <= eps)
            y_jump = jax.lax.cond(
                at_rate_jump, lambda: constraints.momentum_jump(model, y_new, t1), lambda: y_new
            )
            q, qd = y_jump[:n], y_jump[n:]
            y_new = jnp.concatenate([q, qd])
        # a failed step whose residual was NaN or infinite from Newton's start is the
        # model's (a NaN force, parameter or state), not the step's: non_finite
        failed_code = jnp.where(pd["non_finite"], RESULTS.non_finite._value, failed_code)
        code = jnp.where(collapsed, failed_code, success)
        mon = monitors(t1, y_new)
        code = jnp.where(accept & (code == success), mon, code)
        keep = accept & (code == success)
        # save at the next save time if this step reached it (steps end exactly on the
        # save times, so a step passes at most one; repeated times are filled in below).
        # `ys` is a write-only buffer of the loop: neither rewritten every step nor kept
        # in the reverse-mode checkpoints.
        i_save = c["next_save"]
        hit = keep & (ts_end[i_save] <= t1 + eps)
        ys = c["ys"].at[jnp.minimum(i_save, ts.shape[0] - 1)].set(y_new, pred=hit)
        take_state = accept  # a stopped run reports the state where it stopped
        state = jax.tree.map(
            lambda x_new, x_old: jnp.where(take_state, x_new, x_old),
            (q, qd, qdd, a, lam),
            c["state"],
        )
        counted = (valid & ~init).astype(izero.dtype)
        # the rate of (q_ddot, lambda) over this step, for the next step's guess (none
        # across an h = 0 solve, a jump or a rejected step)
        x_n = jnp.concatenate([c["state"][2], c["state"][4]])
        x_new = jnp.concatenate([qdd, lam])
        smooth = accept & ~init & ~at_jump & (h_eff > 0)
        x_rate = jnp.where(smooth, (x_new - x_n) / jnp.where(smooth, h_eff, 1.0), 0.0)
        # a changed step size, a restart or age makes the matrix stale: refresh it then
        age = jnp.where(valid, jnp.where(pd["built"], 0, c["age"]) + 1, c["age"])
        reuse = valid & ok & (jnp.abs(h_eff / c["h_last"] - 1.0) < 0.5) & ~at_jump
        reuse = reuse & (age < method.newton_max_age)
        new = dict(
            t=jnp.where(accept, t1, t),
            h=jnp.where(valid, h_next, h),
            init=jnp.where(valid, accept & at_jump, c["init"]),
            state=state,
            h_last=jnp.where(accept, h_eff, c["h_last"]),
            x_rate=jnp.where(valid, x_rate, c["x_rate"]) if method.extrapolate else c["x_rate"],
            evals=c["evals"] + pd["evals"],
            ys=ys,
            result=jnp.where(valid, code, c["result"]).astype(jnp.int32),
            steps=c["steps"] + counted,
            accepted=c["accepted"] + (accept & ~init).astype(izero.dtype),
            rejected=c["rejected"] + (valid & ~accept).astype(izero.dtype),
            age=age,
            # a rejected step's rate was measured at a step size that is not retried
            rate=jnp.where(valid, jnp.where(accept, pd["rate"], jnp.inf), c["rate"]),
            # one evaluation: the step measured no rate (none is measured from one correction)
            trusted=jnp.where(
                valid, jnp.where(pd["evals"] == 1, c["trusted"] + 1, 0), c["trusted"]
            ),
            calm=jnp.where(valid, calm, c["calm"]),
            halved=c["halved"] + (valid & retry).astype(izero.dtype),
            next_stop=jnp.where(
                accept & (stops[c["next_stop"]] <= t1 + eps),
                after_stop[c["next_stop"]],
                c["next_stop"],
            ),
            next_save=jnp.where(hit, after_save[i_save], i_save),
        )
        return new, pd["Jinv"], reuse

    span = t_final - t0

    def report(t_old, t_new):
        # one line each time the run passes another 1/_PROGRESS_REPORTS of its span
        k = lambda t: jnp.floor(_PROGRESS_REPORTS * (t - t0) / span)
        jax.lax.cond(
            k(t_new) > k(t_old),
            lambda: jax.debug.callback(_report, t_new, t0, t_final),
            lambda: None,
        )

    def body(c):
        t_old = c["t"]
        c, Jinv, reuse = finish(c)
        if progress:
            report(t_old, c["t"])
        return dict(c, pending=start(c, Jinv, reuse))

    steps = max_steps + 1  # the first iteration only starts
    out = _packed.while_loop(
        cond,
        body,
        carry0,
        loop=eqxi.while_loop,
        max_steps=steps,
        buffers=lambda c: c["ys"],
        kind="lax" if mode == "forward" else "checkpointed",
        checkpoints=None
        if mode == "forward"
        else method.checkpoints_for(steps, {k: v for k, v in carry0.items() if k != "ys"}),
    )
    # repeated save times (ts is sorted) take the state saved at the first of them
    ys = out["ys"][jnp.searchsorted(ts, ts - eps, side="left")]
    result = jnp.where(
        (out["result"] == success) & (out["t"] < t_final - eps),
        RESULTS.max_steps_reached._value,
        out["result"],
    ).astype(jnp.int32)
    q, qd = out["state"][0], out["state"][1]
    stats = {
        "num_steps": out["steps"],
        "num_accepted_steps": out["accepted"],
        "num_rejected_steps": out["rejected"],
        "num_residual_evaluations": out["evals"],
        "num_halved_steps": out["halved"],
    }
    return ys, jnp.concatenate([q, qd]), result, out["t"], stats
