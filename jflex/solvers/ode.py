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

from ._checks import check_real

_IMPLICIT = {
    "kvaerno5": diffrax.Kvaerno5,
    "kvaerno4": diffrax.Kvaerno4,
    "kvaerno3": diffrax.Kvaerno3,
    "implicit_euler": diffrax.ImplicitEuler,
}
_EXPLICIT = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}


class Baumgarte(eqx.Module):
    """Baumgarte stabilisation of the index-1 form of closed loops: the constraints obey
    C'' + 2 alpha C' + beta^2 C = 0, so drift decays at rates `alpha`, `beta` [1/s]
    (critically damped for alpha = beta). Unused for open trees."""

    alpha: float = 20.0
    beta: float = 20.0

    def __check_init__(self):
        check_real(self, "alpha", strict=False)
        check_real(self, "beta", strict=False)


def _check_tolerances(solver):
    check_real(solver, "rtol")
    check_real(solver, "atol")
    if not isinstance(solver.baumgarte, Baumgarte):
        raise ValueError(
            f"{type(solver).__name__}: baumgarte must be a jflex.solvers.Baumgarte, got "
            f"{solver.baumgarte!r}"
        )


class AbstractODESolver(eqx.Module):
    """An adaptive diffrax method with its step-size controller. Closed loops are
    integrated in the index-1 form ``[M C_q^T; C_q 0][q''; lambda] = [Q; gamma]`` with the
    solver's :class:`Baumgarte` stabilisation."""

    rtol: eqx.AbstractVar[float]
    atol: eqx.AbstractVar[float]
    baumgarte: eqx.AbstractVar[Baumgarte]

    @abc.abstractmethod
    def diffrax_solver(self) -> diffrax.AbstractSolver: ...

    def controller(self) -> diffrax.AbstractStepSizeController:
        return diffrax.PIDController(rtol=self.rtol, atol=self.atol, pcoeff=0.3, icoeff=0.4)


class Implicit(AbstractODESolver):
    """Implicit (ESDIRK) integration, the default for flexible models.

    **Arguments:** `method`: "kvaerno5" (default), "kvaerno4", "kvaerno3",
    "implicit_euler"; `rtol`, `atol`: step tolerances; `kappa`: Newton's stopping constant;
    `baumgarte`: constraint stabilisation of closed loops.
    """

    method: str = eqx.field(static=True, default="kvaerno5")
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)
    kappa: float = eqx.field(static=True, default=0.5)
    baumgarte: Baumgarte = eqx.field(default_factory=Baumgarte)

    def __check_init__(self):
        if self.method not in _IMPLICIT:
            raise ValueError(
                f"unknown implicit method {self.method!r}; choose from {list(_IMPLICIT)}"
            )
        _check_tolerances(self)
        check_real(self, "kappa", high=1.0)

    def diffrax_solver(self):
        root = diffrax.VeryChord(rtol=self.rtol, atol=self.atol, kappa=self.kappa)
        return _IMPLICIT[self.method](root_finder=root)


class Explicit(AbstractODESolver):
    """Explicit Runge-Kutta integration: "tsit5" (default), "dopri5", "dopri8"."""

    method: str = eqx.field(static=True, default="tsit5")
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)
    baumgarte: Baumgarte = eqx.field(default_factory=Baumgarte)

    def __check_init__(self):
        if self.method not in _EXPLICIT:
            raise ValueError(
                f"unknown explicit method {self.method!r}; choose from {list(_EXPLICIT)}"
            )
        _check_tolerances(self)

    def diffrax_solver(self):
        return _EXPLICIT[self.method]()


from .generalized_alpha import GeneralizedAlpha  # noqa: E402

SOLVERS = {"implicit": Implicit, "explicit": Explicit, "generalized-alpha": GeneralizedAlpha}
