"""Cost of a generalized-alpha step against the element count (issue 17, goal 2).

    python benchmarks/bench_steps.py [--elements 5 10 20 50] [--t1 2.0] [--dt 0.01]
        [--repeats 5] [--newton-matrix auto|dense|grouped] [--json PATH]

Flexible spin-up beam, 0-t1 s, `jflex.solvers.GeneralizedAlpha(dt=...)` (fixed steps), each
element count in this one process: one call to compile, then --repeats timed runs (medians).
"compile" is that first call's wall time (compile and one run); evals counts every residual
evaluation, the iteration matrix's rebuilds included.
Goal: a step at 50 elements costs <= 12x a step at 5 elements.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402
import numpy as np  # noqa: E402

import jflex  # noqa: E402


def timed(fn):
    t = time.perf_counter()
    out = fn()
    jax.block_until_ready(jax.tree.leaves(out))
    return out, time.perf_counter() - t


def bench(n, t1, dt, repeats, newton_matrix):
    model = jflex.examples.spin_up_beam(n_elements=n)
    solver = jflex.solvers.GeneralizedAlpha(dt=dt, newton_matrix=newton_matrix)
    run = lambda: jflex.simulate(model, t1, solver=solver, n_save=201)
    sol, first = timed(run)
    times = [timed(run)[1] for _ in range(repeats)]
    med = statistics.median(times)
    steps = int(sol.stats["num_steps"])
    evals = int(sol.stats["num_residual_evaluations"])
    return dict(
        elements=n,
        n_coords=int(model.n_coords),
        compile_s=first,
        run_s=med,
        run_min_s=min(times),
        run_max_s=max(times),
        steps=steps,
        evals=evals,
        ms_per_step=1e3 * med / steps,
        ms_per_eval=1e3 * med / evals,
        evals_per_step=evals / steps,
        peak=float(np.min(np.asarray(sol.tip_deflection("beam")[:, 1]))),
    )


def main():
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--elements", type=int, nargs="+", default=[5, 10, 20, 50])
    p.add_argument("--t1", type=float, default=2.0)
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument(
        "--newton-matrix",
        default="auto",
        choices=("auto", "dense", "grouped", "batched"),
        help="how Newton's matrix is built (GeneralizedAlpha newton_matrix)",
    )
    p.add_argument("--json", metavar="PATH", help="write the figures to this JSON file")
    a = p.parse_args()
    print(
        f"Flexible spin-up beam, GeneralizedAlpha dt {a.dt:g} s, newton_matrix "
        f"{a.newton_matrix!r}, 0-{a.t1:g} s, "
        f"median of {a.repeats} runs after the compiling one"
    )
    print(
        f"{'elements':>8} {'N':>5} {'compile [s]':>11} {'run [ms]':>9} {'(min-max)':>17} "
        f"{'steps':>6} {'ms/step':>8} {'evals/step':>10} {'peak [m]':>10}"
    )
    rows = []
    for n in a.elements:
        r = bench(n, a.t1, a.dt, a.repeats, a.newton_matrix)
        rows.append(r)
        span = f"({1e3 * r['run_min_s']:.0f}-{1e3 * r['run_max_s']:.0f})"
        print(
            f"{n:>8} {r['n_coords']:>5} {r['compile_s']:>11.2f} {1e3 * r['run_s']:>9.1f} "
            f"{span:>17} {r['steps']:>6} {r['ms_per_step']:>8.3f} "
            f"{r['evals_per_step']:>10.2f} {r['peak']:>10.5f}"
        )
    lo, hi = min(rows, key=lambda r: r["elements"]), max(rows, key=lambda r: r["elements"])
    step_ratio = hi["ms_per_step"] / lo["ms_per_step"]
    eval_ratio = hi["ms_per_eval"] / lo["ms_per_eval"]
    el = f"{hi['elements']} el / {lo['elements']} el"
    print(f"\nstep at {el} = {step_ratio:.1f}x (goal <= 12x)")
    print(f"residual evaluation at {el} = {eval_ratio:.1f}x (run time per evaluation)")
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"cpus {os.cpu_count()}, load average {load}, jax {jax.__version__}")
    if a.json:
        meta = dict(
            t1=a.t1, dt=a.dt, repeats=a.repeats, newton_matrix=a.newton_matrix, jax=jax.__version__
        )
        meta.update(cpus=os.cpu_count(), loadavg=os.getloadavg())
        out = dict(meta, rows=rows, step_ratio=step_ratio, eval_ratio=eval_ratio)
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
