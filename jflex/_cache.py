"""JAX's persistent compilation cache for jflex: a second process with the same model
structure loads the compiled `simulate` from disk instead of compiling it again.

The switches (``JFLEX_NO_CACHE``, ``JFLEX_CACHE_DIR``, :func:`jflex.enable_compilation_cache`,
:func:`jflex.disable_compilation_cache`) and their reasons are in :mod:`jflex.settings`;
this module holds the JAX configuration they set. Entries are keyed by the compiled
program, JAX/XLA version and device, so a stale entry is never used, and deleting the
directory is always safe.
"""

from __future__ import annotations

import contextlib
import importlib.util
from collections.abc import Iterator
from pathlib import Path

import jax

from . import _internals

# Programs compiling faster than this are not written: loading costs a file read, while
# jflex's own programs (simulate, static solves, accessors) compile for longer.
MIN_COMPILE_TIME_S = 0.2
# With the `filelock` package (a jflex dependency) the cache is an LRU directory bounded to
# this size, written under a lock (safe for concurrent processes); JAX refuses the bound
# without it, and then the directory is unbounded: delete it at will.
MAX_SIZE_BYTES = 2 * 1024**3


def _reset() -> None:
    # JAX decides once per process whether the cache is in use; make it decide again
    from jax.experimental.compilation_cache import compilation_cache as cc

    cc.reset_cache()


def turn_on(directory: Path) -> Path:
    """Point JAX's persistent compilation cache at `directory` (created) and enable it."""
    directory.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    if importlib.util.find_spec("filelock") is not None:  # JAX needs it for the LRU bound
        jax.config.update("jax_compilation_cache_max_size", MAX_SIZE_BYTES)
    _reset()
    return directory


def turn_off() -> None:
    """Disable JAX's persistent compilation cache for the rest of the process."""
    jax.config.update("jax_enable_compilation_cache", False)
    _reset()


def in_use() -> Path | None:
    """The directory JAX's persistent cache uses now (None when it is off)."""
    d = jax.config.jax_compilation_cache_dir
    return Path(d) if d and jax.config.jax_enable_compilation_cache else None


@contextlib.contextmanager
def no_runtime_checks_in_trace() -> Iterator[None]:
    """Trace diffrax without its runtime re-checks of the save times.

    ``diffrax.diffeqsolve`` re-validates ``SaveAt(ts=...)`` at run time with
    ``equinox.error_if``, which compiles to host callbacks, and JAX never writes a program
    with host callbacks to the persistent cache. jflex validates its save times in Python
    before tracing (sorted, within [t0, t1], clipped to each segment), so the checks cannot
    fire; equinox's "nan" mode emits no callback. Only affects code traced inside the block.
    Where equinox's internal has moved (:func:`jflex._internals.equinox_errors_as_nan`) it
    warns once and keeps equinox's checks (the program is then not cached).
    """
    missing = _internals.equinox_errors_patchable()
    if missing is not None:
        _internals.warn(missing)
        yield
        return
    with _internals.equinox_errors_as_nan():
        yield
