"""Compile and evaluation time of one beam's body terms against its element count.

For the flexible spin-up beam section (design.md Sec. 6: L 10 m, A 4e-4 m^2, rho 3000,
I 2e-7 m^4, E 7e10, G 2.7e10) and n elements, jit the function evaluating the body terms
at a random state: mass matrix M (6 + nf square), quadratic velocity vector Q_v and
gravity Q_g. The beam is an argument of the jitted function (its parameters are traced),
as in a simulation. Reported per element count: trace+lower time, XLA compile time, their
sum and its ratio to the 1-element sum, and the median (and minimum) of the evaluation
times after a warm-up call, each timed to ``block_until_ready``.

    python benchmarks/bench_fem.py [--elements 1 5 10 50 100] [--repeats 20]
                                   [--formulation nonlinear|linear]
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before jax/numpy load their BLAS

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jflex  # noqa: E402,F401  (float64)
from jflex._math import rotvec  # noqa: E402
from jflex.fem import Beam, BeamSection  # noqa: E402

SPINUP = dict(E=7e10, G=2.7e10, rho=3000.0, A=4e-4, Iy=2e-7)
LENGTH = 10.0


def body_terms(beam, A, omega, q, qd, g):
    """The per-step work of a beam in a simulation: M, Q_v and Q_g at one state."""
    return (
        beam.mass_matrix(A, q),
        beam.quadratic_velocity(A, omega, q, qd),
        beam.gravity_force(A, g, q),
    )


def random_state(beam, seed=0):
    """A random orientation and angular velocity, elastic coordinates of ~1 cm / 1 mrad."""
    rng = np.random.default_rng(seed)
    nf = beam.n_coords
    return (
        rotvec(jnp.asarray(rng.normal(size=3))),
        jnp.asarray(rng.normal(size=3)),
        jnp.asarray(1e-2 * rng.normal(size=nf)),
        jnp.asarray(1e-1 * rng.normal(size=nf)),
        jnp.asarray([0.0, -9.81, 0.0]),
    )


def measure(n, repeats, formulation):
    beam = Beam(LENGTH, BeamSection(**SPINUP), n, formulation=formulation)
    args = (beam, *random_state(beam))
    f = jax.jit(body_terms)
    t0 = time.perf_counter()
    lowered = f.lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    jax.block_until_ready(compiled(*args))  # warm-up
    times = []
    for _ in range(repeats):
        s = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - s)
    return dict(
        n=n,
        nf=beam.n_coords,
        lower=t1 - t0,
        compile=t2 - t1,
        eval_median=statistics.median(times),
        eval_min=min(times),
    )


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--elements", type=int, nargs="+", default=[1, 5, 10, 50, 100])
    p.add_argument("--repeats", type=int, default=20, help="timed evaluations (>= 5)")
    p.add_argument("--formulation", choices=["nonlinear", "linear"], default="nonlinear")
    a = p.parse_args(argv)
    repeats = max(5, a.repeats)
    print(
        f"jflex body terms (M, Q_v, Q_g), {a.formulation} formulation, spin-up beam section; "
        f"jax {jax.__version__}, {jax.default_backend()} ({platform.processor() or 'cpu'}, "
        f"{os.cpu_count()} cores), float64, median of {repeats} evaluations"
    )
    header = (
        f"{'elements':>8} {'nf':>5} {'lower [s]':>10} {'compile [s]':>12} {'total [s]':>10} "
        f"{'vs 1 el.':>9} {'eval median [ms]':>17} {'eval min [ms]':>14}"
    )
    print(header)
    print("-" * len(header))
    base = None
    for n in a.elements:
        r = measure(n, repeats, a.formulation)
        total = r["lower"] + r["compile"]
        base = total if base is None else base
        print(
            f"{r['n']:>8} {r['nf']:>5} {r['lower']:>10.3f} {r['compile']:>12.3f} {total:>10.3f} "
            f"{total / base:>9.2f} {1e3 * r['eval_median']:>17.3f} {1e3 * r['eval_min']:>14.3f}"
        )


if __name__ == "__main__":
    main()
