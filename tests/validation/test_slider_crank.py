"""Paper Sec. 4.2: flexible slider-crank (closed loop) against the Exudyn reference.

The reference is a planar geometrically exact beam (128 elements per body); jflex runs the
paper's discretisation (crank 1 element, rod 2) with the FFR beam and foreshortening,
index-3 generalized-alpha (rho_inf 0.8, h = 1 ms). Measured: rod midpoint deflection
within 1.3 % of its peak before the torque cut-off at 0.7 s and 1.9 % over the run (the
remainder: 2 cubic elements for the rod's bending shape plus the FFR approximation; after
0.7 s the reference itself carries an unconverged +-5e-6 m ripple), crank angle within
0.06 % and slider position within 7e-5 m. Convergence: with 4 rod elements the midpoint
error before 0.7 s falls from 1.32 % to 0.44 % of the peak (2 crank elements: 0.43 %, the
stiff crank needs one); the rest is the FFR beam against the reference's exact one.
"""

import numpy as np
import pytest

import jflex

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper_run(reference):
    ref = reference("slider_crank.csv")
    ts = ref["t"]
    model = jflex.examples.slider_crank()
    sol = jflex.simulate(model, 1.2, ts=ts, solver=jflex.solvers.GeneralizedAlpha(dt=1e-3))
    out = {k: np.asarray(v) for k, v in jflex.examples.slider_crank_outputs(sol).items()}
    return sol, out, ref


def test_rod_midpoint_deflection(paper_run):
    _, out, ref = paper_run
    d, r = out["rod_mid_deflection"], ref["rod_mid_deflection"]
    peak = np.abs(r).max()
    assert peak == pytest.approx(1.2211e-3, rel=1e-3)
    before = ref["t"] <= 0.7
    assert np.abs(d - r)[before].max() < 0.02 * peak
    assert np.abs(d - r).max() < 0.03 * peak
    # the extremes of Fig. 8: -7.60e-4 m at 0.231 s and +1.2211e-3 m at 0.862 s
    assert d.min() == pytest.approx(r.min(), rel=0.03)
    assert d.max() == pytest.approx(r.max(), rel=0.03)


def test_crank_angle_and_slider(paper_run):
    _, out, ref = paper_run
    np.testing.assert_allclose(out["crank_angle"], ref["crank_angle"], atol=1e-3 * 3.73)
    np.testing.assert_allclose(out["slider_x"], ref["slider_x"], atol=2e-4)
    assert out["slider_x"].min() == pytest.approx(0.15198, abs=2e-4)


def test_constraints_energy_and_reactions(paper_run):
    """Index 3: the slider stays on its line to round-off. Energy balance: kinetic +
    strain energy equal the work of the torque (trapezoid rule on the 1 ms saves: error
    ~h^2 of a smooth integrand, far below the 1 % allowed, which also covers the
    numerical dissipation of rho_inf = 0.8 in the stiff axial modes). The pivot's reaction
    about its axis is the applied torque (the joint's own generalized force)."""
    sol, out, _ = paper_run
    drift = np.asarray(sol.constraint_drift())
    assert drift[:, 0].max() < 1e-12
    t = np.asarray(sol.ts)
    torque = np.where(t < 0.7, 0.01 * (1 - np.exp(-t / 0.167)), 0.0)
    rate = np.asarray(sol.qd[:, 0])
    power = torque * rate
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])
    E = np.asarray(sol.total_energy())
    assert np.abs(E - E[0] - work).max() < 0.01 * work.max()
    R = np.asarray(sol.joint_reaction("pivot"))
    np.testing.assert_allclose(R[t < 0.699, 5], torque[t < 0.699], rtol=1e-6, atol=1e-12)


def test_more_rod_elements_converge_towards_the_reference(paper_run, reference):
    """Paper discretisation (crank 1, rod 2) against crank 1, rod 4 over 0-0.7 s (before
    the torque cut-off and the reference's ripple): measured 1.32 % and 0.44 % of the
    peak; the test asks for a 2x smaller error and < 0.6 %."""
    _, out, ref = paper_run
    before = ref["t"] <= 0.7 + 1e-12
    ts = ref["t"][before]
    r = ref["rod_mid_deflection"]
    peak = np.abs(r).max()
    err2 = np.abs(out["rod_mid_deflection"][before] - r[before]).max() / peak
    model = jflex.examples.slider_crank(rod_elements=4)
    sol = jflex.simulate(
        model, float(ts[-1]), ts=ts, solver=jflex.solvers.GeneralizedAlpha(dt=1e-3)
    )
    d4 = np.asarray(jflex.examples.slider_crank_outputs(sol)["rod_mid_deflection"])
    err4 = np.abs(d4 - r[before]).max() / peak
    assert err4 < 0.006, err4
    assert err4 < 0.5 * err2, (err2, err4)


def test_index1_and_generalized_alpha_routes_agree():
    """The same model through both routes over the first 30 ms (the index-1 route needs
    ~6000 steps per second of motion here, for the crank's axial modes): Kvaerno5 with
    Baumgarte stabilisation (rtol 1e-6) against index-3 generalized-alpha at h = 0.25 ms.
    Measured: rod midpoint 1.1e-8 m of 5.0e-5 m (2e-4), crank angle 6.8e-7 of 7.1e-4 rad
    (1e-3, generalized-alpha's O(h^2) phase error), slider 3.5e-11 m; both drift < 1e-18."""
    ts = np.linspace(0.0, 0.03, 11)
    model = jflex.examples.slider_crank()
    outs = {}
    for name, solver in [
        ("ga", jflex.solvers.GeneralizedAlpha(dt=2.5e-4)),
        ("index-1", jflex.solvers.Implicit()),
    ]:
        sol = jflex.simulate(model, 0.03, ts=ts, solver=solver)
        assert np.asarray(sol.constraint_drift())[:, 0].max() < 1e-12
        outs[name] = {k: np.asarray(v) for k, v in jflex.examples.slider_crank_outputs(sol).items()}
    a, b = outs["ga"], outs["index-1"]
    d = a["rod_mid_deflection"]
    assert np.abs(d).max() > 4e-5  # the rod is bending
    assert np.abs(d - b["rod_mid_deflection"]).max() < 1e-3 * np.abs(d).max()
    assert np.abs(a["crank_angle"] - b["crank_angle"]).max() < 5e-3 * np.abs(a["crank_angle"]).max()
    assert np.abs(a["slider_x"] - b["slider_x"]).max() < 1e-9


def test_rod_carried_by_two_frames_agrees(paper_run):
    """The rod carried by 2 floating frames (rod_frames=2: two clamped-free pieces from the
    pin instead of one pinned-pinned beam) closes the same loop: where the deflection is
    small (0.4 % of the rod's length) the two descriptions of the rod agree with each
    other far closer than either does with the reference."""
    _, one, ref = paper_run
    model = jflex.examples.slider_crank(rod_frames=2)
    sol = jflex.simulate(model, 1.2, ts=ref["t"], solver=jflex.solvers.GeneralizedAlpha(dt=1e-3))
    assert sol.ok
    two = {k: np.asarray(v) for k, v in jflex.examples.slider_crank_outputs(sol).items()}
    d1, d2, r = one["rod_mid_deflection"], two["rod_mid_deflection"], ref["rod_mid_deflection"]
    peak = np.abs(r).max()
    # measured: 2.1e-4 of the peak between them, 1.9 % from the reference
    assert np.abs(d2 - d1).max() < 1e-3 * peak
    assert np.abs(d2 - d1).max() < 0.1 * np.abs(d1 - r).max()
    assert np.abs(d2 - r).max() < 0.03 * peak
    np.testing.assert_allclose(two["crank_angle"], one["crank_angle"], atol=1e-3 * 3.73)
    np.testing.assert_allclose(two["slider_x"], one["slider_x"], atol=2e-4)


def test_rod_reduced_to_its_lowest_modes_closes_the_loop(paper_run, reference):
    """Issue 20: the connecting rod (4 elements) on its 2 lowest simply supported modes
    (mbs.ModalBody on the pinned-pinned chord frame; one in the plane of the mechanism)
    in the closed loop: its midpoint deflection against the reference over the whole run
    within 3 % of the peak, as the nodal rod (measured: the reduced rod 1.4 % of the peak
    from the nodal 4-element rod, which lacks its static correction modes), and the crank
    angle at the end within 0.06 % as the nodal run."""
    _, out, ref = paper_run
    sol = jflex.simulate(
        jflex.examples.slider_crank(rod_elements=4, rod_modes=2),
        1.2,
        ts=ref["t"],
        solver=jflex.solvers.GeneralizedAlpha(dt=1e-3),
    )
    red = {k: np.asarray(v) for k, v in jflex.examples.slider_crank_outputs(sol).items()}
    r = ref["rod_mid_deflection"]
    assert np.abs(red["rod_mid_deflection"] - r).max() < 0.03 * np.abs(r).max()
    angle = ref["crank_angle"][-1]
    assert abs(red["crank_angle"][-1] - angle) < 6e-4 * abs(angle)
