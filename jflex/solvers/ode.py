"""ODE integrators, as pluggable objects on top of diffrax (the route: `diffrax_route`).

Flexible beams are stiff (axial modes reach 10^3 rad/s): :class:`Implicit` (Kvaerno5 with
a PID step-size controller) is the default for models with beams; :class:`Explicit`
(Tsit5) suits rigid or soft models. The implicit solver's Newton (chord) iteration uses a
loose kappa: with diffrax's default (1e-2) Newton is asked to converge to round-off and
reports false divergence (extra steps, step-size collapse, wrong checkpointed gradients).
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING

import equinox as eqx
import jax.numpy as jnp

from ._checks import check_int, check_real
from .integrator import AbstractIntegrator, check_mode

if TYPE_CHECKING:
    import diffrax

# diffrax (~0.4 s to import) is imported where a run first needs it, not by `import jflex`

# the implicit route's Newton Jacobian is a jacfwd of the vector field over its 2n states,
# whose working set grows with the cube of the state count: measured peak 2.7 GB at 480
# states, 13.5 GB at 960, one 24.8 TB buffer at 12 000 (the spin-up beam with 40, 80 and
# 1000 elements; jax 0.10.2, CPU)
IMPLICIT_JACOBIAN_BYTES_PER_STATE_CUBED = 14.4

_IMPLICIT = {
    "kvaerno5": "Kvaerno5",
    "kvaerno4": "Kvaerno4",
    "kvaerno3": "Kvaerno3",
    "implicit_euler": "ImplicitEuler",
}
_EXPLICIT = {"tsit5": "Tsit5", "dopri5": "Dopri5", "dopri8": "Dopri8"}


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
    check_int(solver, "checkpoints", none=True)


class AbstractODESolver(AbstractIntegrator):
    """An adaptive diffrax method with its step-size controller. Closed loops are
    integrated in the index-1 form ``[M C_q^T; C_q 0][q''; lambda] = [Q; gamma]`` with the
    solver's :class:`Baumgarte` stabilisation.

    Derivatives: mode "reverse" differentiates the solver's steps themselves
    (:class:`diffrax.RecursiveCheckpointAdjoint` with `checkpoints` stored states, default
    ``O(sqrt(2 max_steps))``: the gradient of exactly the numbers the forward run computed);
    "forward" carries the tangents along the run (:class:`diffrax.ForwardMode`)."""

    rtol: eqx.AbstractVar[float]
    atol: eqx.AbstractVar[float]
    baumgarte: eqx.AbstractVar[Baumgarte]

    @abc.abstractmethod
    def diffrax_solver(self) -> diffrax.AbstractSolver: ...

    def controller(self) -> diffrax.AbstractStepSizeController:
        import diffrax

        return diffrax.PIDController(rtol=self.rtol, atol=self.atol, pcoeff=0.3, icoeff=0.4)

    def step_budget(self, t0, t1, ts, jumps, open_tree, max_steps) -> int:
        """`max_steps`, the budget of each driver segment."""
        return max_steps

    def program(
        self,
        model,
        y0,
        ts,
        bounds,
        *,
        max_steps,
        limits,
        mode="reverse",
        dt0=None,
        adjoint=None,
        progress=False,
    ):
        """See :meth:`AbstractIntegrator.program`: one compiled diffeqsolve, scanned over
        the driver segments. `adjoint` (a diffrax adjoint) overrides the reverse mode's;
        `progress`: diffrax's tqdm bar."""
        import diffrax

        from . import diffrax_route

        check_mode(type(self).__name__, mode)
        if adjoint is not None and mode != "reverse":
            raise ValueError(
                f"{type(self).__name__}: give either mode={mode!r} or a diffrax adjoint, "
                f"not both (got {adjoint!r})"
            )
        if adjoint is None:
            adjoint = (
                diffrax.RecursiveCheckpointAdjoint(checkpoints=self.checkpoints)
                if mode == "reverse"
                else diffrax.ForwardMode()
            )
        return diffrax_route._integrate, (
            model,
            jnp.asarray(y0),
            jnp.asarray(ts),
            jnp.asarray(bounds),
            self,
            max_steps,
            limits[0],
            limits[1],
            bool(progress),
            dt0,
            adjoint,
            self.baumgarte,
        )


class Implicit(AbstractODESolver):
    """Implicit (ESDIRK) integration, the default for flexible models.

    **Arguments:** `method`: "kvaerno5" (default), "kvaerno4", "kvaerno3",
    "implicit_euler"; `rtol`, `atol`: step tolerances; `kappa`: Newton's stopping constant;
    `baumgarte`: constraint stabilisation of closed loops; `checkpoints`: reverse mode's
    stored states (:class:`AbstractODESolver`).
    """

    method: str = eqx.field(static=True, default="kvaerno5")
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)
    kappa: float = eqx.field(static=True, default=0.5)
    baumgarte: Baumgarte = eqx.field(default_factory=Baumgarte)
    checkpoints: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.method not in _IMPLICIT:
            raise ValueError(
                f"unknown implicit method {self.method!r}; choose from {list(_IMPLICIT)}"
            )
        _check_tolerances(self)
        check_real(self, "kappa", high=1.0)

    def diffrax_solver(self):
        import diffrax

        from .diffrax_route import DenseChord

        root = DenseChord(diffrax.VeryChord(rtol=self.rtol, atol=self.atol, kappa=self.kappa))
        return getattr(diffrax, _IMPLICIT[self.method])(root_finder=root)

    def memory(self, n, m, max_steps, mode="reverse"):
        """Newton's Jacobian over the 2n states (cubic in the state count)."""
        jac = IMPLICIT_JACOBIAN_BYTES_PER_STATE_CUBED * (2 * n) ** 3
        return [
            (
                jac,
                f"the implicit solver's Newton Jacobian over {2 * n} states",
                ", or solvers.GeneralizedAlpha (its memory grows linearly with the elements)",
            )
        ]


class Explicit(AbstractODESolver):
    """Explicit Runge-Kutta integration.

    **Arguments:** `method`: "tsit5" (default), "dopri5", "dopri8"; `rtol`, `atol`, `baumgarte`,
    `checkpoints`: as :class:`Implicit`.
    """

    method: str = eqx.field(static=True, default="tsit5")
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)
    baumgarte: Baumgarte = eqx.field(default_factory=Baumgarte)
    checkpoints: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.method not in _EXPLICIT:
            raise ValueError(
                f"unknown explicit method {self.method!r}; choose from {list(_EXPLICIT)}"
            )
        _check_tolerances(self)

    def diffrax_solver(self):
        import diffrax

        return getattr(diffrax, _EXPLICIT[self.method])()

    def memory(self, n, m, max_steps, mode="reverse"):
        """None beside the saved trajectory."""
        return []
