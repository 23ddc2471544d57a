"""Value checks at construction time, shared by every layer (imports nothing of jflex).

A physical value is checked when it is concrete (a Python number or an array); a traced
value (inside ``jit``, ``vmap`` or ``grad``) cannot be inspected at build time and passes.
``jflex run`` and ``jflex sweep`` check every concrete value (each swept one too) before
they compile; a batch handed to ``jax.vmap`` or :func:`jflex.studies.sharded_map` by hand is
checked only as far as its members are built concretely: call the builder (or
``Example.check_parameters``) on the values first. Each check raises ``ValueError`` whose message starts
with `who` (e.g. ``"BeamSection:"``, ``"rigid body 'hub':"``) and names the field.
"""

from __future__ import annotations

import numpy as np

_DOMAINS = {
    "finite": (lambda a: np.ones(a.shape, bool), "finite"),
    "positive": (lambda a: a > 0.0, "finite and positive"),
    "nonnegative": (lambda a: a >= 0.0, "finite and >= 0"),
}


def concrete(value) -> np.ndarray | None:
    """`value` as a float numpy array, or None when it is traced (or not numeric)."""
    if value is None or isinstance(value, str | bytes | bool | np.bool_):
        return None
    try:
        return np.asarray(value, dtype=float)
    except Exception:  # a tracer, or something that is no number at all
        return None


def check_value(
    who: str,
    name: str,
    value,
    domain: str = "finite",
    shape: tuple[int, ...] | None = (),
) -> None:
    """Raise ``ValueError`` naming `name` unless a concrete `value` has `shape` (None: any)
    and every entry lies in `domain` ("finite", "positive" or "nonnegative")."""
    if shape is not None:
        got = _shape(value)
        if got is not None and tuple(got) != tuple(shape):
            want = "a scalar" if shape == () else f"of shape {tuple(shape)}"
            raise ValueError(f"{who} {name} must be {want}, got shape {tuple(got)}: {value!r}")
    if isinstance(value, list | tuple) and any(isinstance(x, str | bool | None) for x in value):
        raise ValueError(f"{who} {name} must hold numbers, got {value!r}")
    arr = concrete(value)
    if arr is None:
        if not _is_traced(value):
            raise ValueError(f"{who} {name} must be a number, got {value!r}")
        return
    ok, text = _DOMAINS[domain]
    if not (np.all(np.isfinite(arr)) and np.all(ok(arr))):
        raise ValueError(f"{who} {name} must be {text}, got {_show(value)}")


def _is_traced(value) -> bool:
    import jax

    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(value))


def _shape(value) -> tuple[int, ...] | None:
    """The array shape of `value` (a number, nested sequence or array, traced or not)."""
    if callable(value) or isinstance(value, str):
        return None
    try:
        return tuple(np.shape(value))
    except Exception:  # a sequence holding tracers
        import jax.numpy as jnp

        try:
            return tuple(jnp.shape(jnp.asarray(value)))
        except Exception:
            return None


def _show(value) -> str:
    arr = np.asarray(value, dtype=float)
    return repr(float(arr)) if arr.ndim == 0 else np.array2string(arr, threshold=8)
