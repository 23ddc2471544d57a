"""The inertia invariants of a reduced body (jflex.fem.invariants) give the same FFR terms
as the sums over its mass points (jflex.fem.ffr's point formulas, an independent
implementation), for positions linear in the modal coordinates and with the quadratic
(foreshortening) term, at a random state with unequal random masses."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import rel_err

from jflex.fem import ffr, invariants
from jflex.fem.structured import quadratic_velocity

FIELDS = ("mass", "first_moment", "inertia", "Nbar", "M_tf", "M_ff")
P, M_MODES = 40, 4


def _cloud(quadratic, seed=0):
    rng = np.random.default_rng(seed)
    X = jnp.asarray(rng.normal(size=(P, 3)))
    Psi = jnp.asarray(rng.normal(size=(P, 3, M_MODES)))
    H = rng.normal(size=(P, M_MODES, M_MODES))
    H = jnp.asarray(H + H.transpose(0, 2, 1)) if quadratic else None
    w = jnp.asarray(rng.uniform(0.5, 2.0, size=P))
    return X, Psi, H, w


def _positions(X, Psi, H, eta):
    u = X + Psi @ eta
    if H is not None:
        u = u.at[:, 0].add(0.5 * jnp.einsum("pab,a,b->p", H, eta, eta))
    return u


@pytest.mark.parametrize("quadratic", [False, True], ids=["linear", "quadratic"])
def test_invariants_equal_the_point_sums(quadratic):
    X, Psi, H, w = _cloud(quadratic)
    inv = invariants.ModalInvariants(
        invariants.gram(invariants.features(X, Psi, H), w), M_MODES, quadratic
    )
    assert inv.G.shape == (invariants.feature_size(M_MODES, quadratic),) * 2
    rng = np.random.default_rng(1)
    eta, eta_dot = (jnp.asarray(rng.normal(size=M_MODES)) for _ in range(2))
    omega = jnp.asarray([0.7, -1.3, 0.4])
    A = jnp.asarray(np.linalg.qr(rng.normal(size=(3, 3)))[0])

    u = _positions(X, Psi, H, eta)
    N = jax.jacfwd(lambda e: _positions(X, Psi, H, e))(eta)  # (P, 3, m)
    along = lambda e: jax.jvp(lambda s: _positions(X, Psi, H, s), (e,), (eta_dot,))[1]
    u_dot = along(eta)
    u_ddot0 = jax.jvp(along, (eta,), (eta_dot,))[1]
    ref_inertia = ffr.inertia_from_points(u, N, w)
    ref_qv = ffr.quadratic_velocity_from_points(A, omega, u, N, u_dot, u_ddot0, w)

    got, sums = inv.inertia_and_velocity_terms(omega, eta, eta_dot)
    for f in FIELDS:
        assert rel_err(getattr(got, f), getattr(ref_inertia, f)) < 1e-13, f
        assert rel_err(getattr(inv.inertia(eta), f), getattr(ref_inertia, f)) < 1e-13, f
    assert rel_err(quadratic_velocity(A, sums), ref_qv) < 1e-13
    if quadratic:  # the quadratic term is really there: a linear cloud differs
        lin = invariants.ModalInvariants(
            invariants.gram(invariants.features(X, Psi, None), w), M_MODES, False
        )
        assert rel_err(lin.inertia(eta).M_ff, ref_inertia.M_ff) > 1e-2
