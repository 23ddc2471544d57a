"""Drivers (prescribed joint motion) against their closed forms, loads, and the
momentum-conserving restart of `simulate` at an impulsive rate jump.

SpinUp (paper eq. 4.1), with theta_dot and theta_ddot differentiated by hand:
    t < T_s:  theta     = w/T [t^2/2 + (T/2pi)^2 (cos(2 pi t/T) - 1)]
              theta_dot = w/T [t - T/(2 pi) sin(2 pi t/T)]
              theta_dd  = w/T [1 - cos(2 pi t/T)]
    t >= T_s: theta = w (t - T/2), theta_dot = w, theta_dd = 0.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mbs_models import OMEGA, RIGID, T_JUMP
from mbs_models import hub_and_arm as _hub_and_arm

import jflex
from jflex import mbs
from jflex.mbs import assemble
from jflex.mbs.constraints import momentum_jump


@eqx.filter_jit
def _jit_derivatives(f, t):
    d1 = jax.grad(f)
    d2 = jax.grad(d1)
    return tuple(jax.vmap(g)(t) for g in (f, d1, d2))


def _derivatives(f, t):
    """(f, f', f'') at the times t, by autodiff (what the assembly uses)."""
    out = _jit_derivatives(f, jnp.asarray(t, dtype=float))
    return tuple(np.asarray(x) for x in out)


# ------------------------------------------------------------------------------ SpinUp
@pytest.mark.parametrize("w, T", [(6.0, 15.0), (2.5, 0.8)])
def test_spin_up_closed_form(w, T):
    t = np.linspace(0.0, 2.0 * T, 41)[1:]  # 0 is covered by the continuity test below
    th, thd, thdd = _derivatives(mbs.SpinUp(w, T), t)
    s = 2.0 * np.pi * t / T
    ramp = t < T
    e_th = np.where(
        ramp, w / T * (t**2 / 2 + (T / (2 * np.pi)) ** 2 * (np.cos(s) - 1)), w * (t - T / 2)
    )
    e_thd = np.where(ramp, w / T * (t - T / (2 * np.pi) * np.sin(s)), w)
    e_thdd = np.where(ramp, w / T * (1 - np.cos(s)), 0.0)
    # double-precision evaluation of the same formulas: ~1e-15 of the largest value
    np.testing.assert_allclose(th, e_th, rtol=1e-12, atol=1e-13 * w * T)
    np.testing.assert_allclose(thd, e_thd, rtol=1e-12, atol=1e-13 * w)
    np.testing.assert_allclose(thdd, e_thdd, atol=1e-12 * w / T)


def test_spin_up_starts_at_rest_and_is_smooth_at_T_s():
    """theta, theta_dot and theta_ddot are continuous at T_s (the manoeuvre is C2) and all
    zero at t = 0; the rate reaches exactly w_s."""
    w, T = 6.0, 15.0
    f = mbs.SpinUp(w, T)
    eps = 1e-7
    before = _derivatives(f, [T - eps])
    after = _derivatives(f, [T + eps])
    at = _derivatives(f, [T])
    # jumps across 2 eps: value changes by w 2eps, rate by O(eps^2), acceleration O(eps)
    assert abs(after[0][0] - before[0][0]) < 3 * w * eps
    assert abs(after[1][0] - before[1][0]) < 1e-10
    assert abs(after[2][0] - before[2][0]) < 1e-6
    np.testing.assert_allclose([a[0] for a in at], [w * T / 2, w, 0.0], atol=1e-12)
    np.testing.assert_allclose([a[0] for a in _derivatives(f, [0.0])], 0.0, atol=1e-15)


def test_spin_up_parameters_are_differentiable():
    """theta is linear in w_s: d theta / d w_s = theta / w_s (gradients through the
    driver's array fields, as parameter studies use them)."""
    t = 4.0
    g = jax.grad(lambda w: mbs.SpinUp(w, 15.0)(t))(6.0)
    assert float(g) == pytest.approx(float(mbs.SpinUp(6.0, 15.0)(t)) / 6.0, rel=1e-14)


# --------------------------------------------------------------------------- RateSteps
def test_rate_steps_without_smoothing():
    """q = sum_k r_k max(t - t_k, 0): piecewise linear, rate jumps by r_k at t_k."""
    times, rates = (0.5, 1.2), (2.0, -3.0)
    f = mbs.RateSteps(times, rates)
    assert f.jump_times == times
    t = np.array([0.0, 0.3, 0.7, 1.0, 1.5, 2.0])
    q, qd, qdd = _derivatives(f, t)
    e_q = sum(r * np.maximum(t - tk, 0.0) for tk, r in zip(times, rates))
    e_qd = sum(r * (t > tk) for tk, r in zip(times, rates))
    np.testing.assert_allclose(q, e_q, atol=1e-15)
    np.testing.assert_allclose(qd, e_qd, atol=1e-15)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-15)


@pytest.mark.parametrize("d", [0.05, 0.3])
def test_rate_steps_with_smoothing(d):
    """Each jump becomes a cosine ramp of the rate over [t_k - d, t_k + d]:
    qd = r (1 - cos(pi (tau + d) / (2 d))) / 2, tau = t - t_k; q and qd are continuous
    and outside the ramps q equals the unsmoothed steps (the ramp is symmetric)."""
    tk, r = 1.0, 2.5
    f = mbs.RateSteps((tk,), (r,), smoothing=d)
    assert f.jump_times == ()
    tau = np.linspace(-2 * d, 2 * d, 41)
    q, qd, qdd = _derivatives(f, tk + tau)
    inside = np.abs(tau) < d
    e_qd = np.where(inside, r * 0.5 * (1 - np.cos(np.pi * (tau + d) / (2 * d))), r * (tau >= d))
    np.testing.assert_allclose(qd, e_qd, atol=1e-13)
    outside = ~inside
    np.testing.assert_allclose(q[outside], r * np.maximum(tau[outside], 0.0), atol=1e-13)
    # the value at the ramp's ends joins the straight pieces: q(t_k - d) = 0, q(t_k + d) = r d
    ends = _derivatives(f, [tk - d, tk + d])
    np.testing.assert_allclose(ends[0], [0.0, r * d], atol=1e-14)
    np.testing.assert_allclose(ends[1], [0.0, r], atol=1e-13)
    np.testing.assert_allclose(ends[2], [0.0, 0.0], atol=1e-12 * r / d)  # C2 at the ends
    assert np.max(np.abs(qdd)) == pytest.approx(r * np.pi / (4 * d), rel=1e-2)


def test_driver_and_load_errors():
    with pytest.raises(ValueError, match="RateSteps: one rate step per time"):
        mbs.RateSteps((0.1, 0.2), (1.0,))
    with pytest.raises(ValueError, match="RateSteps: smoothing must be finite and >= 0"):
        mbs.RateSteps((0.1,), (1.0,), smoothing=-0.1)


def test_point_force_value():
    np.testing.assert_array_equal(mbs.PointForce("f", "b", (1.0, 2.0, 3.0)).value(0.3), [1, 2, 3])
    g = mbs.PointForce("g", "b", lambda t: jnp.stack([t, 2 * t, 0.0 * t]))
    np.testing.assert_allclose(g.value(0.5), [0.5, 1.0, 0.0])


# ------------------------------------------------------ impulsive start at a rate jump
TS = np.array([0.0, T_JUMP - 1e-7, T_JUMP, 0.5, 0.8])


def test_coaxial_arm_keeps_its_absolute_rate_through_the_jump():
    """On the hub's own axis, the frictionless arm feels no torque about it: its absolute
    angle rate stays qd0 through the impulsive start, so its joint rate drops from qd0 to
    qd0 - OMEGA, exactly, and the joint angle is qd0 t - theta_hub(t)."""
    qd0 = 1.5
    sol = jflex.simulate(_hub_and_arm(qd0=qd0), 0.8, ts=TS, solver=RIGID)
    hub = np.maximum(TS - T_JUMP, 0.0) * OMEGA
    # Tsit5 on a constant-rate motion: exact to round-off and the tolerance (~1e-12)
    np.testing.assert_allclose(sol.qd[:, 0], qd0 - OMEGA * (TS >= T_JUMP), atol=1e-9)
    np.testing.assert_allclose(sol.q[:, 0], 0.2 + qd0 * TS - hub, atol=1e-9)


@eqx.filter_jit
def _momentum(model, q, qd, t):
    """Generalized momentum dT/dqd (prescribed motion included)."""
    return jax.grad(lambda v: assemble.kinetic_energy(model, q, v, t))(qd)


def testmomentum_jump_conserves_generalized_momentum():
    """Off the hub's axis the arm's rate does change at the jump; what is kept is its
    generalized momentum dT/dqd (the impulsive hub torque does no work on the free
    coordinate). Checked on `momentum_jump` at several states, and the change is not
    small, so keeping qd instead would fail."""
    model = _hub_and_arm(rim=(0.5, 0.2, 0.0))
    eps = 1e-9  # just before / just after the jump (the driver's rate switches there)
    for q, qd in [(0.2, 1.5), (-1.0, 0.0), (2.5, -3.0)]:
        q, qd = jnp.array([q]), jnp.array([qd])
        y = eqx.filter_jit(momentum_jump)(model, jnp.concatenate([q, qd]), T_JUMP)
        np.testing.assert_array_equal(y[:1], q)  # positions are continuous
        p0 = _momentum(model, q, qd, T_JUMP - eps)
        p1 = _momentum(model, q, y[1:], T_JUMP + eps)
        # the hub turns by OMEGA eps = 4e-9 rad between the two: ~1e-9 relative
        np.testing.assert_allclose(p1, p0, rtol=1e-7, atol=1e-7 * abs(float(p0[0])) + 1e-12)
        assert abs(float(y[1] - qd[0])) > 0.1 * OMEGA  # a real velocity jump


def test_flexible_momentum_and_its_jump_match_the_kinetic_energy():
    """The matrix-free generalized momentum (body momenta by a jvp of the d'Alembert force,
    mapped by the transposed velocity map) equals dT/dqd of the dense mass-matrix route on
    the spatial manipulator (2 beam elements, two driven joints) at a random state, to
    round-off; and its rate jump at t = 2 s keeps it (to the 1e-9 s offset of the
    driver's two sides, as above)."""
    model = jflex.examples.spatial_manipulator(n_elements=2)
    rng = np.random.default_rng(3)
    n = model.n_coords
    q, qd = jnp.asarray(0.01 * rng.normal(size=n)), jnp.asarray(rng.normal(size=n))
    p = eqx.filter_jit(assemble.generalized_momentum)(model, q, qd, 1.3)
    np.testing.assert_allclose(p, _momentum(model, q, qd, 1.3), rtol=1e-11, atol=1e-11)
    t_jump = model.rate_jump_times()[0]
    y = eqx.filter_jit(momentum_jump)(model, jnp.concatenate([q, qd]), t_jump)
    p0 = _momentum(model, q, qd, t_jump - 1e-9)
    p1 = _momentum(model, q, y[n:], t_jump + 1e-9)
    np.testing.assert_allclose(p1, p0, rtol=1e-7, atol=1e-7 * float(jnp.max(jnp.abs(p0))))
    assert float(jnp.max(jnp.abs(y[n:] - qd))) > 0.1  # a real velocity jump


def test_simulate_restarts_with_momentum_kept():
    """End to end: just before (1e-7 s) and at the jump, saved states have the same
    generalized momentum (to O(1e-7) from the motion in between), and the rate did jump."""
    model = _hub_and_arm(rim=(0.5, 0.2, 0.0))
    sol = jflex.simulate(model, 0.8, ts=TS, solver=RIGID)
    q, qd = sol.q, sol.qd
    p_before = _momentum(model, q[1], qd[1], TS[1])
    p_after = _momentum(model, q[2], qd[2], T_JUMP + 1e-9)
    np.testing.assert_allclose(p_after, p_before, rtol=1e-5)
    assert abs(float(qd[2, 0] - qd[1, 0])) > 0.1 * OMEGA
    assert sol.ok and float(sol.t_end) == 0.8


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: mbs.SpinUp(np.nan, 15.0), "SpinUp: omega_s must be finite"),
        (lambda: mbs.SpinUp(6.0, -1.0), "SpinUp: T_s must be finite and positive"),
        (lambda: mbs.SpinUp(6.0, 0.0), "SpinUp: T_s must be finite and positive"),
        (lambda: mbs.SpinUp([6.0, 7.0], 15.0), "SpinUp: omega_s must be a scalar"),
        (lambda: mbs.RateSteps((1.0,), (np.inf,)), "RateSteps: rates must be finite"),
        (lambda: mbs.RateSteps((np.nan,), (1.0,)), "RateSteps: times must be finite"),
        (lambda: mbs.RateSteps((1.0,), (1.0,), smoothing=np.nan), "RateSteps: smoothing must be"),
    ],
)
def test_non_finite_driver_constants_are_named(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_traced_driver_constants_pass_the_checks():
    """Under jit/vmap/grad the constants are tracers: not checked (their concrete values
    were), and the driver still differentiates."""
    d = jax.grad(lambda w: mbs.SpinUp(w, 15.0)(20.0))(6.0)
    assert float(d) == pytest.approx(20.0 - 7.5)
