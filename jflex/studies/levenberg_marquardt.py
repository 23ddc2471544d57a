"""Levenberg-Marquardt on the host, driven by one compiled residual-and-Jacobian program.

The iteration itself is a few k x k solves (k parameters) in numpy; every residual
evaluation is the same jitted call of ``z -> (r, J)``. A traced solver (optimistix's)
compiles the simulation's Jacobian into its own loop and, for the covariance, again
outside it; here it compiles once, whatever the number of steps.

Damping and step control as Madsen, Nielsen & Tingleff, *Methods for non-linear least
squares problems* (2004), Algorithm 3.16, with Marquardt's scaling by ``diag(J^T J)``;
convergence as optimistix's Cauchy test: an accepted step moves every coordinate by less
than ``atol + rtol |z|`` and every residual by less than ``atol + rtol |r|``. A step whose
predicted decrease is below the cost's round-off is taken unless it raises the cost beyond
that round-off: near the minimum the cost cannot tell steps apart (its error is quadratic
in z's), and the steps still converge in z.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

_DAMPING_START = 1e-3  # mu_0 = 1e-3: Madsen et al.'s tau for a start near the solution
_DAMPING_MAX = 1e30  # beyond this no step of any size lowers the cost: give up
_ROUND_OFF = 16 * np.finfo(float).eps  # relative round-off of a cost summed from residuals


class LMResult(NamedTuple):
    """`z` (k,): the last accepted point; `r` (N,), `J` (N, k) there; `steps`: residual
    evaluations after the first; `converged`; `message`: why it stopped."""

    z: np.ndarray
    r: np.ndarray
    J: np.ndarray
    steps: int
    converged: bool
    message: str


def levenberg_marquardt(
    residual_and_jacobian: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    z0: np.ndarray,
    *,
    rtol: float,
    atol: float,
    max_steps: int,
    progress: bool = False,
    failures: tuple[type[Exception], ...] = (),
) -> LMResult:
    """Minimise ``|r(z)|^2 / 2`` from `z0` (k,); `residual_and_jacobian`: z (k,) -> (r (N,),
    J (N, k)). A trial point whose residuals are not finite, or whose evaluation raises one
    of `failures` (e.g. a failed simulation), is rejected like one that raises the cost.
    Raises ValueError when the residuals at `z0` are not finite (`failures` raised there
    pass through)."""
    z = np.asarray(z0, dtype=float)
    r, J = _evaluate(residual_and_jacobian, z)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
        raise ValueError(
            "jflex.studies.fit: the residuals (or their Jacobian) at the start are not "
            f"finite: {np.count_nonzero(~np.isfinite(r))} of {r.size} residuals"
        )
    cost = 0.5 * float(r @ r)
    mu, nu = _DAMPING_START, 2.0
    _report(progress, 0, cost, mu, "start")
    for step in range(1, max_steps + 1):
        A, g = J.T @ J, J.T @ r
        if cost == 0.0 or not np.any(g):
            return LMResult(z, r, J, step - 1, True, "the gradient is zero")
        D = np.maximum(np.diag(A), 1e-12 * max(float(np.max(np.diag(A))), 1e-300))
        try:
            h = np.linalg.solve(A + mu * np.diag(D), -g)
        except np.linalg.LinAlgError:
            h = None
        trial, why = None, "singular"
        if h is not None:
            try:
                trial, why = _evaluate(residual_and_jacobian, z + h), "not finite"
            except failures as e:
                why = f"failed: {e}"
        ok = trial is not None and np.all(np.isfinite(trial[0])) and np.all(np.isfinite(trial[1]))
        if ok:
            r_new, J_new = trial
            cost_new = 0.5 * float(r_new @ r_new)
            predicted = 0.5 * float(h @ (mu * D * h - g))
            rho = (cost - cost_new) / predicted if predicted > 0 else -1.0
            # within the cost's round-off (the last digits of z: a cost error is quadratic
            # in z's) the cost cannot judge a step; the model's, not larger, is taken
            noise = _ROUND_OFF * cost
            if predicted <= noise and cost_new <= cost + noise:
                rho = max(rho, 0.5)
        else:
            rho = -1.0
        if rho > 0:
            small_step = np.all(np.abs(h) < atol + rtol * np.abs(z))
            small_change = np.all(np.abs(r_new - r) < atol + rtol * np.abs(r))
            z, r, J, cost = z + h, r_new, J_new, cost_new
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            _report(progress, step, cost, mu, "accepted")
            if small_step and small_change:
                return LMResult(z, r, J, step, True, "converged")
        else:
            mu, nu = mu * nu, 2.0 * nu
            _report(progress, step, cost, mu, "rejected" if ok else f"rejected ({why})")
            if mu > _DAMPING_MAX:
                return LMResult(
                    z, r, J, step, False, "no step lowers the cost (damping beyond 1e30)"
                )
    return LMResult(z, r, J, max_steps, False, f"not converged in max_steps = {max_steps}")


def _evaluate(residual_and_jacobian, z):
    r, J = residual_and_jacobian(z)
    r = np.asarray(r, dtype=float).ravel()
    return r, np.asarray(J, dtype=float).reshape(r.size, z.size)


def _report(progress, step, cost, mu, what):
    if progress:
        print(
            f"jflex.studies.fit: step {step:3d}  cost {cost:.6e}  damping {mu:.2e}  {what}",
            file=sys.stderr,
        )
