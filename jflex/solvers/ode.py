"""ODE integrators for open-loop models, as pluggable objects on top of diffrax.

Flexible beams are stiff (axial modes reach 10^3 rad/s): :class:`Implicit` (Kvaerno5 with
a PID step-size controller) is the default for models with beams; :class:`Explicit`
(Tsit5) suits rigid or soft models. The implicit solver's Newton (chord) iteration uses a
loose kappa: with diffrax's default (1e-2) Newton is asked to converge to round-off and
reports false divergence (extra steps, step-size collapse, wrong checkpointed gradients).
"""

from __future__ import annotations

import abc

import diffrax
import equinox as eqx

_IMPLICIT = {
    "kvaerno5": diffrax.Kvaerno5,
    "kvaerno4": diffrax.Kvaerno4,
    "kvaerno3": diffrax.Kvaerno3,
    "implicit_euler": diffrax.ImplicitEuler,
}
_EXPLICIT = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}


class AbstractODESolver(eqx.Module):
    """An adaptive diffrax method with its step-size controller."""

    rtol: eqx.AbstractVar[float]
    atol: eqx.AbstractVar[float]

    @abc.abstractmethod
    def diffrax_solver(self) -> diffrax.AbstractSolver: ...

    def controller(self) -> diffrax.AbstractStepSizeController:
        return diffrax.PIDController(rtol=self.rtol, atol=self.atol, pcoeff=0.3, icoeff=0.4)


class Implicit(AbstractODESolver):
    """Implicit (ESDIRK) integration, the default for flexible models.

    **Arguments:** `method`: "kvaerno5" (default), "kvaerno4", "kvaerno3",
    "implicit_euler"; `rtol`, `atol`: step tolerances; `kappa`: Newton's stopping constant.
    """

    method: str = eqx.field(static=True, default="kvaerno5")
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)
    kappa: float = eqx.field(static=True, default=0.5)

    def __check_init__(self):
        if self.method not in _IMPLICIT:
            raise ValueError(
                f"unknown implicit method {self.method!r}; choose from {list(_IMPLICIT)}"
            )

    def diffrax_solver(self):
        root = diffrax.VeryChord(rtol=self.rtol, atol=self.atol, kappa=self.kappa)
        return _IMPLICIT[self.method](root_finder=root)


class Explicit(AbstractODESolver):
    """Explicit Runge-Kutta integration: "tsit5" (default), "dopri5", "dopri8"."""

    method: str = eqx.field(static=True, default="tsit5")
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)

    def __check_init__(self):
        if self.method not in _EXPLICIT:
            raise ValueError(
                f"unknown explicit method {self.method!r}; choose from {list(_EXPLICIT)}"
            )

    def diffrax_solver(self):
        return _EXPLICIT[self.method]()


SOLVERS = {"implicit": Implicit, "explicit": Explicit}
