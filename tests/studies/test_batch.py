"""Batches: ``jax.vmap`` over 16 parameter sets equals a Python loop to round-off, the
device-sharded sweep equals the unsharded one (4 forced CPU devices, in a subprocess),
and the batch helpers check their input. The runs use generalized-alpha with fixed 1 ms
steps (quick to compile; vmap of the adaptive implicit route: tests/studies/test_sweep.py
and the spin-up example's sweeps)."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest

from jflex import studies
from jflex.examples import stiff_spin_up_beam
from jflex.solvers import GeneralizedAlpha

T1 = 0.2
TS = np.linspace(0.0, T1, 5)
SOLVER = GeneralizedAlpha(dt=1e-3)


def _build(p):
    return stiff_spin_up_beam(n_elements=1, T_s=1.0, **p)


def _out(sol):
    return sol.tip_deflection("beam")[:, 1]


def _batch(n):
    rng = np.random.default_rng(0)
    return {
        "youngs_modulus": 7e10 * (1 + 0.3 * rng.uniform(-1, 1, n)),
        "omega_s": 6.0 * (1 + 0.5 * rng.uniform(-1, 1, n)),
        "tip_mass": 2.0 * rng.uniform(0, 1, n),
    }


def test_vmap_equals_python_loop():
    f = studies.trajectory(_build, _out, T1, ts=TS, solver=SOLVER)
    batch = _batch(16)
    batched = np.asarray(jax.vmap(f)(batch))
    loop = np.stack([np.asarray(f({k: v[i] for k, v in batch.items()})) for i in range(16)])
    assert batched.shape == (16, TS.size)
    # batched arithmetic differs from the unbatched one only by round-off, which can flip
    # a Newton stopping decision (each member iterates on its own under vmap): the bound
    # is the Newton tolerance (1e-8 relative), far above round-off
    scale = np.max(np.abs(loop))
    assert np.max(np.abs(batched - loop)) <= 1e-8 * scale
    assert np.min(np.abs(loop[:, -1])) > 0 and np.ptp(loop[:, -1]) > 0.1 * scale  # all differ


SHARDED = textwrap.dedent(
    """
    import json, jax, numpy as np
    from jflex import studies
    from jflex.examples import stiff_spin_up_beam
    from jflex.solvers import GeneralizedAlpha

    def build(p):
        return stiff_spin_up_beam(n_elements=1, T_s=1.0, **p)

    ts = np.linspace(0.0, 0.2, 5)
    f = studies.trajectory(
        build, lambda s: s.tip_deflection("beam")[:, 1], 0.2, ts=ts,
        solver=GeneralizedAlpha(dt=1e-3),
    )
    batch = {"omega_s": np.linspace(3.0, 9.0, 6), "tip_mass": np.linspace(0.0, 3.0, 6)}
    sharded = studies.sharded_map(f, batch)
    plain = np.asarray(jax.vmap(f)(batch))
    print(json.dumps({"devices": len(jax.devices()), "shape": list(sharded.shape),
                      "err": float(np.max(np.abs(sharded - plain))),
                      "scale": float(np.max(np.abs(plain)))}))
    """
)


def test_sharded_sweep_equals_unsharded():
    """6 members over 4 devices (padded to 8): each device integrates two members."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4")
    root = Path(__file__).resolve().parents[2]
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, "-c", SHARDED], env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["devices"] == 4 and res["shape"] == [6, 5]
    assert res["err"] <= 1e-8 * res["scale"] and res["scale"] > 0  # as vmap == loop


def test_batch_helpers_check_their_input():
    with pytest.raises(ValueError, match="different leading sizes"):
        studies.batch.batch_size({"a": np.zeros(3), "b": np.zeros(4)})
    b = studies.stack([{"a": 1.0, "b": 2.0}, {"a": 3.0, "b": 4.0}])
    np.testing.assert_array_equal(b["a"], [1.0, 3.0])
    assert studies.batch.batch_size(b) == 2
    # one device: sharded_map is vmap
    out = studies.sharded_map(lambda p: p["a"] * p["b"], b, devices=jax.devices()[:1])
    np.testing.assert_array_equal(out, [2.0, 12.0])
