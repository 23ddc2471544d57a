"""Cost of gradients and batches through `jflex.simulate` (jflex.studies).

    python benchmarks/bench_studies.py [--repeats 3] [--solver explicit|implicit]
                                       [--sizes 1 16 64 256] [--params 1 4 16]

Model: the stiff spin-up beam (L 3 m, 1 element, spun up in 1 s, first 0.2 s, 11 saved
tip deflections). Gradients: for k = 1, 4, 16 parameters (Young's modulus; then the
tip mass, final rate and spin-up time; then the 12 initial elastic coordinates and
rates), the time of ``jax.jacfwd`` (forward mode, diffrax ForwardMode) and of
``jax.grad`` of the summed squares (reverse mode, RecursiveCheckpointAdjoint) divided by
the time of the forward run. Batches: ``jax.vmap`` over n = 1, 16, 64, 256 members
(random rates and tip masses), the time per member against one single run. Medians of
--repeats runs after a first (compiling) one; compile times are printed apart.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jflex import studies  # noqa: E402
from jflex.examples import stiff_spin_up_beam  # noqa: E402
from jflex.solvers import Explicit, Implicit  # noqa: E402

T1 = 0.2
TS = np.linspace(0.0, T1, 11)
BASE = {"youngs_modulus": 7e10, "tip_mass": 2.0, "omega_s": 6.0, "T_s": 1.0}


def build(p):
    return stiff_spin_up_beam(n_elements=1, **{k: v for k, v in p.items() if k != "y0"})


def y0(model, p):
    q, qd = model.initial_state()
    if "y0" in p:  # 12 initial elastic coordinates and rates, as perturbations
        n = model.n_coords
        q, qd = q + 1e-4 * p["y0"][:n], qd + 1e-3 * p["y0"][n:]
    return q, qd


def out(sol):
    return sol.tip_deflection("beam")[:, 1]


def params(k):
    p = {"youngs_modulus": BASE["youngs_modulus"]}
    if k >= 4:
        p.update({key: BASE[key] for key in ("tip_mass", "omega_s", "T_s")})
    if k >= 16:
        p["y0"] = np.zeros(12)
    return jax.tree.map(lambda v: jnp.asarray(v, dtype=float), p)


def median_time(fn, arg, repeats):
    t = time.perf_counter()
    jax.block_until_ready(fn(arg))
    first = time.perf_counter() - t
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(arg))
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), first


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--solver", choices=("explicit", "implicit"), default="explicit")
    ap.add_argument("--params", type=int, nargs="*", default=[1, 4, 16])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1, 16, 64, 256])
    a = ap.parse_args()
    solver = Explicit() if a.solver == "explicit" else Implicit()
    kw = dict(ts=TS, initial_state=y0, solver=solver)
    print(f"solver {a.solver}, t1 {T1} s, repeats {a.repeats} (medians), {jax.devices()[0]}")
    print(
        "\ngradients: k  forward [s]  jacfwd/forward  grad/forward  (compile: fwd, jacfwd, grad [s])"
    )
    for k in a.params:
        p = params(k)
        f_fwd = studies.trajectory(build, out, T1, mode="forward", **kw)
        f_rev = studies.trajectory(build, out, T1, mode="reverse", **kw)
        t_f, c_f = median_time(f_fwd, p, a.repeats)
        t_jf, c_jf = median_time(jax.jit(jax.jacfwd(f_fwd)), p, a.repeats)
        t_g, c_g = median_time(jax.jit(jax.grad(lambda q: jnp.sum(f_rev(q) ** 2))), p, a.repeats)
        print(
            f"  {k:2d}  {t_f:10.3f}  {t_jf / t_f:14.2f}  {t_g / t_f:12.2f}"
            f"  ({c_f:.1f}, {c_jf:.1f}, {c_g:.1f})"
        )
    print("\nbatches: n  total [s]  per member [s]  per member / single run  (compile [s])")
    f = studies.trajectory(build, out, T1, **kw)
    rng = np.random.default_rng(0)
    single, c1 = median_time(
        f, {"omega_s": jnp.asarray(6.0), "tip_mass": jnp.asarray(1.0)}, a.repeats
    )
    print(f"  single run (no vmap): {single:.4f} s  (compile {c1:.1f} s)")
    for n in a.sizes:
        batch = {
            "omega_s": jnp.asarray(6.0 * (1 + 0.5 * rng.uniform(-1, 1, n))),
            "tip_mass": jnp.asarray(2.0 * rng.uniform(0, 1, n)),
        }
        t, c = median_time(jax.jit(jax.vmap(f)), batch, a.repeats)
        print(f"  {n:4d}  {t:9.3f}  {t / n:14.4f}  {t / n / single:23.2f}  ({c:.1f})")


if __name__ == "__main__":
    main()
