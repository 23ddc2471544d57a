"""Batched parameter studies of the registered examples: ``jflex sweep``.

:func:`sweep` builds one model per variant (values checked as for ``jflex run``), groups
variants of equal structure (same element counts, formulation, flags: only parameter
values differ), stacks each group's models leaf by leaf and runs it as one compiled,
``jax.vmap``-ed program (simulate, initial state and outputs of the example): one
compilation per structure and batch size, whatever the values. Variants that change the
structure (e.g. ``n_elements``) run as separate batches.

Files (``out`` folder, ``stem`` default ``<example>-sweep``):

- ``<stem>-<NNN>.csv``: the chosen outputs of variant NNN over time (units line, a note
  with the variant's parameters; a failed variant has its valid rows only);
- ``<stem>-variants.csv``: the index: variant number, swept parameters, result, time
  reached, steps and the peak (largest |x|) of every output with its time;
- ``<stem>.npz``: ``ts``, every output stacked ``out_<name>`` (N, T) (inf/nan past a
  failure), ``result``, ``t_end`` and the swept parameters ``param_<name>`` (N,);
- ``<stem>.json``: summary (parameters, variants, results, batches, timings);
- ``<stem>.png``: all variants overlaid (up to :data:`MAX_PLOTTED` variants).
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import results as R
from .runner import (
    choose_solver,
    example_step,
    is_number,
    out_of_memory_as_error,
    parse_value,
    resolve_parameters,
    time_grid,
    versions,
)
from .runner.settings import announce_replaced, build_model, solver_summary, solver_text

__all__ = ["SweepResult", "parse_values", "variants", "sweep", "MAX_PLOTTED"]

MAX_PLOTTED = 20


def parse_values(text: str) -> list:
    """Values of one ``--set`` item: ``start:stop:count`` (count equally spaced values,
    both ends included), ``a,b,c`` (a list) or a single value (parsed as by
    ``jflex run``: numbers, true/false, none, pi, strings)."""
    s = text.strip()
    if ":" in s:
        parts = s.split(":")
        if len(parts) != 3:
            raise ValueError(f"expected start:stop:count, got {text!r}")
        a, b, n = (parse_value(p) for p in parts)
        if not all(is_number(x) for x in (a, b)):
            raise ValueError(f"start and stop of {text!r} must be numbers")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"count of {text!r} must be an integer >= 1")
        if n == 1 and a != b:
            raise ValueError(f"count 1 in {text!r} needs start == stop")
        vals = np.linspace(float(a), float(b), n)
        if isinstance(a, int) and isinstance(b, int) and np.all(vals == np.round(vals)):
            return [int(v) for v in vals]
        return [float(v) for v in vals]
    if "," in s:
        items = [p for p in s.split(",")]
        if any(not p.strip() for p in items):
            raise ValueError(f"empty item in the list {text!r}")
        return [parse_value(p) for p in items]
    return [parse_value(s)]


def variants(grid: Mapping[str, Sequence], zip_: bool = False) -> list[dict]:
    """The variants of `grid` (name -> values): the full Cartesian product (first name
    slowest), or with `zip_` the i-th values of every name together (equal lengths)."""
    names = list(grid)
    vals = [list(grid[k]) for k in names]
    if not names:
        return [{}]
    if zip_:
        lens = {k: len(v) for k, v in zip(names, vals)}
        if len(set(lens.values())) != 1:
            raise ValueError(
                "--zip needs the same number of values for every swept parameter, got "
                + ", ".join(f"{k}: {n}" for k, n in lens.items())
            )
        return [dict(zip(names, row)) for row in zip(*vals)]
    return [dict(zip(names, row)) for row in itertools.product(*vals)]


@dataclasses.dataclass
class SweepResult:
    """What :func:`sweep` did. `outputs` name -> (N, T) (non-finite past a failure);
    `result` (N,) codes; `ok` (N,) bool; `t_end` (N,) [s]; `variants` the overrides of each
    variant; `files` written paths; `summary` the JSON content."""

    example: str
    names: list
    variants: list
    ts: np.ndarray
    outputs: dict
    units: dict
    result: np.ndarray
    ok: np.ndarray
    t_end: np.ndarray
    stats: dict
    timings: dict
    files: dict
    summary: dict

    @property
    def all_ok(self) -> bool:
        return bool(np.all(self.ok))


@eqx.filter_jit
def _run_batch(models, initial_state, outputs, t1, ts, solver, max_steps):
    """Simulate a stack of models (array leaves with a leading batch axis) in one vmap."""
    from .simulate import simulate

    dyn, static = eqx.partition(models, eqx.is_array)

    def one(d):
        model = eqx.combine(d, static)
        y0 = initial_state(model)
        sol = simulate(
            model, t1, y0=y0, ts=np.asarray(ts), solver=solver, max_steps=max_steps, throw=False
        )
        return _float_outputs(outputs, sol), sol.result, sol.t_end, sol.stats

    return jax.vmap(one)(dyn)


def _float_outputs(outputs, sol) -> dict:
    return {k: jnp.asarray(v, dtype=float) for k, v in outputs(sol).items()}


def _structure_key(model):
    leaves, treedef = jax.tree.flatten(model)
    key = []
    for x in leaves:
        if eqx.is_array(x):
            key.append(("array", tuple(x.shape), str(x.dtype)))
        else:
            try:
                hash(x)
                key.append(("static", x))
            except TypeError:
                key.append(("static", repr(x)))
    return treedef, tuple(key)


def _stack(models):
    return jax.tree.map(lambda *xs: jnp.stack(xs) if eqx.is_array(xs[0]) else xs[0], *models)


def _fmt(v) -> str:
    return f"{v:g}" if is_number(v) else str(v)


def _check_outputs(ex, names: Sequence[str] | None) -> list[str]:
    avail = [k for k in ex.units if k != "t"]
    if not names:
        return avail
    for k in names:
        if k not in avail:
            close = difflib.get_close_matches(k, avail, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(
                f"example {ex.name!r} has no output {k!r}{hint} (outputs: {', '.join(avail)})"
            )
    return list(dict.fromkeys(names))


def sweep(
    example,
    grid: Mapping[str, Sequence],
    *,
    fixed: Mapping | None = None,
    zip_: bool = False,
    outputs: Sequence[str] | None = None,
    t1: float | None = None,
    dt: float | None = None,
    solver: str | object | None = None,
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    step: float | None = None,
    max_steps: int | None = None,
    batch_size: int | None = None,
    out: str | Path | None = "results",
    stem: str | None = None,
    plot: bool = True,
    progress: bool | None = None,
    log: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run every variant of an example in batches vmapped over the parameter values.

    **Arguments:** `example` a name or :class:`jflex.examples.Example`; `grid` swept
    parameter -> values (numbers); `fixed` further builder keywords for all variants;
    `zip_` pairs the i-th values instead of the full grid (see :func:`variants`);
    `outputs` output names to keep (default all of the example's); `t1`, `dt`, `solver`,
    `method`, `rtol`, `atol`, `step`, `max_steps` as for :class:`jflex.runner.RunSpec`;
    `batch_size` variants per compiled call (default all of a structure group; the last
    batch is padded, so one compilation serves all); `out` folder (None: write nothing);
    `plot` the overlay PNG; `progress` a tqdm bar over batches (default: when stderr is a
    terminal); `log` a callable for progress messages.

    **Returns:** :class:`SweepResult`. Failed variants do not raise: see `ok` and `result`.
    ValueError for unknown names (with the close ones), values of the wrong type, bad
    values (naming the variant) or an empty grid.
    """
    from jflex.examples import Example, get_example

    from ._results import result_message, result_name

    log = log or (lambda msg: None)
    t_start = time.perf_counter()
    ex = example if isinstance(example, Example) else get_example(str(example))
    solver = ex.solver if solver is None else solver
    grid = {k: list(v) for k, v in grid.items()}
    fixed = dict(fixed or {})
    ex.check_names({**grid, **fixed})
    for k in grid:
        if k in fixed:
            raise ValueError(f"parameter {k!r} is both swept and fixed")
        if not grid[k]:
            raise ValueError(f"no values for swept parameter {k!r}")
        for v in grid[k]:
            if not is_number(v):
                raise ValueError(
                    f"swept parameter {k!r} takes numbers, got {v!r}; fix a non-number with "
                    f"--set {k}=VALUE"
                )
    out_names = _check_outputs(ex, outputs)
    var_list = variants(grid, zip_)
    names = list(grid)
    units = {p.name: p.unit for p in ex.parameters()}
    full_list, over_list = [], []
    for i, v in enumerate(var_list):
        try:
            full, over = resolve_parameters(ex, {**fixed, **v})
        except ValueError as e:
            desc = ", ".join(f"{k} = {_fmt(v[k])}" for k in names)
            raise ValueError(f"{ex.name}: variant {i} ({desc}): {e}") from e
        full_list.append(full)
        over_list.append(over)
    t1, dt, ts = time_grid(ex, t1, dt, R.load_reference(ex.reference))
    step = example_step(ex, solver, rtol, atol, step)
    solver, solver_obj = choose_solver(solver, method, rtol, atol, step)
    if batch_size is not None and int(batch_size) < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    stem = stem or f"{ex.name}-sweep"
    announce_replaced(out, (f"{stem}-*", f"{stem}.*"), log)

    # build every variant (concrete values: the builders' checks apply), group by structure
    t = time.perf_counter()
    models = []
    for i, over in enumerate(over_list):
        desc = ", ".join(f"{k} = {_fmt(var_list[i][k])}" for k in names)
        models.append(build_model(ex, over, f"{ex.name}: variant {i} ({desc})"))
    groups: dict = {}
    for i, m in enumerate(models):
        groups.setdefault(_structure_key(m), []).append(i)
    timings = {"build_s": time.perf_counter() - t}

    n, n_ts = len(models), ts.size
    from .simulate import check_memory

    for idx in groups.values():  # each batch of a group, and the stacked outputs of all
        m = models[idx[0]]
        check_memory(
            n_ts,
            m.n_coords,
            m.n_constraints,
            solver_obj,
            int(100_000 if max_steps is None else max_steps),
            batch=len(idx) if batch_size is None else min(int(batch_size), len(idx)),
            extra=(n * n_ts * len(out_names) * 8, f"{n} variants' outputs"),
        )
    outs = {k: np.full((n, n_ts), np.nan) for k in out_names}
    result = np.zeros(n, dtype=int)
    t_end = np.zeros(n)
    stats = {k: np.zeros(n, dtype=int) for k in ("num_steps", "num_accepted_steps")}
    stats["num_rejected_steps"] = np.zeros(n, dtype=int)
    chunks = []
    for idx in groups.values():
        bs = len(idx) if batch_size is None else min(int(batch_size), len(idx))
        chunks += [(idx[a : a + bs], bs) for a in range(0, len(idx), bs)]
    log(
        f"{ex.name}: {n} variant{'s' if n != 1 else ''} in {len(groups)} structure "
        f"group{'s' if len(groups) != 1 else ''}, {len(chunks)} batch"
        f"{'es' if len(chunks) != 1 else ''}; t = 0..{t1:g} s, {n_ts} samples, "
        f"{solver_text(solver, solver_obj)}"
    )
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    from tqdm.auto import tqdm

    bar = tqdm(total=n, unit="variant", desc=f"{ex.name} sweep", disable=not progress)
    batches = []
    t = time.perf_counter()
    try:
        for idx, bs in chunks:
            tb = time.perf_counter()
            padded = idx + [idx[-1]] * (bs - len(idx))
            with out_of_memory_as_error(models[idx[0]], f"a batch of {bs} variants"):
                o, res, te, st = _run_batch(
                    _stack([models[i] for i in padded]),
                    ex.initial_state,
                    ex.outputs,
                    t1,
                    tuple(float(x) for x in ts),
                    solver_obj,
                    int(100_000 if max_steps is None else max_steps),
                )
                jax.block_until_ready((o, res))
            k = len(idx)
            for name in out_names:
                outs[name][idx] = np.asarray(o[name])[:k]
            result[idx] = np.asarray(res)[:k]
            t_end[idx] = np.asarray(te)[:k]
            for key in stats:
                stats[key][idx] = np.asarray(st[key])[:k]
            batches.append({"variants": idx, "batch_size": bs, "wall_s": time.perf_counter() - tb})
            bar.update(k)
    finally:
        bar.close()
    timings["simulate_s"] = time.perf_counter() - t

    ok = result == 0
    # rows past a failure are not a solution: non-finite
    for i in range(n):
        if not ok[i]:
            bad = ts > t_end[i] + 1e-12
            for name in out_names:
                outs[name][i, bad] = np.nan
    files: dict = {}
    records = []
    width = max(3, len(str(n - 1)))
    for i in range(n):
        cols = {"t": ts, **{k: outs[k][i] for k in out_names}}
        n_valid = R.valid_rows(cols)
        peaks = {}
        for k in out_names:
            p, tp = R.peak(ts[:n_valid], outs[k][i][:n_valid])
            peaks[k] = {"peak": p, "t_peak": tp}
        code = int(result[i])
        err = None
        if not ok[i]:
            err = f"simulation failed at t = {t_end[i]:.4g} s: {result_message(code)}"
        records.append(
            {
                "variant": i,
                "swept": var_list[i],
                "parameters": full_list[i],
                "ok": bool(ok[i]),
                "result": result_name(code),
                "error": err,
                "t_end": float(t_end[i]),
                "num_steps": int(stats["num_steps"][i]),
                "peaks": peaks,
                "n_valid_rows": n_valid,
            }
        )
    summary = {
        "example": ex.name,
        "swept": names,
        "mode": "zip" if zip_ else "grid",
        "grid": grid,
        "fixed": fixed,
        "units": {
            **{k: units.get(k, "") for k in names},
            **{k: ex.units.get(k, "") for k in out_names},
        },
        "outputs": out_names,
        "t1": t1,
        "dt": float(dt),
        "n_save": int(n_ts),
        "solver": solver_summary(solver, solver_obj, max_steps=max_steps),
        "n_variants": n,
        "n_ok": int(ok.sum()),
        "n_failed": int((~ok).sum()),
        "n_structure_groups": len(groups),
        "batches": batches,
        "variants": records,
        "timings": timings,
        "versions": versions(),
        "files": files,
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        out_units = {"t": ex.units.get("t", "s"), **{k: ex.units.get(k, "") for k in out_names}}
        var_files = []
        for i, rec in enumerate(records):
            cols = {"t": ts, **{k: outs[k][i] for k in out_names}}
            desc = ", ".join(
                f"{k} = {_fmt(var_list[i][k])} {units.get(k, '')}".strip() for k in names
            )
            notes = [f"variant {i} of {ex.name} sweep: {desc}"]
            if rec["error"]:
                notes.append(
                    f"partial: valid rows up to t = {rec['t_end']:.6g} s only. {rec['error']}"
                )
            p = R.write_csv(
                out / f"{stem}-{i:0{width}d}.csv",
                cols,
                out_units,
                notes=notes,
                n_rows=rec["n_valid_rows"],
            )
            rec["file"] = p.name
            var_files.append(p)
        files["variants"] = var_files
        files["index"] = _write_index(
            out / f"{stem}-variants.csv", records, names, units, out_names, ex.units
        )
        files["npz"] = R.write_npz(
            out / f"{stem}.npz",
            columns=None,
            ts=ts,
            result=result,
            t_end=t_end,
            **{f"out_{k}": v for k, v in outs.items()},
            **{f"param_{k}": np.asarray([v[k] for v in var_list], dtype=float) for k in names},
        )
        if plot and n <= MAX_PLOTTED:
            from .plotting import plot_outputs

            series = [
                (
                    ", ".join(f"{k}={_fmt(var_list[i][k])}" for k in names) or f"variant {i}",
                    {"t": ts, **{k: outs[k][i] for k in out_names}},
                )
                for i in range(n)
            ]
            files["png"] = plot_outputs(
                out / f"{stem}.png",
                series,
                units=ex.units,
                title=f"{ex.name} sweep over {', '.join(names) or 'nothing'}",
            )
        files["json"] = out / f"{stem}.json"
    timings["total_s"] = time.perf_counter() - t_start
    if out is not None:
        R.write_json(files["json"], summary)
    return SweepResult(
        example=ex.name,
        names=names,
        variants=var_list,
        ts=ts,
        outputs=outs,
        units={"t": ex.units.get("t", "s"), **{k: ex.units.get(k, "") for k in out_names}},
        result=result,
        ok=ok,
        t_end=t_end,
        stats=stats,
        timings=timings,
        files=files,
        summary=summary,
    )


def _write_index(path, records, names, units, out_names, out_units) -> Path:
    """The variants table: numbers only (ok as 1/0), with a units line like every CSV."""
    cols = ["variant", *names, "ok", "t_end"]
    cu = {"variant": "", **{k: units.get(k, "") for k in names}, "ok": "", "t_end": "s"}
    cols.append("num_steps")
    cu["num_steps"] = ""
    for k in out_names:
        cols += [f"peak_{k}", f"t_peak_{k}"]
        cu[f"peak_{k}"], cu[f"t_peak_{k}"] = out_units.get(k, ""), "s"
    path = Path(path)
    with open(path, "w", newline="") as f:
        f.write("# " + ", ".join(f"{c} [{cu[c]}]" if cu[c] else c for c in cols) + "\n")
        f.write("# ok: 1 successful, 0 failed (see the JSON summary for why)\n")
        f.write(",".join(cols) + "\n")
        for r in records:
            row = [str(r["variant"])]
            row += [repr(float(r["swept"][k])) for k in names]
            row += ["1" if r["ok"] else "0", repr(r["t_end"]), str(r["num_steps"])]
            for k in out_names:
                row += [repr(float(r["peaks"][k]["peak"])), repr(float(r["peaks"][k]["t_peak"]))]
            f.write(",".join(row) + "\n")
    return path
