"""A workaround for a deadlock in jaxlib 0.10's batched LAPACK kernels on CPU.

jaxlib lowers a batched triangular solve (``lax.linalg.triangular_solve`` with batch
dimensions, as every vmapped LU or Cholesky solve makes) to LAPACK ``trsm`` spread over the
intra-op thread pool by ``ParallelBatchMap``, which blocks the calling pool thread until its
sub-tasks finish. When as many such solves run at once as the pool has threads (2 on a
2-core machine: e.g. vmapped Newton solves of a Campbell diagram over 6 speeds), every
thread waits on tasks no thread is left to run and the call never returns (seen with gdb:
both workers in ``jax::ParallelBatchMap`` -> ``BlockingCounter::Wait``).

:func:`install` routes batched triangular solves on CPU to XLA's own ``TriangularSolve``
(expanded to loops by the compiler, no custom call); unbatched ones keep LAPACK. Results
agree to round-off. ``import jflex`` installs it; set ``JFLEX_LAPACK_BATCHED=1`` to keep
jaxlib's lowering.
"""

from __future__ import annotations

import os

_installed = False


def install() -> None:
    """Register the CPU lowering of ``triangular_solve`` described above (idempotent)."""
    global _installed
    if _installed or os.environ.get("JFLEX_LAPACK_BATCHED", "0") not in ("", "0"):
        return
    try:
        from jax._src.interpreters import mlir
        from jax._src.lax import linalg
    except ImportError:  # JAX reorganised its internals: keep its lowering
        return
    generic = getattr(linalg, "_triangular_solve_lowering", None)
    lapack = getattr(linalg, "_triangular_solve_cpu_lower", None)
    primitive = getattr(linalg, "triangular_solve_p", None)
    if generic is None or lapack is None or primitive is None:
        return

    def lowering(ctx, a, b, **params):
        if len(ctx.avals_in[0].shape) > 2:
            return generic(ctx, a, b, **params)
        return lapack(ctx, a, b, **params)

    mlir.register_lowering(primitive, lowering, platform="cpu")
    _installed = True
