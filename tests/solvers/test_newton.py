"""Newton with a reused iteration matrix (jflex.solvers.newton): the batched build (all
columns from one vmapped residual evaluation) takes the iterates, evaluations and updates
of the column-by-column build, alone and under jax.vmap, and a generalized-alpha run on a
beam carried by several frames is the same with either; a `stale` flag (instead of a
matrix of NaN) says when to build, and `built` reports a build."""

import jax
import jax.numpy as jnp
import numpy as np

import jflex
from jflex.solvers import generalized_alpha as ga
from jflex.solvers import newton

_N = 6


def _problem(b):
    """A nonlinear system with a known structure: A x + 0.5 x^3 = b, A symmetric positive
    definite (diagonally dominant), so Newton converges from 0 for moderate b."""
    rng = np.random.default_rng(3)
    R = rng.normal(size=(_N, _N))
    A = jnp.asarray(R @ R.T / _N + 2.0 * np.eye(_N))
    return lambda x: A @ x + 0.5 * x**3 - b


def _solve(b, batched, J0inv=None):
    F = _problem(b)
    x0 = jnp.zeros(_N)
    J0inv = jnp.full((_N, _N), jnp.nan) if J0inv is None else J0inv
    return newton.newton(F, x0, J0inv, atol=1e-12, rtol=1e-12, max_steps=40, batched=batched)


def test_batched_build_takes_the_column_builds_iterates():
    """From no matrix (NaN) and from a stale one (the inverse at b = 0, refreshed once it
    contracts slowly): the same root to round-off, the same evaluation count (N + 1 per
    build, one per update), the same outcome; and the root solves the system."""
    b = jnp.linspace(-3.0, 4.0, _N)
    stale = jnp.linalg.inv(jax.jacfwd(_problem(0.0 * b))(jnp.zeros(_N)))
    for J0inv in (None, stale):
        col = jax.jit(lambda b: _solve(b, False, J0inv))(b)
        bat = jax.jit(lambda b: _solve(b, True, J0inv))(b)
        assert bool(col[2]) and bool(bat[2])
        assert int(bat[3]) == int(col[3])
        np.testing.assert_allclose(bat[0], col[0], rtol=1e-13, atol=1e-13)
        assert float(jnp.max(jnp.abs(_problem(b)(bat[0])))) < 1e-10
        # the returned matrix is the inverse Jacobian at the last build, to the difference
        # error (steps 1e-5 (1 + |x|), second derivative ~ 3 |x|: ~1e-4 relative)
        np.testing.assert_allclose(bat[1], col[1], rtol=1e-9, atol=1e-12)
    # the stale start did rebuild its matrix (it contracts slowly at b far from 0): the
    # matrix returned is not the stale one, in fewer evaluations than from no matrix
    assert not np.allclose(col[1], stale, rtol=1e-3)
    fresh = _solve(b, False)
    assert int(col[3]) < int(fresh[3])


def test_the_stale_flag_builds_and_built_says_so():
    """stale=True builds before the first update even from a finite matrix: the iterates
    and evaluations of a start from NaN (no matrix); stale=False reuses the matrix, which,
    near b = 0 where it was built, contracts well: no build, and the same root. `built`
    is True exactly where the matrix was rebuilt, for both builds and under jax.vmap."""
    J0 = jnp.linalg.inv(jax.jacfwd(_problem(jnp.zeros(_N)))(jnp.zeros(_N)))
    nan = jnp.full((_N, _N), jnp.nan)
    x0 = jnp.zeros(_N)

    def solve(b, J0inv, stale, batched, active=True):
        return newton.newton(
            _problem(b),
            x0,
            J0inv,
            atol=1e-12,
            rtol=1e-12,
            max_steps=40,
            batched=batched,
            stale=stale,
            active=active,
        )

    for batched in (False, True):
        far, near = jnp.linspace(-3.0, 4.0, _N), 0.01 * jnp.linspace(-1.0, 1.0, _N)
        forced = jax.jit(lambda b: solve(b, J0, True, batched))(far)
        from_nan = jax.jit(lambda b: solve(b, nan, None, batched))(far)
        assert bool(forced[2]) and bool(forced[5]) and bool(from_nan[5])
        assert int(forced[3]) == int(from_nan[3])
        np.testing.assert_allclose(forced[0], from_nan[0], rtol=1e-13, atol=1e-13)
        kept = jax.jit(lambda b: solve(b, J0, False, batched))(near)
        assert bool(kept[2]) and not bool(kept[5])
        np.testing.assert_array_equal(kept[1], J0)  # the matrix comes back unchanged
        assert float(jnp.max(jnp.abs(_problem(near)(kept[0])))) < 1e-10
        rebuilt = jax.jit(lambda b: solve(b, J0, True, batched))(near)
        both = jax.jit(jax.vmap(lambda b, s: solve(b, J0, s, batched)))(
            jnp.stack([near, near]), jnp.asarray([False, True])
        )
        assert [bool(v) for v in both[5]] == [False, True]
        for i, alone in enumerate((kept, rebuilt)):  # each member as solved alone
            np.testing.assert_allclose(both[0][i], alone[0], rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(both[1][i], alone[1], rtol=1e-12, atol=1e-15)
            assert int(both[3][i]) == int(alone[3])
        assert int(rebuilt[3]) > int(kept[3])  # the build's N evaluations
        # inactive: nothing built, whatever the flag
        idle = solve(near, J0, True, batched, active=False)
        assert not bool(idle[5]) and int(idle[3]) == 0


def test_batched_build_under_vmap_is_each_members_own_solve():
    """Members that rebuild their matrices at different iterations (a stale start, b of
    different sizes): each gets its own iterates and counts, as solved alone."""
    bs = jnp.stack([s * jnp.linspace(-1.0, 1.0, _N) for s in (0.1, 1.0, 3.0, 6.0)])
    stale = jnp.linalg.inv(jax.jacfwd(_problem(0.0 * bs[0]))(jnp.zeros(_N)))
    batch = jax.jit(jax.vmap(lambda b: _solve(b, True, stale)))(bs)
    counts = set()
    for i, b in enumerate(bs):
        alone = jax.jit(lambda b: _solve(b, True, stale))(b)
        np.testing.assert_allclose(batch[0][i], alone[0], rtol=1e-13, atol=1e-13)
        assert int(batch[3][i]) == int(alone[3])
        assert bool(batch[2][i])
        counts.add(int(alone[3]))
    assert len(counts) > 1  # the members did differ in their rebuilds


def test_frames_model_runs_the_batched_build_with_the_dense_runs_steps():
    """A beam on 2 frames (whose matrix goes stale: `auto` builds it batched) over 0.15 s:
    the batched and column-by-column runs take the same steps, about the same evaluations
    (observed equal, 82), and the same trajectory to Newton's tolerance (observed 4e-15 m).
    The two matrices differ at round-off (4.5e-11 relative at a random state), so the
    iterates may part where Newton's decisions are marginal: on this coarse beam past
    0.16 s, where both runs still converge to tolerance but rebuild at different steps."""
    model = jflex.examples.spin_up_beam(n_elements=2, frames=2, omega_s=6.0, T_s=0.5)
    assert ga._inner_frames(model)
    assert not ga._inner_frames(jflex.examples.spin_up_beam(n_elements=2))
    out = {}
    for kind in ("dense", "batched"):
        solver = jflex.solvers.GeneralizedAlpha(dt=1e-2, newton_matrix=kind)
        out[kind] = jflex.simulate(model, 0.15, solver=solver, n_save=4)
    d, b = out["dense"], out["batched"]
    assert int(b.stats["num_steps"]) == int(d.stats["num_steps"]) == 15
    evals = [int(r.stats["num_residual_evaluations"]) for r in (d, b)]
    assert abs(evals[1] - evals[0]) <= 0.1 * evals[0], evals
    scale = float(jnp.max(jnp.abs(d.q)))
    assert float(jnp.max(jnp.abs(b.q - d.q))) < 1e-8 * scale


def test_a_measured_rate_stops_newton_at_its_first_correction(monkeypatch):
    """On A x = b with the iteration matrix (0.99 A)^-1 the error contracts by exactly
    1 / 0.99 - 1 (0.0101) a correction. From x = 0 the first correction is about 10
    tolerances: alone it does not
    stop Newton, which measures the rate from the next one (0.01, to the tolerance's
    weighting of |x|). Given that rate, the first correction stops it (10 x 0.01 / 0.99
    tolerances left) after one evaluation, at a point that is within the tolerance of the
    root; a pessimistic rate (0.5) does not; a rebuilt matrix forgets the rate; and a rate
    is used raised to the power 0.8 (Hairer & Wanner): 1e-4 as 6.3e-4, which does not
    vouch for a first correction of ~3800 tolerances where 1e-4 itself would."""
    rng = np.random.default_rng(4)
    R = rng.normal(size=(_N, _N))
    A = jnp.asarray(R @ R.T / _N + 2.0 * np.eye(_N))
    root = jnp.asarray(rng.uniform(0.5, 1.0, size=_N))
    F = lambda x: A @ x - A @ root
    P = jnp.linalg.inv(0.99 * A)
    tol = 0.05

    def solve(rate, stale=False):
        kw = dict(atol=tol, rtol=tol, max_steps=10, stale=stale, rate=rate)
        return newton.newton(F, jnp.zeros(_N), P, **kw)

    x, _, ok, evals, _, built, rate = solve(None)
    assert bool(ok) and int(evals) == 2 and not bool(built)
    assert 0.005 < float(rate) < 0.02, float(rate)
    x1, _, ok1, evals1, _, _, rate1 = solve(rate)
    assert bool(ok1) and int(evals1) == 1
    assert float(rate1) == float(rate)  # nothing new measured: the rate is handed back
    assert np.all(np.abs(x1 - root) <= tol * (1.0 + np.abs(root)))
    np.testing.assert_allclose(x1, root / 0.99, rtol=1e-12)  # the first correction itself
    assert int(solve(jnp.asarray(0.5))[3]) == 2
    # a rebuilt matrix forgets the rate passed in: the same evaluations as without one
    rebuilt, fresh = solve(rate, stale=True), solve(None, stale=True)
    assert bool(rebuilt[5]) and int(rebuilt[3]) == int(fresh[3]) > _N
    np.testing.assert_array_equal(rebuilt[0], fresh[0])

    # the rate measured before is made cautious: 1e-4 counts as 6.3e-4, which does not
    # vouch for a first correction of ~3800 tolerances (200 times the root, absolute
    # tolerance: 2.4 tolerances left by it), though 1e-4 itself would (0.38 left)
    def far(power):
        monkeypatch.setattr(newton, "_PRIOR_POWER", power)
        F_far = lambda x: A @ x - 200.0 * A @ root
        kw = dict(atol=tol, rtol=0.0, max_steps=10, stale=False, rate=jnp.asarray(1e-4))
        return int(newton.newton(F_far, jnp.zeros(_N), P, **kw)[3])

    assert far(0.8) == 2 and far(1.0) == 1
