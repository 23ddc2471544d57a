"""Model order reduction of an elastic body's (M, K): normal modes and Craig-Bampton.

A reduction is a basis T (nf, m) of the elastic coordinates, ``q_f = T eta``. Two bases:

- free-interface normal modes: the m lowest solutions of ``K phi = w^2 M phi`` (the body's
  own reference condition holds its frame, e.g. a cantilever's clamped root), mass
  normalised;
- Craig-Bampton: the m lowest fixed-interface normal modes (the interface coordinates
  held at zero as well) and one static constraint mode per interface coordinate (unit
  value there, the rest of the body in static equilibrium: ``-K_ii^-1 K_ib``). Its
  coordinates are the modal amplitudes followed by the interface coordinates themselves.

Everything is jnp (differentiable in M and K: eigenvectors included, for distinct
eigenvalues); the index sets are static.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jaxtyping import Array, ArrayLike, Float

METHODS = ("free", "craig-bampton")


def normal_modes(
    M: Float[Array, "n n"], K: Float[Array, "n n"]
) -> tuple[Float[Array, " n"], Float[Array, "n n"]]:
    """All solutions of ``K phi = w^2 M phi`` (M positive definite): ``(w^2, Phi)``, w^2
    ascending [rad^2/s^2], Phi (n, n) mass-normalised columns (``Phi^T M Phi = I``)."""
    L = jnp.linalg.cholesky(0.5 * (M + M.T))
    X = jsl.solve_triangular(L, 0.5 * (K + K.T), lower=True)
    S = jsl.solve_triangular(L, X.T, lower=True)
    lam, V = jnp.linalg.eigh(0.5 * (S + S.T))
    return lam, jsl.solve_triangular(L.T, V, lower=False)


def free_interface_basis(
    M: Float[Array, "n n"],
    K: Float[Array, "n n"],
    n_modes: int,
    families: Sequence[int] | None = None,
) -> Float[Array, "n m"]:
    """The `n_modes` lowest mass-normalised normal modes (n, n_modes).

    `families` (static, (n,)): a label per coordinate of uncoupled groups (M and K have no
    terms between two groups, e.g. a straight beam's axial, torsion and two bending
    families). Each group's eigenproblem is solved apart and the modes merged by frequency
    (ties in the order of the labels), so every mode belongs to one group even where two
    groups share a frequency; None: one problem."""
    if families is None:
        return normal_modes(M, K)[1][:, :n_modes]
    families = np.asarray(families)
    lams, cols = [], []
    for f in np.unique(families):
        idx = np.flatnonzero(families == f)
        lam, phi = normal_modes(M[np.ix_(idx, idx)], K[np.ix_(idx, idx)])
        lams.append(lam)
        cols.append(jnp.zeros((M.shape[0], idx.size), dtype=M.dtype).at[idx].set(phi))
    lam, Phi = jnp.concatenate(lams), jnp.concatenate(cols, axis=1)
    return Phi[
        :,
        _merge_order(lam, np.concatenate([np.full(c.shape[1], k) for k, c in enumerate(cols)]))[
            :n_modes
        ],
    ]


def _merge_order(lam, label, rtol: float = 1e-8):
    """Indices sorting `lam` ascending, values within `rtol` of each other counted equal
    and ordered by `label` (static), then by position."""
    lam = jax.lax.stop_gradient(lam)
    tie = jnp.abs(lam[:, None] - lam[None, :]) <= rtol * jnp.maximum(
        jnp.abs(lam[:, None]), jnp.abs(lam[None, :])
    )
    pos = np.arange(lam.size)
    first = (label[None, :] < label[:, None]) | (
        (label[None, :] == label[:, None]) & (pos[None, :] < pos[:, None])
    )
    before = jnp.where(tie, jnp.asarray(first), lam[None, :] < lam[:, None])
    return jnp.argsort(jnp.sum(before, axis=1))


def craig_bampton_basis(
    M: Float[Array, "n n"],
    K: Float[Array, "n n"],
    interface: Sequence[int],
    n_modes: int,
    families: Sequence[int] | None = None,
) -> Float[Array, "n k"]:
    """Craig-Bampton basis (n, n_modes + len(interface)): fixed-interface normal modes,
    then the static constraint modes of the `interface` coordinates (static indices);
    `families` as for :func:`free_interface_basis`."""
    n = M.shape[0]
    b = np.asarray(sorted(set(int(i) for i in interface)), dtype=int)
    i = np.setdiff1d(np.arange(n), b)
    Kii, Kib = K[np.ix_(i, i)], K[np.ix_(i, b)]
    fam = None if families is None else np.asarray(families)[i]
    phi = free_interface_basis(M[np.ix_(i, i)], Kii, n_modes, fam)
    psi = -jnp.linalg.solve(0.5 * (Kii + Kii.T), Kib)
    T = jnp.zeros((n, n_modes + b.size), dtype=M.dtype)
    T = T.at[i, :n_modes].set(phi).at[i, n_modes:].set(psi)
    return T.at[b, n_modes + np.arange(b.size)].set(1.0)


class ModeReport(eqx.Module):
    """What the normal modes of a reduced body capture: `frequencies` [Hz] (m,),
    `effective_mass` [kg] (m, 3) in the body frame's x, y, z (``(Nbar phi)^2`` of the
    mass-normalised mode phi, ``Nbar = sum w N`` the translation coupling of the FFR mass
    matrix) and `mass` [kg] the body's mass. Over all modes of a body, the effective masses
    add up to what its reference condition leaves free to move."""

    frequencies: Float[Array, " m"]
    effective_mass: Float[Array, "m 3"]
    mass: Float[Array, ""]

    def table(self) -> str:
        """A text table: mode, frequency [Hz], effective mass in x, y, z [% of the mass]."""
        f = np.asarray(self.frequencies)
        em = 100.0 * np.asarray(self.effective_mass) / float(self.mass)
        lines = ["mode  frequency [Hz]  eff. mass x [%]    y [%]    z [%]"]
        for k in range(f.size):
            x, y, z = em[k]
            lines.append(f"{k + 1:4d}  {f[k]:14.5g}  {x:15.2f} {y:8.2f} {z:8.2f}")
        x, y, z = em.sum(axis=0)
        lines.append(f"{'sum':>4}  {'':14}  {x:15.2f} {y:8.2f} {z:8.2f}")
        return "\n".join(lines)


def mode_report(
    M: Float[Array, "m m"],
    K: Float[Array, "m m"],
    Nbar: Float[Array, "3 m"],
    mass: Float[ArrayLike, ""],
    *,
    normal: bool = False,
) -> ModeReport:
    """:class:`ModeReport` of a reduced body from its reduced mass and stiffness (m, m) and
    its translation coupling Nbar (3, m) at the undeformed state. `normal`: the coordinates
    are already mass-normalised normal modes (M = I, K diagonal; a free-interface basis),
    reported as they are, in their order (a new eigenproblem would mix modes of equal
    frequency); otherwise the reduced problem's own modes."""
    if normal:
        lam, Phi = jnp.diag(K), jnp.eye(K.shape[0], dtype=K.dtype)
    else:
        lam, Phi = normal_modes(M, K)
    freq = jnp.sqrt(jnp.maximum(lam, 0.0)) / (2.0 * jnp.pi)
    return ModeReport(freq, (Nbar @ Phi).T ** 2, jnp.asarray(mass))
