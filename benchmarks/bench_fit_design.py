"""Identification and design from an empty cache: `studies.fit` and `studies.minimize`
with their host-side loops (the default) against optimistix's traced solvers
(``solver=``), each run in a fresh process with JFLEX_NO_CACHE=1.

    python benchmarks/bench_fit_design.py [--repeats 3] [--cases identification design]

Cases (those of notebooks/identification.ipynb and notebooks/design_optimisation.ipynb):
- ``identification``: Young's modulus and tip mass of the stiff spin-up beam (1 element,
  spin-up in 1 s, 0.4 s, 21 saved tip deflections, 0.1 % noise, seed 1), generalized-alpha
  2 ms, forward mode; start (5e10, 3.0); host LM rtol = atol = 1e-5 against
  ``optx.LevenbergMarquardt(rtol=1e-5, atol=1e-5)``;
- ``design``: the two section areas of the stepped spin-up beam under a 45 kg budget
  (0.5 s, 41 saves, smooth peak p = 8), generalized-alpha 2 ms, forward mode; host BFGS
  rtol 1e-6, atol 1e-8 against ``optx.BFGS(rtol=1e-6, atol=1e-8)``, 30 steps at most.

Per process: `setup` (imports, building, the first forward run that makes the data or the
start's objective), `solve` (the fit or minimisation call, compile included), `whole`
(the process); medians over --repeats processes per route, the routes alternating.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

CASES = ("identification", "design")
ROUTES = ("host", "optx")


def _child(case, route):
    t0 = time.perf_counter()
    import jax.numpy as jnp
    import numpy as np
    import optimistix as optx

    from jflex import studies
    from jflex.examples import stiff_spin_up_beam
    from jflex.solvers import GeneralizedAlpha

    solver = GeneralizedAlpha(dt=2e-3)
    if case == "identification":
        ts = np.linspace(0.0, 0.4, 21)
        f = studies.trajectory(
            studies.parametrize(stiff_spin_up_beam, n_elements=1, T_s=1.0),
            lambda s: s.tip_deflection("beam")[:, 1],
            0.4,
            ts=ts,
            solver=solver,
            mode="forward",
        )
        true = {"youngs_modulus": 7e10, "tip_mass": 2.0}
        clean = np.asarray(f({k: jnp.asarray(v) for k, v in true.items()}))
        sigma = 1e-3 * np.max(np.abs(clean))
        data = clean + sigma * np.random.default_rng(1).normal(size=clean.shape)
        t1 = time.perf_counter()
        opt = None if route == "host" else optx.LevenbergMarquardt(rtol=1e-5, atol=1e-5)
        res = studies.fit(
            lambda p: (f(p) - data) / sigma,
            {"youngs_modulus": 5e10, "tip_mass": 3.0},
            solver=opt,
        )
        result = {k: float(v) for k, v in res.params.items()}
        steps, ok = int(res.steps), bool(res.ok)
    else:
        ts = np.linspace(0.0, 0.5, 41)

        def areas_of(u):
            return studies.budget_areas(1.5 * jnp.tanh(u), 45.0, 3000.0, jnp.full(2, 1.5))

        tip = studies.trajectory(
            lambda u: studies.stepped_spin_up_beam(areas_of(u), T_s=0.5),
            lambda s: s.tip_deflection("beam")[:, 1],
            0.5,
            ts=ts,
            solver=solver,
            mode="forward",
        )

        def objective(z):
            return 1e3 * studies.smooth_peak(tip(z))

        float(objective(jnp.zeros(2)))
        t1 = time.perf_counter()
        opt = None if route == "host" else optx.BFGS(rtol=1e-6, atol=1e-8)
        res = studies.minimize(objective, jnp.zeros(2), solver=opt, max_steps=30)
        result = {"objective_mm": float(res.value), "z": [float(v) for v in res.x]}
        steps, ok = int(res.steps), bool(res.ok)
    t2 = time.perf_counter()
    print(
        json.dumps({"setup": t1 - t0, "solve": t2 - t1, "steps": steps, "ok": ok, "result": result})
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child(*a.child)
    env = {
        **os.environ,
        "JFLEX_NO_CACHE": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "PYTHONPATH": str(Path(__file__).resolve().parents[1]),
    }
    print(f"median of {a.repeats} fresh processes per route (JFLEX_NO_CACHE=1), seconds")
    print(f"{'case':<15} {'route':<5} {'setup':>6} {'solve':>6} {'whole':>6} {'steps':>5}  result")
    for case in a.cases:
        runs = {r: [] for r in ROUTES}
        for _ in range(a.repeats):
            for route in ROUTES:
                t = time.perf_counter()
                p = subprocess.run(
                    [sys.executable, __file__, "--child", case, route],
                    env=env,
                    capture_output=True,
                    text=True,
                )
                whole = time.perf_counter() - t
                if p.returncode:
                    raise SystemExit(f"{case}/{route} failed:\n{p.stderr[-3000:]}")
                runs[route].append(
                    {**json.loads(p.stdout.strip().splitlines()[-1]), "whole": whole}
                )
        med = {}
        for route in ROUTES:
            rs = runs[route]
            med[route] = {
                k: statistics.median(x[k] for x in rs) for k in ("setup", "solve", "whole")
            }
            last = rs[-1]
            print(
                f"{case:<15} {route:<5} {med[route]['setup']:6.1f} {med[route]['solve']:6.1f} "
                f"{med[route]['whole']:6.1f} {last['steps']:5d}  {last['result']}"
                + ("" if last["ok"] else "  (not converged)")
            )
        print(
            f"{case:<15} host/optx: solve {med['host']['solve'] / med['optx']['solve']:.2f}x, "
            f"whole process {med['host']['whole'] / med['optx']['whole']:.2f}x"
        )


if __name__ == "__main__":
    main()
