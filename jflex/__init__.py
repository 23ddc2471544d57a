"""jflex: a JAX engine for flexible multibody dynamics.

Importing jflex switches JAX to float64 (``jax_enable_x64``): the stiff beam models need it.
Set the environment variable ``JFLEX_FLOAT32=1`` before import to leave JAX's default.
It also turns on JAX's persistent compilation cache (``~/.cache/jflex/jax``; set
``JFLEX_NO_CACHE=1`` to leave it off, ``JFLEX_CACHE_DIR`` to move it; see
:func:`enable_compilation_cache`). On CPU it keeps batched linear algebra (LU, Cholesky,
eigen, SVD, QR, triangular solves) off jaxlib's batched LAPACK calls (:mod:`jflex._lapack`:
in jaxlib 0.10 they can deadlock under vmap).
"""

import os as _os

import jax as _jax

if _os.environ.get("JFLEX_FLOAT32", "0") != "1":
    _jax.config.update("jax_enable_x64", True)

from . import _cache, _lapack  # noqa: E402

_lapack.install()  # batched LAPACK decompositions off jaxlib's deadlocking thread-pool path

_cache._enable_at_import()

from . import examples as examples  # noqa: E402
from . import fem as fem  # noqa: E402
from . import mbs as mbs  # noqa: E402
from . import solvers as solvers  # noqa: E402
from ._cache import disable_compilation_cache as disable_compilation_cache  # noqa: E402
from ._cache import enable_compilation_cache as enable_compilation_cache  # noqa: E402
from ._results import RESULTS as RESULTS  # noqa: E402
from ._results import SimulationError as SimulationError  # noqa: E402
from .fem import Beam as Beam  # noqa: E402
from .fem import BeamSection as BeamSection  # noqa: E402
from .mbs import Model as Model  # noqa: E402
from .simulate import simulate as simulate  # noqa: E402
from .solution import Solution as Solution  # noqa: E402
from .solvers import static_equilibrium as static_equilibrium  # noqa: E402

__version__ = "0.1.0"
