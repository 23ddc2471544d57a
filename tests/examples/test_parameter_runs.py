"""Random valid values of every registered example's parameters run a short simulation to
a finite result (hypothesis; the rejections of bad values are in test_parameter_checks)."""

import hypothesis.strategies as st
import numpy as np
import pytest
from helpers import NUMERIC_DOMAINS as NUMERIC
from helpers import SMALL_EXAMPLES as SMALL
from hypothesis import HealthCheck, given, settings

import jflex
from jflex.examples import EXAMPLES


def _traced_parameters(example):
    """The float parameters (non-zero default) whose values are arrays of the model: a new
    value changes no structure, so random values reuse one compilation."""
    from jflex.sweep import _structure_key

    ex = EXAMPLES[example]
    base = _structure_key(ex.build(**SMALL[example]))
    names = []
    for p in ex.parameters():
        d = p.default
        if p.domain not in NUMERIC or d is None or float(d) == 0.0:
            continue
        moved = ex.build(**SMALL[example], **{p.name: float(d) * 1.1})
        if _structure_key(moved) == base:
            names.append((p.name, float(d)))
    return names


@pytest.mark.parametrize("example", sorted(EXAMPLES))
def test_random_valid_values_run_to_a_finite_result(example):
    """Every traced parameter scaled by a random factor in [0.8, 1.25] at once: a 20 ms
    run (generalized-alpha, 1 ms steps, from the example's own initial state) is finite."""
    ex = EXAMPLES[example]
    names = _traced_parameters(example)
    assert len(names) >= 4
    solver = jflex.solvers.GeneralizedAlpha(dt=1e-3)

    @given(factors=st.lists(st.floats(0.8, 1.25), min_size=len(names), max_size=len(names)))
    @settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    def run(factors):
        params = {n: d * f for (n, d), f in zip(names, factors)}
        model = ex.build(**SMALL[example], **params)
        sol = jflex.simulate(model, 0.02, y0=ex.initial_state(model), n_save=3, solver=solver)
        assert sol.ok
        columns = ex.outputs(sol)
        assert all(np.all(np.isfinite(np.asarray(v))) for v in columns.values())

    run()
