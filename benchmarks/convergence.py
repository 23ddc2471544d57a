"""Accuracy against the Exudyn references versus element count (paper Tables 2 and Fig. 13).

    python benchmarks/convergence.py [--spin-up 1 2 5 10] [--manipulator 1 2 4]

Prints, per element count, the peak and the RMSE against the reference: flexible spin-up
tip_transverse over 0-20 s, spatial manipulator tip_magnitude over 0-3 s (impulsive rate
jumps, as the reference file; Kvaerno5 rtol 1e-5).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import jflex  # noqa: E402


def load(name):
    data = np.genfromtxt(jflex.examples.reference_dir() / name, delimiter=",", names=True)
    return {k: np.asarray(data[k]) for k in data.dtype.names}


def run(example, n, solver=None):
    ex = jflex.examples.get_example(example)
    ref = load(ex.reference)
    model = ex.build(n_elements=n)
    t = time.perf_counter()
    y0 = ex.initial_state(model)
    sol = jflex.simulate(model, ex.t1, ts=ref["t"], y0=y0, solver=solver)
    out = {k: np.asarray(v) for k, v in ex.outputs(sol).items()}
    return out, ref, time.perf_counter() - t


def main():
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--spin-up", type=int, nargs="*", default=[1, 2, 5, 10])
    p.add_argument("--manipulator", type=int, nargs="*", default=[1, 2, 4])
    a = p.parse_args()
    print("flexible spin-up, nonlinear: tip_transverse vs spinup_flexible.csv (peak -0.57379 m)")
    print(
        f"{'elements':>8} {'peak [m]':>10} {'peak err':>9} {'RMSE [m]':>10} {'RMSE/peak':>9} {'wall [s]':>8}"
    )
    for n in a.spin_up:
        out, ref, wall = run("spin-up", n)
        peak, rp = out["tip_transverse"].min(), ref["tip_transverse"].min()
        rmse = np.sqrt(np.mean((out["tip_transverse"] - ref["tip_transverse"]) ** 2))
        print(
            f"{n:>8} {peak:>10.5f} {abs(peak - rp) / abs(rp):>9.2%} {rmse:>10.2e} {rmse / abs(rp):>9.2%} {wall:>8.1f}"
        )
    print("\nspatial manipulator: vs spatial_manipulator.csv (peak |d| 0.6983 m)")
    print(
        f"{'elements':>8} {'sag [m]':>10} {'peak |d|':>9} "
        + " ".join(
            f"{'RMSE ' + c[4:]:>16}"
            for c in ("tip_y_b", "tip_z_b", "tip_x_b_shortening", "tip_magnitude")
        )
        + f" {'wall [s]':>8}"
    )
    solver = jflex.solvers.Implicit(rtol=1e-5, atol=1e-7)
    for n in a.manipulator:
        out, ref, wall = run("spatial-manipulator", n, solver)
        rm = [
            np.sqrt(np.mean((out[c] - ref[c]) ** 2))
            for c in ("tip_y_b", "tip_z_b", "tip_x_b_shortening", "tip_magnitude")
        ]
        print(
            f"{n:>8} {out['tip_y_b'][0]:>10.6f} {out['tip_magnitude'].max():>9.4f} "
            + " ".join(f"{r:>16.3e}" for r in rm)
            + f" {wall:>8.1f}"
        )


if __name__ == "__main__":
    main()
