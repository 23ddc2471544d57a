"""Result codes of a simulation (human-readable messages, as diffrax's RESULTS)."""

from __future__ import annotations

import equinox as eqx


class RESULTS(eqx.Enumeration):
    successful = ""
    max_steps_reached = (
        "The maximum number of solver steps was reached. Increase `max_steps`, loosen the "
        "tolerances, or check the model for a stiff or unstable mode."
    )
    step_size_collapsed = (
        "The step size collapsed or the implicit (Newton) solve failed to converge: the "
        "motion became too fast for the integrator (a divergence or a singular mass matrix)."
    )
    non_finite = "The state became NaN or infinite."
    deformation_limit = (
        "A beam's elastic deflection left the small-deformation range of the FFR beam "
        "(see `deformation_limit`); the solution is no longer physical."
    )
    stiffening_limit = (
        "A body that leaves out geometric stiffening (a beam with the linear formulation) "
        "reached the point where the stiffening it neglects is no longer small (see "
        "`stiffening_limit`): its answer is no longer valid."
    )
    newton_failed = (
        "The Newton iteration of a generalized-alpha step did not converge (with "
        "`halve_failed_steps`, also at the step halved down to `dt_min`): the motion is too "
        "fast for the step (reduce `dt` or use adaptive=True), or the constraints are "
        "singular (a lock-up or dead-point of the mechanism)."
    )
    internal_error = "The integrator failed for another reason."


class SimulationError(RuntimeError):
    """A run that failed: the message says when and why."""


def result_message(code) -> str:
    """The message of an integer result code (empty for success)."""
    return RESULTS._index_to_message[int(code)]


def result_code(name: str) -> int:
    """Integer code of a named result, e.g. ``result_code("deformation_limit")``."""
    return int(getattr(RESULTS, name)._value)


def result_name(code) -> str:
    """Name of an integer result code, e.g. "deformation_limit"."""
    for name, item in RESULTS._name_to_item.items():
        if int(item._value) == int(code):
            return name
    raise ValueError(f"unknown result code {code!r}")
