"""Paper Sec. 4.3: spatial manipulator against the geometrically exact Exudyn reference.

The tip deflects by up to 23 % of L, far outside the FFR beam's small-deformation range: the
foreshortening term captures the inertial (tip-mass) softening of large swings but not the
hardening of the exact beam's curvature, so the FFR swing between 1 s and 2 s has a period
about 1.4 % longer than the reference's (0.325 s vs 0.3205 s), and the phase error grows
with time. Where the FFR assumptions hold (small swings), the same model reproduces the
analytic period of a cantilever with a tip mass (test below). The tolerances are what the
FFR beam honestly reaches, measured with 1, 2 and 4 elements (all agree with each other).
"""

import numpy as np
import pytest
from helpers import run_bound_jit
from scipy.optimize import brentq

import jflex
from jflex._results import result_message

pytestmark = pytest.mark.slow

COLS = ("tip_y_b", "tip_z_b", "tip_x_b_shortening", "tip_magnitude")
# 1 ms generalized-alpha steps (the example's default): the tolerances below were first
# measured with Kvaerno5 (rtol 1e-5); over 0-3 s both are 0.28 m from the reference at
# worst (0.283 m Kvaerno5, 0.286 m here; benchmarks/bench_dae.py)
SOLVER = jflex.solvers.GeneralizedAlpha(dt=1e-3)


def _run(n_elements, t1=3.0, run_bound=False, **params):
    """The example's outputs over 0-t1 from its static equilibrium. `run_bound`: compiled
    at XLA's default (`run_bound_jit`): the 3000 steps of several frames then take half
    the time they take at the suite's -O0 (4 frames: 66 -> 32 s, compile included); one
    frame's run is short, and its compile at XLA's default costs more than that saves."""
    ex = jflex.examples.get_example("spatial-manipulator")
    model = ex.build(n_elements=n_elements, **params)
    y0 = ex.initial_state(model)
    ts = np.linspace(0.0, t1, int(round(t1 * 1000)) + 1)

    def outputs():
        sol = jflex.simulate(model, t1, ts=ts, y0=y0, solver=SOLVER, throw=False)
        return sol.result, ex.outputs(sol)

    result, out = (run_bound_jit(outputs) if run_bound else outputs)()
    assert int(result) == 0, result_message(result)
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def runs():
    return {n: _run(n) for n in (1, 2, 4)}


def _rmse(a, b, mask=slice(None)):
    return float(np.sqrt(np.mean((a[mask] - b[mask]) ** 2)))


def test_static_sag(runs, reference):
    ref = reference("spatial_manipulator.csv")
    for n, out in runs.items():
        # the run starts from static equilibrium: tip sag -0.0297348 m
        assert out["tip_y_b"][0] == pytest.approx(ref["tip_y_b"][0], rel=1e-3), n
        # at rest until t = 1 s
        assert np.max(np.abs(out["tip_y_b"][:1000] - ref["tip_y_b"][0])) < 1e-4, n


def test_against_reference(runs, reference):
    ref = reference("spatial_manipulator.csv")
    t = ref["t"]
    first_swing = (t >= 1.0) & (t <= 1.3)
    for n, out in runs.items():
        np.testing.assert_allclose(out["t"], t, atol=1e-12)
        # the impulsive start at 1 s: first swing within 2.5 cm (4 % of the 0.6 m swing)
        assert _rmse(out["tip_magnitude"], ref["tip_magnitude"], first_swing) < 0.025, n
        # peak |d| 0.6983 m at 2.845 s in the reference; the FFR peak within 6 %
        assert out["tip_magnitude"].max() == pytest.approx(ref["tip_magnitude"].max(), rel=0.06)
        # whole run: the phase error of the 1.4 % longer period dominates
        assert _rmse(out["tip_magnitude"], ref["tip_magnitude"]) < 0.12, n


def test_element_convergence(runs, reference):
    ref = reference("spatial_manipulator.csv")
    to_ref = _rmse(runs[4]["tip_magnitude"], ref["tip_magnitude"])
    for n in (1, 2):
        # refinement changes the answer far less than the FFR-vs-exact difference: the
        # remainder is the beam theory, not the discretisation (paper: 1 element converges)
        assert _rmse(runs[n]["tip_magnitude"], runs[4]["tip_magnitude"]) < 0.2 * to_ref


def test_several_frames_converge_to_the_exact_beam(runs, reference):
    """A beam carried by k floating frames (FlexibleBody(frames=k), k elements): the error
    of the single frame goes with k (issue 19's goals: RMSE of |d| <= 2 % of the reference
    peak and the peak within 1 % at the chosen k = 4; measured 13.1 %, 2.1 %, 0.15 % RMSE
    and +4.4 %, +0.9 %, +0.2 % peak for k = 1, 2, 4)."""
    ref = reference("spatial_manipulator.csv")["tip_magnitude"]
    peak = ref.max()
    out = {1: runs[2], 2: _run(2, frames=2, run_bound=True), 4: _run(4, frames=4, run_bound=True)}
    rmse = {k: _rmse(o["tip_magnitude"], ref) / peak for k, o in out.items()}
    assert rmse[1] > rmse[2] > rmse[4], rmse
    assert rmse[4] < 0.02
    assert out[4]["tip_magnitude"].max() == pytest.approx(peak, rel=0.01)
    # the static sag is the same beam's, for any number of frames
    for k, o in out.items():
        assert o["tip_y_b"][0] == pytest.approx(runs[2]["tip_y_b"][0], rel=1e-3), k


def test_small_swings_have_the_analytic_period():
    """With a slow hub (1/20 of the rate) the swing is ~1 % of L: linear theory holds."""
    out = _run(1, t1=2.0, omega_theta=np.pi / 20, omega_beta=0.0, gravity=0.0)
    t, z = out["t"], out["tip_z_b"]
    mask = t > 1.05
    # period from the zero crossings of z about its mean (linear interpolation)
    zc = z[mask] - z[mask].mean()
    tc = t[mask]
    i = np.nonzero(np.sign(zc[1:]) != np.sign(zc[:-1]))[0]
    crossings = tc[i] - zc[i] * (tc[i + 1] - tc[i]) / (zc[i + 1] - zc[i])
    period = 2.0 * np.mean(np.diff(crossings))
    # Euler-Bernoulli cantilever with tip mass ratio 30 kg / 45 kg
    ratio, L, EI, rhoA = 30.0 / 45.0, 3.0, 7e10 * 1.989e-6, 3000.0 * 0.005
    f = lambda b: (
        1 + np.cos(b) * np.cosh(b) + ratio * b * (np.cos(b) * np.sinh(b) - np.sin(b) * np.cosh(b))
    )
    beta = brentq(f, 0.5, 1.8)
    analytic = 2 * np.pi / ((beta / L) ** 2 * np.sqrt(EI / rhoA))  # 0.3222 s
    # 1 element and the slow spin (+0.3 % stiffening) leave about 0.5 %
    assert period == pytest.approx(analytic, rel=0.01)


def test_impulsive_start_of_four_frames_on_eight_elements(reference):
    """The hub's impulsive start at 1 s rings the beam's highest modes: with 4 frames on 8
    elements the first steps' accelerations reach ~1e5 and change by as much per 1 ms step,
    and Newton's chord iterations (the matrix of the step before) diverged at t = 1.011 s.
    Newton now drops a reused matrix's correction that does not shrink (and rebuilds the
    matrix at the iterate). The run starts at rest in the static sag at 0.995 s (nothing
    moves before 1 s) and passes the start; its tip stays within 1 % of the reference's
    peak over these 30 ms."""
    ex = jflex.examples.get_example("spatial-manipulator")
    model = ex.build(n_elements=8, frames=4)
    ts = np.linspace(0.995, 1.025, 31)
    sol = jflex.simulate(model, 1.025, t0=0.995, ts=ts, y0=ex.initial_state(model), solver=SOLVER)
    mag = np.asarray(ex.outputs(sol)["tip_magnitude"])
    data = reference("spatial_manipulator.csv")
    ref = np.interp(ts, data["t"], data["tip_magnitude"])
    peak = np.max(np.abs(data["tip_magnitude"]))
    assert np.max(np.abs(mag - ref)) < 0.01 * peak
