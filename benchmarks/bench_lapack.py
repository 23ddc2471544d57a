"""What jflex._lapack's batched lowerings cost against jaxlib's batched LAPACK calls (CPU).

    python benchmarks/bench_lapack.py [--repeats 7] [--skip-campbell]

Runs the cases in fresh processes, with the jflex lowerings (default) and with
``JFLEX_LAPACK_BATCHED=1`` (jaxlib's own), with the compilation cache off, and prints per
case the median time of one call of each and their ratio: a vmapped LU solve
(``jnp.linalg.solve``), a vmapped Cholesky solve and a vmapped triangular solve at the
sizes jflex uses (n = 20 to 130, batch 8 to 256), and a Campbell diagram of a 10-element
beam over 4 speeds (first call with its compilation, then one call). jaxlib's path can
deadlock on a 2-core machine even here (at random; see tests/test_lapack.py for a case that
always does): a case silent for ``--limit`` seconds is reported as hung and the next
process goes on after it.
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import subprocess
import sys
import time

SIZES = [(n, b) for n in (20, 40, 60, 130) for b in (8, 64, 256)]


def _median(f, *args, repeats):
    import jax
    import numpy as np

    jax.block_until_ready(f(*args))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def _cases(campbell):
    names = []
    for n, b in SIZES:
        names += [
            f"{kind} n={n} batch={b}" for kind in ("LU solve", "Cholesky solve", "triangular solve")
        ]
    if campbell:
        names += ["Campbell, 4 speeds, first call (compile)", "Campbell, 4 speeds, one call"]
    return names


def _measure(repeats, campbell, start):
    """Print one JSON line per case from case number `start` on, as each finishes."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jflex  # noqa: F401  (installs the lowerings unless JFLEX_LAPACK_BATCHED=1)

    rng = np.random.default_rng(0)
    lu = jax.jit(jax.vmap(jnp.linalg.solve))
    cho = jax.jit(
        jax.vmap(lambda a, b: jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), b))
    )
    tri = jax.jit(jax.vmap(lambda a, b: jax.scipy.linalg.solve_triangular(a, b, lower=True)))
    names = _cases(campbell)

    def emit(name, seconds):
        if names.index(name) >= start:
            print(json.dumps({name: seconds}), flush=True)

    for n, b in SIZES:
        if names.index(f"triangular solve n={n} batch={b}") < start:
            continue
        a = rng.normal(size=(b, n, n))
        s = a @ np.swapaxes(a, 1, 2) + n * np.eye(n)
        r = rng.normal(size=(b, n))
        for kind, f, m in (
            ("LU solve", lu, a),
            ("Cholesky solve", cho, s),
            ("triangular solve", tri, np.tril(s)),
        ):
            if names.index(f"{kind} n={n} batch={b}") >= start:
                emit(f"{kind} n={n} batch={b}", _median(f, m, r, repeats=repeats))
    if campbell:
        from jflex.examples import spin_up_beam
        from jflex.studies.linearize import linearize, modes, steady_state

        A = 1e-6
        inertia = A**2 / 12
        E = 1000.0 * A / inertia

        def at(w):
            model = spin_up_beam(
                length=1.0, area=A, density=1000.0, second_moment=inertia, youngs_modulus=E,
                shear_modulus=E / 2.6, omega_s=w, T_s=1.0, n_elements=10, rotary_inertia=False,
            )  # fmt: skip
            q, qd = steady_state(model, 2.0)
            return modes(linearize(model, q, qd, 2.0), 12).frequencies

        f = jax.jit(jax.vmap(at))
        speeds = jnp.arange(0.0, 8.0, 2.0)
        t = time.perf_counter()
        jax.block_until_ready(f(speeds))
        emit("Campbell, 4 speeds, first call (compile)", time.perf_counter() - t)
        emit("Campbell, 4 speeds, one call", _median(f, speeds, repeats=max(1, repeats // 2)))


def _run(label, batched, a):
    """All cases in fresh processes; a case that does not finish within --limit seconds is
    recorded as a hang (None) and the next process goes on after it."""
    env = {**os.environ, "JFLEX_LAPACK_BATCHED": batched, "JFLEX_NO_CACHE": "1"}
    names = _cases(not a.skip_campbell)
    out = {}
    while len(out) < len(names):
        cmd = [sys.executable, __file__, "--child", "--repeats", str(a.repeats)]
        cmd += ["--start", str(len(out))] + (["--skip-campbell"] if a.skip_campbell else [])
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)
        deadline = time.monotonic() + a.limit
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not sel.select(timeout=left):
                proc.kill()
                proc.wait()
                out[names[len(out)]] = None
                print(f"  {label}: {names[len(out) - 1]} did not finish in {a.limit} s", flush=True)
                break
            line = proc.stdout.readline()
            if not line:
                proc.wait()
                if proc.returncode != 0:
                    sys.exit(f"{label} run failed (exit {proc.returncode})")
                break
            out.update(json.loads(line))
            deadline = time.monotonic() + a.limit
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--skip-campbell", action="store_true")
    p.add_argument("--limit", type=float, default=120.0, help="seconds before a case hangs")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--start", type=int, default=0, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child:
        _measure(a.repeats, not a.skip_campbell, a.start)
        return
    results = {
        label: _run(label, batched, a) for label, batched in (("jflex", "0"), ("jaxlib", "1"))
    }
    import jax

    print(f"jax {jax.__version__}, {os.cpu_count()} CPUs; median of {a.repeats} calls [ms]")
    print(f"{'case':45s} {'jflex':>10s} {'jaxlib':>10s} {'ratio':>7s}")
    for case, t in results["jflex"].items():
        ref = results["jaxlib"][case]
        if t is None or ref is None:
            cells = [f"{'hung' if x is None else f'{1e3 * x:.3f}':>10s}" for x in (t, ref)]
            print(f"{case:45s} {cells[0]} {cells[1]} {'-':>7s}")
        else:
            print(f"{case:45s} {1e3 * t:10.3f} {1e3 * ref:10.3f} {t / ref:7.2f}")


if __name__ == "__main__":
    main()
