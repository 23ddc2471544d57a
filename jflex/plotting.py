"""Plots of example outputs against their reference (matplotlib, Agg backend: no display)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["plot_outputs"]

_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_outputs(
    path: str | Path,
    series: Sequence[tuple[str, Mapping]],
    units: Mapping[str, str] | None = None,
    reference: Mapping | None = None,
    reference_label: str = "reference",
    title: str = "",
    t_range: tuple[float, float] | None = None,
    stops: Sequence[tuple[str, float]] = (),
    t_key: str = "t",
) -> Path:
    """One panel per output column against time, every run in `series` (label, columns)
    as a solid line and the reference (if any) dashed; saved as a PNG at `path`.

    `t_range` crops the reference to the simulated span; `stops` marks (label, time) where
    a run stopped early with a dotted vertical line. Non-finite samples (past a failure)
    are not drawn.
    """
    plt = _pyplot()
    units = dict(units or {})
    series = [
        (lab, {k: np.asarray(v, dtype=float) for k, v in cols.items()}) for lab, cols in series
    ]
    names = [k for k in series[0][1] if k != t_key] if series else []
    if not names and reference is not None:
        names = [k for k in reference if k != t_key]
    fig, axes = plt.subplots(
        len(names), 1, figsize=(8.0, 2.3 * len(names) + 1.0), sharex=True, squeeze=False
    )
    axes = axes[:, 0]
    ref_t = None
    if reference is not None:
        ref_t = np.asarray(reference[t_key], dtype=float)
        keep = np.ones_like(ref_t, dtype=bool)
        if t_range is not None:
            keep = (ref_t >= t_range[0] - 1e-12) & (ref_t <= t_range[1] + 1e-12)
    for ax, name in zip(axes, names):
        if reference is not None and name in reference:
            ax.plot(
                ref_t[keep],
                np.asarray(reference[name], dtype=float)[keep],
                color="black",
                linestyle="--",
                linewidth=1.2,
                label=reference_label,
                zorder=3,
            )
        for i, (label, cols) in enumerate(series):
            if name not in cols:
                continue
            t, x = cols[t_key], cols[name]
            ok = np.isfinite(t) & np.isfinite(x)
            ax.plot(t[ok], x[ok], color=_COLORS[i % len(_COLORS)], linewidth=1.5, label=label)
        for label, ts in stops:
            ax.axvline(
                ts,
                color="gray",
                linestyle=":",
                linewidth=1.2,
                label=label if ax is axes[0] else None,
            )
        unit = units.get(name, "")
        ax.set_ylabel(f"{name} [{unit}]" if unit else name)
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useMathText=True)
    if names:
        tu = units.get(t_key, "s")
        axes[-1].set_xlabel(f"{t_key} [{tu}]" if tu else t_key)
        axes[0].legend(loc="best", fontsize="small", framealpha=0.8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
