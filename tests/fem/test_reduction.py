"""Normal modes and Craig-Bampton bases (jflex.fem.reduction) against numpy/scipy and the
Euler-Bernoulli cantilever, and the mode report's effective masses against their sum rule."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from jflex.fem import Beam, BeamSection, reduction

N = 12


def _spd(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(N, N))
    return a @ a.T + N * np.eye(N)


def test_normal_modes_solve_the_generalized_problem():
    M, K = _spd(0), _spd(1)
    lam, Phi = reduction.normal_modes(jnp.asarray(M), jnp.asarray(K))
    np.testing.assert_allclose(lam, scipy.linalg.eigh(K, M, eigvals_only=True), rtol=1e-12)
    np.testing.assert_allclose(Phi.T @ M @ Phi, np.eye(N), atol=1e-12)
    np.testing.assert_allclose(K @ Phi, M @ Phi * lam[None, :], atol=1e-10 * np.abs(K).max())


def test_craig_bampton_basis():
    """Static constraint modes (K_ii psi + K_ib = 0, unit at their own interface coordinate)
    and fixed-interface modes (zero on the interface); with every fixed-interface mode the
    basis spans the whole space, so the reduced problem keeps every frequency, and with a
    few it bounds them from above (Rayleigh-Ritz)."""
    M, K = _spd(2), _spd(3)
    b = [2, 7, 8]
    i = np.setdiff1d(np.arange(N), b)
    full = scipy.linalg.eigh(K, M, eigvals_only=True)
    for n in (N - len(b), 3):
        T = np.asarray(reduction.craig_bampton_basis(jnp.asarray(M), jnp.asarray(K), b, n))
        assert T.shape == (N, n + len(b))
        np.testing.assert_allclose(T[np.ix_(b, range(n))], 0.0, atol=0)
        np.testing.assert_allclose(T[np.ix_(b, range(n, n + len(b)))], np.eye(len(b)))
        psi = T[:, n:]
        np.testing.assert_allclose(
            K[np.ix_(i, i)] @ psi[i] + K[np.ix_(i, b)], 0.0, atol=1e-12 * np.abs(K).max()
        )
        red = scipy.linalg.eigh(T.T @ K @ T, T.T @ M @ T, eigvals_only=True)
        if n == N - len(b):
            np.testing.assert_allclose(red, full, rtol=1e-10)
        else:
            assert np.all(red >= full[: red.size] * (1 - 1e-12))


def _cantilever(n_elements=20, Iy=2e-7, Iz=3e-7):
    sec = BeamSection(E=7e10, G=2.7e10, rho=3000.0, A=4e-4, Iy=Iy, Iz=Iz)
    return Beam(2.0, sec, n_elements, rotary_inertia=False)


@eqx.filter_jit
def _matrices(beam):
    beam = beam.with_stiffness()
    return beam.inertia(jnp.zeros(beam.n_coords)).M_ff, beam.stiffness()


def test_free_interface_modes_of_a_cantilever_match_euler_bernoulli():
    """The lowest bending frequencies of a clamped-free Euler-Bernoulli beam,
    (beta_k L)^2 / (2 pi L^2) sqrt(EI / rho A), beta_k L = 1.8751, 4.6941, 7.8548, in each
    plane. The cubic elements' error grows like (beta_k h)^4: measured 2e-7, 2e-6, 1.6e-5
    for 20 elements, hence 3e-5."""
    lam, _ = reduction.normal_modes(*_matrices(_cantilever()))
    f = np.sqrt(np.asarray(lam)) / (2 * np.pi)
    bl = np.array([1.87510407, 4.69409113, 7.85475744])
    for I in (2e-7, 3e-7):
        exact = bl**2 / (2 * np.pi * 2.0**2) * np.sqrt(7e10 * I / (3000.0 * 4e-4))
        got = np.array([f[np.argmin(abs(f - e))] for e in exact])
        np.testing.assert_allclose(got, exact, rtol=3e-5)


def test_mode_report_effective_masses_sum_to_the_free_mass():
    """Over all modes, sum_k (Nbar phi_k)(Nbar phi_k)^T = Nbar M_ff^-1 Nbar^T (the modes are
    M_ff-orthonormal and complete): the mass that the clamped root leaves free to move,
    computed here by a linear solve instead of the eigenvectors."""
    beam = _cantilever(6)
    inert = eqx.filter_jit(lambda b: b.inertia(jnp.zeros(b.n_coords)))(beam)
    rep = reduction.mode_report(inert.M_ff, _matrices(beam)[1], inert.Nbar, inert.mass)
    free = np.diag(inert.Nbar @ np.linalg.solve(inert.M_ff, inert.Nbar.T))
    np.testing.assert_allclose(np.asarray(rep.effective_mass).sum(axis=0), free, rtol=1e-10)
    assert 0.8 * float(inert.mass) < free.min() < float(inert.mass)
    assert np.all(np.diff(np.asarray(rep.frequencies)) >= 0)
    table = rep.table().splitlines()
    assert len(table) == beam.n_coords + 2 and table[-1].startswith(" sum")


def test_beam_families_are_uncoupled_and_keep_their_modes_apart():
    """A straight beam's M_ff and K_f at rest have no terms between its axial, torsion and
    two bending families (to round-off: what the ModalBody's family-wise eigenproblems rely on), and
    with a square section (equal bending frequencies in y and z) the family-wise modes
    each lie in one family, in the order y before z for a shared frequency."""
    from jflex.mbs.modal import _families

    beam = _cantilever(4, Iy=2e-7, Iz=2e-7)
    M, K = _matrices(beam)
    fam = _families(beam)
    other = fam[:, None] != fam[None, :]
    for A in (np.asarray(M), np.asarray(K)):  # zero but round-off of the quadrature sums
        assert np.abs(A[other]).max() < 1e-14 * np.abs(A).max()
    T = np.asarray(reduction.free_interface_basis(M, K, 6, fam))
    owner = [np.unique(fam[np.abs(T[:, k]) > 0]) for k in range(6)]
    assert all(o.size == 1 for o in owner)
    assert [int(o[0]) for o in owner] == [2, 3, 2, 3, 2, 3]  # v before w at each frequency
    full = scipy.linalg.eigh(np.asarray(K), np.asarray(M), eigvals_only=True)[:6]
    np.testing.assert_allclose(np.diag(T.T @ np.asarray(K) @ T), full, rtol=1e-10)


def test_basis_gradients_match_central_differences():
    """Quantities of the mode shapes themselves, the effective masses (Nbar phi)^2 of the 3
    lowest modes of a beam of two sections, in the modulus of one of them (which changes
    the shapes): jax.grad (reverse mode, through the eigenvectors) against central
    differences with h = 1e-5 (truncation ~1e-10, round-off ~1e-11 relative)."""

    @jax.jit
    def f(E):
        a = BeamSection(E=E, G=2.7e10, rho=3000.0, A=4e-4, Iy=2e-7, Iz=3e-7)
        b = BeamSection(E=7e10, G=2.7e10, rho=3000.0, A=4e-4, Iy=2e-7, Iz=3e-7)
        beam = Beam(2.0, [a, b], 4, section_of_element=[0, 0, 1, 1]).with_stiffness()
        inert = beam.inertia(jnp.zeros(beam.n_coords))
        T = reduction.free_interface_basis(inert.M_ff, beam.stiffness(), 3)
        return jnp.sum((inert.Nbar @ T) ** 2 * jnp.asarray([[1.0, 2.0, 3.0]]))

    E = 2e10
    g = jax.grad(f)(E)
    fd = (f(E * (1 + 1e-5)) - f(E * (1 - 1e-5))) / (2e-5 * E)
    assert abs(float(fd)) * E > 1e-3 * float(f(E))  # the shapes do move with E
    assert float(g) == pytest.approx(float(fd), rel=1e-6)
