"""Settings shared by a single run and a sweep, checked before anything compiles: the
end time and save times, the solver, the output folder, and the model build."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from jaxtyping import Float

from jflex import results as R

__all__ = [
    "MAX_SAVE_TIMES",
    "save_times",
    "reference_spacing",
    "time_grid",
    "solver_table",
    "make_solver",
    "solver_text",
    "solver_summary",
    "announce_replaced",
    "build_model",
]

# Save times of one run at most (each saves the whole state: 10^7 times of a 5-element
# beam's 78 states are 6 GB)
MAX_SAVE_TIMES = 10**7


def save_times(t1: float, dt: float, t0: float = 0.0) -> Float[np.ndarray, " T"]:
    """Save times t0, t0 + dt, ..., t1 [s] (t1 included even when not a multiple of dt)."""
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


def reference_spacing(reference: Mapping | None) -> float | None:
    """The median spacing [s] of a reference's times (None without one)."""
    if reference is None or "t" not in reference or reference["t"].size < 2:
        return None
    return float(np.round(np.median(np.diff(reference["t"])), 12))


def time_grid(
    example, t1: float | None, dt: float | None, reference: Mapping | None
) -> tuple[float, float, Float[np.ndarray, " T"]]:
    """End time `t1` [s] (default the example's), save spacing `dt` [s] (default the
    `reference`'s, else 0.01 s) and the save times; ValueError for bad ones."""
    t1 = float(example.t1 if t1 is None else t1)
    if not (math.isfinite(t1) and t1 > 0):
        raise ValueError(f"t1 must be a positive time in s, got {t1}")
    dt = float((reference_spacing(reference) or 0.01) if dt is None else dt)
    return t1, dt, save_times(t1, dt)


def solver_table() -> dict:
    """Solver kind ("implicit", "explicit", "generalized-alpha") -> solver class."""
    from jflex.solvers import SOLVERS

    return SOLVERS


def make_solver(
    solver: str = "implicit",
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    step: float | None = None,
):
    """The integrator of `solver` ("implicit", "explicit" or "generalized-alpha") with
    `method`, `rtol` and `atol` (default rtol * 1e-2 when only rtol is given); ValueError
    for bad choices. Generalized-alpha runs fixed steps of `step` [s] (default 1 ms,
    rho_inf 0.8) unless a tolerance is given, which makes it adaptive with `step` as the
    first step; the diffrax solvers choose their steps from the tolerances (a `step`
    raises)."""
    solvers = solver_table()
    if solver not in solvers:
        raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(solvers)}")
    skw = {}
    if step is not None:
        if solver != "generalized-alpha":
            raise ValueError(
                f"a step is an option of the generalized-alpha solver; the {solver} solver "
                "chooses its steps from rtol and atol"
            )
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f"step must be a positive number of seconds, got {step}")
        skw["dt"] = float(step)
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
    return solvers[solver](**skw)


def example_step(example, solver, rtol=None, atol=None, step=None) -> float | None:
    """The generalized-alpha step of a run of `example`: `step` if given, else the
    example's own (:attr:`jflex.examples.Example.step`) when the run is generalized-alpha
    by name with no tolerance (a tolerance makes it adaptive)."""
    if step is not None or solver != "generalized-alpha" or rtol is not None or atol is not None:
        return step
    return getattr(example, "step", None)


def choose_solver(
    solver,
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    step: float | None = None,
) -> tuple[str, object]:
    """(kind, integrator) of a run: `solver` is a name of :func:`solver_table` (built by
    :func:`make_solver` with the options) or an integrator object
    (:class:`jflex.solvers.AbstractIntegrator`, which carries its own options: giving
    `method`, `rtol`, `atol` or `step` beside it raises ValueError). The kind of an
    object is its name in the table, else its class name."""
    from jflex.solvers import AbstractIntegrator

    if not isinstance(solver, AbstractIntegrator):
        return solver, make_solver(solver, method, rtol, atol, step)
    options = (("method", method), ("rtol", rtol), ("atol", atol), ("step", step))
    given = [k for k, v in options if v is not None]
    if given:
        raise ValueError(
            f"{', '.join(given)} given beside a {type(solver).__name__} object: set "
            "them on the object itself"
        )
    names = [k for k, cls in solver_table().items() if type(solver) is cls]
    return (names[0] if names else type(solver).__name__), solver


def _option(solver, name):
    """A float option of the solver (None where it has none, or it is traced)."""
    try:
        return float(getattr(solver, name))
    except (AttributeError, TypeError, ValueError):
        return None


def solver_text(kind: str, solver) -> str:
    """The solver as the logs name it: 'implicit (Implicit kvaerno5, rtol 1e-06)'."""
    method = getattr(solver, "method", None)
    rtol = _option(solver, "rtol")
    parts = [type(solver).__name__] + ([str(method)] if method else [])
    return f"{kind} ({' '.join(parts)}" + ("" if rtol is None else f", rtol {rtol:g}") + ")"


def solver_summary(kind: str, solver, **extra) -> dict:
    """The solver as the JSON summaries record it, with `extra` entries (max_steps)."""
    return {
        "kind": kind,
        "class": type(solver).__name__,
        "method": getattr(solver, "method", None),
        "rtol": _option(solver, "rtol"),
        "atol": _option(solver, "atol"),
        **extra,
    }


def announce_replaced(
    out: str | Path | None, patterns: Sequence[str], log: Callable[[str], None]
) -> None:
    """Check the output folder `out` (None: nothing is written) and log which earlier
    result files matching `patterns` the run replaces; ValueError for an unusable one."""
    if out is None:
        return
    existing = R.check_output_folder(out, tuple(patterns))
    if existing:
        log(R.describe_replaced(out, existing))


def build_model(example, overrides: Mapping, label: str):
    """The example's model for `overrides`; the builder's ValueError or TypeError becomes
    a ValueError "`label`: bad parameter value: ..."."""
    try:
        return example.build(**overrides)
    except (ValueError, TypeError) as e:
        raise ValueError(f"{label}: bad parameter value: {e}") from e
