"""The element-level body terms (jflex.fem.structured, used by Beam.inertia, Beam.terms and
FlexibleBody.terms) equal the sums over mass points with the dense point Jacobian (the code
path they replaced, kept in tests/helpers.py) to round-off, for both formulations, both
reference conditions, with and without rotary inertia, on unequal elements of two sections
at a large random state (so the accumulated foreshortening is far from negligible)."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import rel_err, terms_by_points, two_section_beam

from jflex._math import rotvec
from jflex.fem import ffr, structured
from jflex.fem.structured import quadratic_velocity

FIELDS = ("mass", "first_moment", "inertia", "Nbar", "M_tf", "M_ff")


_beam = two_section_beam


@eqx.filter_jit
def _both(beam, A, omega, q, qd):
    inert, qv_body = beam.terms(omega, q, qd)
    new = inert, quadratic_velocity(A, qv_body), beam.quadratic_velocity(A, omega, q, qd)
    return new, terms_by_points(beam, A, omega, q, qd)


@pytest.mark.parametrize(
    "formulation, reference, rotary_inertia",
    [
        ("nonlinear", "clamped-free", True),
        ("nonlinear", "pinned-pinned", False),
        ("linear", "clamped-free", True),
    ],
)
def test_structured_terms_equal_point_sums(formulation, reference, rotary_inertia):
    beam = _beam(formulation, reference, rotary_inertia)
    rng = np.random.default_rng(7)
    q = jnp.asarray(0.2 * rng.normal(size=beam.n_coords))
    qd = jnp.asarray(rng.normal(size=beam.n_coords))
    A, omega = rotvec(jnp.asarray(rng.normal(size=3))), jnp.asarray(rng.normal(size=3))
    (inert, qv, qv_method), (inert_ref, qv_ref) = _both(beam, A, omega, q, qd)
    # same sums in another order: O(1) entries agree to a few ulps
    for f in FIELDS:
        assert rel_err(getattr(inert, f), getattr(inert_ref, f)) < 1e-14, f
    assert rel_err(qv, qv_ref) < 1e-14
    assert rel_err(qv_method, qv_ref) < 1e-14
    if formulation == "nonlinear":
        # the foreshortening parts are exercised: they change M_ff by far more than round-off
        lin = _both(_beam("linear", reference, rotary_inertia), A, omega, q, qd)[1][0]
        assert rel_err(lin.M_ff, inert_ref.M_ff) > 1e-3


@eqx.filter_jit
def _dynamic_both(beam, A, v, v_dot, q, g):
    new = beam.inertial_force(A, v, v_dot, q, g)
    inert_ref, qv_ref = terms_by_points(beam, A, v[3:6], q, v[6:])
    M = ffr.mass_matrix(A, inert_ref)
    ref = M @ v_dot - qv_ref - ffr.gravity_force(A, g, inert_ref)
    return new, (ref, inert_ref.M_ff @ v[6:])


@pytest.mark.parametrize(
    "formulation, reference, rotary_inertia",
    [
        ("nonlinear", "clamped-free", True),
        ("nonlinear", "pinned-pinned", False),
        ("linear", "clamped-free", True),
    ],
)
def test_matrix_free_inertial_force_equals_dense_terms(formulation, reference, rotary_inertia):
    """`Beam.inertial_force` (the residual's O(nf) d'Alembert sums) against M_b v_dot - Q_v
    - Q_g with M_b, Q_v from the dense point Jacobian, at a large random state."""
    beam = _beam(formulation, reference, rotary_inertia)
    rng = np.random.default_rng(11)
    n = 6 + beam.n_coords
    q = jnp.asarray(0.2 * rng.normal(size=beam.n_coords))
    v, v_dot = jnp.asarray(rng.normal(size=n)), jnp.asarray(rng.normal(size=n))
    A, g = rotvec(jnp.asarray(rng.normal(size=3))), jnp.asarray([0.3, -9.81, 1.2])
    (f, mff_qd), (f_ref, mff_qd_ref) = _dynamic_both(beam, A, v, v_dot, q, g)
    assert rel_err(f, f_ref) < 1e-13
    assert rel_err(mff_qd, mff_qd_ref) < 1e-13


def test_elastic_force_equals_stiffness_matrix():
    beam = _beam("nonlinear", "pinned-pinned", True)
    q = jnp.asarray(np.random.default_rng(3).normal(size=beam.n_coords))
    K = beam.stiffness()
    assert rel_err(beam.elastic_force(q), K @ q) < 1e-14
    kept = beam.with_stiffness()
    assert rel_err(kept.elastic_force(q), K @ q) < 1e-14


@pytest.mark.parametrize("ne", [7, 300])
def test_sums_before_and_after_each_element(ne):
    """The prefix sums of the matrix-free force: by a triangular product up to 256
    elements, by cumsum above; both against NumPy's cumsum."""
    x = np.random.default_rng(2).normal(size=(ne, 3))
    before = np.cumsum(x, axis=0) - x
    after = np.sum(x, axis=0) - np.cumsum(x, axis=0)
    assert np.abs(np.asarray(structured._before(jnp.asarray(x))) - before).max() < 1e-12
    assert np.abs(np.asarray(structured._after(jnp.asarray(x))) - after).max() < 1e-12
