"""The batched triangular-solve lowering of jflex._lapack (jaxlib's batched LAPACK path
deadlocks under vmap on a 2-thread pool)."""

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

import jflex  # noqa: F401  (installs the lowering)


def _solve(a, b):
    return jax.scipy.linalg.solve_triangular(a, b, lower=True)


def _hlo(f, *args):
    return jax.jit(f).lower(*args).as_text()


def test_batched_solves_use_xla_and_single_ones_lapack():
    a = jnp.eye(4)
    b = jnp.ones(4)
    assert "trsm" in _hlo(_solve, a, b)
    batched = _hlo(jax.vmap(_solve), jnp.stack([a] * 6), jnp.stack([b] * 6))
    assert "trsm" not in batched and "triangular_solve" in batched


def test_batched_solves_agree_with_scipy():
    rng = np.random.default_rng(0)
    a = np.tril(rng.normal(size=(8, 12, 12))) + 12 * np.eye(12)
    b = rng.normal(size=(8, 12, 3))
    got = jax.vmap(_solve)(a, b)
    ref = np.stack([scipy.linalg.solve_triangular(ai, bi, lower=True) for ai, bi in zip(a, b)])
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13)


def test_vmapped_newton_and_cholesky_solves_equal_the_loop():
    """The shape of program that hung (an optimistix Newton solve, then a Cholesky solve,
    over a batch of 6; the hang itself needs a larger program such as the Campbell diagram
    of tests/studies/test_linearize.py): with the XLA lowering it equals the loop."""
    import optimistix as optx

    def member(c):
        root = optx.root_find(
            lambda x, c: x**3 + x - c, optx.Newton(rtol=1e-12, atol=1e-12), jnp.ones(c.shape), c
        ).value
        m = jnp.eye(c.shape[0]) * (2.0 + c[0]) + 0.1
        return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(m), root)

    cs = jnp.linspace(1.0, 3.0, 6 * 60).reshape(6, 60)
    batched = jax.jit(jax.vmap(member))(cs)
    looped = jnp.stack([jax.jit(member)(c) for c in cs])
    np.testing.assert_allclose(batched, looped, rtol=1e-13, atol=1e-14)
