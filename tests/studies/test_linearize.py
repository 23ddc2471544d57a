"""Linearisation about steady spin: the rotating uniform cantilever.

Reference: S. M. Hamza-Cherif and A. Houmat, "Natural frequencies of rotating cantilever
flexible beams by using the p-version of the finite element method", 24th ICAS congress
(2004), Table 2: first flapwise frequency w sqrt(rho A L^4 / EI) of a uniform Euler-
Bernoulli cantilever with zero hub radius against the speed mu = Omega sqrt(rho A L^4 /
EI) (the classical values of Wright, Smith, Thresher and Wang, J. Appl. Mech. 49 (1982),
to the digits given). The values were read from the test suite of the GNU Octave package
mboct-fem-pkg (fem_tests.m, its test 60), which quotes that table.

The FFR beam here: Euler-Bernoulli (no rotary inertia), square section, slenderness
L / r = 3464 (the axial stretch under the centrifugal load, rho Omega^2 L^2 / 3E ~ 3e-6 at
mu = 10, is negligible as in the inextensible theory), 6 cubic elements.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from jflex.examples import spin_up_beam
from jflex.studies import campbell, linearize, modes, steady_state

MU = np.array([0.0, 2.0, 4.0, 6.0, 8.0, 10.0])
FLAP_1 = np.array([3.5160, 4.1373, 5.5850, 7.3603, 9.2568, 11.2023])  # Table 2 (mu = 0: 1.8751^2)
BETA2 = 4.694091  # second root of cos b cosh b = -1
AREA = 1e-6
I2 = AREA**2 / 12
RHO = 1000.0
E = RHO * AREA / I2  # EI / (rho A) = 1 m^4/s^2 with L = 1 m: mu = Omega, w_bar = w
T_LIN = 2.0  # the spin-up (T_s = 1 s) is over: constant rate


_BEAM_KW = dict(
    length=1.0,
    area=AREA,
    density=RHO,
    second_moment=I2,
    youngs_modulus=E,
    shear_modulus=E / 2.6,
    T_s=1.0,
    n_elements=6,
    rotary_inertia=False,
)


def _beam(omega):
    return spin_up_beam(omega_s=omega, **_BEAM_KW)


@pytest.fixture(scope="module")
def diagram():
    return campbell(_beam, MU, 8, t=T_LIN)


def _flap_chord(m):
    """Split the lowest modes into flapwise (w, out of the rotation plane) and chordwise
    (v, in plane) by the energy of their shapes in the w and v coordinates."""
    names = _beam(1.0).coordinate_names()
    iv = np.array([i for i, n in enumerate(names) if n.endswith(".v")])
    iw = np.array([i for i, n in enumerate(names) if n.endswith(".w")])
    V = np.abs(np.asarray(m.shapes))
    flap = (V[..., iw, :] ** 2).sum(-2) > (V[..., iv, :] ** 2).sum(-2)
    return flap


def test_flapwise_frequencies_rise_as_the_rotating_beam_table(diagram):
    """The first flapwise frequency against the table to 3e-4: the discretisation error
    of 6 cubic elements is ~1e-4 at mu = 10 (4 elements: 7.6e-4; the error falls like
    h^4), the table's rounding 1e-5."""
    w = np.asarray(diagram.frequencies)
    flap = _flap_chord(diagram)
    # at rest flap and chord pairs coincide (their shapes may mix): take every other one
    w_flap = np.stack([w[0][::2]] + [w[k][flap[k]] for k in range(1, len(MU))])
    np.testing.assert_allclose(w_flap[:, 0], FLAP_1, rtol=3e-4)
    # the second flapwise mode: the non-rotating value beta_2^2 (6 elements: 2.5e-4 high)
    # and a rise with speed
    assert w_flap[0, 1] == pytest.approx(BETA2**2, rel=5e-4)
    assert np.all(np.diff(w_flap[:, 1]) > 0) and np.all(np.diff(w_flap[:, 0]) > 0)


def test_chordwise_frequencies_are_softened_by_omega_squared(diagram):
    """In the plane of rotation the centrifugal force also softens (-rho A Omega^2 v): for
    equal bending stiffnesses and an axially rigid beam, w_chord^2 = w_flap^2 - Omega^2
    mode by mode. The Coriolis coupling with the axial motion lowers w_chord^2 by about
    4 Omega^2 w_chord^2 / w_axial^2 (w_axial = (pi / 2) L / r = 5441 here): 1.4e-5
    relative at mu = 10, hence the bound 3e-5."""
    w = np.asarray(diagram.frequencies)
    flap = _flap_chord(diagram)
    np.testing.assert_allclose(w[0][::2], w[0][1::2], rtol=1e-9)  # at rest: v and w alike
    for k in range(1, len(MU)):
        wf, wc = w[k][flap[k]][:3], w[k][~flap[k]][:3]
        np.testing.assert_allclose(wc**2, wf**2 - MU[k] ** 2, rtol=3e-5)
        assert wc[0] < wf[0]


def test_gyroscopic_and_symmetric_problems_agree_without_coriolis_coupling(diagram):
    """K is symmetric at steady spin (a conservative relative equilibrium) and the
    Coriolis terms are gyroscopic (C skew, no damping): the symmetric problem with C
    dropped gives the same flapwise frequencies (no Coriolis force acts along the spin
    axis)."""
    model = _beam(6.0)
    q, qd = steady_state(model, T_LIN)
    lin = linearize(model, q, qd, T_LIN)
    K, C = np.asarray(lin.K), np.asarray(lin.C)
    assert np.max(np.abs(K - K.T)) < 1e-9 * np.max(np.abs(K))
    assert np.max(np.abs(C + C.T)) < 1e-9 * max(np.max(np.abs(C)), 1e-300)
    sym = modes(lin, 8, gyroscopic=False)
    gyro = diagram.frequencies[3]
    flap = _flap_chord(diagram)[3]
    ws = np.asarray(sym.frequencies)
    assert flap.sum() == 4
    for wf in np.asarray(gyro)[flap]:
        assert np.min(np.abs(ws - wf)) < 1e-6 * wf
    assert np.all(np.asarray(diagram.damping_ratios) == pytest.approx(0.0, abs=1e-8))
    assert jnp.all(jnp.isfinite(sym.shapes))


def _flap_frequencies(build, n_modes):
    """The first three flapwise frequencies at every speed of MU, shapes mapped to the
    beam's nodal coordinates (through the reduced body's basis if it has one)."""
    d = campbell(build, MU, n_modes, t=T_LIN)
    model = build(1.0)
    body = model.bodies[1]
    idx = np.array([i for i, n in enumerate(model.coordinate_names()) if n.startswith("beam.")])
    V = np.asarray(d.shapes)[..., idx, :]
    if hasattr(body, "basis"):
        V = np.einsum("nm,smk->snk", np.asarray(body.basis), V)
    kept = np.asarray(body.beam.kept)
    energy = lambda dof: (np.abs(V[..., kept % 6 == dof, :]) ** 2).sum(-2)
    flap = energy(2) > energy(1)
    w = np.asarray(d.frequencies)
    return np.stack([w[0][::2][:3]] + [w[k][flap[k]][:3] for k in range(1, len(MU))])


def test_reduced_body_keeps_the_flapwise_frequencies():
    """Issue 20: the beam on its 6 lowest modes (3 flapwise, 3 chordwise; jflex.mbs.
    ModalBody with the projected foreshortening) against the nodal beam: the first three
    flapwise frequencies within 0.5 % at every speed (measured at most 0.26 %, at mu = 10:
    the stiffened modes are mixtures of more non-rotating modes than the basis holds; 10
    modes: 0.02 %)."""
    nodal = _flap_frequencies(_beam, 8)
    np.testing.assert_allclose(nodal[:, 0], FLAP_1, rtol=3e-4)  # the table's nodal beam
    reduced = _flap_frequencies(lambda w: spin_up_beam(**{**_BEAM_KW, "omega_s": w, "modes": 6}), 6)
    np.testing.assert_allclose(reduced, nodal, rtol=5e-3)
    assert np.all(np.diff(reduced[:, 0]) > 0)  # stiffening: the frequencies rise with speed
