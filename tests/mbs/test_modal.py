"""The reduced flexible body (jflex.mbs.ModalBody).

With every mode kept, the basis T is square and invertible, so the body is the nodal beam
(jflex.mbs.FlexibleBody) in other coordinates: its terms must be the nodal terms projected,
T_b^T M T_b and T_b^T Q with T_b = diag(I_6, T), to round-off. The two sides are computed
independently (element-level sums of jflex.fem.structured against the Gram of the mass
points' features), at a large random state, for both formulations and on unequal elements.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from helpers import arrays, fat_beam, rel_err

import jflex
from jflex import geometry, mbs, studies
from jflex._math import rotvec
from jflex.examples import spin_up_beam
from jflex.mbs.monitors import stiffening_ratios
from jflex.solvers import GeneralizedAlpha


def _state(body, seed=0):
    rng = np.random.default_rng(seed)
    n = body.n_coords
    eta = jnp.asarray(rng.normal(size=n)) * 0.2 / np.sqrt(n)
    return eta, jnp.asarray(rng.normal(size=n))


def _projection(T):
    n = T.shape[0]
    Tb = jnp.zeros((6 + n, 6 + T.shape[1])).at[:6, :6].set(jnp.eye(6))
    return Tb.at[6:, 6:].set(T)


@eqx.filter_jit
def _both(nodal, modal, eta, eta_dot):
    A = rotvec(jnp.asarray([0.3, -0.5, 0.2]))
    omega, g = jnp.asarray([0.4, -1.1, 0.7]), jnp.asarray([0.0, 0.0, -9.81])
    T = modal.basis
    q, qd = T @ eta, T @ eta_dot
    Tb = _projection(T)
    v = jnp.concatenate([jnp.asarray([0.1, 0.2, -0.3]), omega, qd])
    v_m = jnp.concatenate([v[:6], eta_dot])
    a_m = jnp.linspace(-1.0, 1.0, 6 + eta.size)
    f = jnp.asarray([1.0, -2.0, 0.5])
    w0 = jnp.zeros(3)  # at rest the reduced linear body's monitor is the beam's, projected
    pairs = {
        "terms M": (
            Tb.T @ nodal.terms(A, omega, q, qd, g)[0] @ Tb,
            modal.terms(A, omega, eta, eta_dot, g)[0],
        ),
        "terms Q": (
            Tb.T @ nodal.terms(A, omega, q, qd, g)[1],
            modal.terms(A, omega, eta, eta_dot, g)[1],
        ),
        "dynamic force": (
            Tb.T @ nodal.dynamic_force(A, v, Tb @ a_m, q, g),
            modal.dynamic_force(A, v_m, a_m, eta, g),
        ),
        "marker force": (
            Tb.T @ nodal.marker_force(A, f, q, "mid"),
            modal.marker_force(A, f, eta, "mid"),
        ),
        "marker frame": (
            jnp.concatenate([x.ravel() for x in nodal.marker_frame(q, "mid")]),
            jnp.concatenate([x.ravel() for x in modal.marker_frame(eta, "mid")]),
        ),
        "strain energy": (nodal.strain_energy(q), modal.strain_energy(eta)),
        "tip": (nodal.elastic_displacement(q, 1.0), modal.elastic_displacement(eta, 1.0)),
        "deformation ratio": (nodal.deformation_ratio(q), modal.deformation_ratio(eta)),
        "stiffening ratio": (
            nodal.stiffening_ratio(q, w0, w0),
            modal.stiffening_ratio(eta, w0, w0),
        ),
    }
    return pairs


@pytest.mark.parametrize("formulation", ["nonlinear", "linear"])
@pytest.mark.parametrize("method", ["free", "craig-bampton"])
def test_every_mode_kept_is_the_nodal_beam_projected(formulation, method):
    beam = fat_beam(3, formulation=formulation, damping_mass=0.3, damping_stiffness=0.02)
    fractions = {"mid": 0.4}
    nodal = mbs.FlexibleBody("b", beam, fractions=fractions).with_constants()
    if method == "free":
        modal = mbs.ModalBody("b", beam, beam.n_coords, fractions=fractions)
    else:
        modal = mbs.ModalBody(
            "b",
            beam,
            beam.n_coords - 6,
            method="craig-bampton",
            interface=("tip",),
            fractions=fractions,
        )
        assert modal.elastic_coordinate_names()[-6:] == (
            "node3.u",
            "node3.v",
            "node3.w",
            "node3.theta_x",
            "node3.theta_y",
            "node3.theta_z",
        )
    assert modal.n_coords == beam.n_coords
    eta, eta_dot = _state(modal)
    for name, (ref, got) in _both(nodal, modal, eta, eta_dot).items():
        if name == "stiffening ratio" and formulation == "nonlinear":
            assert float(got) == 0.0
            continue
        assert rel_err(got, ref) < 1e-11, name


def test_a_few_modes_keep_the_lowest_frequencies():
    """Rayleigh-Ritz with the exact lowest modes: the reduced body's frequencies are the
    nodal beam's lowest ones, and its report says so."""
    beam = fat_beam(4).with_stiffness()
    M = eqx.filter_jit(lambda b: b.inertia(jnp.zeros(b.n_coords)).M_ff)(beam)
    w2 = scipy.linalg.eigh(np.asarray(beam.stiffness()), np.asarray(M), eigvals_only=True)
    full = np.sqrt(w2) / (2 * np.pi)
    few = mbs.ModalBody("b", beam, 4).mode_report()
    np.testing.assert_allclose(few.frequencies, full[:4], rtol=1e-10)
    picked = mbs.ModalBody("b", beam, (2, 5)).mode_report()
    np.testing.assert_allclose(picked.frequencies, full[np.array([1, 4])], rtol=1e-10)
    assert mbs.ModalBody("b", beam, (2, 5)).elastic_coordinate_names() == ("mode2", "mode5")


def test_the_linear_reduced_body_monitors_the_stiffening_it_leaves_out():
    """A few bending modes carry no axial strain, so the beam's own monitor (the axial
    force through the slopes) cannot see the stiffening that the linear formulation leaves
    out; the reduced body measures it from its angular velocity and specific force. In one
    bending mode k the ratio is the relative rise of that mode's squared frequency it
    misses: S_k Omega^2 / w_k^2 for a spin about an axis across the beam, with the
    Southwell coefficients of the uniform cantilever spun about its root, S_1 = 1.1933 and
    S_2 = 6.479 (Wright et al. 1982; both bending planes alike), none for a spin about the
    beam's axis, and (S_1 + S_R R / L) Omega^2 / w_1^2 at a hub radius R, which the
    monitors take from the frame's centripetal acceleration. S_1 and S_R are the first-
    order (Rayleigh) terms of the exact first mode phi: int 1/2 (1 - s^2) phi'^2 ds and
    int (1 - s) phi'^2 ds over int phi^2 ds, 1.1933 and 1.5709 (quadrature below). The linear spin-up on 4 modes then stops as the nodal linear
    beam does (paper 4.1, after about 4 s), where it ran on blind before."""
    model = spin_up_beam(formulation="linear", n_elements=10, modes=4)
    body = model.body("beam")
    assert body.stiffening_needs_spin
    w2 = np.diag(np.asarray(body.stiffness))  # mass-normalised modes: K_r = diag(w^2)
    no_force = jnp.zeros(3)
    ratio = eqx.filter_jit(lambda b, e, w, f: b.spin_stiffening_ratio(e, w, f))
    eye = jnp.eye(4)

    def coefficients(omega, force=no_force):
        return np.array([float(ratio(body, eye[k], omega, force)) * w2[k] for k in range(4)])

    S = np.array([1.1933, 1.1933, 6.479, 6.479])
    np.testing.assert_allclose(coefficients(jnp.asarray([0.0, 0.0, 2.0])) / 4.0, S, rtol=2e-3)
    np.testing.assert_allclose(coefficients(jnp.asarray([0.0, 2.0, 0.0])) / 4.0, S, rtol=2e-3)
    assert np.all(coefficients(jnp.asarray([3.0, 0.0, 0.0])) < 1e-12)
    assert np.all(np.linalg.eigvalsh(np.asarray(body.monitor_stiffness[2])) > -1e-9 * w2.max())
    assert float(ratio(body, jnp.zeros(4), jnp.asarray([0.0, 0.0, 2.0]), no_force)) == 0.0
    # at a hub radius R = L: the monitors' specific force at a state of the driven hub
    # (past the spin-up, at omega_s) is the centripetal Omega^2 R along the beam
    b = 1.8751040687119611  # the first cantilever mode, closed form
    c = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    phi = lambda s: np.cosh(b * s) - np.cos(b * s) - c * (np.sinh(b * s) - np.sin(b * s))
    dphi = lambda s: b * (np.sinh(b * s) + np.sin(b * s) - c * (np.cosh(b * s) - np.cos(b * s)))
    norm = scipy.integrate.quad(lambda s: phi(s) ** 2, 0, 1)[0]
    S_1 = scipy.integrate.quad(lambda s: 0.5 * (1 - s**2) * dphi(s) ** 2, 0, 1)[0] / norm
    S_R = scipy.integrate.quad(lambda s: (1 - s) * dphi(s) ** 2, 0, 1)[0] / norm
    assert S_1 == pytest.approx(1.1933, abs=1e-4)
    L, R, omega_s = 10.0, 10.0, 6.0
    hub = spin_up_beam(formulation="linear", n_elements=10, modes=4, hub_radius=R)
    q = jnp.zeros(hub.n_coords).at[-4].set(0.01)  # the beam's first mode
    r = float(eqx.filter_jit(stiffening_ratios)(hub, q, jnp.zeros(hub.n_coords), 20.0)[0])
    assert r * w2[0] / omega_s**2 == pytest.approx(S_1 + S_R * R / L, rel=2e-3)
    nonlinear = spin_up_beam(n_elements=10, modes=4).body("beam")
    assert not nonlinear.stiffening_needs_spin
    sol = jflex.simulate(model, 6.0, ts=np.linspace(0.0, 6.0, 13), throw=False)
    assert not sol.ok and "stiffening" in sol.message
    assert "Beam 'beam': stiffening ratio" in sol.failure_message()
    assert sol.failure_message().endswith("Use formulation='nonlinear'.")
    assert 3.5 < float(sol.t_end) < 5.0
    qf = model.elastic_coords(sol.q_end, "beam")
    assert float(body.beam.stiffening_ratio(body.coordinates_of(qf))) < 1e-6  # blind


def test_modal_body_errors_name_the_body():
    beam = fat_beam(2)
    with pytest.raises(ValueError, match="modal body 'b': modes must be >= 1"):
        mbs.ModalBody("b", beam, 0)
    with pytest.raises(ValueError, match="modal body 'b': mode 13 asked for, but the beam's 12"):
        mbs.ModalBody("b", beam, 13)
    with pytest.raises(ValueError, match="modal body 'b': modes must be a count .* got '12'"):
        mbs.ModalBody("b", beam, "12")
    with pytest.raises(ValueError, match="modal body 'b': modes must be distinct"):
        mbs.ModalBody("b", beam, (1, 1))
    with pytest.raises(ValueError, match="unknown method 'guyan'"):
        mbs.ModalBody("b", beam, 2, method="guyan")
    with pytest.raises(ValueError, match="needs interface"):
        mbs.ModalBody("b", beam, 2, method="craig-bampton")
    with pytest.raises(ValueError, match="an interface is for method='craig-bampton'"):
        mbs.ModalBody("b", beam, 2, interface=("tip",))
    with pytest.raises(ValueError, match="interface marker 'mid' .* is not at a node"):
        mbs.ModalBody(
            "b", beam, 2, method="craig-bampton", interface=("mid",), fractions={"mid": 0.5}
        )
    with pytest.raises(ValueError, match="interface marker 'elbow' is not one of its markers"):
        mbs.ModalBody("b", beam, 2, method="craig-bampton", interface=("elbow",))
    with pytest.raises(ValueError, match="marker b.far at x = 9.0 m lies outside"):
        mbs.ModalBody("b", beam, 2, markers={"far": 9.0})
    with pytest.raises(
        ValueError, match="body 'beam': modes=2 .* cannot be combined with frames=2"
    ):
        spin_up_beam(n_elements=4, frames=2, modes=2)


@pytest.fixture(scope="module")
def reduced_run():
    """The spin-up beam (10 elements) on its 6 lowest modes and nodal, over the first 4 s
    of a 6 s spin-up to 4 rad/s."""
    solver = GeneralizedAlpha(dt=0.01)
    ts = np.linspace(0.0, 4.0, 41)
    kw = dict(n_elements=10, omega_s=4.0, T_s=6.0)
    return {
        m: jflex.simulate(spin_up_beam(modes=m, **kw), 4.0, ts=ts, solver=solver) for m in (0, 6)
    }


def test_the_reduced_body_runs_with_the_outputs_of_a_beam(reduced_run, tmp_path):
    """Outputs, energies, the animation's frames and VTK see the reduced body as a beam:
    its tip follows the nodal beam's (6 modes of 60 coordinates: within 0.5 % of the
    peak, the truncation's size)."""
    nodal, modal = reduced_run[0], reduced_run[6]
    d0, d6 = (np.asarray(s.tip_deflection("beam")) for s in (nodal, modal))
    peak = np.abs(d0[:, 1]).max()
    assert peak > 0.05
    assert np.abs(d6[:, 1] - d0[:, 1]).max() < 5e-3 * peak
    for energy in ("kinetic_energy", "strain_energy"):
        e0, e6 = (np.asarray(getattr(s, energy)()) for s in (nodal, modal))
        assert np.abs(e6 - e0).max() < 1e-2 * np.abs(e0).max(), energy
    fr = geometry.solution_frames(modal)
    line0 = geometry.solution_frames(nodal).beams["beam"]
    np.testing.assert_allclose(fr.beams["beam"], line0, atol=5e-3 * peak)
    from jflex.vtk import write_vtk

    write_vtk(tmp_path / "m.pvd", fr)
    assert len(list((tmp_path / "m_vtk").glob("*.vtu"))) == 41


# the stiff spin-up beam (3 m, 4 elements, unequal bending stiffnesses: distinct
# frequencies) on its 3 lowest modes, over 0.5 s of a 1 s spin-up
GRAD_P = {"youngs_modulus": 7e10, "density": 3000.0, "second_moment_z": 3e-6}


def test_gradients_reach_the_reduction_and_match_central_differences():
    """jax.jacfwd of the tip's transverse motion in the modulus, the density and a second
    moment, all three of which move the modes (the eigenvectors), the invariants and the
    reduced stiffness, against central differences with h = 1e-4. Newton runs to 1e-11 so
    that the outputs are smooth enough for the difference quotient (as in
    tests/studies/test_gradients.py); the bound 1e-5 is that file's (truncation ~1e-8)."""
    solver = GeneralizedAlpha(dt=0.01, newton_rtol=1e-11, newton_atol=1e-11)
    ts = np.linspace(0.0, 0.5, 6)

    def build(p):
        return spin_up_beam(
            length=3.0,
            area=0.005,
            second_moment=1.989e-6,
            n_elements=4,
            modes=3,
            omega_s=6.0,
            T_s=1.0,
            **p,
        )

    f = studies.trajectory(
        build,
        lambda s: s.tip_deflection("beam")[:, 1],
        0.5,
        ts=ts,
        solver=solver,
        mode="forward",
    )
    p = arrays(GRAD_P)
    J = jax.jacfwd(f)(p)
    for k in GRAD_P:
        dp = 1e-4 * p[k]
        fd = (
            np.asarray(f(dict(p, **{k: p[k] + dp}))) - np.asarray(f(dict(p, **{k: p[k] - dp})))
        ) / (2 * dp)
        assert np.abs(fd).max() > 0, k
        assert rel_err(J[k], fd) < 1e-5, k


def test_the_reduced_body_on_every_integrator():
    """The stiff spin-up beam (2 elements) on 2 modes, 0.3 s of a 1 s spin-up, through
    generalized-alpha, Kvaerno5 and Tsit5: the same tip motion (the integrators' errors at
    these tolerances, measured below 1e-9 m against a 1e-6 m deflection: bound 2 % of it)."""
    from jflex.solvers import Explicit, Implicit

    model = spin_up_beam(
        length=3.0, area=0.005, second_moment=1.989e-6, n_elements=2, modes=2, omega_s=6.0, T_s=1.0
    )
    ts = np.linspace(0.0, 0.3, 7)
    tips = {}
    for name, solver in (
        ("ga", GeneralizedAlpha(dt=1e-3)),
        ("kvaerno5", Implicit(rtol=1e-8, atol=1e-10)),
        ("tsit5", Explicit(rtol=1e-8, atol=1e-10)),
    ):
        sol = jflex.simulate(model, 0.3, ts=ts, solver=solver)
        tips[name] = np.asarray(sol.tip_deflection("beam")[:, 1])
    scale = np.abs(tips["kvaerno5"]).max()
    assert scale > 1e-7
    for name in ("ga", "tsit5"):
        assert np.abs(tips[name] - tips["kvaerno5"]).max() < 2e-2 * scale, name
