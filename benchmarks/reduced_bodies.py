"""Reduced against nodal: the spin-up beam on a few normal modes (mbs.ModalBody) and nodal.

    python benchmarks/reduced_bodies.py [--elements 50] [--modes 2 4 6 10] [--repeats 3]

Each case runs in a fresh process (empty compilation cache): the spin-up example (paper
4.1, 0-20 s) on `--elements` elements, nodal (FlexibleBody) or reduced to its lowest
`--modes` (ModalBody, the foreshortening projected), with the example's default solver
(generalized-alpha, 10 ms steps). Printed: the model's build time (the reduction's
eigenproblem and invariants included), the first `simulate` (compilation included), the
median of `--repeats` warm calls in the same process, and the whole job; the peak error
and the RMSE of tip_transverse over 0-20 s against the nodal beam and against the Exudyn
reference, in % of the peak; the ratios nodal / reduced of the warm run and of the job.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def child(elements: int, modes: int, repeats: int) -> dict:
    start = time.perf_counter()
    import numpy as np

    import jflex
    from jflex.runner.settings import example_step, make_solver

    ex = jflex.examples.get_example("spin-up")
    solver = make_solver(ex.solver, step=example_step(ex, ex.solver))
    ts = np.linspace(0.0, ex.t1, 2001)
    t0 = time.perf_counter()
    model = ex.build(n_elements=elements, modes=modes)
    build = time.perf_counter() - t0

    def run():
        t = time.perf_counter()
        sol = jflex.simulate(model, ex.t1, ts=ts, solver=solver)
        out = np.asarray(ex.outputs(sol)["tip_transverse"])
        return time.perf_counter() - t, out

    first, out = run()
    warm = float(np.median([run()[0] for _ in range(repeats)]))
    return dict(
        build=build, first=first, warm=warm, job=time.perf_counter() - start, tip=out.tolist()
    )


def _run_child(elements: int, modes: int, repeats: int) -> dict:
    env = dict(os.environ, JFLEX_NO_CACHE="1")
    cmd = [sys.executable, __file__, "--child", str(elements), str(modes), str(repeats)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--elements", type=int, default=50)
    ap.add_argument("--modes", type=int, nargs="+", default=[2, 4, 6, 10])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--child", type=int, nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(*a.child)))
        return
    import numpy as np

    import jflex

    ref_file = jflex.examples.reference_dir() / "spinup_flexible.csv"
    ref = np.genfromtxt(ref_file, delimiter=",", names=True)["tip_transverse"]
    print(
        f"spin-up, {a.elements} elements, 0-20 s, generalized-alpha h 10 ms, fresh process "
        f"each, warm = median of {a.repeats}; errors in % of the peak"
    )
    nodal = _run_child(a.elements, 0, a.repeats)
    base = np.asarray(nodal["tip"])
    peak = abs(base.min())
    head = (
        f"{'body':>10} {'build s':>8} {'first s':>8} {'warm s':>8} {'job s':>7} "
        f"{'peak vs nodal':>13} {'RMSE vs nodal':>13} {'peak vs ref':>11} {'warm x':>7} {'job x':>6}"
    )
    print(head)
    for modes in [0, *a.modes]:
        r = nodal if modes == 0 else _run_child(a.elements, modes, a.repeats)
        tip = np.asarray(r["tip"])
        d_peak = 100 * (tip.min() - base.min()) / peak
        rmse = 100 * np.sqrt(np.mean((tip - base) ** 2)) / peak
        d_ref = 100 * (tip.min() - ref.min()) / abs(ref.min())
        name = "nodal" if modes == 0 else f"{modes} modes"
        print(
            f"{name:>10} {r['build']:8.2f} {r['first']:8.2f} {r['warm']:8.3f} {r['job']:7.2f} "
            f"{d_peak:+12.4f}% {rmse:12.4f}% {d_ref:+10.3f}% "
            f"{nodal['warm'] / r['warm']:7.1f} {nodal['job'] / r['job']:6.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
