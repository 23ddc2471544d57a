"""One process of the multi-process sweep of test_distributed.py.

``python distributed_worker.py HOST:PORT NUM_PROCESSES PROCESS_ID OUT.npy`` joins the
cluster whose coordinator process 0 serves at HOST:PORT (one CPU device per process),
runs :func:`jflex.studies.sharded_map` over :func:`batch` and saves the gathered tip
deflections, the whole batch, to OUT.npy. ``python distributed_worker.py - 1 0 OUT.npy``
saves plain ``jax.vmap`` in one process instead: the reference.
"""

import sys
import time

import jax
import numpy as np

T1 = 0.5
TS = np.linspace(0.0, T1, 6)


def batch():
    """5 spin-up speeds: over 2 devices the batch is padded to 6, 3 members a process."""
    return {"omega_s": np.linspace(2.0, 6.0, 5)}


def tip():
    """Tip deflection of a 2-element spin-up beam at TS (generalized-alpha, 2 ms steps)."""
    from jflex import studies
    from jflex.examples import spin_up_beam
    from jflex.solvers import GeneralizedAlpha

    build = studies.parametrize(spin_up_beam, n_elements=2, T_s=2.0)
    return studies.trajectory(
        build, lambda s: s.tip_deflection("beam")[:, 1], T1, ts=TS, solver=GeneralizedAlpha(dt=2e-3)
    )


def main(coordinator: str, num_processes: int, process_id: int, out: str) -> None:
    t0 = time.perf_counter()
    if coordinator != "-":
        jax.config.update("jax_cpu_collectives_implementation", "gloo")  # 0.10's default
        jax.distributed.initialize(
            coordinator_address=coordinator,
            num_processes=num_processes,
            process_id=process_id,
            initialization_timeout=120,
        )
    from jflex import studies

    f = tip()
    if coordinator == "-":
        res = np.asarray(jax.vmap(f)(batch()))
    else:
        assert jax.process_count() == num_processes
        assert len(jax.devices()) == num_processes and len(jax.local_devices()) == 1
        res = studies.sharded_map(f, batch())
        # a map over this process's own devices is no collective: the other processes
        # need not take part (process 0 does not), nothing waits for them
        if process_id == num_processes - 1:
            local = studies.sharded_map(lambda p: 2 * p["omega_s"], batch(), jax.local_devices())
            np.testing.assert_array_equal(local, 2 * batch()["omega_s"])
    np.save(out, res)
    print(f"process {process_id}: {res.shape} in {time.perf_counter() - t0:.1f} s", flush=True)
    if coordinator != "-":
        jax.distributed.shutdown()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
