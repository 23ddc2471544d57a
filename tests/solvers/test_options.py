"""Solver options: every bad value raises ValueError naming the class, the field and the
value when the solver is made (before anything compiles); traced values are not checked."""

import jax
import jax.numpy as jnp
import pytest

from jflex.solvers import Baumgarte, Explicit, GeneralizedAlpha, Implicit

NAN, INF = float("nan"), float("inf")

BAD = [
    (Implicit, "rtol", -1.0),
    (Implicit, "rtol", 0.0),
    (Implicit, "atol", NAN),
    (Implicit, "atol", INF),
    (Implicit, "kappa", 0.0),
    (Implicit, "kappa", 1.5),
    (Implicit, "baumgarte", 3.0),
    (Explicit, "rtol", INF),
    (Explicit, "atol", -1e-8),
    (Implicit, "checkpoints", 0),
    (Explicit, "checkpoints", 2.5),
    (Baumgarte, "alpha", -1.0),
    (Baumgarte, "beta", NAN),
    (GeneralizedAlpha, "rho_inf", 1.5),
    (GeneralizedAlpha, "rho_inf", -0.1),
    (GeneralizedAlpha, "rho_inf", "x"),
    (GeneralizedAlpha, "dt", 0.0),
    (GeneralizedAlpha, "dt", INF),
    (GeneralizedAlpha, "rtol", -1.0),
    (GeneralizedAlpha, "atol", NAN),
    (GeneralizedAlpha, "dt_min", 0.0),
    (GeneralizedAlpha, "dt_max", -1.0),
    (GeneralizedAlpha, "newton_rtol", -1.0),
    (GeneralizedAlpha, "newton_atol", 0.0),
    (GeneralizedAlpha, "newton_max_steps", 0),
    (GeneralizedAlpha, "newton_max_steps", 2.5),
    (GeneralizedAlpha, "newton_max_age", 0),
    (GeneralizedAlpha, "checkpoints", 0),
    (GeneralizedAlpha, "derivative_solve", "approx"),
    (GeneralizedAlpha, "adaptive", 1),
    (GeneralizedAlpha, "extrapolate", "yes"),
]


@pytest.mark.parametrize(("cls", "field", "value"), BAD)
def test_bad_option_raises_naming_class_field_and_value(cls, field, value):
    with pytest.raises(ValueError) as err:
        cls(**{field: value})
    msg = str(err.value)
    assert msg.startswith(f"{cls.__name__}: {field} must be"), msg
    assert f"got {value!r}" in msg, msg


def test_dt_max_below_dt_min():
    with pytest.raises(ValueError, match=r"GeneralizedAlpha: dt_max = 0.1 must be >= dt_min = 1"):
        GeneralizedAlpha(dt_min=1.0, dt_max=0.1, adaptive=True)


def test_good_options_are_accepted():
    Implicit(rtol=1e-3, atol=1e-5, kappa=1.0, baumgarte=Baumgarte(0.0, 0.0))
    Explicit(method="dopri8", rtol=1e-12, atol=1e-14)
    GeneralizedAlpha(rho_inf=0.0, dt=1e-4, dt_max=INF, newton_rtol=0.0, checkpoints=3)
    GeneralizedAlpha(rho_inf=1.0, adaptive=True, extrapolate=False)


def test_traced_values_are_not_checked():
    f = lambda r: GeneralizedAlpha(rho_inf=r).coefficients()[1]
    assert float(jax.jit(f)(0.5)) == pytest.approx(0.5 / 1.5)
    assert jax.vmap(f)(jnp.array([0.5, 1.0])).shape == (2,)
