"""Time to the first gradient: tracing, XLA compilation and the run of a derivative
through `jflex.simulate`, each case in a fresh process with an empty compilation cache.

    python benchmarks/bench_first_gradient.py [--repeats 3] [--cases NAME ...]

Cases (those of tests/studies/test_gradients.py):
- ``slider-crank-jacrev``: jax.jacrev of the flexible slider-crank's rod deflection and
  crank angle (10 outputs, 4 parameters) over 40 ms, generalized-alpha h 1 ms, Newton
  tolerances 1e-11;
- ``slider-crank-forward``: the same function, forward run only;
- ``spin-up-grad-kvaerno5``: jax.grad of a scalar of the stiff spin-up beam's tip
  deflection (1 element, 0.2 s, 2 parameters) through Kvaerno5 at rtol 1e-10;
- ``spin-up-forward-kvaerno5``: the same function, forward run only.

Each figure is the median over --repeats fresh processes of: tracing and lowering
(``jax.jit(f).lower``), XLA compilation (``.compile()``), the first call of the compiled
program and a second (warm) call.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

CASES = (
    "slider-crank-jacrev",
    "slider-crank-forward",
    "spin-up-grad-kvaerno5",
    "spin-up-forward-kvaerno5",
)


def _function(case):
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jflex import studies
    from jflex.examples import slider_crank, slider_crank_outputs, stiff_spin_up_beam
    from jflex.solvers import GeneralizedAlpha, Implicit

    if case.startswith("slider-crank"):
        p = {"rod_modulus": 0.5e8, "area": 7.854e-5, "crank_length": 0.152, "torque": 0.01}

        def out(sol):
            o = slider_crank_outputs(sol)
            return jnp.concatenate([1e3 * o["rod_mid_deflection"], o["crank_angle"]])

        solver = GeneralizedAlpha(rho_inf=0.8, dt=1e-3, newton_rtol=1e-11, newton_atol=1e-11)
        f = studies.trajectory(
            lambda q: slider_crank(**q), out, 0.04, ts=np.linspace(0, 0.04, 5), solver=solver
        )
        fn = jax.jacrev(f) if case.endswith("jacrev") else f
    else:
        p = {"youngs_modulus": 7e10, "tip_mass": 2.0}

        def build(q):
            return stiff_spin_up_beam(n_elements=1, second_moment=1.989e-6, length=3.0, **q)

        f = studies.trajectory(
            build,
            lambda s: s.tip_deflection("beam")[:, 1],
            0.2,
            ts=np.linspace(0, 0.2, 5),
            solver=Implicit(rtol=1e-10, atol=1e-12),
        )
        loss = lambda q: jnp.sum(f(q) ** 2)  # noqa: E731
        fn = jax.grad(loss) if "grad" in case else loss
    return fn, jax.tree.map(lambda v: jnp.asarray(v, dtype=float), p)


def _child(case):
    import time

    import jax

    fn, p = _function(case)
    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(p)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    jax.block_until_ready(compiled(p))
    t3 = time.perf_counter()
    jax.block_until_ready(compiled(p))
    t4 = time.perf_counter()
    print(json.dumps({"trace": t1 - t0, "compile": t2 - t1, "first": t3 - t2, "warm": t4 - t3}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    ap.add_argument("--child", choices=CASES, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child(a.child)
    env = {
        **os.environ,
        "JFLEX_NO_CACHE": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "PYTHONPATH": str(Path(__file__).resolve().parents[1]),
    }
    print(f"median of {a.repeats} fresh processes (JFLEX_NO_CACHE=1), seconds")
    print(f"{'case':<26} {'trace':>7} {'XLA':>7} {'run 1':>7} {'warm':>7} {'total':>7}")
    for case in a.cases:
        runs = []
        for _ in range(a.repeats):
            r = subprocess.run(
                [sys.executable, __file__, "--child", case],
                env=env,
                capture_output=True,
                text=True,
            )
            if r.returncode:
                raise SystemExit(f"{case} failed:\n{r.stderr[-3000:]}")
            runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
        med = {k: statistics.median(x[k] for x in runs) for k in runs[0]}
        total = med["trace"] + med["compile"] + med["first"]
        print(
            f"{case:<26} {med['trace']:7.1f} {med['compile']:7.1f} {med['first']:7.2f} "
            f"{med['warm']:7.3f} {total:7.1f}"
        )


if __name__ == "__main__":
    main()
