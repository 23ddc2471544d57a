import os
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# the persistent compilation cache of the suite (not the user's ~/.cache/jflex): a second
# run, or a CI run that restores this directory, skips XLA compilation of unchanged programs
os.environ.setdefault("JFLEX_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jflex-cache"))
os.environ.setdefault("MPLBACKEND", "Agg")
# the solid-link example's exported FE data (random geometries in the parameter tests)
os.environ.setdefault("JFLEX_FE_DIR", str(Path(__file__).resolve().parents[1] / ".jflex-cache-fe"))

import jax  # noqa: E402

import jflex  # noqa: E402,F401  (enables float64)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_code():
    """Drop each module's compiled executables when it is done: a long test process keeps
    hundreds of XLA programs otherwise (CI saw XLA's compiler crash late in such a run)."""
    yield
    jax.clear_caches()
