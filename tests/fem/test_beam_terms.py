"""The beam's body terms (M, Q_v, Q_g, Q_e) against the Lagrangian route, and their
quadrature exactness, symmetry and positive definiteness.

The main test: with the orientation parametrised by a rotation vector phi (A = rotvec(phi))
the true coordinates are x = [R, phi, q_f]. The kinetic energy

    T(x, xdot) = 1/2 sum_p w_p |d/dt (R + A(phi) u_p(q_f))|^2

is differentiated by JAX alone, without any of the beam's body-term code. With
omega_body = G(phi) phi_dot and Gamma = blockdiag(I3, G, I_nf) (so v = Gamma xdot):

    d^2T/dxdot^2                          == Gamma^T M Gamma
    dT/dx - (d^2T/dxdot dx) xdot          == Gamma^T (Q_v - M Gammadot xdot)
    -dV/dx,  V = -sum_p w_p g . r_p       == Gamma^T Q_g
    (dr_P/dx)^T F                         == Gamma^T Q_e

(from M vdot = Q_v + Q and vdot = Gamma xddot + Gammadot xdot, premultiplied by Gamma^T).
"""

import equinox as eqx
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import fat_beam, inertia0, rel_err
from hypothesis import given, settings

from jflex._math import rotvec, vee

# Each case is one compile of each route. Both formulations meet
# both element counts and both inertia models; seeds reuse the compiled functions.
CASES = [
    ("nonlinear", 3, True),
    ("nonlinear", 1, False),
    ("linear", 3, True),
    ("linear", 1, False),
]
SEEDS = (0, 1, 2)
# Both routes are exact in exact arithmetic; float64 round-off of sums over ~100 mass points
# gives ~1e-15 (observed). 1e-10 leaves 5 decades of margin while a wrong or missing term
# shows at O(q) ~ 1e-2 relative (the negative controls below check that it does).
RTOL = 1e-10


def _G(phi):
    """omega_body = G(phi) phi_dot for A = rotvec(phi), from vee(A^T dA) by autodiff."""
    omega = lambda pd: vee(rotvec(phi).T @ jax.jvp(rotvec, (phi,), (pd,))[1])
    return jax.jacfwd(omega)(jnp.zeros(3))


def _Gamma(x, nf):
    return jax.scipy.linalg.block_diag(jnp.eye(3), _G(x[3:6]), jnp.eye(nf))


@eqx.filter_jit
def lagrangian_route(beam, x, xd, g, F):
    """(d2T/dxd2, f_L, -dV/dx, (dr_P/dx)^T F) from energies by autodiff only."""
    w = beam.point_masses()

    def positions(x):
        return x[None, :3] + beam.points(x[6:]) @ rotvec(x[3:6]).T

    def T(x, xd):
        rdot = jax.jvp(positions, (x,), (xd,))[1]
        return 0.5 * jnp.sum(w[:, None] * rdot**2)

    dT_dxd = jax.grad(T, argnums=1)
    hess = jax.jacfwd(dT_dxd, argnums=1)(x, xd)
    f_L = jax.grad(T, argnums=0)(x, xd) - jax.jvp(lambda y: dT_dxd(y, xd), (x,), (xd,))[1]
    V = lambda x: -jnp.sum(w * (positions(x) @ g))
    r_P = lambda x: x[:3] + rotvec(x[3:6]) @ beam.displacement_at(x[6:], 0.7)
    return hess, f_L, -jax.grad(V)(x), jax.jacfwd(r_P)(x).T @ F


@eqx.filter_jit
def body_route(beam, x, xd, g, F):
    """The beam's body terms at the same state, mapped to the true coordinates x."""
    nf = beam.n_coords
    Gam = _Gamma(x, nf)
    Gd_xd = jax.jvp(lambda y: _Gamma(y, nf) @ xd, (x,), (xd,))[1]
    v = Gam @ xd
    A, q = rotvec(x[3:6]), x[6:]
    M = beam.mass_matrix(A, q)
    Qv = beam.quadratic_velocity(A, v[3:6], q, v[6:])
    Qg = beam.gravity_force(A, g, q)
    Qe = beam.point_force(A, F, q, 0.7)
    mapped = (Gam.T @ M @ Gam, Gam.T @ (Qv - M @ Gd_xd), Gam.T @ Qg, Gam.T @ Qe)
    controls = (Gam.T @ Qv, -Gam.T @ M @ Gd_xd)
    return mapped, controls, (M, Qv, Qg, Qe)


def random_coordinates(beam, seed, amplitude=0.1):
    """True coordinates x = [R, phi, q_f], their rates xdot, gravity g and a force F."""
    rng = np.random.default_rng(seed)
    nf = beam.n_coords
    x = np.concatenate([rng.normal(size=3), rng.normal(size=3), amplitude * rng.normal(size=nf)])
    xd = rng.normal(size=6 + nf)
    g, F = rng.normal(size=3), rng.normal(size=3)
    return tuple(jnp.asarray(a) for a in (x, xd, g, F))


@pytest.mark.parametrize("formulation,n_elements,rotary", CASES)
def test_body_terms_equal_lagrangian_route(formulation, n_elements, rotary):
    beam = fat_beam(n_elements, formulation=formulation, rotary_inertia=rotary)
    for seed in SEEDS:
        state = random_coordinates(beam, seed)
        mapped, (Qv_only, MGd_only), _ = body_route(beam, *state)
        hess, f_L, f_g, f_e = lagrangian_route(beam, *state)
        assert rel_err(mapped[0], hess) < RTOL  # mass matrix
        assert rel_err(mapped[1], f_L) < RTOL  # quadratic velocity vector
        assert rel_err(mapped[2], f_g) < RTOL  # gravity
        assert rel_err(mapped[3], f_e) < RTOL  # point force at 0.7 L
        # negative controls: the states are generic enough that dropping the frame-rate
        # term or Q_v would be seen far above RTOL
        assert rel_err(Qv_only, f_L) > 1e-3
        assert rel_err(MGd_only, f_L) > 1e-3


def test_nonlinear_terms_differ_from_linear_ones():
    """Control for the cross-check: at the states used, the foreshortening changes every
    body term by far more than RTOL, so the nonlinear cases do test it."""
    nl, li = (fat_beam(3, formulation=f, rotary_inertia=True) for f in ("nonlinear", "linear"))
    state = random_coordinates(nl, seed=3)
    for a, b in zip(body_route(nl, *state)[2], body_route(li, *state)[2], strict=True):
        assert rel_err(a, b) > 1e-4


def test_quadrature_order_6_is_exact():
    """Foreshortening integrands reach degree 10 in x: 6 Gauss points (exact to degree 11)
    give the same terms as 8 points, to round-off (1e-12: sums of O(100) products)."""
    b6 = fat_beam(3, formulation="nonlinear", rotary_inertia=True)
    b8 = fat_beam(3, formulation="nonlinear", rotary_inertia=True, quadrature_order=8)
    for seed in (4, 5):
        state = random_coordinates(b6, seed=seed, amplitude=0.2)
        for t6, t8 in zip(body_route(b6, *state)[2], body_route(b8, *state)[2], strict=True):
            assert rel_err(t6, t8) < 1e-12


def test_quadrature_too_low_order_is_seen():
    """Control: 3 Gauss points (exact to degree 5) miss the degree-6 Hermite products of
    M_ff, so the comparison above can fail."""
    b3 = fat_beam(2, formulation="linear", quadrature_order=3)
    b6 = fat_beam(2, formulation="linear", quadrature_order=6)
    assert rel_err(inertia0(b3).M_ff, inertia0(b6).M_ff) > 1e-4


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    amplitude=st.floats(0.0, 0.5),
    case=st.sampled_from(CASES[:2]),
)
def test_mass_matrix_symmetric_positive_definite(seed, amplitude, case):
    """M is a Gram matrix sum w L^T L of a full-column-rank L: SPD at any deformed state
    and orientation. Reuses the cross-check's compiled functions (same beam structures)."""
    formulation, n_elements, rotary = case
    beam = fat_beam(n_elements, formulation=formulation, rotary_inertia=rotary)
    M = np.asarray(body_route(beam, *random_coordinates(beam, seed, amplitude))[2][0])
    # symmetric to round-off of the O(1) entries
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
    ev = np.linalg.eigvalsh(M)
    # smallest eigenvalue bounded away from 0, far above eigvalsh round-off (~1e-15 max)
    assert ev.min() > 1e-8 * ev.max()
