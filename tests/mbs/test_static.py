"""Static equilibrium (Newton on the accelerations at rest) against closed-form statics.

Cantilevers are nodally exact with cubic Hermite elements and consistent loads (Euler-
Bernoulli statics; the rotary inertia does not act at rest), so the tip values agree with
the formulas to round-off, whatever the element count; the linear formulation keeps the
static problem linear (no foreshortening of the tip)."""

import numpy as np
import pytest
from mbs_models import RIGID, G, pendulum
from scipy.optimize import brentq

import jflex
from jflex import mbs
from jflex.mbs import assemble

L, RHO, A, IY, IZ, E = 2.0, 1000.0, 1e-3, 1e-7, 2.5e-7, 1e11


def cantilever(tip_mass=0.0, gravity=(0.0, 0.0, -G), n_elements=4):
    """A beam welded to the ground along +x, with a point mass welded to its tip."""
    section = jflex.BeamSection(E, 4e10, RHO, A, IY, IZ)
    beam = jflex.Beam(L, section, n_elements, formulation="linear")
    bodies = [mbs.FlexibleBody("beam", beam), mbs.RigidBody("mass", tip_mass)]
    joints = [mbs.Fixed("weld", "ground", "beam"), mbs.Fixed("tip", "beam.tip", "mass")]
    return jflex.Model(bodies, joints, gravity=gravity)


@pytest.mark.parametrize("tip_mass", [0.0, 1.5])
@pytest.mark.parametrize("direction", ["z", "y"])
def test_cantilever_sag_under_gravity(tip_mass, direction):
    """w = q L^4 / (8 E I) + P L^3 / (3 E I), slope q L^3/(6 E I) + P L^2/(2 E I), with
    q = rho A g and P = m g; sagging along z bends about y (I_y), along y about z (I_z)."""
    g = (0.0, 0.0, -G) if direction == "z" else (0.0, -G, 0.0)
    EI = E * (IY if direction == "z" else IZ)
    k = 2 if direction == "z" else 1
    model = cantilever(tip_mass, g)
    q, qd = jflex.static_equilibrium(model, 0.0)
    np.testing.assert_array_equal(qd, 0.0)
    r, Ax = assemble.marker_pose(model, q, 0.0, "beam.tip")
    w_q, P = RHO * A * G, tip_mass * G
    w = w_q * L**4 / (8 * EI) + P * L**3 / (3 * EI)
    slope = w_q * L**3 / (6 * EI) + P * L**2 / (2 * EI)
    assert w > 5e-4  # a visible sag (0.8 to 5 mm on 2 m: small, the linear range)
    # nodally exact elements; Newton converged to atol 1e-11 m: ~1e-12 relative (observed
    # 1e-14). 1e-6 would still see a 10 % error in any single element's load.
    assert -r[k] == pytest.approx(w, rel=1e-9)
    assert r[0] == pytest.approx(L, abs=1e-12)  # no foreshortening in the linear formulation
    assert abs(r[3 - k]) < 1e-15  # no sag in the other plane
    # the tip cross-section turns by the slope: its x axis tilts towards the sag
    assert -Ax[k, 0] == pytest.approx(np.sin(slope), rel=1e-9)


def test_manipulator_static_sag_matches_reference():
    """The spatial manipulator (paper 4.3) hanging at rest before it moves: tip sag in the
    root frame -0.0297348 m in the geometrically exact reference (Exudyn, t = 0 of
    spatial_manipulator.csv). Two nonlinear FFR elements are within 0.1 % (observed
    0.03 %, the second-order foreshortening model against the exact beam)."""
    model = jflex.examples.spatial_manipulator(n_elements=2)
    q, _ = jflex.static_equilibrium(model, 0.0)
    beam = model.body("beam").beam
    d = np.array(beam.displacement_at(model.elastic_coords(q, "beam"), 1.0))
    d[0] -= float(beam.length)
    assert d[1] == pytest.approx(-0.0297348, rel=1e-3)
    assert abs(d[2]) < 1e-12  # gravity acts in the x_b-y_b plane
    assert -d[0] == pytest.approx(1.734e-4, rel=0.02)  # foreshortening of the sagged tip


def test_torsion_spring_pendulum_equilibrium_and_rest():
    """Rigid, nonlinear: k (q - rest) = -m g l sin q. The equilibrium from a guess, then a
    run from it stays there."""
    m, l, k, rest = 1.2, 0.7, 15.0, 1.0
    model = pendulum(mass=m, length=l, stiffness=k, rest=rest)
    exact = brentq(lambda x: k * (x - rest) + m * G * l * np.sin(x), 0.0, rest)
    q, qd = jflex.static_equilibrium(model, 0.0)
    assert float(q[0]) == pytest.approx(exact, abs=1e-12)
    sol = jflex.simulate(model, 1.0, y0=(q, qd), ts=np.linspace(0, 1.0, 5), solver=RIGID)
    np.testing.assert_allclose(sol.q[:, 0], exact, atol=1e-10)


def test_nothing_holds_the_coordinate():
    """A slider under gravity along its rail without a spring has no equilibrium."""
    cart = mbs.RigidBody("cart", 1.0)
    model = jflex.Model(
        [cart], [mbs.Prismatic("rail", "ground", "cart", axis=(0.0, 1.0, 0.0))], gravity=(0, -G, 0)
    )
    with pytest.raises(
        jflex.SimulationError,
        match="(?s)did not converge.*maximum number of steps.*held by a joint",
    ):
        jflex.static_equilibrium(model, 0.0)
