"""BFGS on the host, driven by one compiled value-and-gradient program.

The iteration is a few k x k products (k design variables) in numpy; every evaluation is
the same jitted call of ``x -> (f, grad f)``, so the simulation's derivative compiles
once, outside any solver loop (a traced minimiser compiles it into its own).

Nocedal & Wright, *Numerical Optimization* (2006): the inverse-Hessian update (6.17),
scaled before the first update by (6.20), skipped when the curvature ``y^T s`` is not
positive; a backtracking line search on Armijo's condition (c1 = 0.1, halving, as
optimistix's BFGS) from the full quasi-Newton step, or, while the inverse Hessian is still
the identity (a gradient step), from a step that moves no variable by more than 1. Convergence as optimistix's Cauchy test: an accepted step moves
every variable by less than ``atol + rtol |x|`` and the objective by less than
``atol + rtol |f|``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

_ARMIJO = 0.1  # c1: the sufficient decrease (optimistix's BacktrackingArmijo default)
_MAX_HALVINGS = 40  # step 2^-40 of the quasi-Newton one: no descent along it
_ROUND_OFF = 16 * np.finfo(float).eps  # relative round-off of an objective


class BFGSResult(NamedTuple):
    """`x` (k,): the last accepted point; `f`, `g` (k,) there; `steps`: evaluations after
    the first; `converged`; `message`: why it stopped."""

    x: np.ndarray
    f: float
    g: np.ndarray
    steps: int
    converged: bool
    message: str


def bfgs(
    value_and_grad: Callable[[np.ndarray], tuple[float, np.ndarray]],
    x0: np.ndarray,
    *,
    rtol: float,
    atol: float,
    max_steps: int,
    progress: bool = False,
    failures: tuple[type[Exception], ...] = (),
) -> BFGSResult:
    """Minimise f from `x0` (k,); `value_and_grad`: x (k,) -> (f, grad f (k,)). A trial
    point where f or its gradient is not finite, or whose evaluation raises one of
    `failures` (e.g. a failed simulation), is treated as one that does not decrease f (the
    step is halved). Raises ValueError when f or its gradient at `x0` is not finite
    (`failures` raised there pass through)."""
    x = np.asarray(x0, dtype=float)
    f, g = _evaluate(value_and_grad, x)
    if not (np.isfinite(f) and np.all(np.isfinite(g))):
        raise ValueError(
            f"jflex.studies.minimize: the objective (or its gradient) at the start is not "
            f"finite: f = {f}, {np.count_nonzero(~np.isfinite(g))} of {g.size} gradient "
            "entries not finite"
        )
    H = np.eye(x.size)
    first_update = True
    _report(progress, 0, f, 0.0, "start")
    step = 0
    while step < max_steps:
        if not np.any(g):
            return BFGSResult(x, f, g, step, True, "the gradient is zero")
        p = -H @ g
        slope = float(g @ p)
        if slope >= 0:  # not a descent direction (round-off in H): restart from -g
            H, first_update = np.eye(x.size), True
            p, slope = -g, -float(g @ g)
        max_abs_p = float(np.max(np.abs(p)))
        t = min(1.0, 1.0 / max_abs_p) if first_update else 1.0
        for _ in range(_MAX_HALVINGS):
            step += 1
            try:
                f_new, g_new = _evaluate(value_and_grad, x + t * p)
                finite, why = np.isfinite(f_new) and np.all(np.isfinite(g_new)), "not finite"
            except failures as e:
                finite, why = False, f"failed: {e}"
            # within f's round-off (near the minimum) Armijo's test cannot judge a step:
            # one that does not raise f beyond that round-off is taken
            noise = _ROUND_OFF * abs(f)
            if finite and (
                f_new <= f + _ARMIJO * t * slope or (-t * slope <= noise and f_new <= f + noise)
            ):
                break
            _report(
                progress, step, f, t * max_abs_p, "backtrack" if finite else f"backtrack ({why})"
            )
            t *= 0.5
            if step >= max_steps:
                return BFGSResult(x, f, g, step, False, f"not converged in max_steps = {max_steps}")
        else:
            return BFGSResult(
                x, f, g, step, False, "the line search found no decrease along the step"
            )
        s, y = t * p, g_new - g
        small = np.all(np.abs(s) < atol + rtol * np.abs(x)) and abs(f_new - f) < atol + rtol * abs(
            f
        )
        x, f, g = x + s, f_new, g_new
        _report(progress, step, f, t * max_abs_p, "accepted")
        if small:
            return BFGSResult(x, f, g, step, True, "converged")
        ys = float(y @ s)
        if ys > 1e-12 * np.linalg.norm(y) * np.linalg.norm(s):
            if first_update:
                H = ys / float(y @ y) * np.eye(x.size)
                first_update = False
            rho = 1.0 / ys
            V = np.eye(x.size) - rho * np.outer(s, y)
            H = V @ H @ V.T + rho * np.outer(s, s)
    return BFGSResult(x, f, g, step, False, f"not converged in max_steps = {max_steps}")


def _evaluate(value_and_grad, x):
    f, g = value_and_grad(x)
    return float(f), np.asarray(g, dtype=float).reshape(x.size)


def _report(progress, step, f, size, what):
    if progress:
        print(
            f"jflex.studies.minimize: step {step:3d}  objective {f:.8e}  max |dx| {size:.3g}"
            f"  {what}",
            file=sys.stderr,
        )
