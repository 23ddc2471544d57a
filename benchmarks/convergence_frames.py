"""Accuracy and cost of beams carried by k floating frames (FlexibleBody(frames=k)).

    python benchmarks/convergence_frames.py [--spin-up 1 2 4 8] [--manipulator 1 2 4]

Each case runs in a fresh process (empty compilation cache) with the example's default
solver, as `jflex run` (generalized-alpha: 10 ms steps for the spin-up, 1 ms for the
manipulator), on the example's default element count rounded up to a multiple of k (equal
pieces: their terms are one vmapped program), and prints,
against the Exudyn reference: the peak error and the RMSE over the whole run (spin-up
tip_transverse over 0-20 s, manipulator tip_magnitude over 0-3 s), both in % of the
reference peak, and the whole job, the first simulate call (compile included) and a
second, warm call in the same process.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

EXAMPLES = {"spin-up": ("tip_transverse", 5), "spatial-manipulator": ("tip_magnitude", 2)}


def child(example: str, frames: int) -> dict:
    start = time.perf_counter()
    import numpy as np

    import jflex
    from jflex.runner.settings import example_step, make_solver

    ex = jflex.examples.get_example(example)
    column, default_elements = EXAMPLES[example]
    data = np.genfromtxt(jflex.examples.reference_dir() / ex.reference, delimiter=",", names=True)
    ref = {k: np.asarray(data[k]) for k in data.dtype.names}
    n = frames * -(-default_elements // frames)  # the default or more, a multiple of k
    model = ex.build(n_elements=n, frames=frames)
    y0 = ex.initial_state(model)
    solver = make_solver(ex.solver, step=example_step(ex, ex.solver))  # as `jflex run`
    calls = []
    for _ in range(2):
        t = time.perf_counter()
        sol = jflex.simulate(model, ex.t1, ts=ref["t"], y0=y0, solver=solver)
        out = np.asarray(ex.outputs(sol)[column])
        calls.append(time.perf_counter() - t)
        if len(calls) == 1:
            job = time.perf_counter() - start
    r = ref[column]
    peak = r[np.argmax(np.abs(r))]
    mine = out[np.argmax(np.abs(out))]
    return {
        "elements": n,
        "peak_error_pct": float(100 * (mine - peak) / abs(peak)),
        "rmse_pct": float(100 * np.sqrt(np.mean((out - r) ** 2)) / abs(peak)),
        "job_s": job,
        "first_call_s": calls[0],
        "warm_call_s": calls[1],
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spin-up", nargs="*", type=int, default=[1, 2, 4, 8])
    p.add_argument("--manipulator", nargs="*", type=int, default=[1, 2, 4])
    p.add_argument("--child", nargs=2, metavar=("EXAMPLE", "FRAMES"))
    a = p.parse_args()
    if a.child:
        print(json.dumps(child(a.child[0], int(a.child[1]))))
        return
    print("example, frames, elements, peak error [% of ref. peak], RMSE [%], whole job [s],")
    print("first simulate (compile included) [s], warm simulate [s]; fresh process each")
    for example, ks in (("spin-up", a.spin_up), ("spatial-manipulator", a.manipulator)):
        for k in ks:
            env = {**os.environ, "JFLEX_NO_CACHE": "1"}
            res = subprocess.run(
                [sys.executable, __file__, "--child", example, str(k)],
                capture_output=True,
                text=True,
                env=env,
                check=True,
            )
            r = json.loads(res.stdout.strip().splitlines()[-1])
            print(
                f"{example:20s} k={k:<2d} {r['elements']:2d} el.  peak {r['peak_error_pct']:+7.3f} %"
                f"  RMSE {r['rmse_pct']:6.3f} %  job {r['job_s']:6.1f} s"
                f"  first {r['first_call_s']:6.1f} s  warm {r['warm_call_s']:6.2f} s",
                flush=True,
            )


if __name__ == "__main__":
    main()
