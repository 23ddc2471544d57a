"""Accuracy and cost of beams carried by k floating frames (FlexibleBody(frames=k)).

    python benchmarks/convergence_frames.py [--spin-up 1 2 4 8] [--manipulator 1 2 4 8]
        [--exudyn 4] [--exudyn-configs 24:2500 32:3000 ...] [--repeats 3]

Each case runs in a fresh process (empty compilation cache) with the example's default
solver, as `jflex run` (generalized-alpha: 10 ms steps for the spin-up, 1 ms for the
manipulator), on the example's default element count rounded up to a multiple of k (equal
pieces: their terms are one vmapped program), and prints,
against the Exudyn reference: the peak error and the RMSE over the whole run (spin-up
tip_transverse over 0-20 s, manipulator tip_magnitude over 0-3 s), both in % of the
reference peak, and the whole job, the first simulate call (compile included) and a
second, warm call in the same process. `--manipulator K:DT` runs K frames with the step DT
[s] instead of the example's (8 frames on 8 elements repeat a few steps at half the step
just after the impulsive start at 1 ms: `GeneralizedAlpha(halve_failed_steps=True)`).

`--exudyn K`: the manipulator on K frames in process against Exudyn's geometrically exact
beam (benchmarks/exudyn_models.py, its settings printed), both in one fresh process, each
run `--repeats` times after a first (compiling) call, medians: jflex's warm `simulate`
alone (the initial static equilibrium solved once before) against Exudyn's `SolveDynamic` (its
static equilibrium is in its build), each with the largest error of tip_y_b and tip_z_b
against the reference (maximum and RMSE, [m], the Exudyn table's measure), wall and cpu
time (the cpu time does not count waiting for a core on a shared machine). The matched
Exudyn run is the cheapest at least as accurate as jflex in both measures.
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


def _setup(example: str, frames: int, step: float | None):
    """The example on `frames` frames, on its default element count rounded up to a
    multiple of k (equal pieces), its initial state, the reference and the example's solver
    (as `jflex run`; `step` [s] instead of the example's)."""
    import numpy as np

    import jflex
    from jflex.runner.settings import example_step, make_solver

    ex = jflex.examples.get_example(example)
    default_elements = EXAMPLES[example][1]
    data = np.genfromtxt(jflex.examples.reference_dir() / ex.reference, delimiter=",", names=True)
    ref = {k: np.asarray(data[k]) for k in data.dtype.names}
    n = frames * -(-default_elements // frames)
    model = ex.build(n_elements=n, frames=frames)
    y0 = ex.initial_state(model)
    step = step or example_step(ex, ex.solver)
    return ex, ref, n, model, y0, step, make_solver(ex.solver, step=step)


def child(example: str, frames: int, step: float | None = None) -> dict:
    start = time.perf_counter()
    import numpy as np

    import jflex

    ex, ref, n, model, y0, _, solver = _setup(example, frames, step)
    column = EXAMPLES[example][0]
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


def _tip_errors(ref, t, y_b, z_b) -> tuple[float, float]:
    """The largest over tip_y_b and tip_z_b of the maximum and of the RMSE of the error
    against the reference [m] (a trajectory on its own times t, interpolated)."""
    import numpy as np

    errs = [np.interp(ref["t"], t, v) - ref[c] for v, c in ((y_b, "tip_y_b"), (z_b, "tip_z_b"))]
    return (
        float(max(np.max(np.abs(e)) for e in errs)),
        float(max(np.sqrt(np.mean(e**2)) for e in errs)),
    )


def exudyn_child(frames: int, configs: list[tuple[int, int]], repeats: int) -> dict:
    import jax
    import numpy as np

    import jflex

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import exudyn_models

    ex, ref, n, model, y0, _, solver = _setup("spatial-manipulator", frames, None)
    step = float(solver.dt)
    times, cpus = [], []
    for _ in range(repeats + 1):
        t, c = time.perf_counter(), time.process_time()
        sol = jflex.simulate(model, ex.t1, ts=ref["t"], y0=y0, solver=solver)
        jax.block_until_ready(sol.q)
        times.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    out = {k: np.asarray(v) for k, v in ex.outputs(sol).items()}
    mine = _tip_errors(ref, ref["t"], out["tip_y_b"], out["tip_z_b"])
    rows = []
    for ne, ns in configs:
        runs, run_cpus = [], []
        for _ in range(repeats + 1):
            c = time.process_time()
            t, d, build_s, solve_s = exudyn_models.manipulator(n_elements=ne, n_steps=ns)
            runs.append(solve_s)
            run_cpus.append(time.process_time() - c)  # build and static equilibrium too
        err = _tip_errors(ref, t, d[:, 0], d[:, 1])
        rows.append(
            dict(
                elements=ne,
                steps=ns,
                solve_s=float(np.median(runs[1:])),
                cpu_s=float(np.median(run_cpus[1:])),
                max_err=err[0],
                rmse=err[1],
                settings=exudyn_models.settings_text(exudyn_models.manipulator_settings(ne)),
            )
        )
    return dict(
        frames=frames,
        elements=n,
        step=step,
        warm_s=float(np.median(times[1:])),
        cpu_s=float(np.median(cpus[1:])),
        load=os.getloadavg()[0],
        max_err=mine[0],
        rmse=mine[1],
        exudyn=rows,
    )


def _run_child(args: list[str], env: dict | None = None) -> dict:
    """This script in a fresh process with `args`; its last stdout line, as JSON."""
    res = subprocess.run(
        [sys.executable, __file__, *args], capture_output=True, text=True, env=env, check=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def exudyn_comparison(frames: int, configs: list[tuple[int, int]], repeats: int) -> None:
    r = _run_child(
        ["--exudyn-child", str(frames), str(repeats)] + [f"{ne}:{ns}" for ne, ns in configs]
    )
    print(
        f"\nSpatial manipulator in process, medians of {repeats} warm runs; errors of tip_y_b,"
        " tip_z_b against the reference (largest of the two) [m]"
    )
    print(
        f"jflex {r['frames']} frames, {r['elements']} el., the example's generalized-alpha "
        f"({r['step']} s steps): "
        f"{r['warm_s']:.2f} s wall, {r['cpu_s']:.2f} s cpu, max err {r['max_err']:.2e}, "
        f"RMSE {r['rmse']:.2e}"
    )
    matched = None
    for e in r["exudyn"]:
        ok = e["max_err"] <= r["max_err"] and e["rmse"] <= r["rmse"]
        print(
            f"exudyn {e['elements']:2d} el., {e['steps']:5d} steps: {e['solve_s']:.2f} s wall "
            f"(SolveDynamic), {e['cpu_s']:.2f} s cpu (with the build), "
            f"max err {e['max_err']:.2e}, RMSE {e['rmse']:.2e}"
            + ("  (at least as accurate)" if ok else "")
        )
        if ok and (matched is None or e["solve_s"] < matched["solve_s"]):
            matched = e
    for ne in sorted({e["elements"] for e in r["exudyn"]}):
        (text,) = {e["settings"] for e in r["exudyn"] if e["elements"] == ne}
        print(f"  exudyn {ne} el. settings: {text}")
    if matched is None:
        print("no Exudyn run is as accurate as jflex: add finer --exudyn-configs")
    else:
        print(
            f"jflex / matched Exudyn ({matched['elements']} el., {matched['steps']} steps): "
            f"{r['warm_s'] / matched['solve_s']:.2f}x wall, {r['cpu_s'] / matched['cpu_s']:.2f}x "
            f"cpu (load average {r['load']:.1f} at the end)"
        )


def _config(text: str) -> tuple[int, int]:
    """An Exudyn run "EL:STEPS"."""
    elements, steps = text.split(":")
    return int(elements), int(steps)


def _case(text: str) -> tuple[int, float | None]:
    k, _, step = text.partition(":")
    return int(k), float(step) if step else None


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--spin-up", nargs="*", type=_case, default=[(1, None), (2, None), (4, None), (8, None)]
    )
    p.add_argument(
        "--manipulator", nargs="*", type=_case, default=[(1, None), (2, None), (4, None), (8, None)]
    )
    p.add_argument("--exudyn", type=int, default=0, metavar="K")
    p.add_argument(
        "--exudyn-configs",
        nargs="*",
        type=_config,
        default=[
            (16, 1500),
            (20, 2500),
            (24, 2000),
            (24, 2500),
            (28, 2500),
            (32, 2500),
            (32, 3000),
        ],
        metavar="EL:STEPS",
    )
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--child", nargs=3, metavar=("EXAMPLE", "FRAMES", "STEP"))
    p.add_argument("--exudyn-child", nargs="+")
    a = p.parse_args()
    if a.child:
        step = float(a.child[2]) if a.child[2] != "default" else None
        print(json.dumps(child(a.child[0], int(a.child[1]), step)))
        return
    if a.exudyn_child:
        k, repeats, *cfg = a.exudyn_child
        print(json.dumps(exudyn_child(int(k), [_config(c) for c in cfg], int(repeats))))
        return
    print("example, frames, elements, peak error [% of ref. peak], RMSE [%], whole job [s],")
    print("first simulate (compile included) [s], warm simulate [s]; fresh process each")
    for example, cases in (("spin-up", a.spin_up), ("spatial-manipulator", a.manipulator)):
        for k, step in cases:
            env = {**os.environ, "JFLEX_NO_CACHE": "1"}
            r = _run_child(["--child", example, str(k), str(step or "default")], env)
            print(
                f"{example:20s} k={k:<2d} {r['elements']:2d} el."
                + (f" (step {step} s)" if step else "")
                + f"  peak {r['peak_error_pct']:+7.3f} %"
                f"  RMSE {r['rmse_pct']:6.3f} %  job {r['job_s']:6.1f} s"
                f"  first {r['first_call_s']:6.1f} s  warm {r['warm_call_s']:6.2f} s",
                flush=True,
            )
    if a.exudyn:
        exudyn_comparison(a.exudyn, a.exudyn_configs, a.repeats)


if __name__ == "__main__":
    main()
