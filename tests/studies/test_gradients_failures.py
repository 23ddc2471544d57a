"""Failed runs in studies: with throw=False a failed run's outputs are inf (never NaN)
and its gradient NaN (never a plausible number), alone and as a member of a vmapped
batch, where the other members' gradients are unchanged; with throw=True the error names
the failure, the simulated time and, under jax.vmap, the members that failed."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jflex
from jflex import studies
from jflex._results import result_code
from jflex.examples import spin_up_beam

T1 = 0.5
TS = np.linspace(0.0, T1, 6)
# the examples' integrator, adaptive: the fast spin-up (6 rad/s) needs more steps than
# MAX_STEPS, the slow one (0.01 rad/s) fewer (the failure semantics are the studies', for
# any integrator; this one compiles its reverse mode in a fraction of Kvaerno5's time)
SOLVER = jflex.solvers.GeneralizedAlpha(adaptive=True, dt=0.05, rtol=1e-6, atol=1e-8)
MAX_STEPS = 150  # the fast run fails between 0.3 and 0.4 s (measured)
FAST, SLOW = 6.0, 0.01

build = studies.parametrize(spin_up_beam, n_elements=2, length=3.0, T_s=1.0)


def _tip(sol):
    return sol.tip_deflection("beam")[:, 1]


def _p(w):
    return {"omega_s": jnp.asarray(w)}


@pytest.fixture(scope="module")
def soft():
    return studies.trajectory(
        build, _tip, T1, ts=TS, max_steps=MAX_STEPS, throw=False, solver=SOLVER
    )


@pytest.fixture(scope="module")
def hard():
    return studies.trajectory(build, _tip, T1, ts=TS, max_steps=MAX_STEPS, solver=SOLVER)


def _loss_soft(f):
    return lambda p: jnp.sum(f(p)[0][:3] ** 2)  # the part before the failure: finite


def _reported_time(msg):
    m = re.search(r"at t = ([0-9.eE+-]+) s", msg)
    assert m, msg
    return float(m.group(1))


def test_failed_run_gives_inf_outputs_and_a_nan_gradient(soft, hard):
    out, result = soft(_p(FAST))
    assert int(result) == result_code("max_steps_reached")
    out = np.asarray(out)
    assert not np.any(np.isnan(out))  # was NaN: the tip deflection of inf coordinates
    assert np.isposinf(out[-1]) and np.all(np.isfinite(out[:3]))
    loss = _loss_soft(soft)
    assert np.isfinite(float(loss(_p(FAST))))  # a finite loss, but from a failed run...
    assert np.isnan(float(jax.grad(loss)(_p(FAST))["omega_s"]))  # ...so no gradient
    # a successful run: its gradient is the one without the failure marking (throw=True)
    out, result = soft(_p(SLOW))
    assert int(result) == result_code("successful") and np.all(np.isfinite(np.asarray(out)))
    g = jax.grad(loss)(_p(SLOW))["omega_s"]
    g_ref = jax.grad(lambda p: jnp.sum(hard(p)[:3] ** 2))(_p(SLOW))["omega_s"]
    assert np.isfinite(float(g)) and float(g) != 0.0
    assert float(g) == float(g_ref)


def test_failed_run_gives_a_nan_gradient_through_diffrax():
    """The same marking on the default route (diffrax's Kvaerno5; 60 steps are too few for
    the fast spin-up, enough for the slow one): the cotangent sent into the failed run is
    exactly zero (a NaN one would stop diffrax's linear solves with an error), so the
    gradient comes back NaN, and a passing run's is finite."""
    f = studies.trajectory(build, _tip, T1, ts=TS, max_steps=60, throw=False)
    assert int(f(_p(FAST))[1]) == result_code("max_steps_reached")
    assert int(f(_p(SLOW))[1]) == result_code("successful")
    grad = jax.jit(jax.grad(_loss_soft(f)))
    assert np.isnan(float(grad(_p(FAST))["omega_s"]))
    g = float(grad(_p(SLOW))["omega_s"])
    assert np.isfinite(g) and g != 0.0


def test_vmapped_gradient_over_a_failing_and_a_passing_member(soft):
    loss = _loss_soft(soft)
    g = jax.vmap(jax.grad(loss))({"omega_s": jnp.array([FAST, SLOW])})["omega_s"]
    g = np.asarray(g)
    assert np.isnan(g[0]) and np.isfinite(g[1])
    # its unbatched gradient, to the round-off by which batched arithmetic differs
    # (measured 6e-15 relative; the NaN member does not leak into it)
    np.testing.assert_allclose(g[1], float(jax.grad(loss)(_p(SLOW))["omega_s"]), rtol=1e-12)


def test_throw_says_which_failure_when_and_which_member(soft, hard):
    # the time: the failed run's saved outputs are finite before it and inf after it
    out = np.asarray(soft(_p(FAST))[0])
    with pytest.raises(jflex.SimulationError) as err:
        hard(_p(FAST))
    msg = str(err.value)
    assert msg.startswith("jflex study: the simulation failed at t = ")
    assert "(max_steps_reached)" in msg and "maximum number of solver steps" in msg
    t = _reported_time(msg)
    assert 0.0 < t < T1 and np.all(np.isfinite(out[TS < t])) and np.all(np.isinf(out[TS > t]))
    assert msg.count("\n") == 0
    # a batch: the failing member's index and the same time
    with pytest.raises(jflex.SimulationError) as err:
        jax.vmap(hard)({"omega_s": jnp.array([SLOW, FAST])})
    msg = str(err.value)
    assert msg.startswith("jflex study: 1 of 2 members failed: member 1 at t = "), msg
    assert _reported_time(msg) == t and "max_steps_reached: The maximum" in msg
    assert "member 0" not in msg and msg.count("\n") == 0
    with pytest.raises(jflex.SimulationError, match=r"2 of 2 members failed: member 0 at t = "):
        jax.vmap(hard)({"omega_s": jnp.array([FAST, FAST])})
    # a passing batch runs as before (to the round-off of batched arithmetic)
    both = jax.vmap(hard)({"omega_s": jnp.array([SLOW, SLOW])})
    np.testing.assert_allclose(both[0], soft(_p(SLOW))[0], rtol=1e-12, atol=0)


def test_throw_under_grad_and_jit(hard):
    with pytest.raises(jflex.SimulationError, match=r"failed at t = .* \(max_steps_reached\)"):
        jax.grad(lambda p: jnp.sum(hard(p)))(_p(FAST))
    # under the caller's jit the check runs inside the compiled program: JAX's runtime
    # error carries the message
    with pytest.raises(Exception, match=r"jflex study: the simulation failed at t = "):
        jax.jit(hard)(_p(FAST))
    np.testing.assert_array_equal(jax.jit(hard)(_p(SLOW)), hard(_p(SLOW)))
    # ... and inside simulation_failures_raised it is the SimulationError itself, alone
    with pytest.raises(jflex.SimulationError) as err:
        with studies.simulation_failures_raised():
            jax.jit(hard)(_p(FAST)).block_until_ready()
    assert str(err.value).startswith("jflex study: the simulation failed at t = ")
    assert "(max_steps_reached)" in str(err.value) and str(err.value).count("\n") == 0
    with studies.simulation_failures_raised():
        np.testing.assert_array_equal(jax.jit(hard)(_p(SLOW)), hard(_p(SLOW)))
    with pytest.raises(ZeroDivisionError):  # other errors pass unchanged
        with studies.simulation_failures_raised():
            1 / 0
