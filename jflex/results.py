"""Writing and comparing results: CSV with a units line, .npz, summary JSON, and comparison
metrics against a reference CSV (RMSE, max error, peaks), all with plain numpy.

CSV layout (read back with :func:`read_csv`, or ``numpy.loadtxt(path, delimiter=",",
skiprows=2)``, or pandas ``read_csv(path, comment="#")``)::

    # t [s], tip_transverse [m], tip_axial [m]
    t,tip_transverse,tip_axial
    0.0000000000e+00,0.0000000000e+00,0.0000000000e+00
    ...

The first line names each column with its unit; further ``#`` lines may carry notes (e.g.
that the run stopped early and the file holds the rows up to that time).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = [
    "check_output_folder",
    "columns_to_numpy",
    "valid_rows",
    "write_csv",
    "read_csv",
    "read_csv_units",
    "write_npz",
    "write_json",
    "to_jsonable",
    "reference_path",
    "load_reference",
    "peak",
    "compare",
    "format_value",
]


def check_output_folder(out: str | Path, patterns: tuple[str, ...] = ()) -> list[Path]:
    """Check, before anything is computed, that results can be written to the folder `out`
    (created later if missing); returns the files and folders in it that match the glob
    `patterns` (results that a run will replace).

    Raises ``ValueError`` naming the path when `out` is an existing file, or when it (or
    its nearest existing parent, where it would be created) is not a writable folder.
    """
    out = Path(out).expanduser()
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {str(out)!r} is an existing file, not a folder")
    base = out
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise ValueError(f"cannot create the output folder {str(out)!r}: {str(base)!r} is a file")
    try:  # os.access says yes to root on a read-only file system: try it
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as e:
        where = "" if base == out else f" (its parent {str(base)!r} is not writable)"
        raise ValueError(
            f"cannot write to the output folder {str(out)!r}{where}: {e.strerror or e}"
        ) from None
    if base != out or not os.listdir(out):
        return []
    found = {p for pat in patterns for p in out.glob(pat)}
    return sorted(found)


def describe_replaced(out: str | Path, existing: list[Path], limit: int = 4) -> str:
    """A log line saying which earlier results in `out` a run replaces."""
    names = [p.name + ("/" if p.is_dir() else "") for p in existing]
    shown = ", ".join(names[:limit]) + (
        f" and {len(names) - limit} more" if len(names) > limit else ""
    )
    return f"{out}: replacing {len(names)} earlier result file{'s' if len(names) != 1 else ''} ({shown})"


def columns_to_numpy(columns: Mapping) -> dict[str, np.ndarray]:
    """Columns (JAX or numpy arrays) as 1-d float numpy arrays, order kept."""
    return {k: np.asarray(v, dtype=float).reshape(-1) for k, v in columns.items()}


def valid_rows(columns: Mapping[str, np.ndarray]) -> int:
    """Number of leading rows where every column is finite (after a failed run, the saved
    values past the failure are inf/nan)."""
    arrs = list(columns.values())
    if not arrs:
        return 0
    ok = np.all(np.isfinite(np.stack(arrs, axis=1)), axis=1)
    bad = np.nonzero(~ok)[0]
    return int(bad[0]) if bad.size else int(ok.size)


def write_csv(
    path: str | Path,
    columns: Mapping,
    units: Mapping[str, str] | None = None,
    notes: list[str] | tuple[str, ...] = (),
    n_rows: int | None = None,
) -> Path:
    """Write columns to CSV: a ``# name [unit], ...`` line, optional ``# note`` lines, the
    header (column names exactly as given) and the rows (first `n_rows` rows if given)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = columns_to_numpy(columns)
    names = list(cols)
    units = dict(units or {})
    n = min((c.size for c in cols.values()), default=0) if n_rows is None else int(n_rows)
    data = np.stack([cols[k][:n] for k in names], axis=1) if names else np.zeros((0, 0))
    unit_line = ", ".join(f"{k} [{units[k]}]" if units.get(k) else k for k in names)
    with open(path, "w", newline="") as f:
        f.write(f"# {unit_line}\n")
        for note in notes:
            for line in str(note).splitlines():
                f.write(f"# {line}\n")
        f.write(",".join(names) + "\n")
        for row in data:
            f.write(",".join(f"{x:.10e}" for x in row) + "\n")
    return path


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_csv` or a reference CSV (``#`` lines skipped)."""
    with open(path) as f:
        lines = [ln.strip() for ln in f if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: no header line")
    names = [s.strip() for s in lines[0].split(",")]
    rows = [[float(x) for x in ln.split(",")] for ln in lines[1:]]
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(names))
    return {k: data[:, i] for i, k in enumerate(names)}


def read_csv_units(path: str | Path) -> dict[str, str]:
    """Units from the first ``# name [unit], ...`` line of a CSV written by
    :func:`write_csv` (empty if there is none)."""
    with open(path) as f:
        first = f.readline().strip()
    if not first.startswith("#"):
        return {}
    out = {}
    for item in first.lstrip("#").split(","):
        item = item.strip()
        if "[" in item and item.endswith("]"):
            name, unit = item[:-1].split("[", 1)
            out[name.strip()] = unit.strip()
        elif item:
            out[item] = ""
    return out


def write_npz(path: str | Path, sol=None, columns: Mapping | None = None, **extra) -> Path:
    """Save the outputs (``out_<name>``), and from a :class:`jflex.Solution` ``ts``, ``q``,
    ``qd``, ``result``, ``t_end``, plus any extra arrays, to a compressed .npz."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {}
    if sol is not None:
        arrays["ts"] = np.asarray(sol.ts)
        arrays["q"] = np.asarray(sol.q)
        arrays["qd"] = np.asarray(sol.qd)
        arrays["result"] = np.asarray(sol.result)
        arrays["t_end"] = np.asarray(sol.t_end)
        try:
            arrays["coordinate_names"] = np.asarray(sol.model.coordinate_names())
        except Exception:  # optional metadata
            pass
    for k, v in columns_to_numpy(columns or {}).items():
        arrays[f"out_{k}"] = v
    for k, v in extra.items():
        arrays[k] = np.asarray(v)
    np.savez_compressed(path, **arrays)
    return path


def to_jsonable(x):
    """Convert numpy/JAX scalars and arrays, paths and tuples to JSON-friendly values
    (non-finite floats become None)."""
    if isinstance(x, Mapping):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, str):
        return x
    if hasattr(x, "shape") and hasattr(x, "dtype"):  # numpy or JAX array
        a = np.asarray(x)
        return to_jsonable(a.item()) if a.ndim == 0 else to_jsonable(a.tolist())
    return str(x)


def write_json(path: str | Path, data: Mapping) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        json.dump(to_jsonable(data), f, indent=2)
        f.write("\n")
    return path


def reference_path(name: str | None) -> Path | None:
    """Path of a shipped reference CSV (see :func:`jflex.examples.reference_dir`)."""
    if not name:
        return None
    from .examples import reference_dir

    d = reference_dir()
    if d is None or not (d / name).is_file():
        return None
    return d / name


def load_reference(name: str | None) -> dict[str, np.ndarray] | None:
    """Columns of a reference CSV by file name, or None when it is not available."""
    p = reference_path(name)
    return None if p is None else read_csv(p)


def peak(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """(value, time) of the largest |x| (the signed value)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0 or not np.any(np.isfinite(x)):
        return math.nan, math.nan
    i = int(np.nanargmax(np.abs(x)))
    return float(x[i]), float(np.asarray(t)[i])


def compare(
    columns: Mapping,
    reference: Mapping,
    t_key: str = "t",
) -> dict:
    """Compare solution columns with a reference, interpolating the reference linearly to
    the solution's times.

    Only the leading finite rows of the solution that lie within the reference's time range
    are compared. For every column present in both: ``rmse``, ``max_error`` and its time
    ``t_max_error``, ``rel_rmse`` / ``rel_max_error`` (relative to the reference's largest
    |value| over the window), the solution's ``peak`` (signed value at the largest |x|) and
    ``t_peak``, and the reference's ``ref_peak`` / ``t_ref_peak`` (from the reference's own
    samples over the same window). Returns ``{"t_start", "t_end", "n_points", "columns":
    {name: metrics}}``.
    """
    sol = columns_to_numpy(columns)
    ref = columns_to_numpy(reference)
    t = sol[t_key]
    n = valid_rows(sol)
    t = t[:n]
    tr = ref[t_key]
    inside = (t >= tr[0] - 1e-12) & (t <= tr[-1] + 1e-12)
    ts = t[inside]
    out = {
        "t_start": float(ts[0]) if ts.size else math.nan,
        "t_end": float(ts[-1]) if ts.size else math.nan,
        "n_points": int(ts.size),
        "columns": {},
    }
    if ts.size == 0:
        return out
    win = (tr >= ts[0] - 1e-12) & (tr <= ts[-1] + 1e-12)
    for k, x in sol.items():
        if k == t_key or k not in ref:
            continue
        xs = x[:n][inside]
        xr = np.interp(ts, tr, ref[k])
        err = xs - xr
        i = int(np.argmax(np.abs(err)))
        scale = float(np.max(np.abs(ref[k][win]))) if np.any(win) else float(np.max(np.abs(xr)))
        rmse = float(np.sqrt(np.mean(err**2)))
        p, tp = peak(ts, xs)
        rp, trp = peak(tr[win], ref[k][win]) if np.any(win) else peak(ts, xr)
        out["columns"][k] = {
            "rmse": rmse,
            "max_error": float(abs(err[i])),
            "t_max_error": float(ts[i]),
            "rel_rmse": rmse / scale if scale > 0 else math.nan,
            "rel_max_error": float(abs(err[i])) / scale if scale > 0 else math.nan,
            "peak": p,
            "t_peak": tp,
            "ref_peak": rp,
            "t_ref_peak": trp,
        }
    return out


def format_value(x, unit: str = "", digits: int = 4) -> str:
    """A number with `digits` significant digits and its unit ("n/a" when missing)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    s = f"{float(x):.{digits}g}"
    return f"{s} {unit}".strip()
