"""One XLA CPU thread for jflex's programs: ``PJRT_NPROC=1``.

XLA's CPU client runs the kernels of a program on an intra-op thread pool of one thread
per core, and its thunk executor hands independent kernels to other threads of that pool.
jflex's time loops are hundreds of small kernels a step (tens of nanoseconds each),
where handing one to another thread costs more than the kernel, and on 2 cores a process
sometimes ran its kernels at half speed throughout (1 in 6). Measured on 2 cores (up to
50 elements), with a pool of one thread a 50-element spin-up runs in 0.25 s instead of
0.30-0.35 s, steadily, ``jax.grad`` of a trajectory loss costs the same in every process,
and compilation is as fast; but an unsharded 256-member ``vmap`` batch runs up to 20 %
slower (15.7 ms a variant against 12.8-16.1 ms) and ``jax.jacfwd`` with 4 tangents 25 %
slower (benchmarks/RESULTS.md, "One XLA thread"). The setting is the whole process's, any
JAX work in it included. Batches use the cores as devices instead: one CPU device per core
(``jax.config.update("jax_num_cpu_devices", n)`` before JAX starts, or
``XLA_FLAGS=--xla_force_host_platform_device_count=n``) and
:func:`jflex.studies.sharded_map`, whose members do not share kernels.

:func:`install` sets ``PJRT_NPROC=1`` (the pool size that XLA's CPU client reads, as it
reads Google's ``NPROC``, when JAX starts its backend: the first computation, or
``jax.devices()``), so it acts only where jflex is imported before that. It leaves the
environment alone where ``PJRT_NPROC`` or ``NPROC`` is already set (the user's choice: a
value that jflex set in a parent process, marked by :data:`ADDED`, is dropped beside a
user's ``NPROC``, which XLA would read after it), and where ``JFLEX_XLA_THREAD_POOL=1`` asks
for XLA's own pool (:mod:`jflex.settings`), which also drops the parent's value.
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
    users = [k for k in (NAME, "NPROC") if k in os.environ and not (ours and k == NAME)]
    started = _internals.backends_started_or_why()
    if isinstance(started, str):
        state = started
    elif users:
        if ours and not started:  # a parent's value would hide the user's NPROC from XLA
            del os.environ[NAME], os.environ[ADDED]
        state = f"XLA's, sized by the user's {users[0]}={os.environ[users[0]]!r}"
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
