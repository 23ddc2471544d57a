"""The process-wide settings ``import jflex`` applies, in one place.

Importing jflex calls :func:`apply` once. It changes five things in the process, each for
a reason and each with an environment variable (read at import) that leaves it out:

- **float64** (``jax_enable_x64``); ``JFLEX_FLOAT32=1`` keeps JAX's float32 default. The
  stiff beam models need float64: in float32 the implicit solvers take far more steps or
  hit the step limit.
- **JAX's persistent compilation cache**, in :func:`default_cache_dir`; ``JFLEX_NO_CACHE=1``
  leaves JAX's cache settings alone, ``JFLEX_CACHE_DIR=/path`` moves it. A second process
  with the same model structure (any parameter values) loads the compiled ``simulate`` from
  disk instead of compiling it again. If JAX's own ``jax_compilation_cache_dir`` is already
  set (e.g. by ``JAX_COMPILATION_CACHE_DIR``) and ``JFLEX_CACHE_DIR`` is not, jflex keeps
  JAX's. A directory that cannot be created (a read-only home) only loses the cache. At run
  time use :func:`enable_compilation_cache` / :func:`disable_compilation_cache`.
- **a looped CPU lowering of batched linear algebra** (:mod:`jflex._lapack`);
  ``JFLEX_LAPACK_BATCHED=1`` keeps jaxlib's. jaxlib 0.9.1 to 0.11.0 spread batched LAPACK
  calls over XLA's thread pool in a way that deadlocks under ``vmap`` (e.g. a Campbell
  diagram on 2 cores); jflex lowers them as a loop of unbatched calls instead, with the same
  results. Only installed for those jaxlib versions.
- **XLA CPU's legacy fusion emitters** (``--xla_cpu_use_fusion_emitters=false`` appended to
  ``XLA_FLAGS``, :mod:`jflex._xla_flags`); ``JFLEX_XLA_FUSION_EMITTERS=1`` keeps XLA's
  default. The paper's examples compile 1.5-2x faster with them and run at the same speed.
  Acts only where jflex is imported before JAX's backend starts (the first computation, or
  ``jax.devices()``), and only for the jaxlib versions known to have the flag; an
  ``XLA_FLAGS`` that already names it is left alone. Child processes inherit it.
- **one XLA CPU thread** (``PJRT_NPROC=1``, :mod:`jflex._threads`);
  ``JFLEX_XLA_THREAD_POOL=1`` keeps XLA's pool of one thread per core. jflex's time loops
  are many small kernels, which a second thread slows: on 2 cores a 50-element spin-up
  takes 15-28 % less time, steadily, with one; an unsharded ``vmap`` batch up to 20 % and
  ``jax.jacfwd`` 25 % more (sharded over one CPU device per core,
  :func:`jflex.studies.sharded_map`, a batch uses the cores). Acts, like the flag above,
  only before JAX's backend starts; a ``PJRT_NPROC`` or ``NPROC`` already set is left alone.

While tracing ``simulate`` jflex also sets equinox's run-time error mode to ``"nan"`` (only
inside that trace, :func:`jflex._cache.no_runtime_checks_in_trace`), so that the program has
no host callbacks and the cache can store it. The private JAX/equinox internals behind the
LAPACK lowering, the emitters' check that JAX's backend has not started and the error mode
are all in :mod:`jflex._internals`. :func:`describe` reports what is in effect.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import jax

from . import _cache, _internals, _lapack, _threads, _xla_flags

FLOAT32 = "JFLEX_FLOAT32"
NO_CACHE = "JFLEX_NO_CACHE"
CACHE_DIR = "JFLEX_CACHE_DIR"
LAPACK_BATCHED = "JFLEX_LAPACK_BATCHED"
FUSION_EMITTERS = "JFLEX_XLA_FUSION_EMITTERS"
THREAD_POOL = "JFLEX_XLA_THREAD_POOL"
ENVIRONMENT = (FLOAT32, NO_CACHE, CACHE_DIR, LAPACK_BATCHED, FUSION_EMITTERS, THREAD_POOL)


def _set(name: str) -> bool:
    """A switch is set by any value but empty and ``0``."""
    return os.environ.get(name, "0") not in ("", "0")


def default_cache_dir() -> Path:
    """``$JFLEX_CACHE_DIR``, else ``$XDG_CACHE_HOME/jflex/jax`` (``~/.cache/jflex/jax``)."""
    env = os.environ.get(CACHE_DIR)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jflex" / "jax"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path:
    """Turn JAX's persistent compilation cache on, in `path` (default
    :func:`default_cache_dir`); returns the directory used."""
    d = Path(path).expanduser() if path is not None else default_cache_dir()
    return _cache.turn_on(d)


def disable_compilation_cache() -> None:
    """Turn the persistent compilation cache off for the rest of the process."""
    _cache.turn_off()


def _apply_cache() -> None:
    if _set(NO_CACHE):
        return
    if jax.config.jax_compilation_cache_dir and CACHE_DIR not in os.environ:
        return
    try:
        enable_compilation_cache()
    except OSError:  # never fail the import: a read-only home only loses the cache
        pass


def apply() -> None:
    """What ``import jflex`` does, honouring the environment variables above: XLA's flags
    and thread pool (before anything starts JAX's backend), float64, the batched-LAPACK
    lowering, then the compilation cache. Idempotent."""
    _xla_flags.install(keep_xla_default=_set(FUSION_EMITTERS))
    _threads.install(keep_xla_default=_set(THREAD_POOL))
    if os.environ.get(FLOAT32, "0") != "1":
        jax.config.update("jax_enable_x64", True)
    if not _set(LAPACK_BATCHED):
        _lapack.install()
    else:
        _lapack.state = f"jaxlib's ({LAPACK_BATCHED}=1)"
    _apply_cache()


def describe() -> dict[str, Any]:
    """What is in effect now: ``float64`` (bool), ``compilation_cache`` (directory or None),
    ``lapack_lowering`` (``"looped"`` or why jaxlib's stays), ``fusion_emitters``
    (``"legacy"`` or why XLA's default stays), ``xla_threads`` (``"one thread"`` or why
    XLA's pool stays), ``equinox_errors_in_trace``
    (``"nan"`` or why equinox's checks stay), the jflex ``environment`` variables set, and
    the ``versions`` of jax, jaxlib and equinox."""
    cache = _cache.in_use()
    missing = _internals.equinox_errors_patchable()
    return {
        "float64": bool(jax.config.jax_enable_x64),
        "compilation_cache": str(cache) if cache is not None else None,
        "lapack_lowering": _lapack.state,
        "fusion_emitters": _xla_flags.state,
        "xla_threads": _threads.state,
        "equinox_errors_in_trace": "nan" if missing is None else f"equinox's ({missing})",
        "environment": {k: os.environ[k] for k in ENVIRONMENT if k in os.environ},
        "versions": {p: _internals.installed_version(p) for p in ("jax", "jaxlib", "equinox")},
    }
