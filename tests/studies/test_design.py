"""studies.minimize on closed-form problems (quick; the simulated design case is in
test_identify_design.py): a convex quadratic over a pytree, whose minimiser solves a
linear system, by the host BFGS and by an optimistix solver; bad starts raise before
anything iterates; running out of steps raises or reports."""

import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

from jflex import studies

_M = np.random.default_rng(5).normal(size=(3, 3))
A, B = _M @ _M.T + 3 * np.eye(3), np.array([1.0, -2.0, 0.5])


def _quadratic(x):
    v = jnp.concatenate([x["a"], x["b"][None]])
    return 0.5 * v @ A @ v - B @ v + 7.0


# optimistix's BFGS stops 2e-8 (relative) from the minimiser here: its Armijo search
# judges steps by f, whose round-off hides x's last digits (the error in f is quadratic
# in x's); the host BFGS takes such steps (bfgs.py) and gets to 1e-10
@pytest.mark.parametrize(
    ("solver", "tol"),
    [(None, 1e-10), (optx.BFGS(rtol=1e-10, atol=1e-12), 1e-7)],
    ids=["host", "optx"],
)
def test_quadratic_minimum_solves_its_linear_system(solver, tol):
    x0 = {"a": jnp.zeros(2), "b": jnp.asarray(0.0)}
    opt = studies.minimize(_quadratic, x0, solver=solver, rtol=1e-10, atol=1e-12)
    assert bool(opt.ok)
    v = np.linalg.solve(A, B)
    np.testing.assert_allclose(np.asarray(opt.x["a"]), v[:2], rtol=tol, atol=tol)
    np.testing.assert_allclose(float(opt.x["b"]), v[2], rtol=tol, atol=tol)
    np.testing.assert_allclose(float(opt.value), 7.0 - 0.5 * B @ v, rtol=1e-12)


def test_running_out_of_steps_raises_or_reports():
    x0 = {"a": jnp.full(2, 5.0), "b": jnp.asarray(5.0)}
    with pytest.raises(RuntimeError, match="not converged in max_steps = 1"):
        studies.minimize(_quadratic, x0, max_steps=1)
    opt = studies.minimize(_quadratic, x0, max_steps=1, throw=False)
    assert not bool(opt.ok) and int(opt.steps) == 1


def test_an_objective_that_is_not_finite_at_the_start_raises():
    with pytest.raises(ValueError, match="objective .* at the start is not finite"):
        studies.minimize(lambda x: jnp.log(x - 1.0), jnp.zeros(()))
