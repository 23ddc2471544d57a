"""Free vibration of the undeformed beam from eig(K_f, M_ff): bending (Euler-Bernoulli and
Rayleigh), axial and torsional frequencies against beam theory, and h-convergence."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq

from jflex.fem import Beam, BeamSection

# slenderness r/L ~ 0.08-0.1: thick enough that rotary inertia lowers the third bending
# frequency by ~25 %, Iy != Iz so the two planes differ, J != Iy + Iz
L = 1.0
A_ = 1e-2
SEC = BeamSection(E=1.0, G=0.5, rho=1.0, A=A_, Iy=A_ * 0.08**2, Iz=1.5 * A_ * 0.08**2, J=1.2e-4)
E, G, RHO, IY, IZ, J = (float(getattr(SEC, k)) for k in ("E", "G", "rho", "Iy", "Iz", "J"))
# cantilever roots of cos(bL) cosh(bL) = -1 (1.8751, 4.6941, 7.8548)
BETA_L = np.array(
    [
        brentq(lambda x: np.cos(x) * np.cosh(x) + 1, a, b, xtol=1e-15)
        for a, b in [(1, 3), (4, 5), (7, 8.5)]
    ]
)
GROUPS = dict(u=[0], v=[1, 5], w=[2, 4], phi=[3])  # nodal dof types of each motion


@eqx.filter_jit
def _matrices(beam):
    return beam.stiffness(), beam.inertia(jnp.zeros(beam.n_coords)).M_ff


def _frequencies(beam):
    """Circular frequencies of each uncoupled motion (axial u, bending v and w, twist)."""
    K, M = (np.asarray(a) for a in _matrices(beam))
    types = beam.kept % 6
    out = {}
    for name, group in GROUPS.items():
        i = np.flatnonzero(np.isin(types, group))
        out[name] = np.sqrt(sla.eigh(K[np.ix_(i, i)], M[np.ix_(i, i)], eigvals_only=True))
    return out


def _beam(n, rotary=False, reference="clamped-free"):
    return Beam(L, SEC, n, rotary_inertia=rotary, reference=reference, formulation="linear")


def _eb(second_moment, beta_l):
    return beta_l**2 * np.sqrt(E * second_moment / (RHO * A_ * L**4))


@pytest.mark.parametrize("rotary", [True, False])
def test_motions_decouple_at_rest(rotary):
    """At q_f = 0 axial, both bending planes and twist are uncoupled in K_f and M_ff (the
    section rule's moments y, z and yz vanish): the per-motion eigenproblems below are the
    full one."""
    beam = _beam(5, rotary)
    K, M = (np.asarray(a) for a in _matrices(beam))
    types = beam.kept % 6
    for name, group in GROUPS.items():
        i = np.isin(types, group)
        for X in (K, M):
            assert np.abs(X[np.ix_(i, ~i)]).max() <= 1e-15 * np.abs(X).max(), name


def test_euler_bernoulli_bending_converges_at_rate_4():
    """rotary_inertia=False: (beta_n L)^2 sqrt(EI / (rho A L^4)) in both planes, within
    1e-4 for the first three at 20 elements (observed <= 2e-5), and the error falls as
    h^4 (consistent-mass cubic Hermite; observed ratios 14.1-15.9 per halving)."""
    errs = []
    for n in (5, 10, 20):
        f = _frequencies(_beam(n))
        ev = f["v"][:3] / _eb(IZ, BETA_L) - 1
        ew = f["w"][:3] / _eb(IY, BETA_L) - 1
        # same dimensionless problem in both planes, to eigh round-off (cond(K) ~ 1e8: 1e-9)
        np.testing.assert_allclose(ev, ew, rtol=0, atol=1e-9)
        assert np.all(ev > 0)  # Rayleigh-Ritz: FE frequencies are upper bounds
        errs.append(ev)
    assert np.all(errs[-1] < 1e-4)
    ratios = np.asarray(errs[:-1]) / np.asarray(errs[1:])
    assert np.all((ratios > 12) & (ratios < 17)), ratios


def _rayleigh_beam_frequencies(second_moment, count=3, rotary=1.0):
    """Cantilever frequencies of the Rayleigh beam EI w'''' + rho A w_tt - rho I w''_tt = 0,
    from its exact solution (independent of the FE model). W = C1 cosh(a x) + C2 sinh(a x)
    + C3 cos(b x) + C4 sin(b x), with s = a, i b the roots of EI s^4 + rho I w^2 s^2 -
    rho A w^2 = 0; boundary conditions W(0) = W'(0) = 0, and at the free end W''(L) = 0
    and EI W''' + rho I w^2 W' = 0 (the natural conditions of T - U with rotary inertia)."""
    EI, rhoA, rhoI = E * second_moment, RHO * A_, rotary * RHO * second_moment

    def det(w):
        p = rhoI * w**2 / EI
        disc = np.sqrt(p**2 + 4 * rhoA * w**2 / EI)
        a, b = np.sqrt((disc - p) / 2), np.sqrt((disc + p) / 2)
        ch, sh, c, s = np.cosh(a * L), np.sinh(a * L), np.cos(b * L), np.sin(b * L)
        ka, kb = a**3 + p * a, b**3 - p * b
        m = [
            [1, 0, 1, 0],
            [0, a, 0, b],
            [a**2 * ch, a**2 * sh, -(b**2) * c, -(b**2) * s],
            [ka * sh, ka * ch, kb * s, -kb * c],
        ]
        return np.linalg.det(np.asarray(m))

    # bracket on a fine grid up to the 4th EB frequency (rotary inertia lowers them)
    grid = np.linspace(1e-3, 1.0, 4000) * _eb(second_moment, 10.9955)
    vals = np.array([det(w) for w in grid])
    k = np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[:count]
    return np.array([brentq(det, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-15) for i in k])


def test_rayleigh_reference_reduces_to_euler_bernoulli():
    """The reference solver itself: without rotary inertia it returns the EB roots (to
    brentq's tolerance), and rotary inertia lowers every frequency."""
    no_rotary = _rayleigh_beam_frequencies(IZ, rotary=0.0)
    np.testing.assert_allclose(no_rotary, _eb(IZ, BETA_L), rtol=1e-12)
    assert np.all(_rayleigh_beam_frequencies(IZ) < _eb(IZ, BETA_L))


def test_rayleigh_bending_matches_rayleigh_beam_theory():
    """rotary_inertia=True: the FE frequencies converge to the exact Rayleigh-beam ones
    (within 5e-5 at 20 elements, about the EB discretisation error), which lie 1.5-25 %
    below the EB frequencies for this section, i.e. >= 300 times the tolerance."""
    f_r, f_eb = _frequencies(_beam(20, rotary=True)), _frequencies(_beam(20))
    for plane, second_moment in (("v", IZ), ("w", IY)):
        ref = _rayleigh_beam_frequencies(second_moment)
        shift = 1 - ref / _eb(second_moment, BETA_L)
        assert np.all(shift > 0.014)
        assert np.all(np.abs(f_r[plane][:3] / ref - 1) < 5e-5), plane
        # the FE Rayleigh/EB ratio equals the theory's to the same accuracy
        ratio = f_r[plane][:3] / f_eb[plane][:3]
        np.testing.assert_allclose(ratio, 1 - shift, rtol=5e-5)


def _discrete_rod(n, c, m):
    """Exact FE frequencies of a fixed-free rod of n equal linear elements with consistent
    mass: the discrete modes are sin(k x_j) with k = (2m - 1) pi / (2 L) exactly, so
    omega_h^2 = (6 c^2 / h^2) (1 - cos kh) / (2 + cos kh)."""
    h, k = L / n, (2 * m - 1) * np.pi / (2 * L)
    return c / h * np.sqrt(6 * (1 - np.cos(k * h)) / (2 + np.cos(k * h)))


@pytest.mark.parametrize("rotary", [True, False])
def test_axial_and_torsional_frequencies(rotary):
    """omega_k = (2k - 1) pi / (2L) c with c^2 = E / rho (axial) and GJ / (rho (Iy + Iz))
    (twist: the sections' polar inertia, kept in both inertia models). The FE values equal
    the exact discrete dispersion (round-off of eigh: 1e-12) and converge as h^2 to the
    continuum ((kh)^2 / 24 = 2.6e-4 for the first mode at 20 elements)."""
    m = np.arange(1, 4)
    for n in (5, 20):
        f = _frequencies(_beam(n, rotary))
        for name, c2 in (("u", E / RHO), ("phi", G * J / (RHO * (IY + IZ)))):
            c = np.sqrt(c2)
            np.testing.assert_allclose(f[name][:3], _discrete_rod(n, c, m), rtol=1e-12)
            continuum = (2 * m - 1) * np.pi / (2 * L) * c
            err = f[name][:3] / continuum - 1
            assert np.all(err > 0) and np.all(
                err < 1.01 * ((2 * m - 1) * np.pi / (2 * n)) ** 2 / 24
            )


def test_simply_supported_bending_pinned_pinned_frame():
    """The chord frame (v, w removed at both ends) gives the simply supported beam:
    (k pi)^2 sqrt(EI / (rho A L^4)), within 1e-4 at 20 elements for k = 1..3, decreasing."""
    errs = []
    for n in (10, 20):
        f = _frequencies(_beam(n, reference="pinned-pinned"))
        kpi = np.pi * np.arange(1, 4)
        errs.append(np.concatenate([f["v"][:3] / _eb(IZ, kpi), f["w"][:3] / _eb(IY, kpi)]) - 1)
    assert np.all(errs[1] > 0) and np.all(errs[1] < 1e-4)
    assert np.all(errs[1] < errs[0] / 12)
