"""Modeling (build + trace + compile) and run time of `jflex.simulate` on the paper's cases.

    python benchmarks/bench_simulate.py [--elements 1 2 5 10 24 50] [--repeats 3]

Flexible spin-up beam (0-20 s, Kvaerno5, rtol 1e-6) for each element count (runs longer
than --budget seconds are cut to a shorter t1 and marked), and the spatial manipulator's
whole job (build, static equilibrium, compile, run 3 s). Paper: MapleSim under 10 s for the
manipulator with 1 element, ADAMS 2.6 min with 6; MapleSim's modeling time reached 10 min
at about 8 nonlinear elements. Prints medians of --repeats runs after the first.
"""

from __future__ import annotations

import argparse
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


def spin_up(n, t1, repeats):
    t_build = time.perf_counter()
    model = jflex.examples.spin_up_beam(n_elements=n)
    t_build = time.perf_counter() - t_build
    run = lambda: jflex.simulate(model, t1, n_save=201)
    sol, first = timed(run)
    times = [timed(run)[1] for _ in range(repeats)]
    med = statistics.median(times)
    peak = float(np.min(np.asarray(sol.tip_deflection("beam")[:, 1])))
    return dict(
        build=t_build,
        modeling=t_build + first - med,
        run=med,
        steps=int(sol.stats["num_steps"]),
        peak=peak,
    )


def manipulator(n, repeats):
    ex = jflex.examples.get_example("spatial-manipulator")

    def job():
        model = ex.build(n_elements=n)
        y0 = ex.initial_state(model)
        return jflex.simulate(model, 3.0, ts=np.linspace(0, 3, 3001), y0=y0)

    sol, first = timed(job)
    times = [timed(job)[1] for _ in range(repeats)]
    return dict(first=first, again=statistics.median(times), steps=int(sol.stats["num_steps"]))


def main():
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--elements", type=int, nargs="+", default=[1, 2, 5, 10, 24, 50])
    p.add_argument("--manipulator", type=int, nargs="*", default=[1, 2])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--t1", type=float, default=20.0)
    p.add_argument("--long-t1", type=float, default=1.0, help="t1 for element counts >= 24")
    a = p.parse_args()
    print(f"jax {jax.__version__}, devices {jax.devices()}, float64, OPENBLAS_NUM_THREADS=1")
    print("\nFlexible spin-up beam, nonlinear, Kvaerno5 rtol 1e-6")
    print(
        f"{'elements':>8} {'t1 [s]':>7} {'modeling [s]':>13} {'run [s]':>9} {'steps':>7} {'peak [m]':>10}"
    )
    base = None
    for n in a.elements:
        t1 = a.t1 if n < 24 else a.long_t1
        r = spin_up(n, t1, a.repeats)
        base = base or r["modeling"]
        print(
            f"{n:>8} {t1:>7.1f} {r['modeling']:>13.2f} {r['run']:>9.3f} {r['steps']:>7} "
            f"{r['peak']:>10.5f}   modeling / 1-element: {r['modeling'] / base:.2f}"
        )
    print("\nSpatial manipulator, whole job (build + static equilibrium + compile + 3 s run)")
    print(
        f"{'elements':>8} {'first [s]':>10} {'again [s]':>10} {'steps':>7}   paper: MapleSim < 10 s (1 el.), ADAMS 156 s (6 el.)"
    )
    for n in a.manipulator:
        r = manipulator(n, a.repeats)
        print(f"{n:>8} {r['first']:>10.1f} {r['again']:>10.1f} {r['steps']:>7}")


if __name__ == "__main__":
    main()
