"""Static equilibrium (Newton on the forces at rest) against closed-form statics.

Cantilevers are nodally exact with cubic Hermite elements and consistent loads (Euler-
Bernoulli statics; the rotary inertia does not act at rest), so the tip values agree with
the formulas to round-off, whatever the element count; the linear formulation keeps the
static problem linear (no foreshortening of the tip)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from loops import A as CRANK
from loops import coupler_point, four_bar
from mbs_models import RIGID, G, pendulum
from scipy.optimize import brentq

import jflex
from jflex import mbs
from jflex.mbs import assemble, constraints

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
    exact = brentq(lambda x: k * (x - rest) + m * G * l * np.sin(x), 0.0, rest, xtol=1e-15)
    q, qd = jflex.static_equilibrium(model, 0.0, rtol=1e-10, atol=1e-12)
    # Newton stops once its correction is below atol + rtol |q| = 7e-11 rad; the error left
    # is that times its contraction rate (observed 2e-12); brentq's own is below 1e-15
    assert float(q[0]) == pytest.approx(exact, abs=7e-11)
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
        match="(?s)did not converge.*singular.*held by a joint",
    ):
        jflex.static_equilibrium(model, 0.0)


K_CRANK, REST_CRANK = 4.0, 1.6


def _four_bar_energy(theta1):
    """Potential energy of the loaded four-bar (unit bar masses, base massless) in closed
    form: the crank spring and the bars' weights, with the loop closed by coupler_point."""
    b_pin, c_pin, _ = coupler_point(theta1)
    heights = 0.5 * CRANK * np.sin(theta1) + 0.5 * (b_pin[1] + c_pin[1]) + 0.5 * c_pin[1]
    return 0.5 * K_CRANK * (theta1 - REST_CRANK) ** 2 + G * heights


def _loaded_four_bar():
    return four_bar(omega=0.0, g=G, stiffness=K_CRANK, rest=REST_CRANK)


def test_closed_loop_equilibrium_minimises_the_closed_form_energy():
    """The loop is closed (C = 0) and the crank angle makes dV/dtheta1 = 0 for the closed-
    form potential energy: the cut joint's reaction solved with q, from a start that is
    0.01 rad off the loop. dV by central differences with step 1e-5 (truncation ~1e-10 of
    V'' ~ 5 N m); brentq to 1e-14: the equilibrium to ~1e-10 rad; Newton's tolerance
    1e-9 |q| adds ~1e-9."""
    model = _loaded_four_bar()
    dV = lambda x: (_four_bar_energy(x + 1e-5) - _four_bar_energy(x - 1e-5)) / 2e-5
    exact = brentq(dV, 1.0, 2.5, xtol=1e-14)
    q, _ = jflex.static_equilibrium(model, 0.0)
    assert np.max(np.abs(np.asarray(constraints.constraint_residual(model, q, 0.0)))) < 1e-12
    assert float(q[0]) == pytest.approx(exact, abs=1e-8)
    assert float(q[2]) == pytest.approx(coupler_point(exact)[2], abs=1e-8)


def _with_crank_stiffness(model, k):
    return eqx.tree_at(lambda m: m.joints[1].stiffness, model, jnp.reshape(k, (1,)))


def test_closed_loop_equilibrium_gradient_matches_central_differences():
    """d theta1 / d k of the four-bar's equilibrium through the implicit-function theorem,
    forward and reverse mode, against central differences of the solve (step 1e-4 of k = 4:
    truncation ~1e-9 relative, Newton's tolerance 1e-12 adds ~1e-8)."""
    model = _loaded_four_bar()
    crank = lambda k: jflex.static_equilibrium(
        _with_crank_stiffness(model, k), 0.0, rtol=1e-12, atol=1e-14
    )[0][0]
    h = 1e-4
    fd = (float(crank(K_CRANK + h)) - float(crank(K_CRANK - h))) / (2 * h)
    assert abs(fd) > 1e-3  # the spring moves the equilibrium
    k = jnp.asarray(K_CRANK)
    assert float(jax.grad(crank)(k)) == pytest.approx(fd, rel=1e-5)
    assert float(jax.jacfwd(crank)(k)) == pytest.approx(fd, rel=1e-5)


def test_cantilever_sag_gradient_in_the_modulus():
    """The linear cantilever's sag is proportional to 1/E: dw/dE = -w/E exactly."""
    model = cantilever(1.5)
    E0 = model.body("beam").beam.sections[0].E

    def sag(E):
        m = eqx.tree_at(lambda m_: m_.bodies[0].beam.sections[0].E, model, E)
        q, _ = jflex.static_equilibrium(m, 0.0)
        return assemble.marker_pose(m, q, 0.0, "beam.tip")[0][2]

    w = float(sag(E0))
    assert float(jax.grad(sag)(E0)) == pytest.approx(-w / float(E0), rel=1e-8)


def test_model_with_plain_functions_and_a_guess_tangent():
    """A lambda actuator (a plain function in the model) passes through the solve: the
    torsion pendulum under a constant torque tau, k (q - rest) + m g l sin q = tau; and
    the equilibrium does not depend on the guess (a tangent on it gives 0)."""
    m, l, k, rest, tau = 1.2, 0.7, 15.0, 1.0, 0.8
    bob = mbs.RigidBody("bob", m, com=(0.0, -l, 0.0))
    pin = mbs.Revolute(
        "pin",
        "ground",
        "bob",
        axis=(0.0, 0.0, 1.0),
        stiffness=k,
        rest=rest,
        actuator=lambda t, q, qd: tau,
    )
    model = jflex.Model([bob], [pin], gravity=(0.0, -G, 0.0))
    exact = brentq(lambda x: k * (x - rest) + m * G * l * np.sin(x) - tau, 0.0, 2.0, xtol=1e-15)
    q, _ = jflex.static_equilibrium(model, 0.0, rtol=1e-12, atol=1e-14)
    assert float(q[0]) == pytest.approx(exact, abs=1e-11)
    guess = lambda g: jflex.static_equilibrium(model, 0.0, jnp.reshape(g, (1,)))[0][0]
    assert float(jax.jacfwd(guess)(jnp.asarray(0.5))) == 0.0
