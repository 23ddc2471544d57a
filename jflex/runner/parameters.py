"""Parameters of one run: command-line values, checked overrides, whether the reference
applies, and the element counts as text."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

__all__ = [
    "MODEL_CHOICES",
    "NO_REFERENCE",
    "parse_value",
    "is_number",
    "resolve_parameters",
    "reference_applies",
    "element_text",
    "model_text",
]

# Parameters that choose the discretisation / beam theory rather than the physical problem:
# the reference (a converged solution of the physical problem) still applies when they
# differ from the defaults.
MODEL_CHOICES = (
    "n_elements",
    "crank_elements",
    "rod_elements",
    "frames",
    "crank_frames",
    "rod_frames",
    "modes",
    "rod_modes",
    "formulation",
    "rotary_inertia",
)

NO_REFERENCE = "no reference for these parameters"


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


def is_number(x) -> bool:
    """Whether `x` is a real number (Python or numpy int/float; not a bool)."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(
        x, (bool, np.bool_)
    )


def _coerce(example, name: str, value, default):
    """Check a value against its parameter's default type; ints become floats where the
    default is a float."""
    if value is None or default is None:
        if value is None and default is not None:
            raise ValueError(f"parameter {name!r} of {example!r} cannot be None")
        if default is None and not (value is None or is_number(value)):
            raise ValueError(f"parameter {name!r} of {example!r} expects a number, got {value!r}")
        return None if value is None else float(value)
    if isinstance(default, (bool, np.bool_)):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(
                f"parameter {name!r} of {example!r} expects true or false, got {value!r}"
            )
        return bool(value)
    if isinstance(default, (int, np.integer)):
        if isinstance(value, (bool, np.bool_)) or not is_number(value):
            raise ValueError(f"parameter {name!r} of {example!r} expects an integer, got {value!r}")
        if not math.isfinite(value) or float(value) != int(value):
            raise ValueError(f"parameter {name!r} of {example!r} expects an integer, got {value!r}")
        return int(value)
    if is_number(default) or (hasattr(default, "shape") and np.ndim(default) == 0):
        if not is_number(value):
            raise ValueError(f"parameter {name!r} of {example!r} expects a number, got {value!r}")
        return float(value)
    if isinstance(default, str) and not isinstance(value, str):
        raise ValueError(f"parameter {name!r} of {example!r} expects a string, got {value!r}")
    return value


def _plain_default(d):
    if hasattr(d, "shape") and np.ndim(d) == 0 and not isinstance(d, (bool, str)):
        return float(d)
    return d


def _defaults(example) -> dict:
    return {p.name: _plain_default(p.default) for p in example.parameters()}


def resolve_parameters(example, params: Mapping | None) -> tuple[dict, dict]:
    """Check `params` against the example's parameters (ValueError naming the close name
    for an unknown one, or the expected type). Returns (all parameters with defaults,
    the checked overrides)."""
    params = dict(params or {})
    example.check_names(params)
    defaults = _defaults(example)
    overrides = {k: _coerce(example.name, k, v, defaults[k]) for k, v in params.items()}
    example.check_parameters(overrides)  # values in their domains (finite, positive, ...)
    return {**defaults, **overrides}, overrides


def _same(a, b) -> bool:
    if is_number(a) and is_number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    return a == b


def reference_applies(example, overrides: Mapping) -> bool:
    """Whether the example's reference solution is the answer for these parameters: every
    physical parameter at its default (only :data:`MODEL_CHOICES` may differ)."""
    if not example.reference:
        return False
    defaults = _defaults(example)
    return all(k in MODEL_CHOICES or _same(v, defaults[k]) for k, v in overrides.items())


def element_text(params: Mapping, unit: str = "element") -> str:
    """The beam element counts in `params`: "5 elements" (``n_elements``), "crank 1 + rod
    2 elements" (``crank_elements``, ``rod_elements``), "no elements" without any; `unit`
    "el." gives the short form ("5 el.")."""
    if "n_elements" in params:
        counts = {"": params["n_elements"]}
    else:
        counts = {
            k.removesuffix("_elements"): v for k, v in params.items() if k.endswith("_elements")
        }
    if not counts:
        return f"no {unit}s" if unit == "element" else f"no {unit}"
    total = sum(int(v) for v in counts.values() if is_number(v))
    plural = "s" if unit == "element" and total != 1 else ""
    text = " + ".join(f"{k} {v}".strip() for k, v in counts.items())
    modes = params.get("modes")
    reduced = f" on {modes} mode{'s' if modes != 1 else ''}" if is_number(modes) and modes else ""
    return f"{text} {unit}{plural}{reduced}"


def model_text(params: Mapping) -> str:
    """The beam theory and the element counts of a run's `params` ("nonlinear, 5
    elements"; without a formulation parameter only the counts)."""
    form = params.get("formulation")
    return f"{form}, {element_text(params)}" if form else element_text(params)
