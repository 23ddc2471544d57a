"""The host-side Levenberg-Marquardt iteration behind :func:`jflex.studies.fit`, on
problems with known minimisers: a linear least-squares problem (the normal equations'
solution, numpy's lstsq), Rosenbrock's valley as residuals (minimum at (1, 1)), and an
exponential whose undamped Gauss-Newton step lands where the residuals are not finite."""

import numpy as np
import pytest

from jflex.studies.levenberg_marquardt import levenberg_marquardt

TOL = dict(rtol=1e-10, atol=1e-12)


def test_linear_problem_reaches_the_normal_equations_solution():
    rng = np.random.default_rng(0)
    A, y = rng.normal(size=(30, 3)), rng.normal(size=30)
    res = levenberg_marquardt(lambda z: (A @ z - y, A), np.zeros(3), max_steps=50, **TOL)
    expected = np.linalg.lstsq(A, y, rcond=None)[0]
    assert res.converged, res.message
    # damping 1e-3 of diag(A^T A) shrinks the first step by ~1e-3; each later step
    # removes that much of the rest: converged to round-off in a few steps
    np.testing.assert_allclose(res.z, expected, rtol=1e-9, atol=1e-12)
    assert res.steps < 10
    np.testing.assert_allclose(res.r, A @ res.z - y, rtol=0, atol=1e-14)


def _rosenbrock(z):
    r = np.array([10.0 * (z[1] - z[0] ** 2), 1.0 - z[0]])
    J = np.array([[-20.0 * z[0], 10.0], [-1.0, 0.0]])
    return r, J


def test_rosenbrock_valley_converges_to_its_minimum():
    res = levenberg_marquardt(_rosenbrock, np.array([-1.2, 1.0]), max_steps=100, **TOL)
    assert res.converged, res.message
    np.testing.assert_allclose(res.z, [1.0, 1.0], rtol=0, atol=1e-9)
    assert np.max(np.abs(res.r)) < 1e-9


def _exponential(z):
    # r = exp(z) - 1, minimum at z = 0; not finite for z > 5 (a simulation that fails)
    e = np.exp(z[0])
    r = np.array([e - 1.0]) if z[0] <= 5.0 else np.array([np.nan])
    return r, np.array([[e]])


def test_a_trial_point_with_non_finite_residuals_is_rejected(capsys):
    # from z = -3 the Gauss-Newton step is (1 - e^-3) e^3 = 19: z = 16, not finite
    res = levenberg_marquardt(_exponential, np.array([-3.0]), max_steps=100, progress=True, **TOL)
    err = capsys.readouterr().err
    assert "rejected (not finite)" in err
    assert res.converged, res.message
    assert abs(res.z[0]) < 1e-9
    assert err.count("\n") == res.steps + 1  # one line for the start and one per step


def test_running_out_of_steps_is_reported():
    res = levenberg_marquardt(_rosenbrock, np.array([-1.2, 1.0]), max_steps=2, **TOL)
    assert not res.converged
    assert res.steps == 2
    assert "max_steps = 2" in res.message


def test_a_start_with_non_finite_residuals_raises():
    with pytest.raises(ValueError, match="at the start are not finite: 1 of 1"):
        levenberg_marquardt(_exponential, np.array([6.0]), max_steps=10, **TOL)


def test_zero_gradient_at_the_start_stops_at_once():
    res = levenberg_marquardt(
        lambda z: (np.zeros(2), np.ones((2, 1))), np.zeros(1), max_steps=10, **TOL
    )
    assert res.converged and res.steps == 0


class _Failed(Exception):
    pass


def test_a_trial_that_fails_is_rejected(capsys):
    calls = [0]

    def fails_once(z):  # the first trial raises (a simulation that fails), then as before
        calls[0] += 1
        if calls[0] == 2:
            raise _Failed("left the valid range")
        return _rosenbrock(z)

    res = levenberg_marquardt(
        fails_once, np.array([-1.2, 1.0]), max_steps=100, progress=True, failures=(_Failed,), **TOL
    )
    assert "rejected (failed: left the valid range)" in capsys.readouterr().err.splitlines()[1]
    assert res.converged, res.message
    np.testing.assert_allclose(res.z, [1.0, 1.0], rtol=0, atol=1e-9)
