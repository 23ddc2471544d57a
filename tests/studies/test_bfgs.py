"""The host-side BFGS behind :func:`jflex.studies.minimize`, on problems with known
minimisers: a convex quadratic (the solution of its linear system), Rosenbrock's function
(minimum 0 at (1, 1)), and a line-search trial whose evaluation fails like a simulation
that leaves its valid range."""

import numpy as np
import pytest

from jflex.studies.bfgs import bfgs

TOL = dict(rtol=1e-12, atol=1e-14)


def test_quadratic_reaches_the_solution_of_its_linear_system():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(4, 4))
    A, b = M @ M.T + 4 * np.eye(4), rng.normal(size=4)
    res = bfgs(lambda x: (0.5 * x @ A @ x - b @ x, A @ x - b), np.zeros(4), max_steps=100, **TOL)
    assert res.converged, res.message
    np.testing.assert_allclose(res.x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)


def _rosenbrock(x):
    f = 100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2
    g = np.array(
        [-400.0 * x[0] * (x[1] - x[0] ** 2) - 2.0 * (1.0 - x[0]), 200.0 * (x[1] - x[0] ** 2)]
    )
    return f, g


def test_rosenbrock_converges_to_its_minimum():
    res = bfgs(_rosenbrock, np.array([-1.2, 1.0]), max_steps=500, **TOL)
    assert res.converged, res.message
    np.testing.assert_allclose(res.x, [1.0, 1.0], rtol=0, atol=1e-7)
    assert res.f < 1e-14


class _Failed(Exception):
    pass


def _quadratic_1d(x):
    return 0.5 * (x[0] - 3.0) ** 2, np.array([x[0] - 3.0])


def _failing_on_call(n, fn):
    """fn, except that its n-th call raises (a trial simulation that fails)."""
    calls = [0]

    def wrapped(x):
        calls[0] += 1
        if calls[0] == n:
            raise _Failed("left the valid range")
        return fn(x)

    return wrapped


def test_a_failing_trial_is_backtracked(capsys):
    # from 0 the first step is capped at length 1 (x = 1, the 2nd call), which fails:
    # halved, x = 0.5 is taken; then the secant steps reach the minimum at 3
    res = bfgs(
        _failing_on_call(2, _quadratic_1d),
        np.zeros(1),
        max_steps=50,
        progress=True,
        failures=(_Failed,),
        **TOL,
    )
    lines = capsys.readouterr().err.splitlines()
    assert "max |dx| 1  backtrack (failed: left the valid range)" in lines[1]
    assert "max |dx| 0.5  accepted" in lines[2]
    assert res.converged, res.message
    np.testing.assert_allclose(res.x, [3.0], rtol=0, atol=1e-12)


def test_failure_at_the_start_passes_through_and_non_finite_start_raises():
    with pytest.raises(_Failed):
        bfgs(
            _failing_on_call(1, _quadratic_1d),
            np.zeros(1),
            max_steps=5,
            failures=(_Failed,),
            **TOL,
        )
    with pytest.raises(ValueError, match="at the start is not finite: f = nan"):
        bfgs(lambda x: (np.nan, x), np.zeros(2), max_steps=5, **TOL)


def test_running_out_of_steps_is_reported():
    res = bfgs(_rosenbrock, np.array([-1.2, 1.0]), max_steps=3, **TOL)
    assert not res.converged and res.steps == 3
    assert "max_steps = 3" in res.message
