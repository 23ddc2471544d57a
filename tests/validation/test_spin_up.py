"""Paper Sec. 4.1: planar spin-up beam against the geometrically exact Exudyn reference.

The FFR beam with the foreshortening term is a second-order approximation of the exact
beam, so it is expected to sit a little above the reference peak (design.md Sec. 8 measured
0.36 % with a prototype); the tolerances below are the issue's: peak within 0.5 %, RMSE over
0-20 s below 1 % of the peak. The cases run on the examples' default integrator, as
`jflex run` does (generalized-alpha, h 0.01 s; issue 17: where a default changes, the
validation runs on the new one); the Kvaerno5 route is checked against its own earlier
trajectory below.
"""

import numpy as np
import pytest
from helpers import run_bound_jit

import jflex
from jflex._results import result_message
from jflex.runner.settings import example_step, make_solver

pytestmark = pytest.mark.slow


def _run(example, solver=None, run_bound=False, **params):
    """The example's outputs over 0-20 s with `solver` (default: the example's own).
    `run_bound`: compiled at XLA's default (`run_bound_jit`) instead of the suite's -O0,
    for the runs whose steps cost more than their compile (measured, compile included:
    50 elements 44.7 -> 15.6 s, Kvaerno5 on 5 elements 81.2 -> 46.1 s)."""
    ex = jflex.examples.get_example(example)
    if solver is None:
        solver = make_solver(ex.solver, step=example_step(ex, ex.solver))
    model = ex.build(**params)

    def outputs():
        ts = np.linspace(0.0, 20.0, 2001)
        sol = jflex.simulate(model, 20.0, ts=ts, solver=solver, throw=not run_bound)
        return sol.result, ex.outputs(sol)

    result, out = (run_bound_jit(outputs) if run_bound else outputs)()
    assert int(result) == 0, result_message(result)
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def flexible_runs():
    return {n: _run("spin-up", n_elements=n) for n in (1, 2, 5, 10)}


def test_flexible_nonlinear_matches_reference(flexible_runs, reference):
    ref = reference("spinup_flexible.csv")
    out = flexible_runs[5]
    np.testing.assert_allclose(out["t"], ref["t"], atol=1e-12)
    peak, ref_peak = out["tip_transverse"].min(), ref["tip_transverse"].min()
    assert ref_peak == pytest.approx(-0.57379, abs=1e-5)
    assert abs(peak - ref_peak) / abs(ref_peak) < 5e-3
    rmse = np.sqrt(np.mean((out["tip_transverse"] - ref["tip_transverse"]) ** 2))
    assert rmse < 0.01 * abs(ref_peak)
    # the axial tip motion is the foreshortening (minimum -1.882e-2 m at 6.74 s)
    assert out["tip_axial"].min() == pytest.approx(ref["tip_axial"].min(), rel=0.02)


def test_four_frames_meet_the_reference_peak(flexible_runs, reference):
    """The beam carried by 4 floating frames (8 elements, FlexibleBody(frames=4)): the
    single frame's peak error -0.37 % falls to -0.018 % (issue 19's goal: within 0.1 %),
    and the whole run's RMSE with it (0.15 % -> 0.008 % of the peak)."""
    ref = reference("spinup_flexible.csv")["tip_transverse"]
    ref_peak = ref.min()
    one, four = flexible_runs[5], _run("spin-up", n_elements=8, frames=4)
    assert abs(four["tip_transverse"].min() - ref_peak) < 1e-3 * abs(ref_peak)
    rmse = lambda o: np.sqrt(np.mean((o["tip_transverse"] - ref) ** 2))
    assert rmse(four) < 0.5 * rmse(one)


# tip_transverse [m] of 5 elements at t = 2, 5, 6.76, 10, 15, 20 s computed by the code
# before the beam's body terms were summed element by element (jflex.fem.structured; before:
# sums over the mass points with the dense point Jacobian). Same physics, same integrator
# settings (Kvaerno5).
BEFORE_STRUCTURED = [
    -0.102380304146748,
    -0.46935476459211634,
    -0.5758794877190412,
    -0.3637461057020235,
    0.0016680889502600068,
    0.00047106597647180695,
]


def test_trajectories_unchanged_by_structured_body_terms():
    """Kvaerno5 (rtol 1e-6, jflex.simulate's default for beams), 5 elements: the body terms
    agree with the old ones to 1e-14 (tests/fem/test_beam_structured.py). The adaptive
    step-size controller amplifies round-off: the step sizes follow error estimates that
    are small differences, and with 1 element one step decision flipped (352 steps instead
    of 356). Measured at these times: at most 3.7e-8 m (1 element), 8.5e-10 m (10
    elements), 3e-11 m (2 and 5); over the whole history at most 1.8e-7 m, below the step
    tolerance (rtol 1e-6 of ~0.57 m). 1e-7 m bounds it. (One element count: the others ran
    the same code and cost a Kvaerno5 compilation and run each.)"""
    idx = [200, 500, 676, 1000, 1500, 2000]
    out = _run("spin-up", jflex.solvers.Implicit(), run_bound=True, n_elements=5)
    np.testing.assert_allclose(out["tip_transverse"][idx], BEFORE_STRUCTURED, rtol=0, atol=1e-7)


def test_flexible_converges_with_elements(flexible_runs, reference):
    ref = reference("spinup_flexible.csv")
    peaks = {n: out["tip_transverse"].min() for n, out in flexible_runs.items()}
    # successive refinements change the peak less and less; 5 -> 10 below 0.05 %
    d12, d25, d510 = (abs(peaks[a] - peaks[b]) for a, b in ((1, 2), (2, 5), (5, 10)))
    assert d510 < d25 < d12 or d510 < 1e-5
    assert d510 / abs(peaks[10]) < 5e-4
    # every element count is already within 0.5 % of the reference peak (paper: 1-2 enough)
    for n, p in peaks.items():
        assert abs(p - ref["tip_transverse"].min()) / abs(ref["tip_transverse"].min()) < 5e-3, n


def test_stiff_both_formulations(reference):
    """Stiff beam (paper Fig. 5): both formulations agree with the reference.

    The linear formulation leaves out the centrifugal stiffening; at the time of the peak
    (7.5 s, hub rate ~2.9 rad/s against a first bending frequency of 37.6 rad/s) that is a
    stiffness deficit of about (2.9 / 37.6)^2 * 1.19 = 0.7 %, so its peak is ~0.8 % larger
    (measured 0.79 %). The nonlinear one is within 0.5 %.
    """
    ref = reference("spinup_stiff.csv")
    ref_peak = ref["tip_transverse"].min()
    assert ref_peak == pytest.approx(-1.9176e-3, rel=1e-3)
    errors = {}
    for formulation, tol in (("nonlinear", 5e-3), ("linear", 1e-2)):
        out = _run("spin-up-stiff", n_elements=2, formulation=formulation)
        peak = out["tip_transverse"].min()
        errors[formulation] = abs(peak - ref_peak) / abs(ref_peak)
        assert errors[formulation] < tol, formulation
        rmse = np.sqrt(np.mean((out["tip_transverse"] - ref["tip_transverse"]) ** 2))
        assert rmse < 0.01 * abs(ref_peak), formulation
    # the missing stiffening is visible and has the right sign: linear deflects more
    assert errors["linear"] > errors["nonlinear"]


def test_flexible_linear_fails_at_about_4s():
    with pytest.raises(jflex.SimulationError, match=r"at t = 4\.\d+ s.*stiffening") as err:
        _run("spin-up", formulation="linear", n_elements=5)
    assert "nonlinear" in str(err.value)


def test_fifty_elements_reduced_to_six_modes(reference):
    """Issue 20: the 50-element beam on its 6 lowest normal modes (jflex.mbs.ModalBody with
    the projected foreshortening; 3 of them in the plane of the spin) against the nodal
    50-element beam: peak within 0.5 % (issue 20's goal; measured 0.008 %, asserted
    0.05 %), RMSE over 0-20 s below 0.05 % of the peak (measured 0.012 %). The reduced body has no axial mode, so its axial tip motion lacks the
    centrifugal stretch (measured 0.5 % more shortening): within 2 %."""
    nodal = _run("spin-up", run_bound=True, n_elements=50)
    reduced = _run("spin-up", run_bound=True, n_elements=50, modes=6)
    peak, peak_r = nodal["tip_transverse"].min(), reduced["tip_transverse"].min()
    assert abs(peak_r - peak) < 5e-4 * abs(peak)
    rmse = np.sqrt(np.mean((reduced["tip_transverse"] - nodal["tip_transverse"]) ** 2))
    assert rmse < 5e-4 * abs(peak)
    assert reduced["tip_axial"].min() == pytest.approx(nodal["tip_axial"].min(), rel=0.02)
    ref_peak = reference("spinup_flexible.csv")["tip_transverse"].min()
    assert abs(peak_r - ref_peak) < 5e-3 * abs(ref_peak)  # the paper's tolerance still holds
