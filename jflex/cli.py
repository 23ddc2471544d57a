"""The ``jflex`` command line: ``jflex run``, ``jflex sweep``, ``jflex list``,
``jflex reproduce``.

Exit codes: 0 success; 1 a simulation failed (partial results are still written), for
``sweep`` any variant failed, for ``reproduce`` a case did not behave as expected; 2 a
usage error (unknown example, parameter or output, bad value); 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import warnings

__all__ = ["main", "build_parser"]

EPILOG_RUN = """examples:
  jflex run spin-up
  jflex run spin-up --formulation linear --t1 6
  jflex run spin-up-stiff --elements 3 --set omega_s=4 --set T_s=10
  jflex run spatial-manipulator --set smoothing=0.025 --out manip
  jflex run spatial-manipulator --elements 4 --set frames=4

Values given with --set are read as bool (true/false), int, float, none or a string.
The reference comparison is made only when every physical parameter has its default
(n_elements, frames, formulation and rotary_inertia may differ); see `jflex list`.
"""


EPILOG_SWEEP = """examples:
  jflex sweep spin-up --set omega_s=4:8:5 --elements 2 --t1 10
  jflex sweep spin-up --set omega_s=4:6:3 --set T_s=10,15 --outputs tip_transverse
  jflex sweep spin-up --set omega_s=4:6:3 --set T_s=10:15:3 --zip --batch-size 2
  jflex sweep spatial-manipulator --set tip_mass=10:30:3 --set smoothing=0.025

NAME=start:stop:count sweeps count equally spaced values (both ends included),
NAME=a,b,c the listed values, NAME=value fixes a parameter for all variants.
Several swept parameters give the full grid (first slowest), or with --zip the
i-th values together. Swept values must be numbers; parameters that change the
model's structure (n_elements, frames, tip_mass 0 vs > 0 in spin-up) are allowed and run
as separate batches.
"""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are raised (so main() can return the exit code)."""

    def error(self, message):
        self.print_usage(sys.stderr)
        raise _UsageError(f"{self.prog}: error: {message}")


class _UsageError(Exception):
    pass


def _assignment(text: str) -> tuple[str, str]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected name=value, got {text!r}")
    k, v = text.split("=", 1)
    k = k.strip()
    if not k:
        raise argparse.ArgumentTypeError(f"expected name=value, got {text!r}")
    return k, v


def _positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not x > 0 or x != x or x == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return x


def _positive_int(text: str) -> int:
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if x < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return x


def _nonnegative_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not x >= 0 or x == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return x


def _add_solver_options(r) -> None:
    from .runner.settings import solver_table

    r.add_argument(
        "--solver",
        choices=tuple(solver_table()),
        default=None,
        help="integrator (default: the example's, generalized-alpha for all paper examples)",
    )
    r.add_argument(
        "--method",
        help="integration method: kvaerno5 (default), kvaerno4, kvaerno3, implicit_euler; "
        "explicit: tsit5 (default), dopri5, dopri8",
    )
    r.add_argument(
        "--rtol", type=_positive_float, metavar="R", help="relative tolerance (default 1e-6)"
    )
    r.add_argument(
        "--atol",
        type=_positive_float,
        metavar="A",
        help="absolute tolerance (default 1e-8, or rtol * 1e-2 with --rtol)",
    )
    r.add_argument(
        "--step",
        type=_positive_float,
        metavar="H",
        help="generalized-alpha: the fixed step [s] (default: the example's, see `jflex list "
        "NAME`, else 0.001), or the first step with --rtol/--atol (adaptive)",
    )
    r.add_argument("--max-steps", type=_positive_int, metavar="N", help="step budget per segment")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="jflex",
        description="jflex: a JAX engine for flexible multibody dynamics. Run the paper's "
        "examples and compare them with the reference solutions.",
        epilog="Start with `jflex list`; the main job is `jflex reproduce`. Each command "
        "has --help. Exit codes: 0 ok, 1 a simulation failed, 2 a bad command line.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser(
        "run",
        help="simulate one example and write CSV, NPZ, JSON summary and plot",
        description=textwrap.fill(
            "Simulate one example and write DIR/<example>.csv (outputs with a units line), "
            ".npz (states), .json (parameters, solver statistics, timings, comparison with "
            "the reference) and .png (each output against the reference); with --animate "
            "also .gif (or .mp4), with --vtk .pvd and <example>_vtk/*.vtu for ParaView. A "
            "failed simulation exits with code 1 and still writes the results up to the "
            "failure.",
            78,
        ),
        epilog=EPILOG_RUN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument("example", help="example name (see `jflex list`)")
    r.add_argument(
        "--set",
        dest="set_",
        metavar="NAME=VALUE",
        action="append",
        type=_assignment,
        default=[],
        help="set a builder parameter (SI units); repeatable",
    )
    r.add_argument("--elements", type=_positive_int, metavar="N", help="number of beam elements")
    r.add_argument(
        "--formulation",
        choices=("linear", "nonlinear"),
        help="beam formulation (default nonlinear)",
    )
    r.add_argument("--t1", type=_positive_float, metavar="T", help="end time [s]")
    r.add_argument(
        "--dt",
        type=_positive_float,
        metavar="DT",
        help="spacing of the saved samples [s] (default the reference's, else 0.01)",
    )
    _add_solver_options(r)
    r.add_argument(
        "--out", default="results", metavar="DIR", help="output folder (default results)"
    )
    r.add_argument("--no-plot", action="store_true", help="do not write the PNG plot")
    r.add_argument(
        "--animate",
        nargs="?",
        const="gif",
        choices=("gif", "mp4"),
        help="also write DIR/<example>.gif (default) or .mp4 (needs ffmpeg): the deformed "
        "beams and bodies over time",
    )
    r.add_argument(
        "--deformation-scale",
        type=_nonnegative_float,
        default=1.0,
        metavar="S",
        help="magnify the elastic displacements in the animation by S (default 1)",
    )
    r.add_argument(
        "--vtk",
        action="store_true",
        help="also write DIR/<example>.pvd and DIR/<example>_vtk/*.vtu for ParaView",
    )
    r.add_argument(
        "--progress", action="store_true", help="show the integrator's progress in simulated time"
    )

    sw = sub.add_parser(
        "sweep",
        help="batched parameter study of one example (vmap over the values)",
        description=textwrap.fill(
            "Run an example for every combination of the swept parameter values as one "
            "vmapped batch per model structure (one compilation, whatever the values) and "
            "write DIR/<example>-sweep-NNN.csv (the chosen outputs of variant NNN over "
            "time, with a units line), DIR/<example>-sweep-variants.csv (the index: "
            "variant, parameters, result, peaks), .npz (all outputs stacked), .json "
            "(summary) and .png (the variants overlaid). Exit code 1 when any variant "
            "failed (its valid rows are still written).",
            78,
        ),
        epilog=EPILOG_SWEEP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sw.add_argument("example", help="example name (see `jflex list`)")
    sw.add_argument(
        "--set",
        dest="set_",
        metavar="NAME=SPEC",
        action="append",
        type=_assignment,
        default=[],
        help="sweep NAME over start:stop:count or a,b,c, or fix it with a single value; repeatable",
    )
    sw.add_argument(
        "--zip",
        action="store_true",
        help="pair the i-th values of the swept parameters instead of the full grid",
    )
    sw.add_argument(
        "--outputs",
        metavar="A,B",
        help="comma-separated outputs to write (default all; see `jflex list`)",
    )
    sw.add_argument("--elements", type=_positive_int, metavar="N", help="number of beam elements")
    sw.add_argument(
        "--formulation",
        choices=("linear", "nonlinear"),
        help="beam formulation (default nonlinear)",
    )
    sw.add_argument("--t1", type=_positive_float, metavar="T", help="end time [s]")
    sw.add_argument(
        "--dt",
        type=_positive_float,
        metavar="DT",
        help="spacing of the saved samples [s] (default the reference's, else 0.01)",
    )
    _add_solver_options(sw)
    sw.add_argument(
        "--batch-size",
        type=_positive_int,
        metavar="B",
        help="variants per compiled call (default all; smaller batches use less memory and "
        "move the progress bar)",
    )
    sw.add_argument(
        "--out", default="results", metavar="DIR", help="output folder (default results)"
    )
    sw.add_argument("--no-plot", action="store_true", help="do not write the PNG overlay")
    sw.add_argument(
        "--progress",
        action="store_true",
        help="show a progress bar over the batches (default: when stderr is a terminal)",
    )

    ls = sub.add_parser(
        "list",
        help="list the examples and their parameters",
        description="List the examples with their parameters, units and defaults.",
    )
    ls.add_argument("example", nargs="?", help="show only this example")

    rp = sub.add_parser(
        "reproduce",
        help="run the paper's examples against the references and write REPORT.md",
        description="Run the paper's examples (flexible spin-up nonlinear and linear, stiff "
        "spin-up nonlinear and linear, spatial manipulator), compare each with its reference "
        "and write <case>.csv/.json/.npz/.png and REPORT.md to the output folder. The "
        "flexible linear spin-up is expected to diverge at about 4 s.",
    )
    rp.add_argument(
        "--out", default="results", metavar="DIR", help="output folder (default results)"
    )
    rp.add_argument(
        "--quick", action="store_true", help="shorter end times (smoke test, a few minutes)"
    )
    rp.add_argument("--no-plot", action="store_true", help="do not write plots")
    return p


def _err(msg: str) -> None:
    sys.stderr.write(f"jflex: error: {msg}\n")


def _stderr_log(msg: str) -> None:
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()


def _cmd_list(args) -> int:
    from jflex.examples import EXAMPLES, get_example
    from jflex.examples._registry import DOMAINS

    names = [args.example] if args.example else list(EXAMPLES)
    exs = [get_example(n) for n in names]
    for ex in exs:
        print(f"{ex.name}: {ex.description}")
        print(f"  end time t1 = {ex.t1:g} s; reference: {ex.reference or 'none'}")
        step = f", step {ex.step:g} s" if ex.step is not None else ""
        print(f"  default solver: {ex.solver}{step}")
        outs = ", ".join(f"{k} [{u}]" if u else k for k, u in ex.units.items())
        print(f"  outputs: {outs}")
        print("  parameters:")
        params = ex.parameters()
        w = max(len(p.name) for p in params)
        for p in params:
            d = p.default
            if hasattr(d, "shape") and not isinstance(d, (str, bool)):
                d = float(d)
            ds = f"{d:g}" if isinstance(d, float) else repr(d) if isinstance(d, str) else str(d)
            unit = f"[{p.unit}]" if p.unit else ""
            rule = DOMAINS.get(p.domain, "")
            print(f"    {p.name:<{w}}  {ds:>11} {unit:<8} {p.doc}{f' ({rule})' if rule else ''}")
        print()
    return 0


def _cmd_run(args) -> int:
    from jflex.examples import get_example

    from .runner import RunSpec, format_run, parse_value, run

    ex = get_example(args.example)
    params = {k: parse_value(v) for k, v in _overrides(args).items()}
    ex.check_names(params)  # types and values: run's plan, before anything compiles
    spec = RunSpec(
        ex,
        params,
        t1=args.t1,
        dt=args.dt,
        solver=args.solver,
        method=args.method,
        rtol=args.rtol,
        atol=args.atol,
        step=args.step,
        max_steps=args.max_steps,
        out=args.out,
        plot=not args.no_plot,
        animate=args.animate or False,
        vtk=args.vtk,
        deformation_scale=args.deformation_scale,
        progress=args.progress,
    )
    res = run(spec, _stderr_log)
    print(format_run(res))
    if not res.ok:
        _err(res.error or "simulation failed")
        return 1
    return 0


def _overrides(args) -> dict:
    """--set NAME=VALUE items (checked for repeats) plus --elements and --formulation."""
    from .runner import parse_value

    params = {}
    for k, v in args.set_:
        if k in params:
            raise ValueError(f"parameter {k!r} set twice")
        params[k] = v
    for key, val, opt in (
        ("n_elements", args.elements, "--elements"),
        ("formulation", args.formulation, "--formulation"),
    ):
        if val is None:
            continue
        if key in params and parse_value(params[key]) != val:
            raise ValueError(f"{opt} {val} contradicts --set {key}={params[key]}")
        params[key] = str(val)
    return params


def _cmd_sweep(args) -> int:
    from jflex.examples import get_example

    from .sweep import parse_values, sweep

    ex = get_example(args.example)
    grid, fixed = {}, {}
    raw = _overrides(args)
    ex.check_names(raw)  # the values are checked by sweep() once parsed
    for k, v in raw.items():
        try:
            vals = parse_values(v)
        except ValueError as e:
            raise ValueError(f"--set {k}={v}: {e}") from None
        if len(vals) == 1 and ":" not in v and "," not in v:
            fixed[k] = vals[0]
        else:
            grid[k] = vals
    if not grid:
        raise ValueError(
            "nothing to sweep: give at least one --set NAME=start:stop:count or NAME=a,b,c"
        )
    outputs = None
    if args.outputs:
        outputs = [s.strip() for s in args.outputs.split(",") if s.strip()]
    res = sweep(
        ex,
        grid,
        fixed=fixed,
        zip_=args.zip,
        outputs=outputs,
        t1=args.t1,
        dt=args.dt,
        solver=args.solver,
        method=args.method,
        rtol=args.rtol,
        atol=args.atol,
        step=args.step,
        max_steps=args.max_steps,
        batch_size=args.batch_size,
        out=args.out,
        plot=not args.no_plot,
        progress=True if args.progress else None,
        log=_stderr_log,
    )
    print(format_sweep(res))
    if not res.all_ok:
        bad = [str(i) for i in range(len(res.ok)) if not res.ok[i]]
        _err(
            f"{len(bad)} of {len(res.ok)} variants failed ({', '.join(bad)}); see "
            f"{res.files.get('json', 'the summary')}"
        )
        return 1
    return 0


def format_sweep(res) -> str:
    """What ``jflex sweep`` prints: one line per variant and the files written."""
    from .results import format_value

    s = res.summary
    tm = res.timings
    lines = [
        f"{res.example}: {s['n_variants']} variants ({s['mode']} over {', '.join(res.names)}), "
        f"{s['n_ok']} ok, {s['n_failed']} failed; simulate {tm.get('simulate_s', 0):.2f} s "
        f"(JIT compile included), total {tm.get('total_s', 0):.2f} s"
    ]
    first = s["outputs"][0] if s["outputs"] else None
    for rec in s["variants"]:
        desc = ", ".join(f"{k}={rec['swept'][k]:g}" for k in res.names)
        if rec["ok"]:
            state = "ok"
        else:
            state = f"FAILED at t = {rec['t_end']:.4g} s ({rec['result']})"
        pk = ""
        if first is not None:
            p = rec["peaks"][first]
            u = s["units"].get(first, "")
            pk = f", peak {first} {format_value(p['peak'], u)} at {p['t_peak']:.4g} s"
        lines.append(f"  [{rec['variant']}] {desc}: {state}{pk}")
    if res.files:
        f = res.files
        shown = [str(f[k]) for k in ("index", "npz", "json", "png") if k in f]
        if f.get("variants"):
            shown.insert(0, f"{len(f['variants'])} variant CSVs ({f['variants'][0].name}, ...)")
        lines.append("  wrote " + ", ".join(shown))
    return "\n".join(lines)


def _cmd_reproduce(args) -> int:
    from .reproduce import report_table, reproduce

    done = reproduce(out=args.out, quick=args.quick, plot=not args.no_plot)
    print(report_table(done))
    bad = [cr.case.name for cr in done if not cr.as_expected]
    if bad:
        _err(f"cases not as expected: {', '.join(bad)}")
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``jflex`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as e:
        sys.stderr.write(f"{e}\n")
        return 2
    except SystemExit as e:  # --help
        return e.code if isinstance(e.code, int) else 0
    if args.command is None:
        parser.print_help()
        return 2
    # a warning reads as one line of the run's report, not as a source location
    formatwarning = warnings.formatwarning
    warnings.formatwarning = lambda message, category, *_, **__: (
        f"warning ({category.__name__}): {message}\n"
    )
    try:
        if args.command == "list":
            return _cmd_list(args)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command == "reproduce":
            return _cmd_reproduce(args)
    except ValueError as e:
        _err(str(e))
        return 2
    except OSError as e:
        _err(str(e))
        return 1
    except KeyboardInterrupt:
        _err("interrupted")
        return 130
    except Exception as e:
        from jflex import SimulationError

        if isinstance(e, SimulationError):
            _err(str(e))
            return 1
        raise
    finally:
        warnings.formatwarning = formatwarning
    return 2


if __name__ == "__main__":
    sys.exit(main())
