"""The integrator interface: every solver is a final AbstractIntegrator; a new integrator
defined here runs through `jflex.simulate` unchanged; one differentiation `mode` for every
integrator; options an integrator cannot honour raise; generalized-alpha's progress."""

from __future__ import annotations

import importlib
import inspect

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jflex
from jflex import mbs
from jflex._results import RESULTS
from jflex.mbs import assemble
from jflex.solvers import SOLVERS, AbstractIntegrator, Integration

GA = jflex.solvers.GeneralizedAlpha


def pendulum(q0=0.5):
    """A rigid pendulum (1 kg point mass on a 1 m arm), released at angle q0 [rad]."""
    bob = mbs.RigidBody("bob", 1.0, com=(0.0, -1.0, 0.0))
    pin = mbs.Revolute("pin", "ground", "bob", q0=q0)
    return jflex.Model([bob], [pin], gravity=(0.0, -9.81, 0.0))


def _concrete_overrides(cls):
    """(name, base) of each concrete method of a base class that `cls` or a class between
    them defines again (equinox's abstract-or-final rule forbids it)."""
    mro = [c for c in cls.__mro__ if issubclass(c, AbstractIntegrator)]
    out = []
    for i, base in enumerate(mro):
        for name, v in vars(base).items():
            if name.startswith("__") or not callable(v) or getattr(v, "__isabstractmethod__", 0):
                continue
            out += [(name, base.__name__) for c in mro[:i] if name in vars(c)]
    return out


@pytest.mark.parametrize("name", list(SOLVERS))
def test_every_solver_is_a_final_integrator(name):
    cls = SOLVERS[name]
    assert issubclass(cls, AbstractIntegrator)
    assert not inspect.isabstract(cls) and not cls.__name__.startswith("Abstract")
    assert _concrete_overrides(cls) == []
    solver = cls()
    assert solver.checkpoints is None  # every integrator has the option
    assert isinstance(solver.memory(4, 0, 100), list)
    assert isinstance(solver.step_budget(0.0, 1.0, np.linspace(0, 1, 3), [], True, 100), int)
    assert inspect.isabstract(jflex.solvers.AbstractODESolver)


class Euler(AbstractIntegrator):
    """Fixed-step explicit Euler for open trees (no driver jumps), saving at the step
    nearest each save time: a new integrator, as a user would write it."""

    dt: float = 1e-3
    checkpoints: int | None = eqx.field(static=True, default=None)

    def step_budget(self, t0, t1, ts, jumps, open_tree, max_steps):
        return max_steps

    def memory(self, n, m, max_steps, mode="reverse"):
        return []

    def program(self, model, y0, ts, bounds, *, max_steps, limits, mode="reverse", **kw):
        assert bounds.shape == (2,), "no driver jumps"
        n_steps = int(round(float(bounds[1] - bounds[0]) / self.dt))
        return _euler, (model, y0, ts, bounds[0], self.dt, n_steps)


@eqx.filter_jit
def _euler(model, y0, ts, t0, dt, n_steps):
    n = model.n_coords

    def step(y, k):
        q, qd = y[:n], y[n:]
        y = y + dt * jnp.concatenate([qd, assemble.accelerations(model, q, qd, t0 + k * dt)])
        return y, y

    y_end, traj = jax.lax.scan(step, y0, jnp.arange(n_steps))
    traj = jnp.concatenate([y0[None], traj])
    ys = traj[jnp.round((ts - t0) / dt).astype(int)]
    steps = jnp.asarray(n_steps)
    stats = dict(num_steps=steps, num_accepted_steps=steps, num_rejected_steps=0 * steps)
    ok = jnp.asarray(RESULTS.successful._value, dtype=jnp.int32)
    return Integration(ys, y_end, ok, t0 + n_steps * dt, stats)


def test_a_new_integrator_runs_through_simulate():
    """Euler through `simulate` matches Explicit (Tsit5 at rtol 1e-10) to first order:
    halving the step halves the error."""
    model, ts = pendulum(), np.linspace(0.0, 1.0, 11)
    ref = jflex.simulate(model, 1.0, ts=ts, solver=jflex.solvers.Explicit(rtol=1e-10, atol=1e-12))
    err = {}
    for dt in (2e-3, 1e-3):
        sol = jflex.simulate(model, 1.0, ts=ts, solver=Euler(dt=dt))
        assert sol.ok and sol.q.shape == (11, 1)
        err[dt] = float(jnp.max(jnp.abs(sol.q - ref.q)))
    assert err[1e-3] < 2e-2
    assert 1.8 < err[2e-3] / err[1e-3] < 2.2, err


SOLVERS_BY_MODE = {
    "implicit": jflex.solvers.Implicit(rtol=1e-8, atol=1e-10),
    "generalized-alpha": GA(dt=1e-2),
}


@pytest.mark.parametrize("name", list(SOLVERS_BY_MODE))
def test_forward_and_reverse_mode_agree(name):
    """d(angle at t1)/d(initial angle, rate) by jax.jacfwd (mode "forward") and jax.grad
    (mode "reverse"): both differentiate the same steps, so they agree to 1e-9 (measured
    7e-12 for generalized-alpha, far below the 1e-6 |w| its transposed solves verify)."""
    solver = SOLVERS_BY_MODE[name]

    def angle(y0, mode):
        y = (y0[:1], y0[1:])
        sol = jflex.simulate(pendulum(), 0.3, y0=y, n_save=2, solver=solver, mode=mode)
        return sol.q[-1, 0]

    y0 = jnp.asarray([0.5, 0.2])
    fwd = jax.jit(jax.jacfwd(lambda y: angle(y, "forward")))(y0)
    rev = jax.jit(jax.grad(lambda y: angle(y, "reverse")))(y0)
    np.testing.assert_allclose(fwd, rev, rtol=1e-9, atol=1e-12)
    assert float(jnp.abs(fwd[0])) > 0.5  # a real derivative


@pytest.mark.parametrize(
    "solver, kw, match",
    [
        (GA(), dict(dt0=1e-3), r"GeneralizedAlpha: dt0 is not an option"),
        (GA(), dict(adjoint=diffrax.ForwardMode()), r"GeneralizedAlpha: a diffrax adjoint"),
        (
            jflex.solvers.Explicit(),
            dict(mode="forward", adjoint=diffrax.ForwardMode()),
            r"Explicit: give either mode='forward' or a diffrax adjoint",
        ),
        (GA(), dict(mode="sideways"), r"simulate: mode must be 'reverse' or 'forward'"),
        (None, dict(mode=None), r"simulate: mode must be 'reverse' or 'forward', got None"),
        ("tsit5", {}, r"simulate: solver must be jflex.solvers.Implicit, Explicit or Gen"),
    ],
)
def test_options_an_integrator_cannot_honour_raise(solver, kw, match, monkeypatch):
    """... before anything compiles (the compiled routes are replaced by a function that
    fails the test if it is reached)."""

    def reached(*a, **k):
        raise AssertionError("the integrator was reached")

    monkeypatch.setattr(
        importlib.import_module("jflex.solvers.diffrax_route"), "_integrate", reached
    )
    monkeypatch.setattr(jflex.solvers.generalized_alpha, "_integrate_jit", reached)
    with pytest.raises(ValueError, match=match):
        jflex.simulate(pendulum(), 0.1, solver=solver, **kw)


def test_trajectory_forwards_mode_and_checkpoints():
    """`studies.trajectory` sets `checkpoints` on the solver (also the default one) and
    runs in `mode`: reverse mode with 2 checkpoints agrees with forward mode."""
    from jflex import studies

    build = lambda p: pendulum(q0=p)
    out = lambda s: s.q[-1, 0]
    rev = jax.grad(studies.trajectory(build, out, 0.2, n_save=2, checkpoints=2))(0.5)
    fwd = jax.jacfwd(studies.trajectory(build, out, 0.2, n_save=2, mode="forward"))(0.5)
    np.testing.assert_allclose(fwd, rev, rtol=1e-9)
    with pytest.raises(ValueError, match="Explicit: checkpoints must be an int >= 1"):
        studies.trajectory(build, out, 0.2, checkpoints=0)(0.5)


def test_generalized_alpha_progress(capsys):
    """progress=True prints the simulated time reached (at most ~100 lines, the last at
    t1), also inside the checkpointed loop under jax.grad; the results are those without
    it, and without it no host callback is compiled in."""
    model, solver = pendulum(), GA(dt=2e-3)
    run = lambda progress: jflex.simulate(model, 1.0, n_save=5, solver=solver, progress=progress)
    plain = run(False)
    assert capsys.readouterr().err == ""
    shown = run(True)
    lines = capsys.readouterr().err.strip().splitlines()
    assert 50 <= len(lines) <= 101, lines
    assert lines[-1] == "generalized-alpha: t = 1 s of 1 s (100 %)", lines[-1]
    assert "generalized-alpha: t = 0.5 s of 1 s (50 %)" in lines
    # the same steps; the two programs may differ in XLA's fusions, so by round-off
    # (measured: 1.7e-16 of 0.5 after 500 steps)
    np.testing.assert_allclose(shown.q, plain.q, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(shown.q_end, plain.q_end, rtol=1e-13, atol=1e-15)
    assert int(shown.stats["num_residual_evaluations"]) == int(
        plain.stats["num_residual_evaluations"]
    )

    def angle(q0, progress):
        y = (jnp.reshape(q0, (1,)), jnp.zeros(1))
        return jflex.simulate(
            model, 0.2, y0=y, n_save=2, solver=solver, progress=progress, throw=False
        ).q[-1, 0]

    g = {p: jax.grad(angle)(0.5, p) for p in (False, True)}
    assert capsys.readouterr().err.count("(100 %)") >= 1
    assert float(g[True]) == float(g[False])
    assert "callback" not in str(jax.make_jaxpr(angle, static_argnums=1)(0.5, False))
    assert "callback" in str(jax.make_jaxpr(angle, static_argnums=1)(0.5, True))


def test_the_interface_is_abstract():
    assert inspect.isabstract(AbstractIntegrator)
    assert AbstractIntegrator.__abstractmethods__ == {"program", "step_budget", "memory"}


def test_the_implicit_routes_chord_builds_the_same_matrix_and_trajectory(monkeypatch):
    """DenseChord (the implicit route's stage Newton) against diffrax's VeryChord: the
    same iteration matrix (the Jacobian of the stage relation) to round-off, the same
    chord step, and the same Kvaerno5 trajectory of the flexible spin-up beam to round-off
    (measured identical to 1e-15 m: the matrix differs only by the order of its
    arithmetic)."""
    from jflex.solvers import diffrax_route

    A = jnp.asarray([[3.0, 1.0, 0.0], [0.5, 4.0, 1.0], [0.0, 1.0, 5.0]])
    fn = lambda y, a: (A @ y + a * jnp.sin(y) - 1.0, None)  # noqa: E731
    y0, args = jnp.zeros(3), 0.3
    chord = diffrax.VeryChord(rtol=1e-12, atol=1e-12)
    dense = diffrax_route.DenseChord(chord)
    st = dense.init(fn, y0, args, {}, None, None, frozenset())
    jac = jax.jacfwd(lambda y: fn(y, args)[0])(y0)
    np.testing.assert_allclose(st.linear_state[0].as_matrix(), jac, rtol=1e-14)
    ref = chord.init(fn, y0, args, {}, None, None, frozenset())
    np.testing.assert_allclose(ref.linear_state[0].as_matrix(), jac, rtol=1e-14)
    # one chord step from each state: the same iterate
    steps = [s.step(fn, y0, args, {}, x, frozenset())[0] for s, x in ((dense, st), (chord, ref))]
    np.testing.assert_allclose(steps[0], steps[1], rtol=1e-14)
    np.testing.assert_allclose(steps[0], -jnp.linalg.solve(jac, fn(y0, args)[0]), rtol=1e-14)

    model = jflex.examples.spin_up_beam(n_elements=2)
    solver = jflex.solvers.Implicit()
    run = lambda: jflex.simulate(model, 0.5, n_save=6, solver=solver)  # noqa: E731
    got = run()
    used = []  # diffrax's own chord, traced anew (not the first run's compiled program)
    monkeypatch.setattr(diffrax_route, "DenseChord", lambda c: used.append(c) or c)
    jax.clear_caches()
    want = run()
    assert used and isinstance(used[0], diffrax.VeryChord)
    np.testing.assert_allclose(got.q, want.q, rtol=0, atol=1e-12)
    assert int(got.stats["num_steps"]) == int(want.stats["num_steps"])
