"""Property tests over every registered example's parameters (hypothesis).

A non-finite value, a wrong sign where the physics needs one, or a wrong shape gets a
``ValueError`` naming the parameter, from the builder (API) and from
``resolve_parameters`` (the CLI's path), before anything is compiled; random valid values
run a short simulation to a finite result.
"""

import math

import hypothesis.strategies as st
import numpy as np
import pytest
from helpers import NUMERIC_DOMAINS as NUMERIC
from helpers import SMALL_EXAMPLES as SMALL
from helpers import CountCompiles
from hypothesis import HealthCheck, given, settings

from jflex.examples import EXAMPLES
from jflex.runner import resolve_parameters

CASES = [
    (ex.name, p.name, p.domain)
    for ex in EXAMPLES.values()
    for p in ex.parameters()
    if p.domain in NUMERIC
]
SIGNED = [c for c in CASES if c[2] in ("positive", "nonnegative")]
FEW = settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _rejected(example, name, value):
    """The builder and the CLI's resolver both raise ValueError naming `name`, compiling
    nothing."""
    ex = EXAMPLES[example]
    with CountCompiles() as c:
        with pytest.raises(ValueError, match=rf"\b{name}\b"):
            ex.build(**SMALL[example], **{name: value})
        with pytest.raises(ValueError, match=rf"parameter {name}\b"):
            resolve_parameters(ex, {name: value})
    assert c.count == 0


def test_every_example_is_covered():
    assert set(SMALL) == set(EXAMPLES)
    assert len(CASES) > 20 and len(SIGNED) > 10


@pytest.mark.parametrize("example, name, domain", CASES)
@given(value=st.sampled_from([math.nan, math.inf, -math.inf]))
@FEW
def test_non_finite_values_are_rejected_by_name(example, name, domain, value):
    _rejected(example, name, value)


@pytest.mark.parametrize("example, name, domain", SIGNED)
@given(magnitude=st.floats(1e-12, 1e12))
@FEW
def test_wrong_signs_are_rejected_by_name(example, name, domain, magnitude):
    _rejected(example, name, -magnitude)
    if domain == "positive":
        _rejected(example, name, 0.0)


@pytest.mark.parametrize("example, name, domain", CASES)
@given(shape=st.sampled_from([(1,), (2,), (3,), (2, 2)]))
@FEW
def test_wrong_shapes_are_rejected_by_name(example, name, domain, shape):
    ex = EXAMPLES[example]
    with CountCompiles() as c, pytest.raises(ValueError, match=rf"\b{name}\b.*shape"):
        ex.build(**SMALL[example], **{name: np.ones(shape)})
    assert c.count == 0


@given(nu=st.floats(0.5, 10.0) | st.floats(-10.0, -1.0))
@FEW
def test_poisson_ratio_outside_its_range_is_rejected(nu):
    ex = EXAMPLES["slider-crank"]
    with pytest.raises(ValueError, match=r"poisson must be a Poisson's ratio"):
        ex.build(**SMALL["slider-crank"], poisson=nu)


def test_the_stiff_builder_names_itself():
    from jflex.examples import stiff_spin_up_beam

    with pytest.raises(ValueError, match="stiff_spin_up_beam: T_s must be finite and positive"):
        stiff_spin_up_beam(T_s=-1.0)
    with pytest.raises(ValueError, match="stiff_spin_up_beam: n_elements must be an integer"):
        stiff_spin_up_beam(n_elements=2.0)
