"""Failed runs: a short reason for a failure message, and out-of-memory as a clear error."""

from __future__ import annotations

import contextlib
import re

__all__ = ["SHORT_REASONS", "short_reason", "out_of_memory_as_error"]

# One short phrase per failure code of :class:`jflex._results.RESULTS`
SHORT_REASONS = {
    "max_steps_reached": "maximum number of solver steps reached",
    "step_size_collapsed": "step size collapsed",
    "non_finite": "state became NaN/inf",
    "deformation_limit": "deflection beyond the FFR small-deformation range",
    "stiffening_limit": "neglected geometric stiffening no longer small",
    "newton_failed": "generalized-alpha Newton iteration did not converge",
    "internal_error": "integrator failure",
}

# The monitor's detail in :meth:`jflex.Solution.failure_message`:
# " Beam 'beam': deflection / length 0.123 > 0.1."
_BEAM_DETAIL = re.compile(r"Beam '([^']+)': (.+?) (\S+) > (\S+?)\.(?:\s|$)")


def short_reason(result_name: str, error: str | None) -> str:
    """A one-line reason for a failed run (`result_name` a RESULTS name, `error` the
    failure message), with the monitor's detail where the message has one, e.g.
    "neglected geometric stiffening no longer small: stiffening ratio 0.0501 (limit
    0.05) in 'beam'"."""
    reason = SHORT_REASONS.get(result_name, result_name)
    m = _BEAM_DETAIL.search(error or "")
    if m:
        body, what, value, limit = m.groups()
        reason = f"{reason}: {what} {value} (limit {limit}) in {body!r}"
    return reason


@contextlib.contextmanager
def out_of_memory_as_error(model, what: str):
    """Turn XLA's out-of-memory error (or numpy's MemoryError) inside the block into a
    :class:`jflex.SimulationError` that says how large the model is and what to change."""
    import jax

    from jflex import SimulationError

    try:
        yield
    except (MemoryError, jax.errors.JaxRuntimeError) as e:
        text = str(e)
        if isinstance(e, jax.errors.JaxRuntimeError) and "RESOURCE_EXHAUSTED" not in text:
            raise
        wanted = re.search(r"allocating (\d+) bytes", text)
        size = f" (one buffer of {int(wanted.group(1)) / 2**30:.3g} GiB)" if wanted else ""
        n_el = sum(getattr(getattr(b, "beam", None), "n_elements", 0) for b in model.bodies)
        raise SimulationError(
            f"{what} ran out of memory{size}: the model has {model.n_coords} coordinates "
            f"({n_el} beam elements). Use fewer elements, --solver generalized-alpha (its "
            "memory grows linearly with the elements; the implicit solver's Jacobian grows "
            "with their cube), or fewer save times (--dt, --t1)."
        ) from None
