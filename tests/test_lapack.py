"""The batched linear-algebra lowerings of jflex._lapack (jaxlib 0.10's batched LAPACK path
deadlocks under vmap on a 2-thread pool)."""

import json
import os
import re
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jflex  # noqa: F401  (installs the lowerings)


def _solve(a, b):
    return jax.scipy.linalg.solve_triangular(a, b, lower=True)


def _hlo(f, *args):
    return jax.jit(f).lower(*args).as_text()


def _lapack_batch_dims(text):
    """``num_batch_dims`` of every LAPACK custom call in lowered text."""
    calls = [line for line in text.splitlines() if "custom_call @lapack_" in line]
    return [int(re.search(r'num_batch_dims = "(\d+)"', line).group(1)) for line in calls]


def test_batched_triangular_solves_call_trsm_one_matrix_at_a_time():
    a = jnp.eye(4)
    b = jnp.ones(4)
    assert _lapack_batch_dims(_hlo(_solve, a, b)) == [0]
    batched = _hlo(jax.vmap(_solve), jnp.stack([a] * 6), jnp.stack([b] * 6))
    assert "lapack_dtrsm_ffi" in batched and _lapack_batch_dims(batched) == [0]


def test_batched_solves_agree_with_scipy():
    rng = np.random.default_rng(0)
    a = np.tril(rng.normal(size=(8, 12, 12))) + 12 * np.eye(12)
    b = rng.normal(size=(8, 12, 3))
    got = jax.vmap(_solve)(a, b)
    ref = np.stack([scipy.linalg.solve_triangular(ai, bi, lower=True) for ai, bi in zip(a, b)])
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13)


_rng = np.random.default_rng(1)
_general = _rng.normal(size=(2, 3, 9, 9))
_spd = _general @ np.swapaxes(_general, -1, -2) + 9 * np.eye(9)
_tall = _rng.normal(size=(2, 3, 9, 4))

# Each decomposition jflex reaches (LU in solve, inv and optimistix/lineax Newton; Cholesky;
# eigh and eig in the modal analysis; SVD in pinv; QR for completeness), over a (2, 3) batch.
_DECOMPOSITIONS = {
    "getrf": (jax.scipy.linalg.lu_factor, _general, "lapack_dgetrf_ffi"),
    "potrf": (jnp.linalg.cholesky, _spd, "lapack_dpotrf_ffi"),
    "syevd": (jnp.linalg.eigh, _spd, "lapack_dsyevd_ffi"),
    "geev": (jnp.linalg.eig, _general, "lapack_dgeev_ffi"),
    "gesdd": (jnp.linalg.svd, _general, "lapack_dgesdd_ffi"),
    "pinv": (jnp.linalg.pinv, _tall, "lapack_dgesdd_ffi"),
    "geqrf": (jnp.linalg.qr, _tall, "lapack_dgeqrf_ffi"),
}


@pytest.mark.parametrize("name", sorted(_DECOMPOSITIONS))
def test_batched_decompositions_call_lapack_one_matrix_at_a_time(name):
    f, x, target = _DECOMPOSITIONS[name]
    single = _hlo(f, x[0, 0])
    batched = _hlo(jax.vmap(jax.vmap(f)), x)
    assert target in single and _lapack_batch_dims(single) and max(_lapack_batch_dims(single)) == 0
    assert target in batched and _lapack_batch_dims(batched) == [0] * len(
        _lapack_batch_dims(batched)
    )


@pytest.mark.parametrize("name", sorted(_DECOMPOSITIONS))
def test_batched_decompositions_equal_the_unbatched_ones(name):
    f, x, _ = _DECOMPOSITIONS[name]
    got = jax.jit(jax.vmap(jax.vmap(f)))(x)
    one = jax.jit(f)
    ref = [[one(x[i, j]) for j in range(x.shape[1])] for i in range(x.shape[0])]
    for k, leaf in enumerate(jax.tree.leaves(got)):
        want = np.stack([np.stack([jax.tree.leaves(r)[k] for r in row]) for row in ref])
        np.testing.assert_allclose(leaf, want, rtol=1e-13, atol=1e-13)


def test_batched_decompositions_agree_with_scipy():
    x = _general[0]
    lu, piv = jax.vmap(jax.scipy.linalg.lu_factor)(x)
    w = jax.vmap(jnp.linalg.eigvalsh)(_spd[0])
    chol = jax.vmap(jnp.linalg.cholesky)(_spd[0])
    for i in range(x.shape[0]):
        lu_ref, piv_ref = scipy.linalg.lu_factor(x[i])
        np.testing.assert_allclose(lu[i], lu_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(piv[i], piv_ref)
        np.testing.assert_allclose(w[i], scipy.linalg.eigvalsh(_spd[0, i]), rtol=1e-12)
        np.testing.assert_allclose(
            chol[i], scipy.linalg.cholesky(_spd[0, i], lower=True), rtol=1e-12
        )


def test_vmapped_newton_and_cholesky_solves_equal_the_loop():
    """The shape of program that hung (an optimistix Newton solve, then a Cholesky solve,
    over a batch of 6; the hang itself needs a larger program, such as the Campbell diagram
    below): with the rerouted lowerings it equals the loop."""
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


_CAMPBELL = """
import json
import numpy as np
from jflex.examples import spin_up_beam
from jflex.studies import campbell
A = 1e-6; I = A**2 / 12; E = 1000.0 * A / I
build = lambda w: spin_up_beam(length=1.0, area=A, density=1000.0, second_moment=I,
                               youngs_modulus=E, shear_modulus=E / 2.6, omega_s=w, T_s=1.0,
                               n_elements=10, rotary_inertia=False)
f = campbell(build, np.arange(0, 13.0, 2), 12, t=2.0).frequencies
print(json.dumps(np.asarray(f).tolist()))
"""

# EI / (rho A L^4) = 1: the clamped-free Euler-Bernoulli beam at rest has omega = (beta L)^2
# with beta L = 1.875104, 4.694091 (both bending planes); spinning, the first mode follows
# Southwell's rule omega^2 = omega_0^2 + K Omega^2 with K = 1.1933 flapwise (out of the
# plane) and K - 1 in the plane of rotation (uniform cantilever, no hub radius).
_AT_REST = (1.875104069**2, 4.694091133**2)
_SOUTHWELL_K = 1.1933


def test_campbell_diagram_over_seven_speeds_finishes():
    """Issue 18: with jaxlib's batched LAPACK calls this never returned on 2 cores (it idles
    inside ``lapack_dgetrf_ffi`` -> ``ParallelBatchMap``); in its own process, so that a
    hang fails by the time limit instead of stalling the suite. The bending frequencies rise
    with the spin speed (centrifugal stiffening), start at the analytical ones and follow
    Southwell's rule at 2 rad/s."""
    env = {k: v for k, v in os.environ.items() if k != "JFLEX_LAPACK_BATCHED"}
    done = subprocess.run(
        [sys.executable, "-c", _CAMPBELL], capture_output=True, text=True, timeout=420, env=env
    )
    assert done.returncode == 0, done.stderr[-2000:]
    f = np.array(json.loads(done.stdout.strip().splitlines()[-1]))
    assert f.shape == (7, 12) and np.all(np.isfinite(f))
    assert np.all(np.diff(f, axis=0) > 0)
    # 10 cubic elements: the FE frequencies lie above the exact ones, by < 1e-5 and < 1e-4
    np.testing.assert_allclose(f[0, :4], np.repeat(_AT_REST, 2), rtol=1e-4)
    assert np.all(f[0, :4] >= np.repeat(_AT_REST, 2) * (1 - 1e-9))
    # at 2 rad/s (Omega^2 / omega_0^2 = 0.32) Southwell's linear rule holds to 1e-3
    lag, flap = (np.sqrt(_AT_REST[0] ** 2 + k * 2.0**2) for k in (_SOUTHWELL_K - 1, _SOUTHWELL_K))
    np.testing.assert_allclose(f[1, :2], [lag, flap], rtol=1e-3)
