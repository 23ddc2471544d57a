"""Newton's method with a reused iteration matrix, built by forward differences one
column (or one group of columns) per residual evaluation: the solver of every implicit
step of :mod:`jflex.solvers.generalized_alpha` and of :func:`jflex.static_equilibrium`.

The compiled loop holds one copy of the residual, whatever N, which keeps compile time
small; where the matrix is rebuilt in most steps, a batched build (all columns from one
vmapped evaluation) adds a second copy and costs a fraction of N separate evaluations.
Newton itself runs on values (no gradients): callers differentiate the root by the
implicit-function theorem."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _packed, sparsity


def fd_steps(x):
    """Forward-difference steps of the iteration matrix, relative to |x|. A generalized-
    alpha step residual is nearly linear in x (q depends on q_ddot only through beta h^2),
    so truncation is negligible even for this large a step, while the round-off of the
    constraint rows, amplified by their 1/(beta h^2) scaling, shrinks with it: the columns
    are accurate to ~1e-7 relative at h = 1e-2 (tested), ample for a matrix that Newton
    reuses while stale (for a static residual, nonlinear in x, the stale matrix only slows
    the contraction, which refreshes it)."""
    return 1e-5 * (1.0 + jnp.abs(x))


def newton(
    F: Callable[[Float[Array, " N"]], Float[Array, " N"]],
    x0: Float[Array, " N"],
    J0inv: Float[Array, "N N"],
    *,
    atol,
    rtol,
    max_steps: int,
    active=True,
    coloring: sparsity.Coloring | None = None,
    stop_by_rate: bool = True,
    batched: bool = False,
    stale=None,
    rate=None,
):
    """Solve F(x) = 0 from x0 by Newton with the iteration matrix J0inv reused
    while it contracts well (refreshed otherwise). Returns (x, Jinv, converged,
    residual evaluations, non-finite start: not converged and the residual at x0 was NaN
    or infinite, built: whether the matrix was rebuilt, rate: the contraction rate of the
    returned matrix, last measured, inf if never); with `active` False, (x0, J0inv, True,
    0, False, False, rate) without iterating.

    Every iteration evaluates the residual once, at one point: the Newton iterate, or,
    while the matrix is refreshed, the iterate moved along one coordinate (one column of
    a forward-difference Jacobian per iteration). The compiled loop thus holds a single
    copy of the residual, which keeps compile time small; a refresh costs N + 1
    evaluations, and Newton reuses the matrix over many steps. Newton stops once its
    correction is below ``atol + rtol |x|`` (elementwise), or once the linear contraction
    of the last two corrections says the error left is (`stop_by_rate`; otherwise the
    last correction itself, leaving an error of about its size times the contraction
    rate), or after `max_steps` updates. `rate` (with `stop_by_rate`): the contraction
    rate that J0inv was last measured to give (e.g. in the step before; None or inf:
    unknown), which lets the first correction stop Newton where that rate, made more
    cautious as ``max(rate, 1e-16)^0.8``, says the error it leaves is below the
    tolerance, with no evaluation at its result (Hairer & Wanner, Solving ODEs II, IV.8:
    the first iteration's test uses the previous step's rate so raised). A correction from a
    reused matrix that is not smaller than the one before is not taken: the matrix is
    rebuilt at the iterate.
    `stale` (bool): build the matrix first; None: where J0inv is not all finite (e.g.
    full of NaN: no matrix yet; a flag spares that test of N^2 numbers). A J0inv reused
    with stale False that is not finite gives a non-finite first correction, which counts
    as diverging and rebuilds the matrix (one evaluation and one of `max_steps` lost).
    `coloring`: build it from grouped differences (:mod:`jflex.solvers.sparsity`) instead
    of one column per evaluation.
    `batched` (without `coloring`): build all N columns in one iteration, from the residual
    vmapped over the N displaced points (a second, vmapped copy of the residual in the
    program; N + 1 evaluations per build and the same iterates, up to the round-off in
    which the two matrices differ, at a fraction of the cost of N separate evaluations
    where the residual is many small operations)."""
    if batched and coloring is None:
        return _newton_batched(
            F,
            x0,
            J0inv,
            atol=atol,
            rtol=rtol,
            max_steps=max_steps,
            active=active,
            stop_by_rate=stop_by_rate,
            stale=stale,
            rate=rate,
        )
    N = x0.shape[0]
    eye = jnp.eye(N, dtype=x0.dtype)
    n_build = N if coloring is None else coloring.n_colors

    def cond(c):
        return (~c["done"]) & (c["k"] < max_steps)

    def body(c):
        x, col = c["x"], c["col"]
        building = col >= 0
        ci = jnp.maximum(col, 0)
        finished = building & (col == n_build - 1)
        start = (~building) & c["refresh"]
        # one N x N buffer: the inverse matrix, or, while the dense build runs (when the
        # old inverse is no longer used), the columns built so far (the grouped build keeps
        # its differences in `diffs`, N x n_colors, instead); an iteration that does
        # not build writes at most one column back as it was (a select or a cond over the
        # whole matrix would copy its N^2 numbers in every iteration of every step)
        if coloring is None:  # one column, in place; the inverse at the last one
            step = fd_steps(x)[ci]
            Fp = F(x + jnp.where(building, step, 0.0) * eye[ci])
            column = jnp.where(building, (Fp - c["F0"]) / step, c["Jinv"][:, ci])
            Jinv = _at_most_once(finished, _inverse, c["Jinv"].at[:, ci].set(column))
        else:  # a group's difference, in place; at the last, the matrix and its inverse
            Fp = F(x + jnp.where(building, grouped_steps(x, ci, coloring), 0.0))
            diffs = c["diffs"].at[:, ci].set(jnp.where(building, Fp - c["F0"], c["diffs"][:, ci]))

            def build(_):
                J = grouped_matrix(x, diffs, coloring)
                if coloring.border_rows.size:
                    J = border_rows(F, x, J, coloring)
                return _inverse(J)

            Jinv = _at_most_once(finished, build, c["Jinv"])
        # a Newton update: with F at the iterate (kept while the columns were built); while
        # building, dx is not used
        update = finished | ~(building | c["refresh"])
        dx = Jinv @ jnp.where(finished, c["F0"], Fp)
        x_new = x - dx
        size = jnp.max(jnp.abs(dx) / (atol + rtol * jnp.abs(x_new)))
        # a reused matrix whose correction is not smaller than the last one diverges: its
        # correction is not taken (in a strongly nonlinear step, e.g. just after an
        # impulsive start, taking it throws the iterate away faster than fresh matrices
        # bring it back); the matrix is rebuilt at the iterate, which stays
        diverging = update & ~finished & ~(size < c["size_prev"])
        done = update & ~diverging & _converged(size, c["size_prev"], stop_by_rate, c["rate"])
        # a stale matrix that contracts slowly (or diverges) is refreshed
        refresh = jnp.where(
            update, ((size > 0.25 * c["size_prev"]) | diverging) & ~done, c["refresh"] & ~start
        )
        return dict(
            x=jnp.where(update & ~diverging, x_new, x),
            Jinv=Jinv,
            F0=jnp.where(start, Fp, c["F0"]),
            col=jnp.where(start, 0, jnp.where(building & ~finished, col + 1, -1)),
            k=c["k"] + update.astype(c["k"].dtype),
            evals=c["evals"] + 1,
            size_prev=jnp.where(start, jnp.inf, jnp.where(update, size, c["size_prev"])),
            done=done,
            refresh=refresh,
            built=c["built"] | finished,
            rate=_measured(start, update, size, c["size_prev"], c["rate"]),
            **({} if coloring is None else {"diffs": diffs}),
            # the residual at the start x0 (the first evaluation) is NaN or infinite: the
            # model itself is, at this step's time and predicted state
            bad_start=jnp.where(c["evals"] == 0, ~jnp.all(jnp.isfinite(Fp)), c["bad_start"]),
        )

    init = _carry0(
        x0,
        J0inv,
        active,
        stale,
        rate,
        F0=jnp.zeros(N, dtype=x0.dtype),
        col=jnp.asarray(-1),
        # the grouped build's differences F(x + steps of group k) - F(x), column k
        **({} if coloring is None else {"diffs": jnp.zeros((N, n_build), dtype=x0.dtype)}),
    )
    return _outcome(_packed.while_loop(cond, body, init))


# a rate measured before is used as max(rate, _PRIOR_FLOOR) ** _PRIOR_POWER, Hairer &
# Wanner's (RADAU5's) caution: 1e-4 counts as 6.3e-4, and a rate of 0 as 1.6e-13
_PRIOR_FLOOR, _PRIOR_POWER = 1e-16, 0.8


def _converged(size, size_prev, stop_by_rate, prior):
    """Newton's stop: the correction's scaled size is below 1, or, contracting linearly at
    the rate of the last two corrections (same matrix; at the first, the `prior` rate
    measured with it before, made more cautious), the error it leaves is (or the size is
    not finite: a failure, which the caller sees in x)."""
    cautious = jnp.maximum(prior, _PRIOR_FLOOR) ** _PRIOR_POWER
    rate = jnp.where(jnp.isfinite(size_prev), size / size_prev, cautious)
    left = size * rate / jnp.where(rate < 1.0, 1.0 - rate, 1.0)
    by_rate = stop_by_rate & jnp.isfinite(rate) & (rate < 1.0) & (left < 1.0)
    return (size < 1.0) | by_rate | ~jnp.isfinite(size)


def _measured(new_matrix, update, size, size_prev, rate):
    """The contraction rate of the matrix after an iteration: unknown (inf) for a new
    one, the ratio of the last two corrections where both came from it, else as was."""
    rate = jnp.where(update & jnp.isfinite(size_prev), size / size_prev, rate)
    return jnp.where(new_matrix, jnp.inf, rate)


def _carry0(x0, J0inv, active, stale, rate, **extra):
    """The loop's first carry: no update yet, the matrix to build if `stale` (None: if
    J0inv is not all finite), its contraction `rate` (None: unknown)."""
    stale = ~jnp.all(jnp.isfinite(J0inv)) if stale is None else jnp.asarray(stale)
    rate = jnp.asarray(jnp.inf if rate is None else rate, dtype=x0.dtype)
    return dict(
        x=x0,
        Jinv=J0inv,
        k=jnp.asarray(0),
        evals=jnp.asarray(0),
        size_prev=jnp.asarray(jnp.inf, dtype=x0.dtype),
        done=~jnp.asarray(active),
        refresh=stale,
        built=jnp.asarray(False),
        bad_start=jnp.asarray(False),
        rate=jnp.where(stale, jnp.inf, rate),
        **extra,
    )


def _outcome(out):
    """(x, Jinv, converged, residual evaluations, non-finite start, built, rate) of the
    final carry."""
    x = out["x"]
    ok = out["done"] & jnp.all(jnp.isfinite(x))
    return x, out["Jinv"], ok, out["evals"], out["bad_start"] & ~ok, out["built"], out["rate"]


def _newton_batched(F, x0, J0inv, *, atol, rtol, max_steps, active, stop_by_rate, stale, rate):
    """:func:`newton` with the matrix built in one iteration from the vmapped residual.
    Every iteration evaluates F at the iterate and takes a Newton update; where the matrix
    is to be refreshed, it is first rebuilt at the iterate (N more evaluations, counted).
    The tests of convergence, divergence and refresh are :func:`newton`'s."""
    N = x0.shape[0]

    def cond(c):
        return (~c["done"]) & (c["k"] < max_steps)

    def body(c):
        x, fresh = c["x"], c["refresh"]
        Fx = F(x)

        def build(_):
            steps = fd_steps(x)
            Fs = jax.vmap(F)(x[None, :] + jnp.diag(steps))
            return jnp.linalg.inv(((Fs - Fx[None, :]) / steps[:, None]).T)

        # not a lax.cond: under jax.vmap a cond would build every member's matrix at every
        # iteration
        Jinv = _at_most_once(fresh, build, c["Jinv"])
        dx = Jinv @ Fx
        x_new = x - dx
        size = jnp.max(jnp.abs(dx) / (atol + rtol * jnp.abs(x_new)))
        size_prev = jnp.where(fresh, jnp.inf, c["size_prev"])
        diverging = ~fresh & ~(size < size_prev)
        prior = jnp.where(fresh, jnp.inf, c["rate"])
        done = ~diverging & _converged(size, size_prev, stop_by_rate, prior)
        return dict(
            x=jnp.where(diverging, x, x_new),
            Jinv=Jinv,
            k=c["k"] + 1,
            evals=c["evals"] + 1 + jnp.where(fresh, N, 0),
            size_prev=size,
            done=done,
            refresh=((size > 0.25 * size_prev) | diverging) & ~done,
            built=c["built"] | fresh,
            rate=_measured(fresh, True, size, size_prev, prior),
            bad_start=jnp.where(c["evals"] == 0, ~jnp.all(jnp.isfinite(Fx)), c["bad_start"]),
        )

    return _outcome(_packed.while_loop(cond, body, _carry0(x0, J0inv, active, stale, rate)))


def _inverse(J):
    """J^-1, laid out row-major: LAPACK leaves it column-major, and XLA, whose product with
    a vector wants it row-major, would copy it there in every Newton iteration instead of
    once here (a flattening behind an optimisation barrier, which it cannot fold away)."""
    flat = jax.lax.optimization_barrier(jnp.linalg.inv(J).reshape(-1))
    return flat.reshape(J.shape)


def _at_most_once(pred, f, M):
    """f(M) where `pred`, else M, as a while loop of at most one pass: its carry is
    updated in place, where a lax.cond or a select would copy the N x N matrix that it
    passes through (under jax.vmap, each member's where its own `pred`)."""
    return jax.lax.while_loop(lambda s: s[1], lambda s: (f(s[0]), s[1] & False), (M, pred))[0]


def grouped_steps(x, color, coloring):
    """The displacement of one grouped difference (:mod:`jflex.solvers.sparsity`): the
    forward-difference step on every coordinate of `color`, zero elsewhere."""
    return jnp.where(jnp.asarray(coloring.colors) == color, fd_steps(x), 0.0)


def grouped_matrix(x, diffs, coloring):
    """The matrix of the grouped differences (:func:`grouped_steps`): column j from the
    difference of its colour, ``diffs[:, color_j]`` (N, n_colors) divided by its step, on
    the rows it can reach (all rows for a border column, its own and the neighbouring
    nodes of its body for an interior one), zero elsewhere. The border rows are
    :func:`border_rows`'."""
    colors = np.asarray(coloring.colors)
    body, node = np.asarray(coloring.body), np.asarray(coloring.node)
    reach = (body[None, :] < 0) | (
        (body[:, None] == body[None, :]) & (np.abs(node[:, None] - node[None, :]) <= 1)
    )
    return jnp.where(reach, diffs[:, colors] / fd_steps(x)[None, :], 0.0)


def border_rows(F, x, J, coloring):
    """J with its border rows (:mod:`jflex.solvers.sparsity`) replaced by the exact rows
    of dF/dx at x, from vector-Jacobian products."""
    rows = np.asarray(coloring.border_rows)
    _, vjp = jax.vjp(F, x)
    E = jnp.eye(x.shape[0], dtype=x.dtype)[rows]
    return J.at[rows].set(jax.vmap(lambda e: vjp(e)[0])(E))
