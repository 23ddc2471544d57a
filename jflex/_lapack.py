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
loop from n = 32 up.) ``import jflex`` installs it; set ``JFLEX_LAPACK_BATCHED=1`` to keep
jaxlib's lowering. It reaches into JAX's private lowering registry
(``jax._src.interpreters.mlir``, ``jax._src.lax.linalg``, as of jax 0.10.2) and leaves
jaxlib's lowering in place where those names are missing.
"""

from __future__ import annotations

import math
import os

_installed = False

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


def _looped_lowering(primitive, lapack, core_rank, lax, mlir):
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

    looped = mlir.lower_fun(member_loop, multiple_results=primitive.multiple_results)

    def lowering(ctx, *args, **params):
        if math.prod(_batch_shape(ctx, core_rank)) <= 1:
            return lapack(ctx, *args, **params)
        return looped(ctx, *args, **params)

    return lowering


def install() -> None:
    """Register the CPU lowerings described above (idempotent)."""
    global _installed
    if _installed or os.environ.get("JFLEX_LAPACK_BATCHED", "0") not in ("", "0"):
        return
    try:
        from jax import lax
        from jax._src.interpreters import mlir
        from jax._src.lax import linalg

        registry = mlir._platform_specific_lowerings["cpu"]
    except (ImportError, AttributeError, KeyError):  # JAX reorganised its internals
        return
    rules = {}
    for name, core_rank in _LOOPED.items():
        primitive = getattr(linalg, name, None)
        entry = registry.get(primitive) if primitive is not None else None
        if entry is not None and callable(getattr(entry, "rule", None)):
            rules[primitive] = _looped_lowering(primitive, entry.rule, core_rank, lax, mlir)
    for primitive, rule in rules.items():
        mlir.register_lowering(primitive, rule, platform="cpu")
    _installed = True
