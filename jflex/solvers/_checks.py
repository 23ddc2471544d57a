"""Checks of solver options (in the solvers' ``__check_init__``): a bad value raises
ValueError naming the class, the field and the value, before anything compiles."""

from __future__ import annotations

import numbers

import jax
import numpy as np


def _values(x):
    """The float values of an option, or None where it is traced (not checkable)."""
    try:
        return np.asarray(x, dtype=float).ravel()
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return None
    except ValueError:
        return np.asarray([np.nan])  # not a number at all


def check_real(obj, name, *, low=0.0, strict=True, high=None, high_strict=False, inf=False):
    """A real option in (low, high] (`strict`: low excluded; `high_strict`: high excluded),
    finite unless `inf` allows +inf."""
    value = getattr(obj, name)
    v = _values(value)
    if v is None:
        return
    if isinstance(value, bool):
        v = np.asarray([np.nan])
    lo = (v > low) if strict else (v >= low)
    hi = True if high is None else ((v < high) if high_strict else (v <= high))
    fin = np.isfinite(v) | (inf & (v == np.inf))
    if not np.all(lo & hi & fin):
        rng = (
            f"{'>' if strict else '>='} {low:g}"
            if high is None
            else f"in {'(' if strict else '['}{low:g}, {high:g}{')' if high_strict else ']'}"
        )
        what = ("a finite number " if not inf else "a number ") + rng
        shown = v[0].item() if (v.size == 1 and not isinstance(value, str)) else value
        raise ValueError(f"{type(obj).__name__}: {name} must be {what}, got {shown!r}")


def check_int(obj, name, *, low=1, none=False):
    """An integer option >= low (None allowed with `none`)."""
    value = getattr(obj, name)
    if none and value is None:
        return
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= low
    if not ok:
        raise ValueError(
            f"{type(obj).__name__}: {name} must be an int >= {low}"
            f"{' or None' if none else ''}, got {value!r}"
        )


def check_bool(obj, name):
    value = getattr(obj, name)
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{type(obj).__name__}: {name} must be True or False, got {value!r}")


def check_choice(obj, name, choices):
    value = getattr(obj, name)
    if value not in choices:
        raise ValueError(
            f"{type(obj).__name__}: {name} must be one of {list(choices)}, got {value!r}"
        )


__all__ = ["check_real", "check_int", "check_bool", "check_choice"]
