"""Run the paper's examples and report them against the reference solutions.

:func:`run_example` runs one example (build, initial state, simulate, outputs) and writes
its CSV, .npz, summary JSON and plot; :func:`reproduce` runs a list of :class:`Case` specs
(:data:`CASES`: the paper's examples) and writes ``REPORT.md`` with a summary table.
Both are what ``jflex run`` and ``jflex reproduce`` call.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import math
import re
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from . import results as R

__all__ = [
    "Case",
    "CASES",
    "RunResult",
    "CaseResult",
    "MODEL_CHOICES",
    "parse_value",
    "resolve_parameters",
    "reference_applies",
    "save_times",
    "make_solver",
    "run_example",
    "reproduce",
    "report_table",
]

# Parameters that choose the discretisation / beam theory rather than the physical problem:
# the reference (a converged solution of the physical problem) still applies when they
# differ from the defaults.
MODEL_CHOICES = ("n_elements", "crank_elements", "rod_elements", "formulation", "rotary_inertia")

NO_REFERENCE = "no reference for these parameters"


# ---------------------------------------------------------------------------------------
# parameters


def parse_value(text: str):
    """A command-line value: bool (true/false/yes/no), None (none/null), int, float or
    the string itself."""
    s = text.strip()
    low = s.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("none", "null"):
        return None
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        pass
    if low in ("pi", "2pi", "pi/2"):
        return {"pi": math.pi, "2pi": 2 * math.pi, "pi/2": math.pi / 2}[low]
    return s


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(
        x, (bool, np.bool_)
    )


def _coerce(example, name: str, value, default):
    """Check a value against its parameter's default type; ints become floats where the
    default is a float."""
    if value is None or default is None:
        if value is None and default is not None:
            raise ValueError(f"parameter {name!r} of {example!r} cannot be None")
        if default is None and not (value is None or _is_number(value)):
            raise ValueError(f"parameter {name!r} of {example!r} expects a number, got {value!r}")
        return None if value is None else float(value)
    if isinstance(default, (bool, np.bool_)):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(
                f"parameter {name!r} of {example!r} expects true or false, got {value!r}"
            )
        return bool(value)
    if isinstance(default, (int, np.integer)):
        if isinstance(value, (bool, np.bool_)) or not _is_number(value):
            raise ValueError(f"parameter {name!r} of {example!r} expects an integer, got {value!r}")
        if not math.isfinite(value) or float(value) != int(value):
            raise ValueError(f"parameter {name!r} of {example!r} expects an integer, got {value!r}")
        return int(value)
    if _is_number(default) or (hasattr(default, "shape") and np.ndim(default) == 0):
        if not _is_number(value):
            raise ValueError(f"parameter {name!r} of {example!r} expects a number, got {value!r}")
        return float(value)
    if isinstance(default, str) and not isinstance(value, str):
        raise ValueError(f"parameter {name!r} of {example!r} expects a string, got {value!r}")
    return value


def _plain_default(d):
    if hasattr(d, "shape") and np.ndim(d) == 0 and not isinstance(d, (bool, str)):
        return float(d)
    return d


def resolve_parameters(example, params: dict | None) -> tuple[dict, dict]:
    """Check `params` against the example's parameters (ValueError naming the close name
    for an unknown one, or the expected type). Returns (all parameters with defaults,
    the checked overrides)."""
    params = dict(params or {})
    example.check_names(params)
    defaults = {p.name: _plain_default(p.default) for p in example.parameters()}
    overrides = {k: _coerce(example.name, k, v, defaults[k]) for k, v in params.items()}
    example.check_parameters(overrides)  # values in their domains (finite, positive, ...)
    return {**defaults, **overrides}, overrides


def _same(a, b) -> bool:
    if _is_number(a) and _is_number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    return a == b


def reference_applies(example, overrides: dict) -> bool:
    """Whether the example's reference solution is the answer for these parameters: every
    physical parameter at its default (only :data:`MODEL_CHOICES` may differ)."""
    if not example.reference:
        return False
    defaults = {p.name: _plain_default(p.default) for p in example.parameters()}
    return all(k in MODEL_CHOICES or _same(v, defaults[k]) for k, v in overrides.items())


# Save times of one run at most (each saves the whole state: 10^7 times of a 5-element
# beam's 78 states are 6 GB)
MAX_SAVE_TIMES = 10**7


def save_times(t1: float, dt: float, t0: float = 0.0) -> np.ndarray:
    """Save times t0, t0 + dt, ..., t1 (t1 included even when not a multiple of dt)."""
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be positive, got {dt}")
    if not (t1 > t0 and math.isfinite(t1)):
        raise ValueError(f"t1 must be a finite time greater than {t0}, got {t1}")
    count = (t1 - t0) / dt + 1.0  # a float: no overflow for any finite t1 and dt
    if not count <= MAX_SAVE_TIMES:
        raise ValueError(
            f"t1 = {t1:g} s saved every dt = {dt:g} s is {count:.3g} save times (more than "
            f"{MAX_SAVE_TIMES:.0e}, {8 * count / 2**30:.3g} GiB for the times alone): "
            "raise the save spacing (dt, --dt) or shorten the run (t1, --t1)"
        )
    n = int(math.floor((t1 - t0) / dt + 1e-9))
    ts = t0 + np.arange(n + 1) * dt
    ts = np.round(ts, 12)
    ts = ts[ts <= t1]
    if t1 - ts[-1] > 1e-9 * dt:
        ts = np.append(ts, t1)
    return ts


def make_solver(
    solver: str = "implicit",
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
):
    """The integrator of `solver` ("implicit", "explicit" or "generalized-alpha") with
    `method`, `rtol` and `atol` (default rtol * 1e-2 when only rtol is given); ValueError
    for bad choices. Generalized-alpha runs fixed 1 ms steps (rho_inf 0.8) unless a
    tolerance is given, which makes it adaptive."""
    from jflex.solvers import SOLVERS

    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    skw = {}
    if solver == "generalized-alpha":
        if method is not None:
            raise ValueError("the generalized-alpha solver has no methods to choose from")
        if rtol is not None or atol is not None:
            skw["adaptive"] = True
    if method is not None:
        skw["method"] = method
    if rtol is not None:
        if not rtol > 0:
            raise ValueError(f"rtol must be positive, got {rtol}")
        skw["rtol"] = float(rtol)
        skw["atol"] = float(rtol) * 1e-2
    if atol is not None:
        if not atol > 0:
            raise ValueError(f"atol must be positive, got {atol}")
        skw["atol"] = float(atol)
    return SOLVERS[solver](**skw)


def reference_spacing(reference: dict | None) -> float | None:
    if reference is None or "t" not in reference or reference["t"].size < 2:
        return None
    return float(np.round(np.median(np.diff(reference["t"])), 12))


# ---------------------------------------------------------------------------------------
# timing


class _CompileTimer:
    """Seconds JAX spends tracing, lowering and compiling, from its monitoring events."""

    EVENTS = (
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
        "/jax/core/compile/backend_compile_duration",
    )
    total = 0.0
    _registered = False
    _lock = threading.Lock()

    @classmethod
    def ensure(cls):
        with cls._lock:
            if cls._registered:
                return
            try:
                import jax.monitoring

                def listener(event, duration, **kwargs):
                    if event in cls.EVENTS:
                        cls.total += float(duration)

                jax.monitoring.register_event_duration_secs_listener(listener)
            except Exception:  # older/newer JAX without these hooks: report no compile time
                pass
            cls._registered = True


class Heartbeat:
    """Context manager printing the elapsed time of a long step to `stream`: an updating
    line on a terminal, otherwise a line every `interval` seconds."""

    def __init__(self, label: str, stream=None, interval: float = 30.0, enabled: bool = True):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = 1.0 if self.tty else interval
        self.enabled = enabled
        self._stop = threading.Event()
        self._thread = None
        self.t0 = 0.0

    def _loop(self):
        while not self._stop.wait(self.interval):
            el = time.perf_counter() - self.t0
            try:
                if self.tty:
                    self.stream.write(f"\r  {self.label}: {el:.0f} s elapsed ")
                else:
                    self.stream.write(f"  {self.label}: still running, {el:.0f} s elapsed\n")
                self.stream.flush()
            except (ValueError, OSError):
                return

    def __enter__(self):
        self.t0 = time.perf_counter()
        if self.enabled:
            self._thread = threading.Thread(target=self._loop, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            if self.tty:
                try:
                    self.stream.write("\r\033[K")
                    self.stream.flush()
                except (ValueError, OSError):
                    pass
        return False


# ---------------------------------------------------------------------------------------
# one run


@dataclasses.dataclass
class RunResult:
    """What :func:`run_example` did: `ok` False with `error` (the SimulationError message)
    when the simulation failed; `columns` hold the leading valid rows only."""

    example: str
    stem: str
    params: dict
    overrides: dict
    t1: float
    ok: bool
    error: str | None
    result_code: int
    result_name: str
    t_end: float
    columns: dict
    units: dict
    reference: str | None
    reference_note: str | None
    comparison: dict | None
    stats: dict
    timings: dict
    files: dict
    summary: dict


def _result_name(code: int) -> str:
    from ._results import result_name

    return result_name(code)


_SHORT_REASONS = {
    "stiffening_limit": "neglected geometric stiffening no longer small",
    "deformation_limit": "deflection beyond the FFR small-deformation range",
    "non_finite": "state became NaN/inf",
    "max_steps_reached": "maximum number of solver steps reached",
    "step_size_collapsed": "step size collapsed",
    "internal_error": "integrator failure",
}


def short_reason(result_name: str, error: str | None) -> str:
    """A one-line reason for a failed run, with the monitor's detail if the message has
    one (e.g. "Body 'beam': stiffening ratio, limit 0.05: 0.0501")."""
    reason = _SHORT_REASONS.get(result_name, result_name)
    if error and "Body " in error:
        detail = error[error.index("Body ") :].strip().rstrip(".")
        m = re.fullmatch(r"Body '([^']+)': (.+), limit ([^:]+): (\S+)", detail)
        if m:
            body, what, limit, value = m.groups()
            detail = f"{what} {value} (limit {limit}) in {body!r}"
        reason = f"{reason}: {detail}"
    return reason


@contextlib.contextmanager
def out_of_memory_as_error(model, what: str):
    """Turn XLA's out-of-memory error (or numpy's MemoryError) inside the block into a
    :class:`jflex.SimulationError` that says how large the model is and what to change."""
    import jax

    from jflex import SimulationError

    try:
        yield
    except (MemoryError, jax.errors.JaxRuntimeError) as e:
        text = str(e)
        if isinstance(e, jax.errors.JaxRuntimeError) and "RESOURCE_EXHAUSTED" not in text:
            raise
        wanted = re.search(r"allocating (\d+) bytes", text)
        size = f" (one buffer of {int(wanted.group(1)) / 2**30:.3g} GiB)" if wanted else ""
        n_el = sum(getattr(getattr(b, "beam", None), "n_elements", 0) for b in model.bodies)
        raise SimulationError(
            f"{what} ran out of memory{size}: the model has {model.n_coords} coordinates "
            f"({n_el} beam elements). Use fewer elements, --solver generalized-alpha (its "
            "memory grows linearly with the elements; the implicit solver's Jacobian grows "
            "with their cube), or fewer save times (--dt, --t1)."
        ) from None


def _log_to(stream):
    def log(msg: str):
        if stream is not None:
            stream.write(msg + "\n")
            stream.flush()

    return log


def run_example(
    example,
    params: dict | None = None,
    *,
    t1: float | None = None,
    dt: float | None = None,
    solver: str | None = None,
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int | None = None,
    out: str | Path | None = "results",
    stem: str | None = None,
    plot: bool = True,
    npz: bool = True,
    animate: bool | str = False,
    vtk: bool = False,
    deformation_scale: float = 1.0,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
    heartbeat: bool = True,
    title: str | None = None,
) -> RunResult:
    """Build and simulate an example, compare it with its reference and write the files.

    **Arguments:** `example` a name or :class:`jflex.examples.Example`; `params` builder
    keywords (checked: ValueError for unknown names or wrong types, and the model's own
    ValueError for bad values); `t1` end time [s] (default the example's); `dt` save
    spacing [s] (default the reference's, else 0.01 s); `solver` "implicit" or "explicit",
    `method`, `rtol`, `atol` (default rtol * 1e-2 when only rtol is given), `max_steps`;
    `out` folder for ``<stem>.csv/.npz/.json/.png`` (None: write nothing); `stem` default
    the example name; `animate` also writes ``<stem>.gif`` (True or "gif") or
    ``<stem>.mp4`` ("mp4", needs ffmpeg) of the deformed bodies, with the elastic
    displacements magnified by `deformation_scale`; `vtk` writes ``<stem>.pvd`` and
    ``<stem>_vtk/*.vtu`` for ParaView (true scale, see :mod:`jflex.vtk`).

    A :class:`jflex.SimulationError` does not propagate: the run is repeated with
    ``throw=False``, the valid rows up to the failure are written and the result has
    `ok` False and the message in `error`.
    """
    import jflex
    from jflex.examples import Example, get_example

    log = log or (lambda msg: None)
    ex = example if isinstance(example, Example) else get_example(str(example))
    solver = ex.solver if solver is None else solver
    full, overrides = resolve_parameters(ex, params)
    t1 = float(ex.t1 if t1 is None else t1)
    if not (math.isfinite(t1) and t1 > 0):
        raise ValueError(f"t1 must be a positive time in s, got {t1}")
    stem = stem or ex.name
    if animate:
        fmt = "gif" if animate is True else str(animate).lower().lstrip(".")
        if fmt not in ("gif", "mp4"):
            raise ValueError(f"animation format must be gif or mp4, got {animate!r}")
        if fmt == "mp4":
            from .animation import mp4_available

            if not mp4_available():
                raise ValueError("an .mp4 animation needs ffmpeg, which is not installed; use gif")
    if not (math.isfinite(deformation_scale) and deformation_scale >= 0):
        raise ValueError(f"deformation scale must be >= 0, got {deformation_scale}")
    ref_cols = R.load_reference(ex.reference)
    applies = ref_cols is not None and reference_applies(ex, overrides)
    if dt is None:
        dt = reference_spacing(ref_cols) or 0.01
    dt = float(dt)
    ts = save_times(t1, dt)

    solver_obj = make_solver(solver, method, rtol, atol)
    sim_kw = {}
    if max_steps is not None:
        sim_kw["max_steps"] = int(max_steps)
    if out is not None:
        existing = R.check_output_folder(out, (f"{stem}.*", f"{stem}_vtk"))
        if existing:
            log(R.describe_replaced(out, existing))

    _CompileTimer.ensure()
    log(f"{stem}: building the model and its initial state")
    timings = {}
    t_start = time.perf_counter()
    try:
        model = ex.build(**overrides)
    except (ValueError, TypeError) as e:
        raise ValueError(f"{ex.name}: bad parameter value: {e}") from e
    timings["build_s"] = time.perf_counter() - t_start

    c0 = _CompileTimer.total
    t = time.perf_counter()
    with (
        Heartbeat(f"{stem}: initial state", enabled=heartbeat and not progress),
        out_of_memory_as_error(model, "the initial state"),
    ):
        y0 = ex.initial_state(model)
    timings["initial_state_s"] = time.perf_counter() - t

    n_el = full.get("n_elements")
    log(
        f"{stem}: simulating {full.get('formulation', '')} "
        f"{n_el} element{'s' if n_el != 1 else ''}, t = 0..{t1:g} s, {ts.size} samples, "
        f"{solver} ({type(solver_obj).__name__} {solver_obj.method}, rtol {float(solver_obj.rtol):g})"
    )
    error = None
    c1 = _CompileTimer.total
    t = time.perf_counter()
    with (
        Heartbeat(f"{stem}: simulating", enabled=heartbeat and not progress),
        out_of_memory_as_error(model, "the simulation"),
    ):
        sol = jflex.simulate(
            model, t1, y0=y0, ts=ts, solver=solver_obj, progress=progress, throw=False, **sim_kw
        )
        error = sol.failure_message() or None
        if error:
            log(f"{stem}: {error}")
    if "simulate_s" not in timings:
        timings["simulate_s"] = time.perf_counter() - t
    timings["compile_s"] = _CompileTimer.total - c1
    timings["initial_state_compile_s"] = c1 - c0

    t = time.perf_counter()
    columns = R.columns_to_numpy(ex.outputs(sol))
    n_valid = R.valid_rows(columns)
    columns = {k: v[:n_valid] for k, v in columns.items()}
    timings["outputs_s"] = time.perf_counter() - t
    code = int(sol.result)
    name = _result_name(code)
    ok = error is None and bool(sol.ok)
    t_end = float(sol.t_end)
    stats = {k: int(np.asarray(v)) for k, v in sol.stats.items()}

    comparison, note = None, None
    if applies:
        comparison = R.compare(columns, ref_cols)
        comparison["reference"] = ex.reference
    else:
        note = "no reference for this example" if not ex.reference else NO_REFERENCE
        if ex.reference and ref_cols is None:
            note = f"reference {ex.reference} not found"

    files = {}
    summary = {
        "example": ex.name,
        "description": ex.description,
        "case": stem,
        "parameters": full,
        "overrides": overrides,
        "t1": t1,
        "dt": dt,
        "n_save": int(ts.size),
        "solver": {
            "kind": solver,
            "class": type(solver_obj).__name__,
            "method": solver_obj.method,
            "rtol": float(solver_obj.rtol),
            "atol": float(solver_obj.atol),
            **sim_kw,
        },
        "result": {
            "ok": ok,
            "code": code,
            "name": name,
            "message": sol.message,
            "error": error,
            "t_end": t_end,
            "n_valid_rows": n_valid,
        },
        "stats": stats,
        "timings": None,
        "reference": ex.reference if applies else None,
        "reference_note": note,
        "comparison": comparison,
        "units": ex.units,
        "versions": _versions(),
        "files": files,
        "created": datetime.datetime.now().isoformat(timespec="seconds"),
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        notes = []
        if error:
            notes.append(f"partial: valid rows up to t = {t_end:.6g} s only. {error}")
        files["csv"] = R.write_csv(out / f"{stem}.csv", columns, ex.units, notes=notes)
        if npz:
            files["npz"] = R.write_npz(out / f"{stem}.npz", sol, columns)
        if plot:
            t = time.perf_counter()
            label = f"jflex {full.get('formulation', '')}, {n_el} el."
            if error:
                label += f" (stopped at {t_end:.3g} s)"
            files["png"] = _plot(
                out / f"{stem}.png",
                [(label, columns)],
                ex,
                ref_cols if applies else None,
                title or f"{ex.name}: {ex.description}",
                t1,
                [(f"stopped at {t_end:.3g} s", t_end)] if error else [],
            )
            timings["plot_s"] = time.perf_counter() - t
        if animate or vtk:
            from .geometry import solution_frames

            t = time.perf_counter()
            if animate:
                from .animation import animate as _animate
                from .animation import vertical_axis

                fmt = "gif" if animate is True else str(animate).lower().lstrip(".")
                fr = solution_frames(sol, n_rows=n_valid, scale=deformation_scale)
                files[fmt] = _animate(
                    out / f"{stem}.{fmt}",
                    fr,
                    title=f"{ex.name}, {full.get('formulation', '')} {n_el} el.",
                    scale=deformation_scale,
                    vertical=vertical_axis(model.gravity),
                )
            if vtk:
                from .vtk import write_vtk

                fr = solution_frames(sol, n_rows=n_valid)
                files["pvd"] = write_vtk(out / f"{stem}.pvd", fr)
            timings["export_s"] = time.perf_counter() - t
        files["json"] = out / f"{stem}.json"
    timings["total_s"] = time.perf_counter() - t_start
    summary["timings"] = timings
    if out is not None:
        R.write_json(files["json"], summary)
    return RunResult(
        example=ex.name,
        stem=stem,
        params=full,
        overrides=overrides,
        t1=t1,
        ok=ok,
        error=error,
        result_code=code,
        result_name=name,
        t_end=t_end,
        columns=columns,
        units=dict(ex.units),
        reference=ex.reference if applies else None,
        reference_note=note,
        comparison=comparison,
        stats=stats,
        timings=timings,
        files=files,
        summary=summary,
    )


def _plot(path, series, ex, ref_cols, title, t1, stops):
    from .plotting import plot_outputs

    return plot_outputs(
        path,
        series,
        units=ex.units,
        reference=ref_cols,
        reference_label=f"reference ({ex.reference})" if ref_cols is not None else "reference",
        title=title,
        t_range=(0.0, t1),
        stops=stops,
    )


def _versions() -> dict:
    out = {}
    try:
        import jax

        import jflex

        out["jflex"] = jflex.__version__
        out["jax"] = jax.__version__
        out["backend"] = jax.default_backend()
        out["device"] = str(jax.devices()[0].device_kind)
    except Exception:
        pass
    return out


def _device_text(v: dict) -> str:
    b, d = v.get("backend", "?"), v.get("device", "?")
    return b if d.lower() == b.lower() else f"{b} ({d})"


def format_run(res: RunResult) -> str:
    """A short human-readable summary of a run (what ``jflex run`` prints)."""
    p = res.params
    tm = res.timings
    lines = [
        f"{res.example}: {p.get('formulation', '')}, {p.get('n_elements')} element{'s' if p.get('n_elements') != 1 else ''}, "
        f"t = 0..{res.t1:g} s"
    ]
    st = res.stats
    steps = (
        f"{st.get('num_steps', 0)} steps ({st.get('num_accepted_steps', 0)} accepted, "
        f"{st.get('num_rejected_steps', 0)} rejected)"
    )
    if res.ok:
        lines.append(f"  result: successful, {steps}")
    else:
        lines.append(f"  result: FAILED: {res.error}")
        lines.append(f"  partial results up to t = {res.t_end:.4g} s; {steps}")
    lines.append(
        f"  time: simulate {tm.get('simulate_s', 0):.2f} s (of which JIT compile "
        f"{tm.get('compile_s', 0):.2f} s), initial state {tm.get('initial_state_s', 0):.2f} s,"
        f" total {tm.get('total_s', 0):.2f} s"
    )
    if res.comparison is not None:
        c = res.comparison
        lines.append(
            f"  vs reference {res.reference} (t = {c['t_start']:g}..{c['t_end']:g} s, "
            f"{c['n_points']} points):"
        )
        for k, m in c["columns"].items():
            u = res.units.get(k, "")
            lines.append(
                f"    {k}: peak {R.format_value(m['peak'], u)} at {m['t_peak']:.4g} s "
                f"(reference {R.format_value(m['ref_peak'], u)} at {m['t_ref_peak']:.4g} s), "
                f"RMSE {R.format_value(m['rmse'], u, 3)}, max error "
                f"{R.format_value(m['max_error'], u, 3)} at {m['t_max_error']:.4g} s"
            )
    else:
        lines.append(f"  {res.reference_note}")
    if res.files:
        lines.append("  wrote " + ", ".join(str(v) for v in res.files.values()))
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# the paper's cases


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
    log = _log_to(stream)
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
            res = run_example(
                case.example,
                case.params,
                t1=t1,
                dt=case.dt,
                **({"solver": case.solver} if case.solver else {}),
                out=out,
                stem=case.name,
                plot=plot,
                log=lambda m: log("    " + m),
                heartbeat=heartbeat,
                title=f"{case.name}: {case.description}" if case.description else None,
            )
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
            files[name] = _plot(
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
    v = _versions()
    lines = [
        "# jflex: the paper's examples against the reference solutions",
        "",
        f"Generated {datetime.datetime.now().isoformat(timespec='seconds')} by "
        f"`jflex reproduce{' --quick' if quick else ''}` (jflex {v.get('jflex', '?')}, "
        f"JAX {v.get('jax', '?')} on {_device_text(v)}).",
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
