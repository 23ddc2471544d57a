"""FFR inertia invariants of a reduced body: the mass-weighted Gram of its point features.

A reduced body's mass points have body-frame positions that are polynomials of its modal
coordinates eta (m,):

    u_p(eta) = X_p + Psi_p eta + e_x 1/2 eta^T H_p eta

(X_p the undeformed position, Psi_p (3, m) the modes at the point, H_p (m, m) the projected
foreshortening of a beam: the axial shortening is quadratic in the slopes, paper 2.9-2.12;
H = 0 for a linear body). Every FFR term of :mod:`jflex.fem.ffr` is a sum over the points of
products of two quantities that are each *linear* in the point's feature vector
``g_p = [1, X_p, vec Psi_p, triu H_p]`` (d,): e.g. ``J = sum w (|u|^2 I - u u^T)``,
``M_ff = sum w N^T N``, ``Q_f = -sum w N^T b``. With ``quantity = C(eta)^T g_p`` for a
coefficient matrix C that depends only on the state, every such sum is

    sum_p w_p (C_a^T g_p)(C_b^T g_p)^T = C_a^T G C_b,      G = sum_p w_p g_p g_p^T (d, d),

so the body's terms need only the Gram G (the standard inertia invariants, all of them,
including the stiffening ones), computed once, and cost O(d^2 m) per evaluation whatever the
number of points. The result equals the point sums exactly (same algebra, reordered;
tested against :func:`jflex.fem.ffr.inertia_from_points`). A consistent FE mass matrix
M = M_s (x) I_3 of translational nodes gives ``G = g^T M_s g`` in the same way.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .ffr import BodyInertia


def feature_size(n_modes: int, quadratic: bool) -> int:
    """d: 1 (the mass) + 3 (X) + 3 m (Psi) + m (m + 1) / 2 (H, if `quadratic`)."""
    return 4 + 3 * n_modes + (n_modes * (n_modes + 1) // 2 if quadratic else 0)


def _pairs(m: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(m)


def features(
    X: Float[Array, "P 3"], Psi: Float[Array, "P 3 m"], H: Float[Array, "P m m"] | None
) -> Float[Array, "P d"]:
    """Feature vectors ``[1, X, vec Psi, triu H]`` of the points (H None: linear body)."""
    P, _, m = Psi.shape
    parts = [jnp.ones((P, 1), dtype=X.dtype), X, Psi.reshape(P, 3 * m)]
    if H is not None:
        a, b = _pairs(m)
        parts.append(H[:, a, b])
    return jnp.concatenate(parts, axis=1)


def gram(g: Float[Array, "P d"], w: Float[Array, " P"]) -> Float[Array, "d d"]:
    """``G = sum_p w_p g_p g_p^T`` of point features with masses w [kg]."""
    G = jnp.einsum("p,pi,pj->ij", w, g, g)
    return 0.5 * (G + G.T)


class ModalInvariants(eqx.Module):
    """The Gram `G` (d, d) of a reduced body's point features (:func:`gram`) with its layout:
    `n_modes` m and whether the positions have the quadratic (stiffening) term (static)."""

    G: Float[Array, "d d"]
    n_modes: int = eqx.field(static=True)
    quadratic: bool = eqx.field(static=True)

    def position(self, eta: Float[Array, " m"]) -> Float[Array, "d 3"]:
        """Coefficients C_u (d, 3) with ``u_p = C_u^T g_p``."""
        m, dtype = self.n_modes, eta.dtype
        rows = [jnp.zeros((1, 3), dtype), jnp.eye(3, dtype=dtype)]
        rows.append((jnp.eye(3, dtype=dtype)[:, None, :] * eta[None, :, None]).reshape(3 * m, 3))
        if self.quadratic:
            a, b = _pairs(m)
            c = eta[a] * eta[b] * jnp.asarray(np.where(a == b, 0.5, 1.0))
            rows.append(c[:, None] * jnp.asarray([1.0, 0.0, 0.0])[None, :])
        return jnp.concatenate(rows, axis=0)

    def jacobian(self, eta: Float[Array, " m"]) -> Float[Array, "d 3 m"]:
        """Coefficients C_N (d, 3, m) of the point Jacobians ``N_p = du_p/deta``."""
        return jax.jacfwd(self.position)(eta)

    def inertia(self, eta: Float[Array, " m"]) -> BodyInertia:
        """The mass integrals of :class:`jflex.fem.ffr.BodyInertia` at eta."""
        G, Cu, CN = self.G, self.position(eta), self.jacobian(eta)
        m = self.n_modes
        mass = G[0, 0]
        S = Cu.T @ G[:, 0]
        uu = Cu.T @ G @ Cu
        J = jnp.trace(uu) * jnp.eye(3, dtype=uu.dtype) - uu
        Nbar = jnp.einsum("dia,d->ia", CN, G[:, 0])
        GCN = (G @ CN.reshape(-1, 3 * m)).reshape(-1, 3, m)
        uN = jnp.einsum("dj,dka->jka", Cu, GCN)  # sum w u_j N_ka
        M_tf = _cross_sum(uN)
        M_ff = jnp.einsum("dia,dib->ab", CN, GCN)
        return BodyInertia(mass, S, J, Nbar, M_tf, 0.5 * (M_ff + M_ff.T))

    def inertia_and_velocity_terms(
        self, omega: Float[Array, "3"], eta: Float[Array, " m"], eta_dot: Float[Array, " m"]
    ) -> tuple[BodyInertia, Float[Array, " n"]]:
        """The inertia at eta and the body-frame sums of the quadratic velocity vector
        ``[sum w b, sum w u x b, sum w N^T b]`` (6 + m,) with
        ``b = omega x (omega x u) + 2 omega x u_dot + u_ddot0`` (:mod:`jflex.fem.ffr`)."""
        G = self.G
        Cu = self.position(eta)
        Cud, Cudd = _along(self.position, eta, eta_dot)
        CN = self.jacobian(eta)
        om = jnp.broadcast_to(omega, Cu.shape)
        Cb = jnp.cross(om, jnp.cross(om, Cu)) + 2.0 * jnp.cross(om, Cud) + Cudd
        Gb = G @ Cb
        sums = jnp.concatenate(
            [Gb[0], _cross_sum((Cu.T @ Gb)[:, :, None])[:, 0], jnp.einsum("dia,di->a", CN, Gb)]
        )
        return self.inertia(eta), sums


def _along(fn, x, dx):
    """First and second derivatives of `fn` at x along dx (fn quadratic: exact)."""
    first = lambda y: jax.jvp(fn, (y,), (dx,))[1]
    return first(x), jax.jvp(first, (x,), (dx,))[1]


def _cross_sum(T: Float[Array, "3 3 k"]) -> Float[Array, "3 k"]:
    """``eps_ijk T_jk.`` (3, k): the cross product's contraction of ``T = sum w a_j b_k.``"""
    return jnp.stack([T[1, 2] - T[2, 1], T[2, 0] - T[0, 2], T[0, 1] - T[1, 0]])
