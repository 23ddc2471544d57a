"""Generalized-alpha (index 3) and the index-1 Baumgarte route on a rigid four-bar: closed-form
kinematics, order of convergence, energy, drift, agreement of routes, gradients."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from loops import coupler_point, four_bar

import jflex
from jflex.mbs import constraints

T1 = 0.5
TS = np.linspace(0.0, T1, 6)
GA = jflex.solvers.GeneralizedAlpha


@pytest.fixture(scope="module")
def model():
    return four_bar()


@pytest.fixture(scope="module")
def y0(model):
    return constraints.assemble_state(model, *model.initial_state(), 0.0)


@pytest.fixture(scope="module")
def reference(model, y0):
    """Index-1 route with Tsit5 at rtol 1e-11: error ~1e-10, far below the
    generalized-alpha errors (~1e-5 at h = 4e-3) it is compared with."""
    solver = jflex.solvers.Explicit(rtol=1e-11, atol=1e-13)
    return jflex.simulate(model, T1, y0=y0, ts=TS, solver=solver)


def _run(model, y0, **kw):
    return jflex.simulate(model, T1, y0=y0, ts=TS, solver=GA(**kw))


def test_index1_route_follows_the_closed_form_kinematics_and_conserves_energy(model, reference):
    """Rocker angle vs the closed-form loop closure for the simulated crank angle; energy
    (no forces do work) constant; Baumgarte keeps the drift at the integration error."""
    theta4 = np.array([coupler_point(float(q[0]))[2] for q in reference.q])
    np.testing.assert_allclose(reference.q[:, 2], theta4, atol=1e-9)
    E = reference.total_energy()
    np.testing.assert_allclose(E, E[0], rtol=1e-9)
    assert float(jnp.max(reference.constraint_drift())) < 1e-9


def test_second_order_convergence_and_closed_form_kinematics(model, y0, reference):
    """Halving h divides the error at t1 by ~4 (second order, rho_inf = 0.8); the
    constraints hold to round-off at every step (index 3), so the kinematics equal the
    closed form to round-off whatever the time error."""
    errors = []
    for h in (4e-3, 2e-3, 1e-3):
        sol = _run(model, y0, rho_inf=0.8, dt=h)
        errors.append(float(jnp.max(jnp.abs(sol.q[-1] - reference.q[-1]))))
        assert float(jnp.max(sol.constraint_drift()[:, 0])) < 1e-13
        theta4 = np.array([coupler_point(float(q[0]))[2] for q in sol.q])
        np.testing.assert_allclose(sol.q[:, 2], theta4, atol=1e-12)
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((rates > 1.8) & (rates < 2.3)), (errors, rates)


def test_energy_without_numerical_damping(model, y0):
    """rho_inf = 1 has no numerical dissipation: the energy error stays O(h^2) small and
    oscillates (2.5e-6 relative at h = 2e-3, a quarter of that at 1e-3); with rho_inf =
    0.5 the same run loses more."""
    drift = []
    for rho, h in ((1.0, 2e-3), (1.0, 1e-3), (0.5, 1e-3)):
        E = _run(model, y0, rho_inf=rho, dt=h).total_energy()
        drift.append(float(jnp.max(jnp.abs(E - E[0])) / E[0]))
    assert drift[0] < 1e-5 and drift[1] < 3e-6
    assert 3.0 < drift[0] / drift[1] < 5.0
    assert drift[2] > drift[1]


def test_adaptive_steps_meet_the_tolerance(model, y0, reference):
    sol = jflex.simulate(
        model, T1, y0=y0, ts=TS, solver=GA(adaptive=True, dt=1e-2, rtol=1e-6, atol=1e-8)
    )
    err = float(jnp.max(jnp.abs(sol.q - reference.q)))
    assert err < 1e-4
    assert int(sol.stats["num_accepted_steps"]) < 500


def test_newton_failure_is_reported_with_time(model, y0):
    """A step of 0.3 s is far too large for this motion: Newton fails; throw=False gives
    the code, throw=True the message with the time. Halving the failed steps, the run needs
    far more steps than its loop holds (its own 2 steps and 64 more), and says so."""
    solver = GA(dt=0.3, newton_max_steps=3, halve_failed_steps=False)
    sol = jflex.simulate(model, T1, y0=y0, ts=TS, solver=solver, throw=False)
    assert int(sol.result) == jflex.RESULTS.newton_failed._value
    with pytest.raises(jflex.SimulationError, match="failed at t = 0 s"):
        jflex.simulate(model, T1, y0=y0, ts=TS, solver=solver)
    with pytest.raises(jflex.SimulationError, match="maximum number .* repeated at half"):
        jflex.simulate(model, T1, y0=y0, ts=TS, solver=GA(dt=0.3, newton_max_steps=3))


def test_failed_fixed_steps_are_halved_and_keep_second_order_accuracy(model, y0, reference):
    """At 50 ms with at most 6 Newton iterations, the step to 0.15 s fails; halving the
    failed steps (and doubling back after 10 accepted ones) the run finishes, and its
    error is that of second order at the steps it took: below C dt^2, where C = err / h^2
    at h = 4 ms and 2 ms (whose ratio, 4.0, shows second order). A run whose Newton never
    fails takes exactly the steps of dt, bit for bit the run without halving."""
    tight = dict(dt=0.05, newton_max_steps=6)
    failed = jflex.simulate(
        model, T1, y0=y0, ts=TS, solver=GA(halve_failed_steps=False, **tight), throw=False
    )
    assert int(failed.result) == jflex.RESULTS.newton_failed._value
    assert float(failed.t_end) == pytest.approx(0.1)
    halved = _run(model, y0, **tight)
    assert int(halved.stats["num_halved_steps"]) >= 1
    assert halved.stats["num_halved_steps"] == halved.stats["num_rejected_steps"]
    assert int(halved.stats["num_accepted_steps"]) > round(T1 / 0.05)
    err = lambda sol: float(jnp.max(jnp.abs(sol.q[-1] - reference.q[-1])))
    e4, e2 = err(_run(model, y0, dt=4e-3)), err(_run(model, y0, dt=2e-3))
    assert 3.5 < e4 / e2 < 4.5
    assert err(halved) < (e4 / 4e-3**2) * 0.05**2
    on = _run(model, y0, dt=4e-3)
    off = _run(model, y0, dt=4e-3, halve_failed_steps=False)
    assert int(on.stats["num_rejected_steps"]) == 0
    np.testing.assert_array_equal(np.asarray(on.q), np.asarray(off.q))
    assert {k: int(v) for k, v in on.stats.items()} == {k: int(v) for k, v in off.stats.items()}


@pytest.mark.parametrize("halved", [False, True], ids=["steps of dt", "halved steps"])
def test_gradient_through_generalized_alpha_matches_finite_differences(model, y0, halved):
    """d(crank angle at t1)/d(coupler mass) by reverse mode through the checkpointed time
    loop (implicit-function-theorem derivative of each Newton solve) against central
    differences of the same discrete map (eps 1e-5: truncation ~1e-10, Newton error
    ~1e-8 / 1e-5 = 1e-3 of nothing: relative error observed 1e-8). With halved steps (50 ms
    and at most 6 Newton iterations, whose failed steps are repeated at half the step),
    the derivative is that of the steps taken, which the +-eps runs also take; Newton
    stops there after fewer, slower-contracting iterations, and its stopping error over
    eps leaves 1e-5 (observed 1.8e-6)."""
    solver = GA(dt=0.05, newton_max_steps=6) if halved else GA(rho_inf=0.8, dt=1e-2)

    def run(scale):
        m = eqx.tree_at(lambda m: m.bodies[2].mass, model, model.bodies[2].mass * scale)
        return jflex.simulate(m, 0.3, y0=y0, ts=np.array([0.0, 0.3]), solver=solver)

    crank_angle = lambda scale: run(scale).q[-1, 0]
    g = jax.grad(crank_angle)(1.0)
    eps = 1e-5
    fd = (crank_angle(1.0 + eps) - crank_angle(1.0 - eps)) / (2 * eps)
    assert abs(float(g - fd)) < (1e-5 if halved else 1e-6) * abs(float(fd)), (g, fd)
    rejected = {int(run(s).stats["num_rejected_steps"]) for s in (1.0 - eps, 1.0, 1.0 + eps)}
    assert (min(rejected) >= 1) if halved else rejected == {0}
    assert len(rejected) == 1


def test_adaptive_step_gradients_are_those_of_the_steps_taken():
    """With adaptive steps, jax.grad (checkpointed loop) of a spin-up's tip equals
    jax.jacfwd (plain loop) to 1e-9 (measured 8e-13, far below the 1e-6 |w| its transposed
    solves verify: the adaptive steps keep Newton's matrix fresh), and is finite: the
    step control is not
    differentiated (its error norm's sqrt at zero, in the h = 0 solve, made the reverse
    gradient NaN). Central differences also move the adaptive grid with the parameter,
    which the derivative leaves out: they agree to 1e-3 (measured 8e-5)."""
    from jflex import studies
    from jflex.examples import spin_up_beam

    build = studies.parametrize(spin_up_beam, n_elements=2, length=3.0, T_s=1.0)
    solver = GA(adaptive=True, dt=0.05, rtol=1e-6, atol=1e-8)
    tip = lambda sol: sol.tip_deflection("beam")[:, 1]
    kw = dict(ts=TS, max_steps=150, solver=solver)
    rev = studies.trajectory(build, tip, T1, **kw)
    fwd = studies.trajectory(build, tip, T1, mode="forward", **kw)
    loss = lambda f: lambda w: jnp.sum(f({"omega_s": w}))
    w = jnp.asarray(0.5)
    g = jax.grad(loss(rev))(w)
    assert np.isfinite(float(g))
    np.testing.assert_allclose(g, jax.jacfwd(loss(fwd))(w), rtol=1e-9)
    eps = 1e-4
    fd = (loss(rev)(w + eps) - loss(rev)(w - eps)) / (2 * eps)
    assert abs(float(g / fd) - 1.0) < 1e-3, (g, fd)


def test_newton_root_matches_exact_newton(model, y0):
    """One step's Newton solve (forward-difference iteration matrix, built one column per
    residual evaluation) reaches the root that Newton with the exact Jacobian (jax.jacfwd)
    finds, to its tolerance (1e-8 (1 + |x|)); the matrix it returns is
    the inverse Jacobian at the start (where it was built) to the difference error, and,
    started from it at the root,
    Newton stops after one residual evaluation at the same root."""
    from jflex.solvers import generalized_alpha as ga

    method = GA(dt=1e-2)
    q, qd = y0
    qdd, lam = constraints.constrained_accelerations(model, q, qd, 0.0)
    h = jnp.asarray(1e-2)
    p = (model, (q, qd, qdd, qdd, lam), h, h)
    F = lambda x: ga._residual(x, p, method)
    exact = jnp.concatenate([qdd, lam])
    for _ in range(10):
        exact = exact - jnp.linalg.solve(jax.jacfwd(F)(exact), F(exact))
    assert float(jnp.max(jnp.abs(F(exact)))) < 1e-9
    x0 = jnp.concatenate([qdd, lam])
    x, Jinv, ok, _, _, _, _ = ga._newton(x0, jnp.full((x0.size,) * 2, jnp.nan), p, method)
    assert bool(ok)
    np.testing.assert_allclose(x, exact, rtol=1e-7, atol=1e-7)
    J0 = jax.jacfwd(F)(x0)
    # forward differences: round-off of the 1/(beta h^2)-scaled constraint rows, ~1e-7
    assert float(jnp.linalg.norm(jnp.linalg.inv(Jinv) - J0) / jnp.linalg.norm(J0)) < 1e-6
    x2, _, ok2, evals, _, _, _ = ga._newton(x, Jinv, p, method)
    assert bool(ok2) and int(evals) == 1
    np.testing.assert_allclose(x2, exact, rtol=1e-7, atol=1e-7)


def test_newton_start_and_matrix_age_change_results_only_within_tolerance():
    """On the flexible spin-up beam over 8 s (800 steps), the same trajectory to the Newton
    tolerance (accelerations to 1e-8 (1 + |x|)) from:
    - Newton's start extrapolated from the last two steps (the default) or the last step's
      accelerations, with the matrix kept as long as it contracts (no age limit): the
      extrapolated start takes fewer residual evaluations (measured 2216 -> 1619: the
      spin-up itself needs about two a step either way, the free vibration after it three
      without extrapolation, where the stale matrix contracts slowly);
    - the matrix rebuilt after at most 100 steps (the default): N + 1 more evaluations per
      rebuild, of which 8 are due in 800 steps less those that fall on a rebuild Newton
      makes anyway (measured 6: 1619 -> 1661, N = 6), and no more than those 8: the age
      restarts at every rebuild (Newton's `built` flag; without it, every step after the
      100th would rebuild).
    Each step tests its own corrections (newton_rate_steps=0): the rate carried from the
    step before would mix its savings into these counts (its own test follows)."""
    model = jflex.examples.spin_up_beam(n_elements=1)
    own = dict(dt=1e-2, newton_rate_steps=0)
    configs = {
        "default": GA(**own),
        "extrapolated": GA(**own, newton_max_age=10**9),
        "last step": GA(**own, newton_max_age=10**9, extrapolate=False),
    }
    runs = {k: jflex.simulate(model, 8.0, n_save=81, solver=s) for k, s in configs.items()}
    for k in ("extrapolated", "last step"):
        np.testing.assert_allclose(runs[k].q, runs["default"].q, rtol=0, atol=1e-7)
    evals = {k: int(r.stats["num_residual_evaluations"]) for k, r in runs.items()}
    assert evals["extrapolated"] < 0.9 * evals["last step"], evals
    N = model.n_coords
    assert evals["default"] >= evals["extrapolated"] + 5 * (N + 1), evals
    assert evals["default"] <= evals["extrapolated"] + 8 * (N + 1), evals
    with pytest.raises(ValueError, match="newton_max_age"):
        GA(newton_max_age=0)


def test_the_rate_from_the_step_before_saves_evaluations_within_tolerance():
    """The same spin-up (800 steps): letting up to k steps in a row stop Newton at the
    first correction by the rate measured before, raised to the power 0.8
    (newton_rate_steps, default 4) saves evaluations (measured 1661 -> 1596 for k = 1,
    1551 for k = 4) and keeps the trajectory of every step testing its own corrections to
    the Newton tolerance (measured 6e-11 m against the 1e-7 that test allows)."""
    model = jflex.examples.spin_up_beam(n_elements=1)
    runs = {
        k: jflex.simulate(model, 8.0, n_save=81, solver=GA(dt=1e-2, newton_rate_steps=k))
        for k in (0, 1, 4)
    }
    evals = {k: int(r.stats["num_residual_evaluations"]) for k, r in runs.items()}
    assert evals[4] < evals[1] < evals[0] and evals[4] < 0.95 * evals[0], evals
    for k in (1, 4):
        np.testing.assert_allclose(runs[k].q, runs[0].q, rtol=0, atol=1e-7)
    assert GA().newton_rate_steps == 4
    with pytest.raises(ValueError, match="newton_rate_steps"):
        GA(newton_rate_steps=-1)


def test_transposed_solve_refines_a_stale_matrix_and_falls_back_to_the_exact_one(monkeypatch):
    """The reverse-mode solve J^T w = b from Newton's stale iteration matrix, with the rest
    of the vjp (here 2 w) at the w it returns: refined until a correction is below rtol |w|
    (100 newton_rtol kept within 1e-10 and 1e-6) when the matrix contracts, in fewer vjps
    than the exact matrix's N. With Jinv = 0.95 J^-1 the error contracts by exactly 0.05 a
    refinement, from 0.05 |w|: after k corrections it is 0.05^(k+1) |w|, and the next
    correction 0.95 times that. The corrections by the x part stop where the error they
    leave, estimated from their rate, is below rtol |w|, and a whole vjp verifies that w:
    at rtol 1e-8 (newton_rtol
    1e-10) after 6 corrections (error 7.8e-10 |w|, its correction 7.4e-10 |w|), 7 vjps;
    at 1e-10, 8; at the default 1e-6, 5 (error 3.1e-7 |w|). J^T built from N vjps and
    solved, and one whole vjp at its w, when the matrix does not contract (the wrong sign:
    it diverges, and after 12 vjps the columns are built) or is missing (NaN, before
    Newton built one), or with derivative_solve "exact"; w = 0, the zeros and no vjp for
    b = 0; batched, each member as alone; in float32, refined to 8 epsilon. A w that the
    whole vjps cannot verify (as if the first loop had stopped on a matrix of the wrong
    sign) is solved exactly once 12 vjps went by, and its rest taken there."""
    from jflex.solvers import generalized_alpha as ga

    rng = np.random.default_rng(3)
    N = 12
    J = jnp.asarray(np.eye(N) * 4.0 + rng.normal(size=(N, N)))
    b = jnp.asarray(rng.normal(size=N))
    exact = np.linalg.solve(np.asarray(J).T, np.asarray(b))
    vjp = lambda v: (J.T @ v, 2.0 * v)  # noqa: E731
    zeros = jnp.zeros(N)
    stale = jnp.linalg.inv(J + 0.02 * jnp.asarray(rng.normal(size=(N, N))))
    tight = GA(newton_rtol=1e-10)
    cases = {  # (Jinv, method, vjps, tolerance on w)
        "stale": (stale, tight, None, 2e-8),
        "contraction 0.05": (0.95 * jnp.linalg.inv(J), tight, 7, 1e-9),
        "contraction 0.05, rtol 1e-10": (0.95 * jnp.linalg.inv(J), GA(newton_rtol=1e-12), 8, 1e-10),
        "contraction 0.05, default tolerance": (0.95 * jnp.linalg.inv(J), GA(), 5, 4e-7),
        "wrong sign": (-stale, tight, ga._REFINE_MAX_STEPS + N + 1, 1e-10),
        "missing": (stale * jnp.nan, tight, N + 1, 1e-10),
        "exact": (stale, GA(derivative_solve="exact"), N + 1, 1e-10),
    }
    for name, (Jinv, method, applications, rtol) in cases.items():
        solve = jax.jit(lambda Ji, bb, m=method: ga._transposed_solve(vjp, Ji, bb, m, zeros))
        w, rest, count = solve(Jinv, b)
        err = np.max(np.abs(w - exact)) / np.max(np.abs(exact))
        assert err < rtol, (name, err)
        np.testing.assert_array_equal(rest, 2.0 * w)
        if applications is None:
            assert 2 <= int(count) < N, (name, int(count))
        else:
            assert int(count) == applications, (name, int(count))
        w0, rest0, count0 = solve(Jinv, jnp.zeros(N))
        assert int(count0) == 0 and not np.any(w0) and not np.any(rest0), name
    # batched: a member that refines, one whose matrix is missing (the exact loop then runs
    # for the whole batch) and one with b = 0, each as its unbatched solve
    members = (stale, stale * jnp.nan, stale)
    rhs = jnp.stack([b, b, jnp.zeros(N)])
    batched = jax.jit(jax.vmap(lambda Ji, bb: ga._transposed_solve(vjp, Ji, bb, tight, zeros)))
    wb, rb, cb = batched(jnp.stack(members), rhs)
    for k in range(3):
        w1, r1, c1 = ga._transposed_solve(vjp, members[k], rhs[k], tight, zeros)
        np.testing.assert_allclose(wb[k], w1, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(rb[k], r1, rtol=1e-12, atol=1e-15)
        assert int(cb[k]) == int(c1), k
    # float32: refined to 8 epsilon (1e-6 is ~8 of its epsilon), not run to the fallback
    J32 = J.astype(jnp.float32)
    w32, _, c32 = ga._transposed_solve(
        lambda v: (J32.T @ v, v),
        stale.astype(jnp.float32),
        b.astype(jnp.float32),
        GA(),
        jnp.zeros(N, jnp.float32),
    )
    assert w32.dtype == jnp.float32 and int(c32) < ga._REFINE_MAX_STEPS, int(c32)
    assert np.max(np.abs(w32 - exact)) / np.max(np.abs(exact)) < 1e-5
    # unverifiable: the first loop "stops" after one correction on the wrong-sign matrix
    monkeypatch.setattr(
        ga, "_corrected", lambda vjp, Jinv, b, zero, rtol: (b @ Jinv, 1, jnp.asarray(False))
    )
    w_bad, rest_bad, count_bad = ga._transposed_solve(vjp, -stale, b, tight, zeros)
    np.testing.assert_allclose(w_bad, exact, rtol=1e-10)
    np.testing.assert_array_equal(rest_bad, 2.0 * w_bad)
    assert int(count_bad) == ga._REFINE_MAX_STEPS + N + 1, int(count_bad)


def test_refined_derivative_solves_agree_with_the_exact_jacobian():
    """jax.grad (checkpointed loop) of the tip deflection of the flexible spin-up beam
    (2 elements, 150 steps) with respect to E, rho and the final hub rate, with the
    transposed solves refined from Newton's matrix (the default) and with the exact
    transposed Jacobian (built from N vjps), against jax.jacfwd (plain loop, exact
    Jacobian); and vmapped over two parameter sets (batched refinement) against the
    unbatched gradients. The refinement verifies each step's w to 1e-6 |w| (100
    newton_rtol), and the test allows half that in the gradient, 5e-7 relative (measured
    4.5e-8 refined); the exact and batched ones agree to 1e-12 (measured 5.2e-15,
    2.3e-14)."""
    model = jflex.examples.spin_up_beam(n_elements=2)
    sec = lambda m: m.bodies[1].beam.sections[0]

    def tip(p, mode="reverse", **kw):
        m = eqx.tree_at(lambda m: (sec(m).E, sec(m).rho), model, (p[0] * 7e10, p[1] * 3000.0))
        m = eqx.tree_at(lambda m: m.joints[0].driver.omega_s, m, p[2] * 6.0)
        sol = jflex.simulate(m, 1.5, n_save=4, solver=GA(dt=1e-2, **kw), mode=mode)
        return jnp.sum(sol.tip_deflection("beam")[:, 1])

    p = jnp.ones(3)
    p2 = jnp.stack([p, jnp.asarray([1.2, 0.9, 1.1])])
    ref = jax.jit(jax.jacfwd(lambda p: tip(p, mode="forward")))
    grad = {
        h: jax.jit(jax.grad(lambda p, h=h: tip(p, derivative_solve=h)))
        for h in ("refined", "exact")
    }
    got = {how: (g(p), ref(p)) for how, g in grad.items()}
    # batched: each member as the unbatched refined gradient at its parameters
    got["vmap"] = (jax.vmap(grad["refined"])(p2), jnp.stack([grad["refined"](x) for x in p2]))
    errs = {k: float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b))) for k, (a, b) in got.items()}
    assert errs["refined"] < 5e-7 and errs["exact"] < 1e-12 and errs["vmap"] < 1e-12, errs


@pytest.mark.parametrize(
    "case",
    ["four-bar, closed loop", "spin-up, saves off the grid", "hub and arm, driver jump"],
)
def test_fixed_step_count_is_the_loops_iteration_count(case):
    """A fixed-step run's loop is sized by `fixed_step_iterations` (a float64 replay of the
    time grid, before the run): the count equals the steps the run takes plus its h = 0
    solves, for save times on and off the step grid (steps split to end on them), a closed
    loop (its h = 0 solve at the start) and a driver jump (an impulsive restart and an h = 0 solve after
    it); and a run given exactly that budget completes."""
    import sys
    from pathlib import Path

    from jflex.solvers import generalized_alpha as ga

    sys.path.insert(0, str(Path(__file__).parents[1] / "mbs"))
    from mbs_models import T_JUMP, hub_and_arm

    if case.startswith("four-bar"):
        model, t1, ts, dt = four_bar(), 0.5, TS, 4e-3
        y0 = constraints.assemble_state(model, *model.initial_state(), 0.0)
    elif case.startswith("spin-up"):
        model, t1, dt = jflex.examples.spin_up_beam(n_elements=1), 0.7, 0.03
        ts, y0 = np.array([0.0, 0.05, 0.1, 0.101, 0.33, 0.7]), model.initial_state()
    else:
        model, t1, ts, dt = hub_and_arm(), 0.5, np.linspace(0.0, 0.5, 4), 0.01
        y0 = model.initial_state()
    jumps = [t for t in model.jump_times() if 0.0 < t < t1]
    assert bool(jumps) == case.endswith("jump") and (not jumps or jumps[0] == T_JUMP)
    open_tree = model.n_constraints == 0
    known = ga.fixed_step_iterations(GA(dt=dt), 0.0, t1, ts, jumps, open_tree)
    sol = jflex.simulate(model, t1, y0=y0, ts=ts, solver=GA(dt=dt), max_steps=known)
    assert int(sol.result) == 0, sol.failure_message()
    h0_solves = 1 + len(jumps)  # consistent accelerations, closed loops included
    assert known == int(sol.stats["num_steps"]) + h0_solves
    # saves off the grid and jumps split steps; the four-bar's saves are on it
    split = int(sol.stats["num_steps"]) - round(t1 / dt)
    assert split == 0 if case.startswith("four-bar") else split > 0
    # not known before the run: adaptive steps, a traced step
    assert ga.fixed_step_iterations(GA(dt=dt, adaptive=True), 0.0, t1, ts, [], True) is None
    traced = jax.jit(lambda h: ga.fixed_step_iterations(GA(dt=h), 0.0, t1, ts, [], True) or 0)
    assert int(traced(dt)) == 0


def test_nearby_step_sizes_and_end_times_share_a_compilation():
    """The loop size a fixed-step run takes (its step count + 2, + 64 for halved steps,
    rounded up to one of 8 sizes per octave) is static: runs whose counts round to the
    same size reuse one compiled program; a count in another size compiles anew."""
    import importlib

    compiled = importlib.import_module("jflex.solvers.generalized_alpha")._integrate_jit._cached
    model = jflex.examples.spin_up_beam(n_elements=1)
    # iterations + 2 + 64 for halved steps, rounded up
    jflex.simulate(model, 0.7, n_save=3, solver=GA(dt=0.03))  # 25 + 66 -> 96
    n = compiled._cache_size()
    jflex.simulate(model, 0.69, n_save=3, solver=GA(dt=0.031))  # 24 + 66 -> 96
    assert compiled._cache_size() == n
    jflex.simulate(model, 1.4, n_save=3, solver=GA(dt=0.03))  # 49 + 66 -> 120
    assert compiled._cache_size() == n + 1


def test_repeated_and_off_grid_save_times(model, y0):
    """Save times repeated, off the step grid and at the start: each row is the state at
    its time (the loop carries the index of its next save time and next stop): repeated
    times give equal rows, the rows equal those of the run with each time once, and the
    off-grid time is a stop of the steps, within generalized-alpha's error of the index-1
    route at 1e-11 (measured 2.2e-6 at h = 4e-3; a row one step off would be ~1e-2 away)."""
    ts = np.asarray([0.0, 0.0, 0.1, 0.1, 0.137, 0.25, 0.25, 0.25, T1])
    run = lambda t: jflex.simulate(model, T1, y0=y0, ts=t, solver=GA(dt=4e-3))
    rep, once = run(ts), run(np.unique(ts))
    q_rep, q_once = np.asarray(rep.q), np.asarray(once.q)
    index = np.searchsorted(np.unique(ts), ts)
    for i in range(1, len(ts)):  # a repeated time's rows are copies of one saved state
        if ts[i] == ts[i - 1]:
            np.testing.assert_array_equal(q_rep[i], q_rep[i - 1])
    # the same steps in two programs (which XLA may fuse differently): by round-off
    np.testing.assert_allclose(q_rep, q_once[index], rtol=0, atol=1e-13)
    ref = jflex.simulate(
        model, T1, y0=y0, ts=np.unique(ts), solver=jflex.solvers.Explicit(rtol=1e-11, atol=1e-13)
    )
    np.testing.assert_allclose(q_once, np.asarray(ref.q), atol=1e-5)
    assert np.max(np.abs(q_once[3] - q_once[2])) > 1e-3  # the state moved between them
    assert int(rep.stats["num_steps"]) == int(once.stats["num_steps"])
