"""jflex.solvers._packed: a while loop with its scalar carries packed by dtype gives what
``jax.lax.while_loop`` gives, bit for bit, under jit, vmap and reverse-mode AD (equinox's
checkpointed loop), and its compiled loop carries one buffer per scalar dtype."""

import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jflex.solvers import _packed


def _cond(c):
    return (c["k"] < 7) & ~c["flags"]["done"]


def _body(c):
    x = c["x"] * jnp.cos(c["t"]) + c["h"]
    return dict(
        x=x,
        t=c["t"] + c["h"],
        h=0.9 * c["h"],
        k=c["k"] + 1,
        flags=dict(done=jnp.max(jnp.abs(x)) > 50.0, any_neg=jnp.any(x < 0) | c["flags"]["any_neg"]),
        hist=c["hist"].at[c["k"]].set(jnp.sum(x)),
    )


def _init(x0, h):
    return dict(
        x=x0,
        t=jnp.asarray(0.3),
        h=h,
        k=jnp.asarray(0),
        flags=dict(done=jnp.asarray(False), any_neg=jnp.asarray(False)),
        hist=jnp.zeros(8),
    )


def test_the_packed_loop_equals_laxs_bitwise():
    x0, h = jnp.linspace(-1.0, 2.0, 5), jnp.asarray(0.7)
    ours = jax.jit(lambda x0, h: _packed.while_loop(_cond, _body, _init(x0, h)))(x0, h)
    theirs = jax.jit(lambda x0, h: jax.lax.while_loop(_cond, _body, _init(x0, h)))(x0, h)
    assert jax.tree.structure(ours) == jax.tree.structure(theirs)
    for a, b in zip(jax.tree.leaves(ours), jax.tree.leaves(theirs)):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    assert int(ours["k"]) == 7 and bool(ours["flags"]["any_neg"])  # the loop did run
    # under vmap, each member stops on its own
    hs = jnp.asarray([0.1, 0.7, 3.0])
    f = lambda loop: jax.vmap(lambda h: loop(_cond, _body, _init(x0, h)))(hs)
    for a, b in zip(jax.tree.leaves(f(_packed.while_loop)), jax.tree.leaves(f(jax.lax.while_loop))):
        np.testing.assert_array_equal(a, b)


def test_reverse_mode_through_equinoxs_checkpointed_loop_with_a_buffer():
    x0 = jnp.linspace(-1.0, 2.0, 5)

    def loss(h, run, **kw):
        out = run(_cond, _body, _init(x0, h), **kw)
        return jnp.sum(out["hist"] ** 2) + out["t"]

    kw = dict(max_steps=8, kind="checkpointed", checkpoints=3, buffers=lambda c: c["hist"])
    ours = jax.grad(lambda h: loss(h, _packed.while_loop, loop=eqxi.while_loop, **kw))(0.7)
    theirs = jax.grad(lambda h: loss(h, eqxi.while_loop, **kw))(0.7)
    np.testing.assert_array_equal(ours, theirs)
    # against central differences of the plain loop (the same function of h)
    e = 1e-6
    fd = (loss(0.7 + e, jax.lax.while_loop) - loss(0.7 - e, jax.lax.while_loop)) / (2 * e)
    np.testing.assert_allclose(ours, fd, rtol=1e-6)


def test_the_compiled_loop_carries_one_buffer_per_scalar_dtype():
    x0, h = jnp.linspace(-1.0, 2.0, 5), jnp.asarray(0.7)
    hlo = (
        jax.jit(lambda x0, h: _packed.while_loop(_cond, _body, _init(x0, h))).lower(x0, h).as_text()
    )
    line = next(ln for ln in hlo.splitlines() if "stablehlo.while" in ln)
    # x, hist; then (t, h) as f64[2], k as i64[1] (or i32[1]), (done, any_neg) as i1[2]
    assert line.count("%iterArg") == 5, line


def test_a_scalar_whose_type_changes_is_refused():
    """As lax.while_loop refuses a carry whose type changes, the packed loop does, rather
    than casting it into its dtype's vector (a float counter truncated to 0 would never
    advance)."""
    init = dict(k=jnp.asarray(0), x=jnp.zeros(3))
    for bad in (lambda c: dict(c, k=c["k"] + 0.25), lambda c: dict(c, k=c["k"] > 0)):
        with pytest.raises(TypeError, match="carried scalar of int"):
            _packed.while_loop(lambda c: c["k"] < 3, bad, init)
