"""`jflex sweep` (jflex.sweep.sweep: one vmapped batch) against a loop of single runs
(jflex.runner.run_example), both after their compilation, on the flexible spin-up beam.

    python benchmarks/bench_sweep.py [--variants 8] [--elements 1] [--t1 2] [--repeats 3]

Prints the compile+first-call time of each route, then the median over --repeats of the
batch's wall time, of the loop's, their per-variant times and the ratio loop / batch (a
ratio > 1: the batch is faster). Variants: omega_s from 4 to 8 rad/s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import jflex  # noqa: E402,F401
from jflex.runner import run_example  # noqa: E402
from jflex.sweep import sweep  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=8)
    ap.add_argument("--elements", type=int, default=1)
    ap.add_argument("--t1", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    omegas = list(np.linspace(4.0, 8.0, a.variants))
    fixed = {"n_elements": a.elements}

    def batch():
        return sweep("spin-up", {"omega_s": omegas}, fixed=fixed, t1=a.t1, out=None)

    def loop():
        return [
            run_example("spin-up", {**fixed, "omega_s": w}, t1=a.t1, out=None, heartbeat=False)
            for w in omegas
        ]

    for name, fn in (("batch", batch), ("loop", loop)):
        t = time.perf_counter()
        fn()
        print(f"{name}: first call (compile included) {time.perf_counter() - t:.2f} s")
    tb, tl = [], []
    for _ in range(a.repeats):
        t = time.perf_counter()
        res = batch()
        tb.append(time.perf_counter() - t)
        t = time.perf_counter()
        singles = loop()
        tl.append(time.perf_counter() - t)
    err = max(
        float(np.max(np.abs(res.outputs["tip_transverse"][i] - s.columns["tip_transverse"])))
        for i, s in enumerate(singles)
    )
    mb, ml = statistics.median(tb), statistics.median(tl)
    n = a.variants
    print(
        f"spin-up, {a.elements} element(s), t1 = {a.t1:g} s, {n} variants: batch {mb:.3f} s "
        f"({mb / n * 1e3:.1f} ms/variant), loop {ml:.3f} s ({ml / n * 1e3:.1f} ms/variant), "
        f"loop / batch {ml / mb:.2f}; max |batch - loop| tip_transverse {err:.1e} m"
    )


if __name__ == "__main__":
    main()
