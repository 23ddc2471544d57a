"""Every private JAX or equinox internal jflex touches, in one place.

Each access names the version it was written for and checks that the internal is still
there before using it; where it is missing, the caller gets :class:`MissingInternal`
(a ``RuntimeError`` naming the package, its installed version and the version jflex was
written for) instead of an ``AttributeError`` deep inside a run. The callers
(:mod:`jflex._lapack`, :mod:`jflex._cache`) turn it into an :class:`InternalsWarning` and
keep the library's own behaviour.

1. JAX's CPU lowering registry (``jax._src.interpreters.mlir``, ``jax._src.lax.linalg``;
   written for jax 0.10.2), used by :mod:`jflex._lapack` to route batched LAPACK calls
   through a loop. Only needed where jaxlib fans batched LAPACK calls out over its thread
   pool (:data:`LAPACK_FAN_OUT`); upstream turned that off after jaxlib 0.11.0, and there
   the patch is skipped (:func:`lapack_fan_out`).
2. equinox's run-time error mode (``equinox._errors.EQX_ON_ERROR``; written for equinox
   0.13.8), switched to ``"nan"`` while jflex traces diffrax (:func:`equinox_errors_as_nan`)
   so that the program has no host callbacks and JAX's persistent cache can store it. No
   upstream switch exists (equinox reads ``EQX_ON_ERROR`` from the environment once, at
   its import).
3. Whether JAX has started its backends (``jax._src.xla_bridge.backends_are_initialized``;
   written for jax 0.10.2), read by :mod:`jflex._xla_flags`: ``XLA_FLAGS`` acts only when
   read at the start. Where it is missing, XLA's default emitters stay, with a warning.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import re
import warnings
from collections.abc import Callable, Iterable, Iterator
from typing import Any

JAX_WRITTEN_FOR = "0.10.2"
EQUINOX_WRITTEN_FOR = "0.13.8"
# jaxlib versions (inclusive) whose batched LAPACK kernels fan out over the intra-op thread
# pool and can deadlock (jax commit bfd9e1fb; the SVD kernel since 0.9.1); turned off in
# open-source builds after 0.11.0 (jax commit 85999240, jax issue #36927).
LAPACK_FAN_OUT = ("0.9.1", "0.11.0")


class MissingInternal(RuntimeError):
    """A private JAX/equinox internal jflex relies on is not in the installed version."""


class InternalsWarning(RuntimeWarning):
    """A jflex workaround built on a private internal is off: the internal is missing."""


def version_tuple(version: str) -> tuple[int, ...]:
    """The leading numeric release of a version string: ``"0.11.0.dev20260101"`` ->
    ``(0, 11, 0)``."""
    release = re.match(r"\d+(\.\d+)*", version.strip())
    if release is None:
        raise ValueError(f"not a version: {version!r}")
    return tuple(int(p) for p in release.group(0).split("."))


def installed_version(package: str) -> str:
    """``package.__version__`` (``"unknown"`` where it has none)."""
    return str(getattr(importlib.import_module(package), "__version__", "unknown"))


def _missing(what: str, package: str, written_for: str, consequence: str) -> MissingInternal:
    return MissingInternal(
        f"{what} is missing in {package} {installed_version(package)} (jflex was written "
        f"against it as of {package} {written_for}); {consequence}"
    )


def warn(error: MissingInternal) -> None:
    """Report a missing internal as an :class:`InternalsWarning` (once per message)."""
    _warn_once(str(error))


@functools.cache
def _warn_once(message: str) -> None:
    warnings.warn(message, InternalsWarning, stacklevel=3)


# --- 1. JAX's CPU lowering registry (jflex._lapack) -------------------------------------


def lapack_fan_out(jaxlib_version: str | None = None) -> bool:
    """Whether `jaxlib_version` (default: the installed jaxlib) spreads batched LAPACK calls
    over its thread pool, the path that deadlocks (:data:`LAPACK_FAN_OUT`)."""
    if jaxlib_version is None:
        jaxlib_version = installed_version("jaxlib")
    return release_between(jaxlib_version, *LAPACK_FAN_OUT)


def release_between(version: str, first: str, last: str) -> bool:
    """Whether the release (major, minor, patch; missing parts 0) of `version` lies in
    [first, last]; ValueError where `version` is not a version."""

    def release(v: str) -> tuple[int, ...]:
        t = version_tuple(v)[:3]
        return t + (0,) * (3 - len(t))

    return release(first) <= release(version) <= release(last)


_LAPACK_CONSEQUENCE = (
    "batched linear algebra keeps jaxlib's lowering and can deadlock under vmap on CPU "
    "(set JFLEX_LAPACK_BATCHED=1 to choose that and silence this warning)"
)


def _mlir():
    try:
        from jax._src.interpreters import mlir
    except ImportError:
        raise _missing(
            "jax._src.interpreters.mlir", "jax", JAX_WRITTEN_FOR, _LAPACK_CONSEQUENCE
        ) from None
    for name in ("_platform_specific_lowerings", "lower_fun", "register_lowering"):
        if not hasattr(mlir, name):
            raise _missing(
                f"jax._src.interpreters.mlir.{name}", "jax", JAX_WRITTEN_FOR, _LAPACK_CONSEQUENCE
            )
    return mlir


def cpu_linalg_lowerings(names: Iterable[str]) -> dict[str, tuple[Any, Callable]]:
    """``{name: (primitive, jaxlib's CPU lowering rule)}`` for the primitives `names` of
    ``jax._src.lax.linalg`` (e.g. ``"lu_p"``). Raises :class:`MissingInternal` when the
    modules or the registry are missing; a primitive (or its rule) that is missing is left
    out, with an :class:`InternalsWarning`."""
    mlir = _mlir()
    try:
        from jax._src.lax import linalg
    except ImportError:
        raise _missing("jax._src.lax.linalg", "jax", JAX_WRITTEN_FOR, _LAPACK_CONSEQUENCE) from None
    registry = mlir._platform_specific_lowerings.get("cpu")
    if registry is None:
        raise _missing(
            "jax._src.interpreters.mlir._platform_specific_lowerings['cpu']",
            "jax",
            JAX_WRITTEN_FOR,
            _LAPACK_CONSEQUENCE,
        )
    out, missing = {}, []
    for name in names:
        primitive = getattr(linalg, name, None)
        entry = registry.get(primitive) if primitive is not None else None
        rule = getattr(entry, "rule", None)
        if callable(rule):
            out[name] = (primitive, rule)
        else:
            missing.append(name)
    if missing:
        what = "the CPU lowering of jax._src.lax.linalg." + ", ".join(missing)
        warn(_missing(what, "jax", JAX_WRITTEN_FOR, "those keep jaxlib's lowering"))
    return out


def lower_fun(fun: Callable, multiple_results: bool) -> Callable:
    """``jax._src.interpreters.mlir.lower_fun``: a lowering rule that traces `fun`."""
    return _mlir().lower_fun(fun, multiple_results=multiple_results)


def register_cpu_lowering(primitive: Any, rule: Callable) -> None:
    """``jax._src.interpreters.mlir.register_lowering(primitive, rule, platform="cpu")``."""
    _mlir().register_lowering(primitive, rule, platform="cpu")


def cpu_lowering_rule(primitive: Any) -> Callable | None:
    """The CPU lowering rule registered now for `primitive` (None where there is none)."""
    entry = _mlir()._platform_specific_lowerings.get("cpu", {}).get(primitive)
    return getattr(entry, "rule", None)


# --- 2. equinox's run-time error mode (jflex._cache) ------------------------------------

_EQUINOX_CONSEQUENCE = (
    "jflex keeps equinox's run-time checks in its traces, and JAX's persistent compilation "
    "cache then stores no simulate program"
)


def _equinox_errors():
    """``equinox._errors``, checked to hold ``EQX_ON_ERROR`` and to read it at call time."""
    try:
        errors = importlib.import_module("equinox._errors")
    except ImportError:
        raise _missing(
            "equinox._errors", "equinox", EQUINOX_WRITTEN_FOR, _EQUINOX_CONSEQUENCE
        ) from None
    impl = getattr(errors, "branched_error_if_impl", None)
    code = getattr(impl, "__code__", None)
    if (
        not isinstance(getattr(errors, "EQX_ON_ERROR", None), str)
        or code is None
        or "EQX_ON_ERROR" not in code.co_names
    ):
        raise _missing(
            "equinox._errors.EQX_ON_ERROR (read by branched_error_if_impl)",
            "equinox",
            EQUINOX_WRITTEN_FOR,
            _EQUINOX_CONSEQUENCE,
        )
    return errors


def equinox_errors_patchable() -> MissingInternal | None:
    """None where :func:`equinox_errors_as_nan` takes effect, else the reason it cannot."""
    try:
        _equinox_errors()
    except MissingInternal as e:
        return e
    return None


@contextlib.contextmanager
def equinox_errors_as_nan() -> Iterator[None]:
    """Trace with equinox's default run-time error mode set to ``"nan"`` (no host callback).

    Raises :class:`MissingInternal` on entry where equinox's internal has moved."""
    errors = _equinox_errors()
    old = errors.EQX_ON_ERROR
    errors.EQX_ON_ERROR = "nan"
    try:
        yield
    finally:
        errors.EQX_ON_ERROR = old


def backends_started() -> bool:
    """Whether JAX has started its backends; :class:`MissingInternal` where jax no longer
    says (``jax._src.xla_bridge.backends_are_initialized``)."""
    try:
        from jax._src import xla_bridge

        started = xla_bridge.backends_are_initialized
    except (ImportError, AttributeError):
        raise _missing(
            "jax._src.xla_bridge.backends_are_initialized",
            "jax",
            JAX_WRITTEN_FOR,
            "jflex cannot tell whether XLA still reads XLA_FLAGS and PJRT_NPROC, and keeps "
            "XLA's fusion emitters and thread pool (set JFLEX_XLA_FUSION_EMITTERS=1 and "
            "JFLEX_XLA_THREAD_POOL=1 to choose that and silence this warning)",
        ) from None
    return bool(started())


def backends_started_or_why() -> bool | str:
    """:func:`backends_started`, or, where jax cannot say, the state "XLA's (why)" that a
    setting made before the backend starts reports (with an :class:`InternalsWarning`)."""
    try:
        return backends_started()
    except MissingInternal as e:
        warn(e)
        return f"XLA's ({e})"


def tracing() -> bool:
    """Whether a JAX transformation (jit, vmap, grad) is tracing the caller; True where jax
    no longer says (``jax._src.core.trace_state_clean``): a caller that would compile on
    its own then does not."""
    try:
        from jax._src import core

        clean = core.trace_state_clean
    except (ImportError, AttributeError):
        return True
    return not clean()
