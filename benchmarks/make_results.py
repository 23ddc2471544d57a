"""Generate benchmarks/RESULTS.md: run compare_exudyn.py and bench_fem.py, write the
machine, the versions, the issue-6 targets with the measured figures, and the raw output.

    python benchmarks/make_results.py [--repeats 3] [--batch 256] [compare_exudyn options]

Options after the known ones are passed to compare_exudyn.py (e.g. ``--modeling 1 10 50``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
KEPT_FROM = "## bench_dae.py output"


def _run(args, **extra_env):
    env = {**os.environ, "PYTHONPATH": str(HERE.parent), **extra_env}
    r = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"{args[0]} failed:\n{r.stdout}\n{r.stderr[-4000:]}")
    return r.stdout


def _version(pkg):
    try:
        return metadata.version(pkg)
    except metadata.PackageNotFoundError:
        return "not installed"


def _cpu():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    p.add_argument(
        "--from-json",
        type=Path,
        help="tabulate a saved compare_exudyn.py --json "
        "result (and its printed output in the same path with .txt) instead",
    )
    a, rest = p.parse_known_args()
    if a.from_json:
        R = json.loads(a.from_json.read_text())
        txt = a.from_json.with_suffix(".txt")
        compare = txt.read_text() if txt.exists() else "(not kept)"
    else:
        with tempfile.TemporaryDirectory() as d:
            js = Path(d) / "r.json"
            compare = _run([str(HERE / "compare_exudyn.py"), "--json", str(js), *rest])
            R = json.loads(js.read_text())
    # bench_fem measures XLA compilation itself: without the persistent cache
    fem = _run(
        [str(HERE / "bench_fem.py"), "--elements", "1", "10", "50", "100"], JFLEX_NO_CACHE="1"
    )
    rows = []
    if "modeling" in R:
        ms = {int(k): v for k, v in R["modeling"].items()}
        flat = max(v["in_process"] for v in ms.values()) / min(v["in_process"] for v in ms.values())
        rows.append(
            (
                "Modeling time, spin-up, 1-50 elements",
                "< 5 s, flat",
                ", ".join(f"{n} el.: {v['in_process']:.1f} s" for n, v in ms.items())
                + f" (max/min {flat:.2f})",
            )
        )
        rows.append(
            (
                "Second process, same structure (persistent cache)",
                "skips compilation",
                ", ".join(
                    f"{n} el.: {v['process_warm']:.1f} s vs {v['process_cold']:.1f} s "
                    f"({v['hits']} cache hits)"
                    for n, v in ms.items()
                )
                + " (whole process: import + build + trace + run)",
            )
        )
    if "jflex_run" in R and "exudyn_run" in R:
        j, e, em = R["jflex_run"], R["exudyn_run"], R.get("exudyn_matched")
        solver = R["solver"]
        cmp = lambda x: (
            f"{j['wall']:.3f} s vs {x['wall']:.3f} s: {j['wall'] / x['wall']:.3f}x wall, "
            f"{j['cpu'] / x['cpu']:.3f}x cpu"
        )
        rows.append(
            (
                f"One run ({R['elements']} el., {solver}) vs Exudyn, "
                f"ANCF {e['elements']} el., {e['steps']} steps",
                "<= 0.5x (issue 6)",
                cmp(e),
            )
        )
        if em:
            rows.append(
                (
                    f"... vs Exudyn at matched accuracy (cheapest run at least as accurate: "
                    f"{em['elements']} el., {em['steps']} steps)",
                    "<= 0.5x (issue 17 goal 3)",
                    cmp(em),
                )
            )
        extra = (
            f"; against converged jflex {j['discretisation_err']:.2e} m; converged jflex "
            f"against the reference {j['converged_err']:.2e} m (FFR model error)"
        )
        rows.append(
            (
                "Accuracy, max abs error vs spinup_flexible.csv",
                "1e-3 m",
                f"jflex {j['max_err']:.2e} m{extra}; Exudyn "
                + ", ".join(
                    f"{r['elements']}:{r['steps']} {r['max_err']:.1e} m" for r in R["exudyn_runs"]
                ),
            )
        )
    f50 = R.get("fifty")
    if isinstance(f50, dict) and isinstance(f50.get("exudyn"), dict):
        x = f50["exudyn"]
        rows.append(
            (
                f"{f50['elements']}-element spin-up, 20 s ({R['solver']}) vs Exudyn ANCF "
                f"{f50['elements']} el., {f50['steps']} steps",
                "<= 0.5x (issue 17 goal 2)",
                f"{f50['wall']:.3f} s vs {x['wall']:.3f} s: {f50['wall'] / x['wall']:.3f}x wall, "
                f"{f50['cpu'] / x['cpu']:.3f}x cpu (max err {f50['max_err']:.1e} m vs "
                f"{x['max_err']:.1e} m)",
            )
        )
    if isinstance(R.get("batch"), dict) and "exudyn_run" in R:
        b = R["batch"]
        size = round(b["wall"] / b["per_variant"])
        em = R.get("exudyn_matched")
        rows.append(
            (
                f"vmap batch ({size} variants), per variant, vs one Exudyn run",
                "<= 0.25x (issue 17 goal 5)",
                f"{1e3 * b['per_variant']:.1f} ms: {b['per_variant'] / R['exudyn_run']['wall']:.4f}x"
                + (f" ({b['per_variant'] / em['wall']:.4f}x matched)" if em else ""),
            )
        )
        bs = R.get("batch_sharded")
        if isinstance(bs, dict):
            rows.append(
                (
                    f"... sharded over {bs['devices']} CPU devices (one per core), per variant",
                    "<= 0.25x (issue 17 goal 5)",
                    f"{1e3 * bs['per_variant']:.1f} ms: "
                    f"{bs['per_variant'] / R['exudyn_run']['wall']:.4f}x"
                    + (f" ({bs['per_variant'] / em['wall']:.4f}x matched)" if em else ""),
                )
            )
    if "grad" in R:
        g = R["grad"]
        for mode in ("grad", "jacfwd"):
            if isinstance(g.get(mode), dict):
                rows.append(
                    (
                        f"jax.{mode} (4 parameters) vs forward",
                        "<= 4x (issue 17 goal 5)",
                        f"{g[mode]['wall']:.3f} s vs {g['loss_wall']:.3f} s: "
                        f"{g[mode]['ratio']:.2f}x",
                    )
                )
    if "manipulator" in R:
        m = R["manipulator"]
        rows.append(
            (
                "Spatial manipulator whole job, 2 el.",
                "MapleSim < 10 s, ADAMS 156 s",
                f"{m['no_cache']:.1f} s fresh, {m['cache_warm']:.1f} s with warm cache "
                f"(peak \\|d\\| {m['peak']:.4f} m, reference 0.6983 m; tip y_b, z_b max err "
                f"{m.get('max_err', float('nan')):.2e} m, rmse {m.get('rmse', float('nan')):.2e} m)",
            )
        )
        mm = R.get("exudyn_manipulator_matched")
        rows.append(
            (
                "Spatial manipulator vs Exudyn at matched accuracy (whole jobs)",
                "",
                (
                    f"Exudyn {mm['elements']} el., {mm['steps']} steps (max err "
                    f"{mm['max_err']:.2e} m, rmse {mm['rmse']:.2e} m): {mm['wall']:.2f} s; "
                    f"jflex / Exudyn {m['no_cache'] / mm['wall']:.1f}x fresh, "
                    f"{m['cache_warm'] / mm['wall']:.1f}x warm cache; Exudyn runs: "
                    + ", ".join(
                        f"{r['elements']}:{r['steps']} {r['wall']:.2f} s {r['max_err']:.1e} m"
                        for r in R["exudyn_manipulator"]
                    )
                )
                if mm
                else "not measured (Exudyn not installed or no configuration as accurate)",
            )
        )
    parts = {
        "modeling": "modeling time vs element count and the second process",
        "jflex_run": "jflex run",
        "fifty": "many-element run",
        "exudyn_run": "Exudyn run",
        "batch": "vmap batch",
        "grad": "jax.grad",
        "manipulator": "manipulator job",
    }
    missing = [v for k, v in parts.items() if not isinstance(R.get(k), dict)]
    if missing:
        rows.append(("Not measured in this run", "", ", ".join(missing)))
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",) * 3
    lines = [
        "# Benchmark results (generated by `python benchmarks/make_results.py`)",
        "",
        f"- Generated: {now}; command: `python benchmarks/make_results.py {' '.join(sys.argv[1:])}`"
        + (f" (compare_exudyn.py {' '.join(R['argv'])})" if "argv" in R else ""),
        f"- Machine: {_cpu()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}; "
        f"load average at the end {load[0]:.1f} (a shared machine: wall times include waiting "
        "for a core; the cpu columns do not)",
        f"- Python {platform.python_version()}, jax {_version('jax')}, diffrax {_version('diffrax')}, "
        f"equinox {_version('equinox')}, exudyn {_version('exudyn')}, numpy {_version('numpy')}",
        f"- Medians of {R['repeats']} runs after the first (compiling) call.",
        "",
        "## Targets (issues 6 and 17)",
        "",
        "| target | goal | measured |",
        "|---|---|---|",
        *[f"| {a_} | {b_} | {c_} |" for a_, b_, c_ in rows],
        "",
        "## Exudyn settings (benchmarks/exudyn_models.py)",
        "",
        *_exudyn_settings_lines(R),
        "",
        "## compare_exudyn.py output",
        "",
        "```",
        compare.strip(),
        "```",
        "",
        "## bench_fem.py output (body terms M, Q_v, Q_g of one beam)",
        "",
        "```",
        fem.strip(),
        "```",
        "",
    ]
    kept = ""
    if a.out.exists():  # sections added by other benchmarks (bench_dae.py) stay
        old = a.out.read_text()
        i = old.find(KEPT_FROM)
        kept = old[i:] if i >= 0 else ""
    a.out.write_text("\n".join(lines) + ("\n" + kept if kept else ""))
    print(a.out.read_text())


def _exudyn_settings_lines(R):
    """The Exudyn SimulationSettings of every Exudyn figure, one line per case."""
    cases = dict(R.get("exudyn_settings", {}))
    for r in R.get("exudyn_manipulator") or []:
        if "settings" in r:
            cases[f"manipulator {r['elements']} el."] = r["settings"]
    if not cases:
        return ["not recorded in this run (measured before issue 17's tuned settings)"]
    lines = [
        "Unset fields are Exudyn's defaults; `benchmarks/exudyn_settings_check.py` compares",
        "these settings with Exudyn's defaults (peak, wall time).",
        "",
    ]
    for case, st in cases.items():
        lines.append(f"- {case}: " + ", ".join(f"`{k}={v}`" for k, v in st.items()))
    return lines


if __name__ == "__main__":
    main()
