"""The integrator interface: what :func:`jflex.simulate` asks of every time integrator.

An integrator is an :class:`AbstractIntegrator`: it names the function that integrates a
model over driver segments, and its arguments (:meth:`~AbstractIntegrator.program`,
which :meth:`~AbstractIntegrator.integrate` calls), says how many steps its loop needs
(:meth:`~AbstractIntegrator.step_budget`) and what memory it takes beside the saved
trajectory (:meth:`~AbstractIntegrator.memory`). ``simulate`` validates its arguments,
then calls these (and, to compile ahead, :meth:`~AbstractIntegrator.program` itself), so a
new integrator is a new final subclass and nothing else. Where that function is compiled
(it has ``lower``: ``jax.jit``, ``equinox.filter_jit``), it can compile ahead of the run
(:func:`jflex.compile_ahead`).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Literal

import equinox as eqx
from jaxtyping import Array, Float, Int

from ..mbs.model import Model

MODES = ("reverse", "forward")
"""The differentiation modes: "reverse" (``jax.grad``, ``jax.jacrev``) and "forward"
(``jax.jacfwd``, ``jax.jvp``)."""

Mode = Literal["reverse", "forward"]


def check_mode(who: str, mode) -> None:
    """ValueError naming `who` unless `mode` is one of :data:`MODES`."""
    if not isinstance(mode, str) or mode not in MODES:
        raise ValueError(f"{who}: mode must be 'reverse' or 'forward', got {mode!r}")


class Integration(eqx.Module):
    """What an integration returns (T save times, n coordinates).

    - `ys`: saved states (q, qd), (T, 2n); inf where the run did not reach.
    - `y_end`: the state where the run ended (or stopped), (2n,).
    - `result`: a :data:`jflex.RESULTS` code, int32 scalar.
    - `t_end`: the time where the run ended [s].
    - `stats`: step counts (at least "num_steps", "num_accepted_steps",
      "num_rejected_steps"), integer scalars.
    """

    ys: Float[Array, "T 2n"]
    y_end: Float[Array, " 2n"]
    result: Int[Array, ""]
    t_end: Float[Array, ""]
    stats: dict


class AbstractIntegrator(eqx.Module):
    """A time integrator of :func:`jflex.simulate`.

    `checkpoints`: reverse mode: how many states the integration keeps for the backward
    pass (None: the integrator's own choice).
    """

    checkpoints: eqx.AbstractVar[int | None]

    def integrate(
        self,
        model: Model,
        y0: Float[Array, " 2n"],
        ts: Float[Array, " T"],
        bounds: Float[Array, " S"],
        *,
        max_steps: int,
        limits: tuple[float | None, float | None],
        mode: Mode = "reverse",
        dt0: float | None = None,
        adjoint=None,
        progress: bool = False,
    ) -> Integration:
        """Integrate from `bounds[0]` to `bounds[-1]` [s], restarting at the interior
        `bounds` (driver rate jumps: the generalized momentum is conserved across them),
        saving the state at the sorted times `ts` [s]: the call of :meth:`program`.

        `y0`: the initial (q, qd), consistent with the constraints; `max_steps`: the step
        budget (:meth:`step_budget`); `limits`: (deformation_limit, stiffening_limit) of
        :func:`jflex.simulate` (None: off), whose violation ends the run; `mode`: the
        differentiation mode (:data:`MODES`); `dt0` [s]: the initial step; `adjoint`: a
        diffrax adjoint overriding `mode`; `progress`: report progress while running.
        An option the integrator cannot honour raises ValueError before compiling.
        """
        fn, args = self.program(
            model,
            y0,
            ts,
            bounds,
            max_steps=max_steps,
            limits=limits,
            mode=mode,
            dt0=dt0,
            adjoint=adjoint,
            progress=progress,
        )
        out = fn(*args)
        return out if isinstance(out, Integration) else Integration(*out)

    @abc.abstractmethod
    def program(
        self,
        model: Model,
        y0: Float[Array, " 2n"],
        ts: Float[Array, " T"],
        bounds: Float[Array, " S"],
        *,
        max_steps: int,
        limits: tuple[float | None, float | None],
        mode: Mode = "reverse",
        dt0: float | None = None,
        adjoint=None,
        progress: bool = False,
    ) -> tuple[Callable, tuple]:
        """What :meth:`integrate` calls, with its arguments (those of :meth:`integrate`):
        `(fn, args)`, where ``fn(*args)`` returns the :class:`Integration` or its fields
        as a tuple. Where `fn` is compiled (``jax.jit``, ``equinox.filter_jit``), it can
        be lowered and compiled ahead of the call (:func:`jflex.compile_ahead`; a closed
        loop's :func:`jflex.simulate` compiles it while the initial state is assembled).
        An option the integrator cannot honour raises ValueError here.
        """

    @abc.abstractmethod
    def step_budget(
        self, t0: float, t1: float, ts, jumps: list[float], open_tree: bool, max_steps: int
    ) -> int:
        """The `max_steps` that :meth:`integrate` gets for a run from `t0` to `t1` [s]
        with save times `ts` and driver jumps `jumps` [s] (`open_tree`: the model has no
        constraints), given the user's `max_steps`."""

    @abc.abstractmethod
    def memory(
        self, n: int, m: int, max_steps: int, mode: Mode = "reverse"
    ) -> list[tuple[float, str, str]]:
        """The memory a run takes beside the saved trajectory, for n coordinates, m
        constraints and a step budget `max_steps`: a list of (bytes, what it is, advice),
        where the advice completes "..., or use fewer beam elements" (e.g. ", or fewer
        `checkpoints`")."""


__all__ = ["AbstractIntegrator", "Integration", "MODES", "check_mode"]
