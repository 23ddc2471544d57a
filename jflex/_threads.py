"""One XLA CPU thread for jflex's programs: ``PJRT_NPROC=1``.

XLA's CPU client runs the kernels of a program on an intra-op thread pool of one thread
per core, and its thunk executor hands independent kernels to other threads of that pool.
jflex's time loops are hundreds of small kernels a step (a few microseconds each, or
less), where handing one to another thread costs more than the kernel, and on 2 cores a
process sometimes ran its kernels at half speed throughout (1 in 6). With a pool of one
thread, a 50-element spin-up runs in 0.25 s instead of 0.30-0.37 s, steadily, ``jax.grad``
of a trajectory loss costs the same in every process, a 256-member ``vmap`` batch no more
than with two threads, and compilation is as fast (benchmarks/RESULTS.md, "One XLA
thread"). Batches use the cores as devices instead: one CPU device per core
(``jax.config.update("jax_num_cpu_devices", n)`` before JAX starts, or
``XLA_FLAGS=--xla_force_host_platform_device_count=n``) and
:func:`jflex.studies.sharded_map`, whose members do not share kernels.

:func:`install` sets ``PJRT_NPROC=1`` (the pool size that XLA's CPU client reads, as it
reads Google's ``NPROC``, when JAX starts its backend: the first computation, or
``jax.devices()``), so it acts only where jflex is imported before that. It leaves the
environment alone where ``PJRT_NPROC`` or ``NPROC`` is already set (the user's choice), and
where ``JFLEX_XLA_THREAD_POOL=1`` asks for XLA's own pool (:mod:`jflex.settings`), which
also drops the value that jflex set in a parent process (marked by :data:`ADDED`).
"""

from __future__ import annotations

import os

from . import _internals

NAME = "PJRT_NPROC"
VALUE = "1"
# set in the environment when jflex set NAME: a child process tells jflex's value from
# the user's
ADDED = "JFLEX_PJRT_NPROC_ADDED"

# What install() did: "one thread" (set), or why XLA's pool stays
state = "not installed"


def install(keep_xla_default: bool = False) -> str:
    """Set ``PJRT_NPROC=1`` where it can act (see the module docstring), or with
    `keep_xla_default` drop the one that jflex set in a parent process; returns and
    records in :data:`state` what was done."""
    global state
    ours = os.environ.get(ADDED) == VALUE and os.environ.get(NAME) == VALUE
    users = [] if ours else [k for k in (NAME, "NPROC") if k in os.environ]
    started = _started()
    if isinstance(started, str):
        state = started
    elif users:
        state = f"{users[0]}={os.environ[users[0]]}'s"
    elif keep_xla_default and ours and started:
        state = "one thread (JAX's backend was started before jflex could drop PJRT_NPROC)"
    elif keep_xla_default:
        if ours:  # a parent jflex set it: drop exactly that
            del os.environ[NAME], os.environ[ADDED]
        state = "XLA's (JFLEX_XLA_THREAD_POOL=1)"
    elif ours:
        state = "one thread"  # set here before, or by a parent process
    elif started:
        state = "XLA's (JAX's backend was started before jflex was imported)"
    else:
        os.environ[NAME] = VALUE
        os.environ[ADDED] = VALUE
        state = "one thread"
    return state


def _started() -> bool | str:
    """Whether JAX's backend has started, or why XLA's pool stays when jax cannot say."""
    try:
        return _internals.backends_started()
    except _internals.MissingInternal as e:
        _internals.warn(e)
        return f"XLA's ({e})"
