"""Identification and design on the spin-up beam (stiff case, 1-2 elements, spin-up in
1 s, the first 0.4 s).

Identification: Young's modulus and the tip mass are recovered from the transverse tip
deflection with Gaussian noise of 0.1 % of its peak (over 0.4 s the two are strongly
correlated: with 1 % noise the standard error of E is 25 %). To first order the least-squares estimate is normal
about the true values with the covariance s^2 (J^T J)^-1 that :func:`jflex.studies.fit`
reports; the test asks for every estimate within 4 standard errors (probability > 0.9999
for each; the noise seed is fixed, so the test is deterministic) and for standard errors
below 5 % (E) and 25 % (tip mass; measured 15 %).

Design: the section areas of a two-element beam under a fixed mass budget (the uniform
stiff beam's 45 kg) minimising the smooth peak (p = 8 mean) of the tip's transverse
deflection during the spin-up; the optimum must beat the uniform beam clearly (10 %), in
the smooth and in the true peak, keep the budget to round-off, and put the material at the
root (the bending moment of the inertial load is largest there).
"""

import jax.numpy as jnp
import numpy as np

from jflex import studies
from jflex.examples import stiff_spin_up_beam
from jflex.solvers import GeneralizedAlpha

T1 = 0.4
TS = np.linspace(0.0, T1, 21)
# fixed steps (200, h = 2 ms: omega_1 h ~ 0.08 for the stiff beam's 6 Hz first mode), run
# with mode="forward" (the plain loop): the data come from the same solver, so the fit is
# self-consistent (and cheaper than Tsit5 at rtol 1e-8)
SOLVER = GeneralizedAlpha(dt=2e-3)
TRUE = {"youngs_modulus": 7e10, "tip_mass": 2.0}
# standard errors measured: E 2.1 %, tip mass 15 % (0.4 s of the lag pins the tip mass
# down less): the bounds ask that the data determine both
BOUND = {"youngs_modulus": 0.05, "tip_mass": 0.25}


def _build(p):
    return stiff_spin_up_beam(n_elements=1, T_s=1.0, **p)


def test_identification_recovers_modulus_and_tip_mass():
    f = studies.trajectory(
        _build, lambda s: s.tip_deflection("beam")[:, 1], T1, ts=TS, solver=SOLVER, mode="forward"
    )
    clean = np.asarray(f({k: jnp.asarray(v) for k, v in TRUE.items()}))
    sigma = 1e-3 * np.max(np.abs(clean))
    data = clean + sigma * np.random.default_rng(1).normal(size=clean.shape)

    def residuals(p):
        return (f(p) - data) / sigma

    res = studies.fit(residuals, {"youngs_modulus": 5e10, "tip_mass": 3.0})
    assert bool(res.ok)
    for k, v in TRUE.items():
        est, std = float(res.params[k]), float(res.std[k])
        assert abs(est - v) < 4 * std, (k, est, std)
        assert std < BOUND[k] * v, (k, std)
    # the fit explains the data to the noise: chi^2 / dof ~ 1 (19 dof: outside
    # [0.25, 2.5] with probability < 1e-3)
    assert 0.25 < 2 * float(res.cost) / (TS.size - 2) < 2.5


MASS = 3000.0 * 0.005 * 3.0  # the uniform stiff beam's 45 kg
DESIGN_T1 = 0.5
DESIGN_TS = np.linspace(0.0, DESIGN_T1, 41)


def _areas(u):
    # shares bounded to 1:20 (z = 1.5 tanh u): a line-search trial step never makes an
    # element so thin that the run fails
    return studies.budget_areas(1.5 * jnp.tanh(u), MASS, 3000.0, jnp.full(2, 1.5))


def _design_model(u):
    return studies.stepped_spin_up_beam(_areas(u), T_s=0.5)


def test_design_optimum_improves_and_keeps_the_budget():
    tip = studies.trajectory(
        _design_model,
        lambda s: s.tip_deflection("beam")[:, 1],
        DESIGN_T1,
        ts=DESIGN_TS,
        solver=SOLVER,
        mode="forward",
    )

    def objective(z):
        return studies.smooth_peak(tip(z)) * 1e3  # [mm]

    z0 = jnp.zeros(2)
    opt = studies.minimize(objective, z0, max_steps=30)
    assert bool(opt.ok)
    f0 = float(objective(z0))
    assert float(opt.value) < 0.9 * f0
    assert np.max(np.abs(tip(opt.x))) < 0.9 * np.max(np.abs(tip(z0)))
    areas = np.asarray(_areas(opt.x))
    assert abs(3000.0 * 1.5 * areas.sum() / MASS - 1) < 1e-12
    assert areas[0] > areas[1]
    # the smooth peak bounds: N^(-1/p) max <= peak_p <= max
    x = np.asarray(tip(opt.x))
    pk = float(studies.smooth_peak(x))
    assert x.size ** (-1 / 8) * np.max(np.abs(x)) <= pk <= np.max(np.abs(x))
