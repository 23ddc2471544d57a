"""The persistent compilation cache: on by default, a second process with the same model
structure loads `simulate`'s program from disk (counted by JAX's own monitoring events,
not by timing), with the same result as a fresh compile; JFLEX_NO_CACHE=1 leaves JAX's
cache settings alone."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# A rigid pendulum with the explicit solver: the smallest model whose simulate program
# compiles for longer than the cache's threshold. Prints JAX's cache events and the dir.
_SCRIPT = """
import json, sys
import jax, jax.monitoring as mon
counts = {}
mon.register_event_listener(lambda name, **kw: counts.__setitem__(name, counts.get(name, 0) + 1))
import jflex
from jflex import mbs
m = jflex.Model(
    [mbs.RigidBody("bob", 1.0, com=(0.0, -1.0, 0.0))],
    [mbs.Revolute("pin", "ground", "bob", axis=(0, 0, 1), q0=float(sys.argv[1]))],
    gravity=(0.0, -9.81, 0.0),
)
sol = jflex.simulate(m, 0.2, n_save=5, solver=jflex.solvers.Explicit())
print(json.dumps({
    "hits": counts.get("/jax/compilation_cache/cache_hits", 0),
    "misses": counts.get("/jax/compilation_cache/cache_misses", 0),
    "dir": jax.config.jax_compilation_cache_dir,
    "enabled": jax.config.jax_enable_compilation_cache,
    "q_end": float(sol.q_end[0]),
}))
"""


def _run(env_extra, q0="0.3"):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JFLEX_", "JAX_COMP"))}
    env.update(env_extra, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, q0],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("jflex-cache")


def test_second_process_loads_simulate_from_disk(cache_dir):
    first = _run({"JFLEX_CACHE_DIR": str(cache_dir)})
    assert first["dir"] == str(cache_dir) and first["enabled"]
    assert first["hits"] == 0 and first["misses"] >= 1
    entries = [p.name for p in cache_dir.iterdir()]
    # the integrator program was written: diffrax's host callbacks are kept out of it
    assert any(name.startswith("jit__integrate") for name in entries), entries
    # another process, same structure, another parameter value: no compile of simulate
    second = _run({"JFLEX_CACHE_DIR": str(cache_dir)}, q0="0.5")
    assert second["hits"] >= 1 and second["misses"] == 0
    # the same program from disk gives the same result as a fresh compile
    # JFLEX_NO_CACHE=1 leaves JAX's settings alone
    fresh = _run({"JFLEX_NO_CACHE": "1"}, q0="0.5")
    assert fresh["dir"] is None and fresh["hits"] == 0 and fresh["misses"] == 0
    assert second["q_end"] == fresh["q_end"]


def test_enable_and_disable_at_run_time(tmp_path):
    import jax

    import jflex
    from jflex import _cache

    before = (jax.config.jax_compilation_cache_dir, jax.config.jax_enable_compilation_cache)
    try:
        d = jflex.enable_compilation_cache(tmp_path / "cache")
        assert d == tmp_path / "cache" and d.is_dir()
        assert jflex.settings.describe()["compilation_cache"] == str(d)
        jflex.disable_compilation_cache()
        assert jflex.settings.describe()["compilation_cache"] is None
    finally:
        jax.config.update("jax_compilation_cache_dir", before[0])
        jax.config.update("jax_enable_compilation_cache", before[1])
        _cache._reset()
