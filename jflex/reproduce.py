"""The paper's examples against the reference solutions: ``jflex reproduce``.

:func:`reproduce` runs a list of :class:`Case` specs (:data:`CASES`: the paper's
examples) through :func:`jflex.runner.run`, and writes overlay plots per example and
``REPORT.md`` with a summary table (:func:`report_table`).
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from . import results as R
from .runner import (
    RunResult,
    RunSpec,
    device_text,
    log_to,
    plot_columns,
    run,
    short_reason,
    versions,
)

__all__ = ["Case", "CASES", "CaseResult", "reproduce", "report_table", "write_report"]


@dataclasses.dataclass(frozen=True)
class Case:
    """One run of :func:`reproduce`: an example with builder keywords, its end time
    (None: the example's; `quick_t1` with ``--quick``), whether the run is expected to
    fail, and the output column whose peak goes into the table (default the first)."""

    name: str
    example: str
    params: dict = dataclasses.field(default_factory=dict)
    t1: float | None = None
    quick_t1: float | None = None
    expect_failure: bool = False
    primary: str | None = None
    dt: float | None = None
    description: str = ""
    solver: str | None = None


CASES: tuple[Case, ...] = (
    Case(
        "spin-up-nonlinear",
        "spin-up",
        {"n_elements": 5, "formulation": "nonlinear"},
        quick_t1=5.0,
        primary="tip_transverse",
        description="flexible spin-up beam with geometric stiffening (paper Fig. 4)",
    ),
    Case(
        "spin-up-linear",
        "spin-up",
        {"n_elements": 5, "formulation": "linear"},
        quick_t1=5.0,
        expect_failure=True,
        primary="tip_transverse",
        description="flexible spin-up beam without stiffening: diverges at ~4 s (paper Fig. 4)",
    ),
    Case(
        "spin-up-stiff-nonlinear",
        "spin-up-stiff",
        {"n_elements": 5, "formulation": "nonlinear"},
        quick_t1=5.0,
        primary="tip_transverse",
        description="stiff spin-up beam with geometric stiffening (paper Fig. 5)",
    ),
    Case(
        "spin-up-stiff-linear",
        "spin-up-stiff",
        {"n_elements": 5, "formulation": "linear"},
        quick_t1=5.0,
        primary="tip_transverse",
        description="stiff spin-up beam without stiffening: close to nonlinear (paper Fig. 5)",
    ),
    Case(
        "slider-crank",
        "slider-crank",
        {"crank_elements": 1, "rod_elements": 2, "formulation": "nonlinear"},
        quick_t1=0.3,
        primary="rod_mid_deflection",
        solver="generalized-alpha",
        description="flexible slider-crank, a closed loop (paper Fig. 7-8)",
    ),
    Case(
        "spatial-manipulator",
        "spatial-manipulator",
        {"n_elements": 2, "formulation": "nonlinear"},
        quick_t1=1.2,
        primary="tip_magnitude",
        solver="generalized-alpha",
        description="spatial manipulator with tip mass (paper Fig. 10-13)",
    ),
)


@dataclasses.dataclass
class CaseResult:
    case: Case
    run: RunResult | None
    status: str
    as_expected: bool
    error: str | None = None


def _status(case: Case, res: RunResult) -> tuple[str, bool]:
    if res.ok:
        st = "ok"
        if case.expect_failure:
            return st + " (expected to diverge!)", False
        return st, True
    st = f"diverged at t = {res.t_end:.3g} s: {short_reason(res.result_name, res.error)}"
    if case.expect_failure:
        return st + " (expected)", True
    return st, False


def reproduce(
    out: str | Path = "results",
    quick: bool = False,
    cases: Sequence[Case] | None = None,
    stream=None,
    plot: bool = True,
    heartbeat: bool = True,
) -> list[CaseResult]:
    """Run every case (default :data:`CASES`), write ``<case>.csv/.json/.npz/.png``,
    overlay plots per example and ``REPORT.md`` in `out`; progress goes to `stream`
    (default stderr). A case that raises (other than a SimulationError, which is recorded
    as a divergence) is reported as an error and the others still run."""
    cases = CASES if cases is None else tuple(cases)
    stream = sys.stderr if stream is None else stream
    log = log_to(stream)
    existing = R.check_output_folder(out, ("REPORT.md", *(f"{c.name}.*" for c in cases)))
    if existing:
        log(R.describe_replaced(out, existing))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    done: list[CaseResult] = []
    for i, case in enumerate(cases, 1):
        t1 = case.quick_t1 if (quick and case.quick_t1 is not None) else case.t1
        log(
            f"[{i}/{len(cases)}] {case.name}: {case.example} {case.params}"
            + (f", t1 = {t1:g} s" if t1 is not None else "")
            + f" (elapsed {time.perf_counter() - t_all:.0f} s)"
        )
        try:
            spec = RunSpec(
                case.example,
                case.params,
                t1=t1,
                dt=case.dt,
                solver=case.solver,
                out=out,
                stem=case.name,
                plot=plot,
                heartbeat=heartbeat,
                title=f"{case.name}: {case.description}" if case.description else None,
            )
            res = run(spec, lambda m: log("    " + m))
        except Exception as e:  # a broken case must not stop the others
            msg = f"{type(e).__name__}: {e}"
            log(f"[{i}/{len(cases)}] {case.name}: ERROR {msg}")
            done.append(CaseResult(case, None, f"error: {msg}", False, msg))
            continue
        status, good = _status(case, res)
        done.append(CaseResult(case, res, status, good))
        log(
            f"[{i}/{len(cases)}] {case.name}: {status} in {res.timings['total_s']:.1f} s "
            f"(elapsed {time.perf_counter() - t_all:.0f} s)"
        )
    overlays = _overlay_plots(done, out) if plot else {}
    report = write_report(done, out, quick=quick, overlays=overlays)
    log(f"wrote {report} (total {time.perf_counter() - t_all:.0f} s)")
    return done


def _overlay_plots(done: list[CaseResult], out: Path) -> dict:
    """One figure per example run by several cases (e.g. linear vs nonlinear, paper
    Fig. 4): ``compare-<example>.png``."""
    from jflex.examples import get_example

    by_ex: dict[str, list[CaseResult]] = {}
    for cr in done:
        if cr.run is not None:
            by_ex.setdefault(cr.case.example, []).append(cr)
    files = {}
    for name, crs in by_ex.items():
        if len(crs) < 2:
            continue
        ex = get_example(name)
        with_ref = [cr for cr in crs if cr.run.comparison is not None]
        ref = R.load_reference(ex.reference) if with_ref else None
        series = [(f"{cr.case.name}", cr.run.columns) for cr in crs]
        stops = [
            (f"{cr.case.name} stopped at {cr.run.t_end:.3g} s", cr.run.t_end)
            for cr in crs
            if not cr.run.ok
        ]
        t1 = max(cr.run.t1 for cr in crs)
        try:
            files[name] = plot_columns(
                out / f"compare-{name}.png",
                series,
                ex,
                ref,
                f"{name}: " + " vs ".join(cr.case.name for cr in crs),
                t1,
                stops,
            )
        except Exception:  # a plot problem must not lose the report
            pass
    return files


def _peak_cell(case: Case, res: RunResult) -> str:
    cols = [k for k in res.columns if k != "t"]
    key = case.primary if case.primary in res.columns else (cols[0] if cols else None)
    if key is None or res.columns[key].size == 0:
        return "n/a"
    u = res.units.get(key, "")
    p, tp = R.peak(res.columns["t"], res.columns[key])
    cell = f"{key}: {R.format_value(p, u)} @ {tp:.3g} s"
    if res.comparison is not None and key in res.comparison["columns"]:
        m = res.comparison["columns"][key]
        cell += f" vs {R.format_value(m['ref_peak'], u)} @ {m['t_ref_peak']:.3g} s"
        if res.comparison["t_end"] < res.t1 - 1e-9:
            cell += f" (t <= {res.comparison['t_end']:.3g} s)"
    else:
        cell += f" ({res.reference_note})"
    return cell


def _rmse_cell(case: Case, res: RunResult) -> str:
    if res.comparison is None:
        return "n/a"
    key = case.primary if case.primary in res.comparison["columns"] else None
    if key is None and res.comparison["columns"]:
        key = next(iter(res.comparison["columns"]))
    if key is None:
        return "n/a"
    m = res.comparison["columns"][key]
    u = res.units.get(key, "")
    rel = m["rel_rmse"]
    rel_s = f" ({100 * rel:.2g} %)" if rel is not None and math.isfinite(rel) else ""
    return f"{R.format_value(m['rmse'], u, 3)}{rel_s}"


def report_table(done: Sequence[CaseResult]) -> str:
    """The markdown summary table of :func:`reproduce`."""
    head = [
        "case",
        "elements",
        "formulation",
        "status",
        "peak vs reference peak",
        "RMSE",
        "run time",
    ]
    rows = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for cr in done:
        res = cr.run
        if res is None:
            p = cr.case.params
            cells = [cr.case.name, str(p.get("n_elements", "")), str(p.get("formulation", ""))]
            cells += [cr.status, "n/a", "n/a", "n/a"]
        else:
            tm = res.timings
            cells = [
                cr.case.name,
                str(res.params.get("n_elements", "")),
                str(res.params.get("formulation", "")),
                cr.status,
                _peak_cell(cr.case, res),
                _rmse_cell(cr.case, res),
                f"{tm['total_s']:.1f} s (compile {tm.get('compile_s', 0) + tm.get('initial_state_compile_s', 0):.1f} s)",
            ]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows)


def write_report(
    done: Sequence[CaseResult], out: Path, quick: bool = False, overlays: dict | None = None
) -> Path:
    """``REPORT.md``: the table, then every case's per-column metrics and files."""
    v = versions()
    lines = [
        "# jflex: the paper's examples against the reference solutions",
        "",
        f"Generated {datetime.datetime.now().isoformat(timespec='seconds')} by "
        f"`jflex reproduce{' --quick' if quick else ''}` (jflex {v.get('jflex', '?')}, "
        f"JAX {v.get('jax', '?')} on {device_text(v)}).",
    ]
    if quick:
        lines += ["", "**Quick mode:** shortened end times; metrics cover the simulated span only."]
    lines += [
        "",
        "Peak: the signed value of the largest |x| of the case's main output and its time; "
        "RMSE against the reference interpolated to the solution's times, relative to the "
        "reference's largest |x| in brackets. Run time includes JIT compilation.",
        "",
        report_table(done),
        "",
    ]
    all_good = all(cr.as_expected for cr in done)
    lines += [
        "All cases behaved as expected."
        if all_good
        else "**Some cases did not behave as expected** (see the status column).",
        "",
    ]
    if overlays:
        lines += ["## Overlays", ""]
        lines += [f"![{k}]({Path(p).name})" for k, p in overlays.items()]
        lines += [""]
    lines += ["## Cases", ""]
    for cr in done:
        lines.append(f"### {cr.case.name}")
        lines.append("")
        if cr.case.description:
            lines += [cr.case.description, ""]
        res = cr.run
        if res is None:
            lines += [f"Error: `{cr.error}`", ""]
            continue
        lines.append(
            f"Example `{res.example}`, parameters {res.overrides}, t1 = {res.t1:g} s; "
            f"{res.stats.get('num_steps', 0)} steps "
            f"({res.stats.get('num_rejected_steps', 0)} rejected)."
        )
        lines.append("")
        if res.error:
            lines += [f"Stopped: {res.error}", ""]
        if res.comparison is not None:
            c = res.comparison
            lines += [
                f"Against `{res.reference}` over t = {c['t_start']:g}..{c['t_end']:g} s "
                f"({c['n_points']} points):",
                "",
                "| output | peak | reference peak | RMSE | max error |",
                "|---|---|---|---|---|",
            ]
            for k, m in c["columns"].items():
                u = res.units.get(k, "")
                lines.append(
                    f"| {k} | {R.format_value(m['peak'], u)} @ {m['t_peak']:.4g} s | "
                    f"{R.format_value(m['ref_peak'], u)} @ {m['t_ref_peak']:.4g} s | "
                    f"{R.format_value(m['rmse'], u, 3)} | "
                    f"{R.format_value(m['max_error'], u, 3)} @ {m['t_max_error']:.4g} s |"
                )
            lines.append("")
        else:
            lines += [f"{res.reference_note}.", ""]
        files = ", ".join(f"[{Path(p).name}]({Path(p).name})" for p in res.files.values())
        lines += [f"Files: {files}", ""]
        if "png" in res.files:
            lines += [f"![{cr.case.name}]({Path(res.files['png']).name})", ""]
    path = Path(out) / "REPORT.md"
    path.write_text("\n".join(lines))
    return path
