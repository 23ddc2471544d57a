"""What a run did: :class:`RunResult`, its printed summary and the versions it ran with."""

from __future__ import annotations

import dataclasses

from jflex import results as R

from .parameters import model_text

__all__ = ["RunResult", "format_run", "versions", "device_text"]


@dataclasses.dataclass
class RunResult:
    """What :func:`jflex.runner.run` did: `ok` False with `error` (the failure message)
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


def versions() -> dict:
    """jflex and JAX versions, the backend and the device kind (what is known)."""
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


def device_text(v: dict) -> str:
    """The backend of :func:`versions`, with the device kind where it says more."""
    b, d = v.get("backend", "?"), v.get("device", "?")
    return b if d.lower() == b.lower() else f"{b} ({d})"


def format_run(res: RunResult) -> str:
    """A short human-readable summary of a run (what ``jflex run`` prints)."""
    p = res.params
    tm = res.timings
    lines = [f"{res.example}: {model_text(p)}, t = 0..{res.t1:g} s"]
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
    compile_s = tm.get("compile_s", 0) + tm.get("initial_state_compile_s", 0)
    lines.append(
        f"  time: total {tm.get('total_s', 0):.2f} s: tracing the time loop "
        f"{tm.get('trace_ahead_s', 0):.2f} s, initial state {tm.get('initial_state_s', 0):.2f}"
        f" s, simulate {tm.get('simulate_s', 0):.2f} s; JIT compile {compile_s:.2f} s in all"
        " (the time loop's XLA compile in the background)"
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
