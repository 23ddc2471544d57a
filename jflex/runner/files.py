"""The files of one run: ``<stem>.csv``, ``.npz``, ``.png``, ``.gif``/``.mp4``, ``.pvd``
with ``<stem>_vtk/``, and the ``.json`` summary (see docs/results.md)."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from jflex import results as R

from .parameters import element_text

__all__ = ["plot_columns", "write"]


def plot_columns(path, series: Sequence, example, reference, title: str, t1: float, stops):
    """Plot `series` ((label, columns) pairs) of `example` over t = 0..`t1` [s] against
    the `reference` columns (None: none), with vertical `stops` ((label, t) pairs)."""
    from jflex.plotting import plot_outputs

    return plot_outputs(
        path,
        series,
        units=example.units,
        reference=reference,
        reference_label=f"reference ({example.reference})"
        if reference is not None
        else "reference",
        title=title,
        t_range=(0.0, t1),
        stops=stops,
    )


def write(p, model, sol, columns: Mapping, n_valid: int, error: str | None):
    """Write the run's files (all but the JSON summary, whose path is entered) to the
    plan's output folder; returns (kind -> path, timings [s])."""
    spec, ex, stem, full = p.spec, p.example, p.stem, p.params
    out = Path(spec.out)
    out.mkdir(parents=True, exist_ok=True)
    files, timings = {}, {}
    t_end = float(sol.t_end)
    notes = [f"partial: valid rows up to t = {t_end:.6g} s only. {error}"] if error else []
    files["csv"] = R.write_csv(out / f"{stem}.csv", columns, ex.units, notes=notes)
    if spec.npz:
        files["npz"] = R.write_npz(out / f"{stem}.npz", sol, columns)
    if spec.plot:
        t = time.perf_counter()
        label = f"jflex {full.get('formulation', '')}, {element_text(full, 'el.')}"
        if error:
            label += f" (stopped at {t_end:.3g} s)"
        files["png"] = plot_columns(
            out / f"{stem}.png",
            [(label, columns)],
            ex,
            p.reference if p.applies else None,
            spec.title or f"{ex.name}: {ex.description}",
            p.t1,
            [(f"stopped at {t_end:.3g} s", t_end)] if error else [],
        )
        timings["plot_s"] = time.perf_counter() - t
    if p.animation or spec.vtk:
        from jflex.geometry import solution_frames

        t = time.perf_counter()
        if p.animation:
            from jflex.animation import animate, vertical_axis

            scale = spec.deformation_scale
            files[p.animation] = animate(
                out / f"{stem}.{p.animation}",
                solution_frames(sol, n_rows=n_valid, scale=scale),
                title=f"{ex.name}, {full.get('formulation', '')} {element_text(full, 'el.')}",
                scale=scale,
                vertical=vertical_axis(model.gravity),
            )
        if spec.vtk:
            from jflex.vtk import write_vtk

            files["pvd"] = write_vtk(out / f"{stem}.pvd", solution_frames(sol, n_rows=n_valid))
        timings["export_s"] = time.perf_counter() - t
    files["json"] = out / f"{stem}.json"
    return files, timings
