"""The grouped Newton matrix (jflex.solvers.sparsity): its colouring is valid, it equals the
column-by-column matrix where the coupling structure is exact (the linear formulation), it
stays close where the foreshortening adds first-order couplings, and a run with it gives
the dense run's trajectory to Newton's tolerance, on an open tree and on a closed loop."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jflex
from jflex.solvers import generalized_alpha as ga
from jflex.solvers import newton, sparsity

sys.path.insert(0, str(Path(__file__).parents[1] / "mbs"))
from mbs_models import beam_pendulum  # noqa: E402


def _step_jacobians(model, coloring, seed=0, scale=1e-2, h=1e-2):
    """(grouped, exact) Newton matrices of a generalized-alpha step at a random state."""
    model = model.with_constants()
    method = jflex.solvers.GeneralizedAlpha(dt=h)
    n, m = model.n_coords, model.n_constraints
    rng = np.random.default_rng(seed)
    q0, qd0, qdd0 = (jnp.asarray(scale * rng.normal(size=n)) for _ in range(3))
    state = (q0, qd0, qdd0, qdd0, jnp.zeros(m))
    p = (model, state, jnp.asarray(h), jnp.asarray(0.37))
    F = lambda x: ga._residual(x, p, method)
    x = jnp.asarray(rng.normal(size=n + m))

    @jax.jit
    def both(x):
        F0 = F(x)

        def column(k, diffs):
            return diffs.at[:, k].set(F(x + newton.grouped_steps(x, k, coloring)) - F0)

        diffs = jax.lax.fori_loop(
            0, coloring.n_colors, column, jnp.zeros((n + m, coloring.n_colors))
        )
        J = newton.grouped_matrix(x, diffs, coloring)
        if coloring.border_rows.size:
            J = newton.border_rows(F, x, J, coloring)
        return J, jax.jacfwd(F)(x)

    return both(x)


def _rel(a, b):
    return float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))


def test_colouring_is_valid_and_small():
    """Columns of one colour never reach a common non-border row, and a 40-element beam
    needs 18 colours (3 nodes apart x 6 coordinates), not one per coordinate."""
    model = jflex.examples.spin_up_beam(n_elements=40)
    c = sparsity.coloring(model)
    assert c is not None and c.n_colors == 18 and c.border_rows.size == 0
    N = model.n_coords
    reach = (c.body[None, :] < 0) | (
        (c.body[:, None] == c.body[None, :]) & (np.abs(c.node[:, None] - c.node[None, :]) <= 1)
    )
    for k in range(c.n_colors):
        cols = np.flatnonzero(c.colors == k)
        assert np.all(reach[:, cols].sum(axis=1) <= 1), k
    assert np.unique(c.colors).size == c.n_colors and len(c.colors) == N
    # a small beam is built column by column: grouping would save less than half
    assert sparsity.coloring(jflex.examples.spin_up_beam(n_elements=3)) is None


def test_grouped_matrix_equals_exact_where_the_structure_is_exact():
    """Linear formulation (no foreshortening): the grouped matrix is the exact Jacobian to
    the forward differences' accuracy; nonlinear, at slopes ~1e-2, within ~1e-3 of it."""
    lin = jflex.examples.spin_up_beam(n_elements=12, formulation="linear")
    J, J_exact = _step_jacobians(lin, sparsity.coloring(lin, force=True))
    assert _rel(J, J_exact) < 1e-6
    non = jflex.examples.spin_up_beam(n_elements=12)
    J, J_exact = _step_jacobians(non, sparsity.coloring(non, force=True))
    assert 1e-8 < _rel(J, J_exact) < 1e-3  # the first-order couplings it leaves out


def test_border_rows_on_a_closed_loop():
    """Slider-crank with 2 + 3 elements: a joint coordinate, attachment nodes at both
    beams' ends and the loop's constraint rows form the border; the matrix is exact for
    the linear formulation."""
    model = jflex.examples.slider_crank(crank_elements=2, rod_elements=3, formulation="linear")
    c = sparsity.coloring(model, force=True)
    assert c.border_rows.size > model.n_constraints
    J, J_exact = _step_jacobians(model, c)
    assert _rel(J, J_exact) < 1e-6


@pytest.mark.parametrize(
    "build, t1",
    [
        (lambda: jflex.examples.spin_up_beam(n_elements=16), 4.0),
        (lambda: beam_pendulum(stiffening=1.0, n_elements=12), 0.5),
    ],
    ids=["spin-up", "free-pin"],
)
def test_grouped_run_matches_dense_run(build, t1):
    """The same run with either matrix agrees to Newton's tolerance, in fewer residual
    evaluations when grouped: a prescribed hub (no border), and a beam swinging on a free
    pin (its coordinate's row, a border row, by vector-Jacobian products in the loop)."""
    model = build()
    out = {}
    for kind in ("dense", "grouped"):
        solver = jflex.solvers.GeneralizedAlpha(dt=2e-3, newton_matrix=kind)
        out[kind] = jflex.simulate(model, t1, solver=solver, n_save=11)
    d, g = out["dense"], out["grouped"]
    assert int(g.stats["num_steps"]) == int(d.stats["num_steps"])
    assert int(g.stats["num_residual_evaluations"]) < int(d.stats["num_residual_evaluations"])
    scale = float(jnp.max(jnp.abs(d.q)))
    assert float(jnp.max(jnp.abs(g.q - d.q))) < 1e-6 * scale


def test_bad_newton_matrix_option_raises():
    with pytest.raises(ValueError, match="newton_matrix"):
        jflex.solvers.GeneralizedAlpha(newton_matrix="banded")
