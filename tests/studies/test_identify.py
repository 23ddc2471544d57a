"""studies.fit on problems with closed-form answers (quick; the simulated identification
is in test_identify_design.py): a proportional model y = p t with noise, whose least-squares
estimate and standard error are textbook regression (p = sum t y / sum t^2, se = s /
sqrt(sum t^2), s^2 = |r|^2 / (N - 1)), and a noise-free exponential decay, recovered
exactly; the optimistix route gives the same; bad starts raise before anything runs."""

import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

from jflex import studies

T = np.linspace(0.1, 2.0, 25)
Y = 3.0 * T + 0.05 * np.random.default_rng(3).normal(size=T.size)


def _proportional(p):
    return p["slope"] * T - Y


def _closed_form():
    slope = float(T @ Y / (T @ T))
    r = slope * T - Y
    s = np.sqrt(r @ r / (T.size - 1))
    return slope, s / np.sqrt(T @ T), 0.5 * float(r @ r)


@pytest.mark.parametrize(
    "solver", [None, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10)], ids=["host", "optx"]
)
def test_proportional_model_matches_the_regression_formulas(solver):
    slope, se, cost = _closed_form()
    res = studies.fit(_proportional, {"slope": 1.0}, solver=solver, rtol=1e-10, atol=1e-10)
    assert bool(res.ok)
    # the estimate to round-off of the normal equations; the standard error is evaluated
    # at it (its relative error is the estimate's)
    np.testing.assert_allclose(float(res.params["slope"]), slope, rtol=1e-10)
    np.testing.assert_allclose(float(res.std["slope"]), se, rtol=1e-8)
    np.testing.assert_allclose(float(res.cost), cost, rtol=1e-10)


def test_noise_free_decay_is_recovered_with_zero_cost():
    t = jnp.linspace(0.0, 3.0, 40)
    data = 2.5 * jnp.exp(-0.7 * t)

    def residuals(p):
        return p["a"] * jnp.exp(-p["b"] * t) - data

    res = studies.fit(residuals, {"a": 1.0, "b": 2.0}, rtol=1e-12, atol=1e-12)
    assert bool(res.ok) and int(res.steps) < 50
    np.testing.assert_allclose(float(res.params["a"]), 2.5, rtol=1e-10)
    np.testing.assert_allclose(float(res.params["b"]), 0.7, rtol=1e-10)
    assert float(res.cost) < 1e-20


def test_running_out_of_steps_raises_or_reports():
    with pytest.raises(RuntimeError, match="not converged in max_steps = 1"):
        studies.fit(_proportional, {"slope": 1e-3}, max_steps=1)
    res = studies.fit(_proportional, {"slope": 1e-3}, max_steps=1, throw=False)
    assert not bool(res.ok) and int(res.steps) == 1


@pytest.mark.parametrize("bad", [0.0, -2.0, np.inf, np.nan])
def test_a_start_that_is_not_positive_and_finite_raises_naming_it(bad):
    with pytest.raises(ValueError, match=r"p_ref\['tip_mass'\] = .* positive and finite"):
        studies.fit(_proportional, {"slope": 1.0, "tip_mass": bad})


def test_residuals_that_are_not_finite_at_the_start_raise():
    with pytest.raises(ValueError, match="at the start are not finite: 25 of 25"):
        studies.fit(lambda p: p["slope"] * T * jnp.nan, {"slope": 1.0})
