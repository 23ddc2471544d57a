"""A real multi-process run: :func:`jflex.studies.sharded_map` with ``jax.distributed`` over
2 processes on this machine (coordinator on 127.0.0.1, one CPU device each, gloo
collectives), each process integrating its own members of a 5-member spin-up batch; the
batch gathered in each process equals a single-process ``jax.vmap`` member by member.

The workers (tests/studies/distributed_worker.py) and the reference run as 3 concurrent
subprocesses, killed if they outlive TIMEOUT; compilation dominates their run time."""

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

WORKER = Path(__file__).with_name("distributed_worker.py")
ROOT = Path(__file__).resolve().parents[2]
TIMEOUT = 300.0  # s for all 3 processes: a wide margin for a loaded 2-core machine


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu", OPENBLAS_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    # one device per process, whatever the caller forces
    flags = env.get("XLA_FLAGS", "").split()
    env["XLA_FLAGS"] = " ".join(f for f in flags if "force_host_platform_device_count" not in f)
    env.pop("JAX_NUM_CPU_DEVICES", None)
    return env


def _start(args: list[str], log: Path) -> subprocess.Popen:
    with open(log, "w") as fh:  # a file, not a pipe: gloo and XLA may log a lot
        return subprocess.Popen(
            [sys.executable, str(WORKER), *args], env=_env(), stdout=fh, stderr=subprocess.STDOUT
        )


def _wait(procs: list[subprocess.Popen], deadline: float) -> bool:
    """Wait for all `procs` until one fails or `deadline` (time.monotonic()) passes, then
    kill the others (SIGKILL: jax.distributed turns SIGTERM into a preemption notice, and
    a peer of a failed process would wait for it). False if the deadline passed."""
    while any(p.poll() is None for p in procs):
        failed = any(p.returncode not in (None, 0) for p in procs)
        if failed or time.monotonic() > deadline:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                p.wait()
            return failed
        time.sleep(0.2)
    return True


def _tail(log: Path, n: int = 2500) -> str:
    text = log.read_text(errors="replace")
    # XLA's fatal-error stack dumps say nothing here: keep the message lines
    lines = [ln for ln in text.splitlines() if not ln.lstrip().startswith("@ ")]
    return f"--- {log.name}:\n" + "\n".join(lines)[-n:]


def test_two_process_sweep_equals_vmap(tmp_path):
    deadline = time.monotonic() + TIMEOUT
    t0 = time.perf_counter()
    ref = _start(["-", "1", "0", str(tmp_path / "ref.npy")], tmp_path / "ref.log")
    for attempt in range(2):  # a second port if another process took the first one
        addr = f"127.0.0.1:{_free_port()}"
        logs = [tmp_path / f"p{i}.{attempt}.log" for i in range(2)]
        outs = [tmp_path / f"p{i}.npy" for i in range(2)]
        workers = [_start([addr, "2", str(i), str(outs[i])], logs[i]) for i in range(2)]
        finished = _wait(workers, deadline)
        clash = "Failed to start RPC server" in logs[0].read_text(errors="replace")
        if not (finished and clash and attempt == 0):
            break
    finished = _wait([ref], deadline) and finished
    elapsed = time.perf_counter() - t0
    report = "\n".join(_tail(p) for p in [*logs, tmp_path / "ref.log"])
    assert finished, f"killed after {TIMEOUT} s\n{report}"
    assert [p.returncode for p in [*workers, ref]] == [0, 0, 0], report

    plain = np.load(tmp_path / "ref.npy")
    assert plain.shape == (5, 6)
    # the members differ (a gather that repeated or dropped a shard would show)
    assert np.all(np.abs(np.diff(plain[:, -1])) > 0.05 * np.max(np.abs(plain)))
    rel = 0.0
    for out in outs:
        gathered = np.load(out)
        assert gathered.shape == plain.shape
        # every member and time; the same program on the same CPU: round-off at most
        np.testing.assert_allclose(gathered, plain, rtol=1e-10, atol=1e-14)
        nz = plain != 0
        rel = max(rel, float(np.max(np.abs(gathered - plain)[nz] / np.abs(plain[nz]))))
    print(f"2 processes + reference in {elapsed:.1f} s, max relative difference {rel:.1e}")
