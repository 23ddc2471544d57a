"""jflex against Exudyn on the paper's flexible spin-up beam, in one process (issue 6).

    python benchmarks/compare_exudyn.py [--repeats 3] [--batch 256] [--elements 2]
                                        [--solver generalized-alpha] [--dt 0.01]
                                        [--newton-tol 1e-8]
                                        [--modeling 1 10 50] [--json out.json]

Prints absolute figures, accuracy against ``spinup_flexible.csv`` (max |error| of the tip
transverse deflection over 0-20 s) and the ratios of the issue's targets:

- modeling time (build + trace + compile of ``simulate``) for --modeling element counts,
  in this process (no persistent cache: JFLEX_NO_CACHE=1 is set here) and in a second
  process loading the compiled program from a fresh persistent cache;
- one run after compilation (median of --repeats) with --solver (generalized-alpha with
  fixed --dt steps and Newton's tolerance --newton-tol, or implicit: Kvaerno5 rtol 1e-6),
  its error against the reference and against a converged jflex run (10 elements, dt / 4:
  the discretisation error), against
  Exudyn's ``SolveDynamic`` (ANCF cable) for each of --exudyn-configs (elements:steps):
  the issue's 8:4000 and the cheapest one at least as accurate as jflex (matched accuracy);
- the same run with many elements (--fifty elements:steps, default 50:2000) against
  Exudyn's ANCF cable with as many elements and the given steps (issue 17 goal 2);
- a --batch ``jax.vmap`` over the final hub rate: time per variant against Exudyn's run;
  with --sharded also split over one XLA CPU device per core (``jflex.studies.sharded_map``
  in a child process with ``--xla_force_host_platform_device_count`` set to the core count;
  each device runs its members on a thread of its own);
- ``jax.grad`` of a trajectory loss (mean squared tip error against the reference) with
  respect to 4 parameters (E, rho, I, omega_s) against one forward run of the same loss;
- the spatial manipulator's whole job (build, static equilibrium, compile, run 3 s with
  1 ms generalized-alpha steps) with 2 elements, in fresh processes, against the paper's
  MapleSim (< 10 s) and ADAMS (2.6 min), and against Exudyn's whole job (3D geometrically
  exact beam, --exudyn-manipulator-configs) at matched accuracy against
  ``spatial_manipulator.csv``.

Wall times are medians, cpu the process CPU time (all threads) of the same calls: on a
shared machine the wall time includes waiting for a core, cpu does not.
"""

from __future__ import annotations

import os
import sys

os.environ["JFLEX_NO_CACHE"] = "1"  # this process measures compilation itself
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# the child of --sharded: one XLA CPU device per core for the sharded batch alone (in
# this process, a single run on the first of 2 devices ran up to 1.7x slower)
DEVICES_FLAG = f"--xla_force_host_platform_device_count={os.cpu_count() or 1}"
if "--sharded-child" in sys.argv and "device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " " + DEVICES_FLAG

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jflex  # noqa: E402
import jflex.studies  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
T1 = 20.0


def reference():
    d = np.genfromtxt(
        jflex.examples.reference_dir() / "spinup_flexible.csv", delimiter=",", names=True
    )
    return np.asarray(d["t"]), np.asarray(d["tip_transverse"])


def timed(fn, *args):
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args)
    jax.block_until_ready(jax.tree.leaves(out))
    return out, time.perf_counter() - w, time.process_time() - c


def median_times(fn, *args, repeats=3):
    ws, cs = [], []
    for _ in range(repeats):
        _, w, c = timed(fn, *args)
        ws.append(w)
        cs.append(c)
    return statistics.median(ws), statistics.median(cs)


# ------------------------------------------------------------------ jflex spin-up
def with_params(model, prm):
    """The spin-up model with E, rho, I (= Iy = Iz, J = 2 I) and omega_s replaced by `prm`
    (arrays: traced under jit/vmap/grad; the structure is unchanged, nothing recompiles)."""
    sec = lambda m: m.bodies[1].beam.sections[0]
    I = prm["second_moment"]
    model = eqx.tree_at(
        lambda m: (sec(m).E, sec(m).rho, sec(m).Iy, sec(m).Iz, sec(m).J),
        model,
        (prm["youngs_modulus"], prm["density"], I, I, 2.0 * I),
    )
    return eqx.tree_at(lambda m: m.joints[0].driver.omega_s, model, prm["omega_s"])


def make_solver(kind, dt, newton_tol=1e-8):
    """The jflex integrator of a run: generalized-alpha with steps `dt` [s] and Newton's
    relative and absolute tolerance `newton_tol` on (q_ddot, lambda) (1e-8: its default),
    or Kvaerno5."""
    if kind == "generalized-alpha":
        return jflex.solvers.GeneralizedAlpha(dt=dt, newton_rtol=newton_tol, newton_atol=newton_tol)
    return jflex.solvers.Implicit()  # Kvaerno5, rtol 1e-6


def tip_history(model, params, ts, solver, mode="reverse"):
    """Tip transverse deflection [m] at `ts` of the spin-up `model` with `params` (`mode`:
    simulate's differentiation mode)."""
    sol = jflex.simulate(
        with_params(model, params), T1, ts=ts, throw=False, solver=solver, mode=mode
    )
    return sol.tip_deflection("beam")[:, 1]


def modeling_time(n, solver, t1=0.1):
    """Build + trace + compile of simulate for n elements (a short run: the time is all
    compile), measured as the first call minus the median of three more."""
    model = lambda: jflex.examples.spin_up_beam(n_elements=n)
    run = lambda: jflex.simulate(model(), t1, n_save=11, solver=solver).q
    _, first, _ = timed(run)
    again = median_times(run, repeats=3)[0]
    return first - again


_SECOND_PROCESS = """
import os, sys, time
t = time.perf_counter()
import jflex
import jax.monitoring as mon
hits = []
mon.register_event_listener(lambda name, **kw: hits.append(name) if name.endswith("cache_hits") else None)
m = jflex.examples.spin_up_beam(n_elements=int(sys.argv[1]))
s = jflex.solvers.GeneralizedAlpha(dt=float(sys.argv[2])) if len(sys.argv) > 2 else None
jflex.simulate(m, 0.1, n_save=11, solver=s).q.block_until_ready()
print(time.perf_counter() - t, len(hits))
"""


def second_process_modeling(n, cache_dir, dt=None):
    """Wall time [s] of a whole process (import, build, simulate 0.1 s) with the persistent
    cache in `cache_dir`: run once to fill it, then measured; returns (cold, warm, hits)."""
    env = {k: v for k, v in os.environ.items() if k != "JFLEX_NO_CACHE"}
    env.update(JFLEX_CACHE_DIR=str(cache_dir), PYTHONPATH=str(ROOT))
    out = []
    for _ in range(2):
        r = subprocess.run(
            [sys.executable, "-c", _SECOND_PROCESS, str(n)] + ([str(dt)] if dt else []),
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        wall, hits = r.stdout.split()
        out.append((float(wall), int(hits)))
    return out[0][0], out[1][0], out[1][1]


# ------------------------------------------------------------------ manipulator
_MANIPULATOR_JOB = """
import sys, time
t = time.perf_counter()
import numpy as np
import jflex
ex = jflex.examples.get_example("spatial-manipulator")
m = ex.build(n_elements=2)
y0 = ex.initial_state(m)
ga = jflex.solvers.GeneralizedAlpha(dt=1e-3)
ts = np.linspace(0, 3, 3001)
sol = jflex.simulate(m, 3.0, ts=ts, y0=y0, solver=ga)
out = ex.outputs(sol)
d = np.stack([np.asarray(out[k]) for k in ("tip_y_b", "tip_z_b", "tip_x_b_shortening")], 1)
wall = time.perf_counter() - t
np.savez(sys.argv[1], t=ts, d=d)
print(wall)
"""

_EXUDYN_MANIPULATOR_JOB = """
import sys, time
t = time.perf_counter()
import numpy as np
sys.path.insert(0, sys.argv[2])
import exudyn_models
ts, d, build_s, solve_s = exudyn_models.manipulator(int(sys.argv[3]), int(sys.argv[4]))
wall = time.perf_counter() - t
np.savez(sys.argv[1], t=ts, d=d)
print(wall, build_s, solve_s)
"""


def manipulator_accuracy(t, d):
    """Max |error| and RMS error [m] of the tip's (y_b, z_b) against
    spatial_manipulator.csv, over both components, and the peak |d|."""
    ref = np.genfromtxt(
        jflex.examples.reference_dir() / "spatial_manipulator.csv", delimiter=",", names=True
    )
    err = np.stack(
        [np.interp(ref["t"], t, d[:, j]) - ref[k] for j, k in enumerate(("tip_y_b", "tip_z_b"))]
    )
    return dict(
        max_err=float(np.max(np.abs(err))),
        rmse=float(np.sqrt(np.mean(err**2))),
        peak=float(np.max(np.linalg.norm(d, axis=1))),
    )


def _run_job(script, env, *args):
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out.npz"
        r = subprocess.run(
            [sys.executable, "-c", script, str(out), *map(str, args)],
            env=env,
            capture_output=True,
            text=True,
        )
        if r.returncode:
            raise RuntimeError(f"job failed:\n{r.stderr[-3000:]}")
        z = np.load(out)
        return [float(x) for x in r.stdout.split()[-3:]], z["t"], z["d"]


def manipulator_job(cache_dir):
    """Whole job in fresh processes: no cache, then twice with a persistent cache (the
    second loads the programs from disk). Returns wall times and the accuracy."""
    base = {k: v for k, v in os.environ.items() if not k.startswith("JFLEX_")}
    base["PYTHONPATH"] = str(ROOT)
    res = {}
    for label, extra in (
        ("no_cache", {"JFLEX_NO_CACHE": "1"}),
        ("cache_cold", {"JFLEX_CACHE_DIR": str(cache_dir)}),
        ("cache_warm", {"JFLEX_CACHE_DIR": str(cache_dir)}),
    ):
        (wall, *_), t, d = _run_job(_MANIPULATOR_JOB, {**base, **extra})
        res[label] = wall
    res.update(manipulator_accuracy(t, d))
    return res


def exudyn_manipulator_jobs(configs):
    """Exudyn's manipulator (benchmarks/exudyn_models.py) as whole jobs in fresh processes
    (import, build, static equilibrium, solve) for "elements:steps" configs."""
    from exudyn_models import manipulator_settings, settings_text

    rows = []
    for c in configs:
        ne, ns = (int(x) for x in c.split(":"))
        print(f"  exudyn manipulator {ne} el. settings: {settings_text(manipulator_settings(ne))}")
        (wall, build_s, solve_s), t, d = _run_job(
            _EXUDYN_MANIPULATOR_JOB, dict(os.environ), HERE, ne, ns
        )
        rows.append(
            dict(
                elements=ne,
                steps=ns,
                wall=wall,
                build=build_s,
                solve=solve_s,
                **manipulator_accuracy(t, d),
                settings=manipulator_settings(ne),
            )
        )
        print(
            f"  exudyn manipulator {ne} el., {ns} steps: whole job {wall:.2f} s (build + "
            f"static {build_s:.2f} s, solve {solve_s:.2f} s), max err {rows[-1]['max_err']:.2e}"
            f" m, rmse {rows[-1]['rmse']:.2e} m"
        )
    return rows


def exudyn_spin_up_timed(n_elements, steps, repeats, t_ref, v_ref):
    """Exudyn's ANCF spin-up `repeats` times: (wall times, cpu times, max |error| against
    the reference tip deflection v_ref at t_ref)."""
    from exudyn_models import spin_up

    ws, cs = [], []
    for _ in range(max(1, repeats)):
        c = time.process_time()
        t, vx, _, _, w = spin_up(n_elements=n_elements, n_steps=steps)
        ws.append(w)
        cs.append(time.process_time() - c)
    return ws, cs, float(np.max(np.abs(np.interp(t_ref, t, vx) - v_ref)))


def sharded_batch(a):
    """The --sharded batch's figures from a child process with one CPU device per core
    (`--sharded-child`, its output captured), or why there are none."""
    with tempfile.TemporaryDirectory() as tmp:
        js = Path(tmp) / "sharded.json"
        args = ["--sharded-child", "--json", str(js), "--batch", str(a.batch)]
        args += ["--elements", str(a.elements), "--repeats", str(a.repeats)]
        args += ["--solver", a.solver, "--dt", str(a.dt), "--newton-tol", str(a.newton_tol)]
        args += ["--skip", "modeling", "exudyn", "run", "fifty", "grad", "manipulator"]
        child = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True)
        found = json.loads(js.read_text()).get("batch_sharded") if js.exists() else None
    return found or f"the child process failed: {child.stderr.strip()[-1000:]}"


def main(argv=None):
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--elements", type=int, default=2, help="jflex elements for the runs")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--modeling", type=int, nargs="*", default=[1, 10, 50])
    p.add_argument(
        "--solver", choices=["generalized-alpha", "implicit"], default="generalized-alpha"
    )
    p.add_argument("--dt", type=float, default=0.01, help="generalized-alpha step [s]")
    p.add_argument(
        "--newton-tol",
        type=float,
        default=1e-8,
        help="generalized-alpha Newton tolerance (rtol = atol) on the accelerations; "
        "1e-8 is jflex's default; on the spin-up, Newton's first correction from its "
        "extrapolated start is ~1e-4 (1 + |x|), so at 1e-4 most steps stop after it",
    )
    p.add_argument(
        "--exudyn-configs",
        nargs="*",
        default=["8:4000", "4:2000", "3:2000", "2:2000"],
        help="Exudyn runs as elements:steps (the first is the issue's yardstick)",
    )
    p.add_argument(
        "--exudyn-manipulator-configs",
        nargs="*",
        default=["2:1500", "3:1500", "4:1500", "8:1500", "32:3000"],
        help="Exudyn manipulator runs as elements:steps",
    )
    p.add_argument(
        "--skip",
        nargs="*",
        default=[],
        help="parts to skip: modeling exudyn run fifty batch grad manipulator",
    )
    p.add_argument(
        "--fifty",
        default="50:2000",
        help="the many-element comparison as elements:Exudyn steps (jflex: --solver, --dt)",
    )
    p.add_argument("--json", type=Path)
    p.add_argument(
        "--sharded",
        action="store_true",
        help="also time the batch sharded over the cores (in a child process with one XLA "
        "CPU device per core)",
    )
    p.add_argument("--sharded-child", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    R = {"elements": a.elements, "batch_size": a.batch, "repeats": a.repeats}
    R["argv"] = list(sys.argv[1:] if argv is None else argv)

    def save():  # after each part, so that an interrupted run keeps what it measured
        if a.json:
            a.json.write_text(json.dumps(R, indent=1))

    t_ref, v_ref = reference()
    ts = jnp.asarray(t_ref)
    peak_ref = float(v_ref.min())
    print(f"jax {jax.__version__}, jflex {jflex.__version__}, {os.cpu_count()} cores, float64")

    solver = make_solver(a.solver, a.dt, a.newton_tol)
    label = (
        f"generalized-alpha h {a.dt:g} s, Newton tolerance {a.newton_tol:g}"
        if a.solver != "implicit"
        else "Kvaerno5 rtol 1e-6"
    )
    R["solver"] = label
    if "modeling" not in a.skip:
        print(f"\nModeling time of the spin-up beam (build + trace + compile of simulate, {label})")
        R["modeling"] = {}
        dt = a.dt if a.solver != "implicit" else None
        with tempfile.TemporaryDirectory() as d:
            for n in a.modeling:
                m = modeling_time(n, solver)
                cold, warm, hits = second_process_modeling(n, Path(d) / f"n{n}", dt)
                R["modeling"][n] = dict(
                    in_process=m, process_cold=cold, process_warm=warm, hits=hits
                )
                print(
                    f"  {n:>3} elements: {m:6.2f} s in process; whole 2nd process (import + "
                    f"build + run) {cold:6.2f} s without, {warm:6.2f} s with the disk cache "
                    f"({hits} hits)"
                )

    save()
    # one run
    n = a.elements
    model = jflex.examples.spin_up_beam(n_elements=n)
    defaults = dict(youngs_modulus=7e10, density=3000.0, second_moment=2e-7, omega_s=6.0)
    params = {k: jnp.asarray(v) for k, v in defaults.items()}
    f = jax.jit(lambda prm: tip_history(model, prm, ts, solver))
    if "run" not in a.skip:
        v, first, _ = timed(f, params)
        run_w, run_c = median_times(f, params, repeats=a.repeats)
        err = float(np.max(np.abs(np.asarray(v) - v_ref)))
        # the discretisation error: against a converged jflex run (10 elements, dt / 4)
        fine = jflex.examples.spin_up_beam(n_elements=10)
        fine_solver = make_solver(a.solver, a.dt / 4)  # Newton at the default 1e-8
        v_fine = np.asarray(tip_history(fine, params, ts, fine_solver))
        disc = float(np.max(np.abs(np.asarray(v) - v_fine)))
        err_fine = float(np.max(np.abs(v_fine - v_ref)))
        R["jflex_run"] = dict(
            wall=run_w,
            cpu=run_c,
            first_call=first,
            max_err=err,
            discretisation_err=disc,
            converged_err=err_fine,
            peak=float(np.min(v)),
        )
        print(
            f"\njflex spin-up, {n} elements, {label}: run {run_w:.3f} s (cpu {run_c:.3f} s), "
            f"first call {first:.1f} s; peak {float(np.min(v)):.5f} m (reference "
            f"{peak_ref:.5f}), max |error| {err:.2e} m\n"
            f"  against converged jflex (10 elements, dt / 4) {disc:.2e} m; converged jflex "
            f"against the reference {err_fine:.2e} m (the FFR beam's foreshortening "
            f"approximation against the exact beam)"
        )
    if "exudyn" not in a.skip:
        from exudyn_models import settings_text, spinup_settings

        R["exudyn_runs"] = []
        R.setdefault("exudyn_settings", {})
        print("\nExudyn settings (benchmarks/exudyn_models.py; check: exudyn_settings_check.py):")
        for ne in sorted({int(c.split(":")[0]) for c in a.exudyn_configs}):
            R["exudyn_settings"][f"spin-up {ne} el."] = spinup_settings(ne)
            print(f"  spin-up {ne} el.: {settings_text(spinup_settings(ne))}")
        for cfg in a.exudyn_configs:
            ne, steps = (int(x) for x in cfg.split(":"))
            ws, cs, ex_err = exudyn_spin_up_timed(ne, steps, a.repeats, t_ref, v_ref)
            R["exudyn_runs"].append(
                dict(
                    elements=ne,
                    steps=steps,
                    wall=statistics.median(ws),
                    cpu=statistics.median(cs),
                    max_err=ex_err,
                )
            )
            print(
                f"Exudyn ANCF cable {ne} elements, {steps} generalized-alpha steps: solve "
                f"{statistics.median(ws):.3f} s (cpu {statistics.median(cs):.3f} s); "
                f"max |error| {ex_err:.2e} m"
            )
        R["exudyn_run"] = R["exudyn_runs"][0]  # the yardstick
        if "jflex_run" in R:
            jr = R["jflex_run"]
            ok = [r for r in R["exudyn_runs"] if r["max_err"] <= jr["max_err"]]
            R["exudyn_matched"] = min(ok, key=lambda r: r["wall"]) if ok else None
            for name, ex in (("the issue's", R["exudyn_run"]), ("matched", R["exudyn_matched"])):
                if ex is None:
                    print(f"  no Exudyn run is as accurate as jflex ({jr['max_err']:.2e} m)")
                    continue
                print(
                    f"  ratio jflex run / Exudyn solve ({name}: {ex['elements']} el., "
                    f"{ex['steps']} steps, {ex['max_err']:.2e} m): {jr['wall'] / ex['wall']:.3f} "
                    f"wall, {jr['cpu'] / ex['cpu']:.3f} cpu (target <= 0.5)"
                )

    save()
    if "fifty" not in a.skip:
        # issue 17 goal 2: the same 20 s at many elements, jflex against Exudyn's ANCF
        n50, steps50 = (int(x) for x in a.fifty.split(":"))
        model50 = jflex.examples.spin_up_beam(n_elements=n50)
        f50 = jax.jit(lambda prm: tip_history(model50, prm, ts, solver))
        v50, first50, _ = timed(f50, params)
        w50, c50 = median_times(f50, params, repeats=a.repeats)
        err50 = float(np.max(np.abs(np.asarray(v50) - v_ref)))
        R["fifty"] = dict(
            elements=n50, wall=w50, cpu=c50, first_call=first50, max_err=err50, steps=steps50
        )
        print(
            f"\njflex spin-up, {n50} elements, {label}: run {w50:.3f} s (cpu {c50:.3f} s), "
            f"first call {first50:.1f} s; max |error| {err50:.2e} m"
        )
        try:
            from exudyn_models import settings_text, spinup_settings
        except ImportError:
            print("  Exudyn is not installed (pip install -e '.[bench]'): no comparison")
        else:
            ws, cs, ex_err = exudyn_spin_up_timed(n50, steps50, a.repeats, t_ref, v_ref)
            R["fifty"]["exudyn"] = dict(
                wall=statistics.median(ws), cpu=statistics.median(cs), max_err=ex_err
            )
            R.setdefault("exudyn_settings", {})[f"spin-up {n50} el."] = spinup_settings(n50)
            print(
                f"Exudyn ANCF cable {n50} elements, {steps50} steps "
                f"({settings_text(spinup_settings(n50))}): solve {statistics.median(ws):.3f} s "
                f"(cpu {statistics.median(cs):.3f} s); max |error| {ex_err:.2e} m\n"
                f"  ratio jflex run / Exudyn solve ({n50} el.): "
                f"{w50 / statistics.median(ws):.3f} wall, {c50 / statistics.median(cs):.3f} cpu "
                "(target <= 0.5)"
            )

    save()
    if a.sharded_child:  # only the sharded batch, reported in --json
        omegas = jnp.linspace(5.0, 7.0, a.batch)
        fs = lambda w: tip_history(model, {**params, "omega_s": w}, ts, solver)
        vs, first_s, _ = timed(jflex.studies.sharded_map, fs, omegas)
        sw, sc = median_times(jflex.studies.sharded_map, fs, omegas, repeats=max(1, a.repeats - 1))
        R["batch_sharded"] = dict(
            wall=sw,
            cpu=sc,
            per_variant=sw / a.batch,
            first_call=first_s,
            devices=jax.device_count(),
            values=np.asarray(vs).tolist(),
        )
        save()
        return R
    if "batch" not in a.skip:
        omegas = jnp.linspace(5.0, 7.0, a.batch)
        fb = jax.jit(jax.vmap(lambda w: tip_history(model, {**params, "omega_s": w}, ts, solver)))
        vb, first_b, _ = timed(fb, omegas)
        bw, bc = median_times(fb, omegas, repeats=max(1, a.repeats - 1))
        ok = bool(np.all(np.isfinite(np.asarray(vb))))
        # the member at the default rate equals the single run
        i6 = int(np.argmin(np.abs(np.asarray(omegas) - 6.0)))
        v6 = np.asarray(tip_history(model, {**params, "omega_s": omegas[i6]}, ts, solver))
        dev = float(np.max(np.abs(np.asarray(vb)[i6] - v6)))
        R["batch"] = dict(
            wall=bw,
            cpu=bc,
            per_variant=bw / a.batch,
            first_call=first_b,
            all_finite=ok,
            member_vs_single=dev,
        )
        print(
            f"\nvmap batch of {a.batch} hub rates: {bw:.2f} s (cpu {bc:.2f} s), "
            f"{1e3 * bw / a.batch:.1f} ms per variant; all finite: {ok}; a member against "
            f"its single run: {dev:.1e} m"
        )
        runs = [("vmap, 1 device", bw)]
        bs = sharded_batch(a) if a.sharded and (os.cpu_count() or 1) > 1 else None
        if isinstance(bs, str):  # recorded; the other parts go on
            R["batch_sharded"] = bs
            print(f"sharded batch: {bs}")
        elif bs is not None:
            vs = np.asarray(bs.pop("values"))
            bs["vs_vmap"] = dev_s = float(np.max(np.abs(vs - np.asarray(vb))))
            R["batch_sharded"] = bs
            sw, sc, nd = bs["wall"], bs["cpu"], bs["devices"]
            print(
                f"sharded over {nd} CPU devices (one per core, in a child process): {sw:.2f} s "
                f"(cpu {sc:.2f} s), {1e3 * sw / a.batch:.1f} ms per variant; against the "
                f"vmap batch: {dev_s:.1e} m"
            )
            runs.append((f"sharded, {nd} devices", sw))
        if "exudyn_run" in R:
            for name, ex in (
                ("the issue's", R["exudyn_run"]),
                ("matched", R.get("exudyn_matched")),
            ):
                for how, w in runs if ex else ():
                    print(
                        f"  ratio per variant ({how}) / Exudyn solve ({name}): "
                        f"{w / a.batch / ex['wall']:.4f} (target <= 0.25)"
                    )

    save()
    if "grad" not in a.skip:
        vref = jnp.asarray(v_ref)
        # jax.grad needs mode "reverse" (the default), jax.jacfwd mode "forward"
        loss_with = lambda s, mode="reverse": (
            lambda prm: jnp.mean((tip_history(model, prm, ts, s, mode) - vref) ** 2)
        )
        scale = {k: jnp.asarray(v) for k, v in defaults.items()}
        # gradients w.r.t. relative changes, so that the four entries are comparable
        rel_with = lambda s, mode="reverse": (
            lambda z: loss_with(s, mode)({k: scale[k] * (1.0 + z[i]) for i, k in enumerate(scale)})
        )
        fl = jax.jit(rel_with(solver))
        z = jnp.zeros(4)
        timed(fl, z)
        lw, lc = median_times(fl, z, repeats=a.repeats)
        R["grad"] = dict(loss_wall=lw, loss_cpu=lc)
        for mode, fg in (
            ("grad", jax.jit(jax.grad(rel_with(solver)))),
            ("jacfwd", jax.jit(jax.jacfwd(rel_with(solver, "forward")))),
        ):
            g, gfirst, _ = timed(fg, z)
            gw, gc = median_times(fg, z, repeats=a.repeats)
            R["grad"][mode] = dict(
                wall=gw, cpu=gc, ratio=gw / lw, grad=[float(x) for x in g], first_call=gfirst
            )
            print(
                f"\njax.{mode} of the trajectory loss w.r.t. (E, rho, I, omega_s): {gw:.3f} s "
                f"(cpu {gc:.3f}) vs forward {lw:.3f} s (cpu {lc:.3f}): ratio {gw / lw:.2f} "
                f"(target <= 4); dloss/dlog p = {np.asarray(g)}"
            )

    save()
    if "manipulator" not in a.skip:
        with tempfile.TemporaryDirectory() as d:
            mres = manipulator_job(Path(d))
        R["manipulator"] = mres
        print(
            f"\nSpatial manipulator, 2 elements, whole job (fresh process: import, build, "
            f"static equilibrium, compile, run 3 s): {mres['no_cache']:.1f} s without the "
            f"cache, {mres['cache_warm']:.1f} s with a warm cache; peak |d| "
            f"{mres['peak']:.4f} m (reference 0.6983), tip (y_b, z_b) max err "
            f"{mres['max_err']:.2e} m, rmse {mres['rmse']:.2e} m. Paper: MapleSim < 10 s, "
            "ADAMS 156 s"
        )
        try:
            import exudyn  # noqa: F401

            rows = exudyn_manipulator_jobs(a.exudyn_manipulator_configs)
        except ImportError:
            rows = None
            print("  Exudyn is not installed (pip install -e '.[bench]'): no comparison")
        if rows:
            R["exudyn_manipulator"] = rows
            ok = [r for r in rows if r["max_err"] <= mres["max_err"] and r["rmse"] <= mres["rmse"]]
            match = min(ok, key=lambda r: r["wall"]) if ok else None
            R["exudyn_manipulator_matched"] = match
            if match:
                print(
                    f"  matched accuracy: Exudyn {match['elements']} el., {match['steps']} steps "
                    f"(max err {match['max_err']:.2e} m, rmse {match['rmse']:.2e} m), whole job "
                    f"{match['wall']:.2f} s: jflex / Exudyn {mres['no_cache'] / match['wall']:.1f}"
                    f" without the cache, {mres['cache_warm'] / match['wall']:.1f} with a warm one"
                )
            else:
                print("  no Exudyn configuration is as accurate as jflex")

    save()
    return R


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    main()
