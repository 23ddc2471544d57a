"""The reference conditions' coordinate maps (jflex.fem.reference) and the element
gathers and sums built on them: ``take`` and ``spread`` against NumPy indexing for any
sorted index set, and a beam's element coordinates, element sums (`scatter`) and element
rows (`_rows`) against their definitions by index arrays (a gather and a scatter-add into
zeros), exactly: each entry is one value, or the sum of the same two."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import jflex
from jflex.fem import kept_dofs, structured
from jflex.fem.reference import spread, take

SECTION = jflex.BeamSection(E=7e10, G=2.7e10, rho=3000.0, A=4e-4, Iy=2e-7)


@st.composite
def _index_sets(draw):
    size = draw(st.integers(1, 40))
    mask = draw(hnp.arrays(bool, size, elements=st.booleans()).filter(np.any))
    return size, np.flatnonzero(mask)


@settings(max_examples=60, deadline=None)
@given(_index_sets(), st.integers(0, 2**31 - 1))
def test_take_and_spread_equal_indexing(size_index, seed):
    size, index = size_index
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(2, size))
    np.testing.assert_array_equal(np.asarray(take(jnp.asarray(x), index)), x[:, index])
    v = rng.normal(size=(2, index.size))
    full = np.zeros((2, size))
    full[:, index] = v
    np.testing.assert_array_equal(np.asarray(spread(jnp.asarray(v), index, size)), full)


@pytest.mark.parametrize("reference", ["clamped-free", "pinned-pinned"])
@pytest.mark.parametrize("n_elements", [1, 2, 5])
def test_element_gathers_and_sums_equal_their_index_definitions(reference, n_elements):
    beam = jflex.Beam(3.0, SECTION, n_elements=n_elements, reference=reference)
    nf, emap = beam.n_coords, beam.element_map
    assert np.array_equal(beam.kept, kept_dofs(reference, n_elements))
    rng = np.random.default_rng(n_elements)
    q = jnp.asarray(rng.normal(size=nf))
    q_pad = np.append(np.asarray(q), 0.0)  # slot nf: the fixed coordinates' zero
    np.testing.assert_array_equal(np.asarray(beam.element_dofs(q)), q_pad[emap])
    np.testing.assert_array_equal(np.asarray(beam.nodal(q)).reshape(-1), q_pad[beam.coordinate_map])
    v = rng.normal(size=(3, n_elements, 12))
    summed = np.zeros((3, nf + 1))
    np.add.at(summed, (slice(None), emap), v)
    np.testing.assert_array_equal(
        np.asarray(structured.scatter(beam, jnp.asarray(v))), summed[:, :nf]
    )
    rows = np.zeros((n_elements, nf + 1))
    np.add.at(rows, (np.arange(n_elements)[:, None], emap), v[0])
    np.testing.assert_array_equal(
        np.asarray(structured._rows(beam, jnp.asarray(v[0]))), rows[:, :nf]
    )
    # the element sum is the transpose of the element gather
    _, vjp = jax.vjp(beam.element_dofs, q)
    np.testing.assert_array_equal(
        np.asarray(vjp(jnp.asarray(v[0]))[0]),
        np.asarray(structured.scatter(beam, jnp.asarray(v[0]))),
    )
