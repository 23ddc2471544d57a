"""The integrators by name (the CLI's `--solver`), the default integrator of a model, and
the check that a solver is an integrator."""

from __future__ import annotations

from ..mbs.model import Model
from .generalized_alpha import GeneralizedAlpha
from .integrator import AbstractIntegrator
from .ode import Explicit, Implicit

SOLVERS: dict[str, type[AbstractIntegrator]] = {
    "implicit": Implicit,
    "explicit": Explicit,
    "generalized-alpha": GeneralizedAlpha,
}


def default_solver(model: Model) -> AbstractIntegrator:
    """:class:`Implicit` for a model with beams (stiff), :class:`Explicit` otherwise."""
    return Implicit() if model.flexible_bodies() else Explicit()


def check_solver(who: str, solver) -> None:
    """ValueError naming `who` unless `solver` is an :class:`AbstractIntegrator`."""
    if not isinstance(solver, AbstractIntegrator):
        raise ValueError(
            f"{who}: solver must be jflex.solvers.Implicit, Explicit or GeneralizedAlpha "
            f"(or another jflex.solvers.AbstractIntegrator), got {type(solver).__name__}"
        )


__all__ = ["SOLVERS", "default_solver", "check_solver"]
