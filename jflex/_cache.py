"""JAX's persistent compilation cache for jflex: a second process with the same model
structure loads the compiled `simulate` from disk instead of compiling it again.

On by default (``import jflex`` calls :func:`enable_compilation_cache`). Control it with
environment variables set before the import:

- ``JFLEX_NO_CACHE=1``: leave the cache off (jflex changes no JAX cache setting).
- ``JFLEX_CACHE_DIR=/some/dir``: put it there (default ``$XDG_CACHE_HOME/jflex/jax``, i.e.
  ``~/.cache/jflex/jax``).

If JAX's own ``jax_compilation_cache_dir`` is already set (e.g. by ``JAX_COMPILATION_CACHE_DIR``)
jflex keeps it. At run time use :func:`enable_compilation_cache` (another directory) or
:func:`disable_compilation_cache`; entries are keyed by the compiled program, JAX/XLA version
and device, so a stale entry is never used, and deleting the directory is always safe.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
from pathlib import Path

import jax

# Programs compiling faster than this are not written: loading costs a file read, and
# jflex's own programs (simulate, static solves, accessors) take 0.3 s to minutes.
MIN_COMPILE_TIME_S = 0.2
# With the `filelock` package (a jflex dependency) the cache is an LRU directory bounded to
# this size, written under a lock (safe for concurrent processes); JAX refuses the bound
# without it, and then the directory is unbounded: delete it at will.
MAX_SIZE_BYTES = 2 * 1024**3


def default_cache_dir() -> Path:
    """``$JFLEX_CACHE_DIR``, else ``$XDG_CACHE_HOME/jflex/jax`` (``~/.cache/jflex/jax``)."""
    env = os.environ.get("JFLEX_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jflex" / "jax"


def _reset() -> None:
    # JAX decides once per process whether the cache is in use; make it decide again
    from jax.experimental.compilation_cache import compilation_cache as cc

    cc.reset_cache()


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path:
    """Turn JAX's persistent compilation cache on, in `path` (default
    :func:`default_cache_dir`); returns the directory used."""
    d = Path(path).expanduser() if path is not None else default_cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(d))
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    if importlib.util.find_spec("filelock") is not None:  # JAX needs it for the LRU bound
        jax.config.update("jax_compilation_cache_max_size", MAX_SIZE_BYTES)
    _reset()
    return d


def disable_compilation_cache() -> None:
    """Turn the persistent compilation cache off for the rest of the process."""
    jax.config.update("jax_enable_compilation_cache", False)
    _reset()


def _enable_at_import() -> None:
    """What ``import jflex`` does: honour JFLEX_NO_CACHE and a JAX cache dir already set;
    never fail the import (a read-only home only loses the cache)."""
    if os.environ.get("JFLEX_NO_CACHE", "0") not in ("", "0"):
        return
    if jax.config.jax_compilation_cache_dir and "JFLEX_CACHE_DIR" not in os.environ:
        return
    try:
        enable_compilation_cache()
    except OSError:
        pass


@contextlib.contextmanager
def no_runtime_checks_in_trace():
    """Trace diffrax without its runtime re-checks of the save times.

    ``diffrax.diffeqsolve`` re-validates ``SaveAt(ts=...)`` at run time with
    ``equinox.error_if``, which compiles to host callbacks, and JAX never writes a program
    with host callbacks to the persistent cache. jflex validates its save times in Python
    before tracing (sorted, within [t0, t1], clipped to each segment), so the checks cannot
    fire; equinox's "nan" mode emits no callback. Only affects code traced inside the block.
    """
    import equinox._errors as errors

    old = getattr(errors, "EQX_ON_ERROR", None)
    if old is None:  # equinox changed its internals: keep its behaviour, lose the cache
        yield
        return
    errors.EQX_ON_ERROR = "nan"
    try:
        yield
    finally:
        errors.EQX_ON_ERROR = old
