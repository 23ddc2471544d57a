"""Linearisation of the equations of motion about any state, natural frequencies and mode
shapes, and Campbell diagrams (frequencies against a spin speed).

About a state (q0, qd0, t) with accelerations a0 = M*^-1 Q*, small perturbations obey

    M δq'' + C δq' + K δq = 0,   M = M*(q0, t),   C = -dQ*/dqd,
    K = -d/dq [Q*(q, qd0, t) - M*(q, t) a0]   (at q0),

Jacobians by ``jax.jacfwd`` of :func:`jflex.mbs.assemble.equations_of_motion`. With a
prescribed hub rate (a driver) the generalized coordinates are the elastic ones in the
rotating body frame, so at a steady spin K holds the elastic stiffness, the centrifugal
stiffening (through the foreshortening) and the centrifugal softening (-Omega^2 terms),
and C the gyroscopic (Coriolis) coupling plus damping. The frequencies are those of the
first-order system ``x' = [[0, I], [-M^-1 K, -M^-1 C]] x`` (eigenvalues ``s = -zeta w +-
i w sqrt(1 - zeta^2)``), or, with ``gyroscopic=False``, the square roots of the generalized
symmetric eigenproblem ``K phi = w^2 M phi`` (C dropped, K symmetrised).
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Complex, Float

from ..fem.reduction import normal_modes
from ..mbs import assemble
from ..mbs.model import Model
from ..solvers.static import static_equilibrium


class Linearization(eqx.Module):
    """``M δq'' + C δq' + K δq = 0`` about a state: `M`, `C`, `K` (n, n)."""

    M: Float[Array, "n n"]
    C: Float[Array, "n n"]
    K: Float[Array, "n n"]


class Modes(eqx.Module):
    """Modes sorted by frequency: `frequencies` (m,) [rad/s] (undamped for the symmetric
    problem, damped for the state-space one), `damping_ratios` (m,), `shapes` (n, m)
    (columns; real for the symmetric problem, complex for the state-space one)."""

    frequencies: Float[Array, " m"]
    damping_ratios: Float[Array, " m"]
    shapes: Float[Array, "n m"] | Complex[Array, "n m"]


@eqx.filter_jit
def linearize(
    model: Model,
    q: Float[Array, " n"],
    qd: Float[Array, " n"] | None = None,
    t: ArrayLike = 0.0,
) -> Linearization:
    """Mass, damping and stiffness of the motion linearised about (q, qd, t)."""
    q = jnp.asarray(q, dtype=float)
    qd = jnp.zeros_like(q) if qd is None else jnp.asarray(qd, dtype=float)
    t = jnp.asarray(t, dtype=float)
    M, Q = assemble.equations_of_motion(model, q, qd, t)
    a0 = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(M), Q)

    def residual(q_, qd_):
        M_, Q_ = assemble.equations_of_motion(model, q_, qd_, t)
        return Q_ - M_ @ a0

    K = -jax.jacfwd(residual, argnums=0)(q, qd)
    C = -jax.jacfwd(residual, argnums=1)(q, qd)
    return Linearization(M, C, K)


def steady_state(model: Model, t: ArrayLike = 0.0, q_guess=None) -> tuple[Array, Array]:
    """Relative equilibrium at time t (prescribed joints at their t-values, e.g. a hub at
    a constant rate): :func:`jflex.static_equilibrium`, i.e. zero accelerations at
    qd = 0 in the coordinates of the driven frames."""
    return static_equilibrium(model, t, q_guess, throw=False)


@eqx.filter_jit
def modes(lin: Linearization, n_modes: int | None = None, *, gyroscopic: bool = True) -> Modes:
    """The `n_modes` lowest modes of a :class:`Linearization` (default: all n).

    ``gyroscopic=True``: eigenvalues of the first-order system (damping and Coriolis
    coupling kept; complex shapes; not differentiable, CPU only as ``jnp.linalg.eig``).
    ``gyroscopic=False``: ``K phi = w^2 M phi`` with C dropped and K symmetrised
    (M-orthonormal real shapes; differentiable; negative w^2 of an unstable coordinate
    gives a negative "frequency" -sqrt(-w^2)).
    """
    M, C, K = lin.M, lin.C, lin.K
    n = M.shape[0]
    m = n if n_modes is None else int(n_modes)
    if not gyroscopic:
        w2, phi = normal_modes(M, K)
        w = jnp.sign(w2) * jnp.sqrt(jnp.abs(w2))
        return Modes(w[:m], jnp.zeros(m), phi[:, :m])
    Minv = jnp.linalg.inv(M)
    A = jnp.block([[jnp.zeros((n, n)), jnp.eye(n)], [-Minv @ K, -Minv @ C]])
    s, V = jnp.linalg.eig(A)
    # the upper half-plane member of each conjugate pair, ordered by natural frequency |s|
    upper = jnp.argsort(-s.imag)[:n]
    s, V = s[upper], V[:n, upper]
    order = jnp.argsort(jnp.abs(s))
    s, V = s[order][:m], V[:, order][:, :m]
    wn = jnp.abs(s)
    zeta = jnp.where(wn > 0, -s.real / jnp.where(wn > 0, wn, 1.0), 0.0)
    return Modes(s.imag, zeta, V)


def campbell(
    build: Callable[[Array], Model],
    speeds: Float[ArrayLike, " k"],
    n_modes: int,
    *,
    t: ArrayLike = 0.0,
    gyroscopic: bool = True,
) -> Modes:
    """Modes about the steady state against a speed: ``build(speed)`` is a model whose
    driver turns at that speed (e.g. a spin-up finished before `t`); vmapped over
    `speeds`, one compilation. Returns :class:`Modes` with a leading speed axis."""

    @eqx.filter_jit
    def at(speed):
        model = build(speed)
        q, qd = steady_state(model, t)
        return modes(linearize(model, q, qd, t), n_modes, gyroscopic=gyroscopic)

    return jax.vmap(at)(jnp.asarray(speeds, dtype=float))
