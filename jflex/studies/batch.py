"""Batched studies: one compiled simulation mapped over a batch of parameter sets, on one
device (``jax.vmap``) or sharded over all devices (``jax.sharding``).

The batch axis is the leading axis of every leaf of the parameter pytree. Sharding splits
it over a 1-d device mesh (``NamedSharding(Mesh(devices, ("batch",)), P("batch"))``):
each device integrates its own members, with no communication (the adaptive steps of
different members differ: under ``vmap`` a batch on one device takes as many steps as its
slowest member, so a sharded batch also balances better).

Several hosts: start every process with :func:`jax.distributed.initialize` (its
coordinator address, process count and id, or the cluster's environment) before any other
JAX call; :func:`jax.devices` then lists the devices of all hosts, every process calls
:func:`sharded_map` with the same batch, each computes its own shards, and the result is
gathered to every process (an allgather; CPUs use gloo, jax 0.10's
``jax_cpu_collectives_implementation`` default). Tested with 2 processes on one machine,
one CPU device each (tests/studies/test_distributed.py): the gathered batch equals a
single-process ``jax.vmap`` to round-off.

One CPU split into one device per core (``jax.config.update("jax_num_cpu_devices", n)``
before JAX starts, or ``XLA_FLAGS=--xla_force_host_platform_device_count=n``) is how a batch
uses the cores, since jflex runs XLA's kernels on one thread (:mod:`jflex._threads`): a
256-member spin-up batch over 2 devices on 2 cores took 9.7 ms a variant against 15.6 ms
as one ``vmap`` (benchmarks/RESULTS.md). Run single trajectories in a process of one
device: there, a 3-element run took up to 1.7x longer beside a second device. Before
:mod:`jflex._lapack`, such a batch stalled, idle, inside XLA (both pool threads waiting in
jaxlib's batched LAPACK triangular solves); with it the 256 members finish.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P
from jaxtyping import PyTree


def batch_size(batch: PyTree) -> int:
    """The common leading dimension of all leaves of `batch`."""
    sizes = {int(np.shape(x)[0]) for x in jax.tree.leaves(batch)}
    if len(sizes) != 1:
        raise ValueError(f"batch leaves have different leading sizes {sorted(sizes)}")
    return sizes.pop()


def stack(members: list[PyTree]) -> PyTree:
    """A batch (leading axis) from a list of parameter pytrees of one structure."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x, dtype=float) for x in xs]), *members)


@functools.lru_cache(maxsize=16)
def _cached_mapped(f, sharding):
    return jax.jit(jax.vmap(f), out_shardings=sharding)


def _mapped(f, sharding):
    """The jitted vmap of `f`, kept for the next call with the same f (no retrace)."""
    try:
        return _cached_mapped(f, sharding)
    except TypeError:  # an unhashable callable
        return jax.jit(jax.vmap(f), out_shardings=sharding)


def sharded_map(
    f: Callable[[PyTree], PyTree], batch: PyTree, devices: list | None = None
) -> PyTree:
    """``jax.vmap(f)(batch)``, the batch split over `devices` (default: all devices of
    all processes, :func:`jax.devices`).

    The batch is padded to a multiple of the device count by repeating its last member
    (results of the padding are dropped), placed with
    ``NamedSharding(mesh, P("batch"))`` and mapped by one jitted ``vmap``. Returns host
    (numpy) arrays of the full batch in every process: when `devices` span several
    processes, every one of them must call this with the same `f` and batch (the results
    are allgathered); over one process's own devices no other process takes part.
    """
    devices = list(jax.devices() if devices is None else devices)
    n, nd = batch_size(batch), len(devices)
    pad = (-n) % nd
    host = jax.tree.map(
        lambda x: np.concatenate([np.asarray(x), np.repeat(np.asarray(x)[-1:], pad, 0)]), batch
    )
    mesh = Mesh(np.asarray(devices), ("batch",))
    sharding = NamedSharding(mesh, P("batch"))
    # every process supplies the shards of its own devices (the batch is the same everywhere)
    placed = jax.tree.map(
        lambda x: jax.make_array_from_callback(x.shape, sharding, lambda idx, x=x: x[idx]), host
    )
    out = _mapped(f, sharding)(placed)
    return jax.tree.map(lambda x: _gathered(x)[:n], out)


def _gathered(x: jax.Array) -> np.ndarray:
    """The whole of `x` as a numpy array in this process. Shards on other processes'
    devices come by an allgather, a collective that every process of the mesh joins (all
    of them call :func:`sharded_map`); an array on this process's devices alone (one
    process, or `devices` of this process only) is copied without any communication."""
    if x.is_fully_addressable:
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))
