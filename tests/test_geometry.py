"""jflex.geometry: the sampled centre lines and rigid-body frames equal the marker poses of
the assembly (:func:`jflex.mbs.assemble.marker_pose`) at arbitrary (random) coordinates."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jflex
from jflex import geometry, mbs
from jflex.mbs import assemble

PER_ELEMENT = 3


def _model(formulation):
    """A beam on a hub pitching about z on a rim, tip mass welded to its 2-element tip, with a
    marker at every sample point of the centre line (non-uniform elements)."""
    section = jflex.BeamSection(E=7e10, G=2.7e10, rho=3000.0, A=5e-3, Iy=2e-6, Iz=3e-6)
    beam = jflex.Beam(3.0, section, 2, formulation=formulation, element_fractions=(0.4, 0.6))
    fr = geometry.centerline_fractions(beam, PER_ELEMENT)
    markers = {f"p{i}": float(f) * 3.0 for i, f in enumerate(fr)}
    bodies = [
        mbs.RigidBody("hub", mass=1.0, markers={"rim": mbs.Frame((0.5, 0.0, 0.0))}),
        mbs.FlexibleBody("beam", beam, markers=markers),
        mbs.RigidBody("tip_mass", mass=30.0),
    ]
    joints = [
        mbs.Revolute("hub", "ground", "hub", axis=(0, 1, 0)),
        mbs.Revolute("pitch", "hub.rim", "beam", axis=(0, 0, 1)),
        mbs.Fixed("tip", "beam.tip", "tip_mass"),
    ]
    return jflex.Model(bodies, joints), fr


@pytest.mark.parametrize("formulation", ["nonlinear", "linear"])
def test_centerline_and_bodies_equal_marker_poses(formulation):
    model, fr = _model(formulation)
    T = 3
    q = 0.05 * jax.random.normal(jax.random.PRNGKey(0), (T, model.n_coords))
    ts = jnp.linspace(0.0, 1.0, T)
    g = geometry.frames(model, ts, q, per_element=PER_ELEMENT)
    assert fr.size == 2 * PER_ELEMENT + 1 and fr[0] == 0.0 and fr[-1] == 1.0
    assert np.allclose(fr[PER_ELEMENT], 0.4)  # element boundary
    pts = np.asarray(g.beams["beam"])
    assert pts.shape == (T, fr.size, 3)

    @jax.jit
    @jax.vmap
    def reference(qk, tk):
        poses = assemble.body_poses(model, qk, tk)  # marker_pose without repeating these
        beam = [assemble.marker_global(model, poses, f"beam.p{i}")[0] for i in range(fr.size)]
        rigid = [assemble.marker_global(model, poses, n) for n in ("hub", "tip_mass")]
        return jnp.stack(beam), rigid

    ref_pts, rigid = reference(q, ts)
    np.testing.assert_allclose(pts, ref_pts, rtol=0, atol=1e-13)
    for name, (r, A) in zip(("hub", "tip_mass"), rigid):
        np.testing.assert_allclose(g.bodies[name], r, atol=1e-13)
        np.testing.assert_allclose(g.axes[name], A, atol=1e-13)
    # the tip mass sits on the beam tip; deflection is the elastic displacement's size
    np.testing.assert_allclose(g.bodies["tip_mass"], pts[:, -1], atol=1e-13)
    qf = model.elastic_coords(q, "beam")
    beam = model.body("beam").beam
    u_tip = jax.vmap(lambda x: beam.displacement_at(x, 1.0))(qf) - jnp.array([[3.0, 0.0, 0.0]])
    np.testing.assert_allclose(g.deflection["beam"][:, -1], np.linalg.norm(u_tip, axis=1))


def test_scale_magnifies_elastic_coordinates():
    """scale 0: the undeformed beam carried by the joints; scale s: the geometry of the
    state with s times the elastic coordinates, tip mass still on the tip."""
    model, fr = _model("nonlinear")
    q = 0.05 * jax.random.normal(jax.random.PRNGKey(1), (2, model.n_coords))
    ts = jnp.zeros(2)
    a, e = model.topology.elastic_slices[model.body_index("beam")]
    q5 = q.at[:, a:e].multiply(5.0)
    g0 = geometry.frames(model, ts, q, per_element=PER_ELEMENT, scale=0.0)
    g5 = geometry.frames(model, ts, q, per_element=PER_ELEMENT, scale=5.0)
    ref5 = geometry.frames(model, ts, q5, per_element=PER_ELEMENT)
    b0 = np.asarray(g0.beams["beam"])
    seg = np.linalg.norm(np.diff(b0, axis=1), axis=2)
    np.testing.assert_allclose(seg.sum(axis=1), 3.0, rtol=1e-12)
    direction = np.broadcast_to((b0[:, -1:] - b0[:, :1]) / 3.0, (2, seg.shape[1], 3))
    np.testing.assert_allclose(np.diff(b0, axis=1) / seg[..., None], direction)
    np.testing.assert_allclose(g5.beams["beam"], ref5.beams["beam"], atol=1e-13)
    np.testing.assert_allclose(g5.bodies["tip_mass"], g5.beams["beam"][:, -1], atol=1e-13)
    np.testing.assert_allclose(g5.bodies["hub"], ref5.bodies["hub"])
    g1 = geometry.frames(model, ts, q, per_element=PER_ELEMENT)
    np.testing.assert_allclose(g5.deflection["beam"], g1.deflection["beam"])  # unscaled


def test_bad_shapes():
    model, _ = _model("nonlinear")
    with pytest.raises(ValueError, match="q must be"):
        geometry.frames(model, jnp.zeros(2), jnp.zeros((3, model.n_coords)))
