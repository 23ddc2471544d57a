"""A workaround for a deadlock in jaxlib 0.10's batched LAPACK kernels on CPU.

jaxlib 0.10.0 to 0.11.0 (jax commit bfd9e1fb, "Add support for parallelizing lapack
invocations on the batch dimension"; the SVD kernel since 0.9.1) spread every batched LAPACK
custom call (``trsm``, ``getrf``, ``potrf``, ``geqrf``/``geqp3``/``orgqr``/``ormqr``,
``gesdd``/``gesvd``, ``syevd``/``heevd``, ``geev``, ``gees``, ``gehrd``, ``sytrd``,
``gtsv``) over XLA's intra-op thread pool by ``ParallelBatchMap``, which blocks the calling
pool thread until its sub-tasks finish. When as many such calls run at once as the pool has
threads (2 on a 2-core machine: e.g. the vmapped Newton and Cholesky solves of a Campbell
diagram over 6 or 7 speeds), every thread waits on tasks no thread is left to run and the
call never returns (seen with gdb: workers in ``lapack_dgetrf_ffi`` or ``trsm`` ->
``jax::ParallelBatchMap`` -> ``BlockingCounter::Wait``). A call with a batch of one, or with
too little work to split, runs inline and is safe. Upstream turned the fan-out off in
open-source builds after 0.11.0 (jax commit 85999240, 2026-07-21, "Don't try to parallelize
LAPACK kernels in opensource builds", for jax issue #36927, a slowdown of batched
``jnp.linalg.solve`` since 0.10.0).

:func:`install` replaces the CPU lowering of each linear-algebra primitive whose operands
carry batch dimensions by a loop (``lax.map``) over the batch of the same primitive without
them, which lowers to jaxlib's LAPACK call with a batch of one, run inline. Unbatched calls
keep jaxlib's lowering. Each member's result is that of its unbatched call. (XLA's own
``TriangularSolve``, used here for batched triangular solves before, costs more than the
loop from n = 32 up.) ``import jflex`` installs it where the installed jaxlib has the
fan-out (:func:`jflex._internals.lapack_fan_out`); set ``JFLEX_LAPACK_BATCHED=1`` to keep
jaxlib's lowering (:mod:`jflex.settings`). The registry it changes is private to JAX; every
access goes through :mod:`jflex._internals`, and where it is missing jaxlib's lowering stays
in place with an :class:`~jflex._internals.InternalsWarning`.
"""

from __future__ import annotations

import math

from jax import lax

from . import _internals

# What install() did: "looped" (installed), "not installed", or why not
state = "not installed"

# Primitives of jax._src.lax.linalg lowered to batched LAPACK custom calls on CPU (jax
# 0.10.2), with the rank of the core (unbatched) form of their first operand.
_LOOPED = {
    "lu_p": 2,
    "cholesky_p": 2,
    "eigh_p": 2,
    "eig_p": 2,
    "svd_p": 2,
    "geqrf_p": 2,
    "geqp3_p": 2,
    "householder_product_p": 2,
    "ormqr_p": 2,
    "schur_p": 2,
    "hessenberg_p": 2,
    "tridiagonal_p": 2,
    "tridiagonal_solve_p": 1,
    "triangular_solve_p": 2,
}


def _batch_shape(ctx, core_rank):
    shape = ctx.avals_in[0].shape
    return tuple(shape[: len(shape) - core_rank])


def _looped_lowering(primitive, lapack, core_rank):
    """A CPU lowering of ``primitive`` that loops over the batch, calling ``lapack`` (jaxlib's
    rule) on each member, and ``lapack`` itself where there is no batch to split."""

    def member_loop(*args, **params):
        batch = args[0].shape[: args[0].ndim - core_rank]
        size = math.prod(batch)
        flat = [x.reshape((size,) + x.shape[len(batch) :]) for x in args]
        out = lax.map(lambda xs: primitive.bind(*xs, **params), flat)
        outs = out if primitive.multiple_results else [out]
        outs = [y.reshape(batch + y.shape[1:]) for y in outs]
        return outs if primitive.multiple_results else outs[0]

    looped = _internals.lower_fun(member_loop, multiple_results=primitive.multiple_results)

    def lowering(ctx, *args, **params):
        if math.prod(_batch_shape(ctx, core_rank)) <= 1:
            return lapack(ctx, *args, **params)
        return looped(ctx, *args, **params)

    lowering.jflex_looped = True  # marks jflex's rule (tests, settings.describe)
    return lowering


def install(jaxlib_version: str | None = None) -> str:
    """Register the CPU lowerings described above where `jaxlib_version` (default: the
    installed one) needs them; idempotent. Returns :data:`state`: ``"looped"``, or why
    jaxlib's lowering stays (a missing internal also warns; a primitive missing from JAX
    keeps jaxlib's lowering, the others are looped)."""
    global state
    if state == "looped":
        return state
    if not _internals.lapack_fan_out(jaxlib_version):
        version = jaxlib_version or _internals.installed_version("jaxlib")
        state = f"jaxlib's (not needed: jaxlib {version} runs batched LAPACK calls inline)"
        return state
    try:
        found = _internals.cpu_linalg_lowerings(_LOOPED)
    except _internals.MissingInternal as e:
        _internals.warn(e)
        state = f"jaxlib's (unavailable: {e})"
        return state
    rules = {
        primitive: _looped_lowering(primitive, rule, _LOOPED[name])
        for name, (primitive, rule) in found.items()
    }
    for primitive, rule in rules.items():
        _internals.register_cpu_lowering(primitive, rule)
    state = "looped"
    return state
