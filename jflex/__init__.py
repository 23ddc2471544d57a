"""jflex: a JAX engine for flexible multibody dynamics.

Importing jflex changes five process-wide JAX settings, each with its reason and its
environment variable to leave it out in :mod:`jflex.settings` (:func:`jflex.settings.describe`
reports what is in effect): float64 (``JFLEX_FLOAT32=1`` keeps float32), the persistent
compilation cache in ``~/.cache/jflex/jax`` (``JFLEX_NO_CACHE=1``, ``JFLEX_CACHE_DIR``),
a looped CPU lowering of batched linear algebra that avoids a deadlock of jaxlib 0.10's
batched LAPACK calls under vmap (``JFLEX_LAPACK_BATCHED=1``), XLA CPU's legacy fusion
emitters, which compile jflex's programs faster (``JFLEX_XLA_FUSION_EMITTERS=1``), and one
XLA CPU thread, which runs jflex's many small kernels faster than a pool of one thread per
core (``JFLEX_XLA_THREAD_POOL=1``).
"""

from . import settings as settings

settings.apply()

from . import examples as examples  # noqa: E402
from . import fem as fem  # noqa: E402
from . import mbs as mbs  # noqa: E402
from . import solvers as solvers  # noqa: E402
from ._results import RESULTS as RESULTS  # noqa: E402
from ._results import SimulationError as SimulationError  # noqa: E402
from .fem import Beam as Beam  # noqa: E402
from .fem import BeamSection as BeamSection  # noqa: E402
from .mbs import Model as Model  # noqa: E402
from .settings import disable_compilation_cache as disable_compilation_cache  # noqa: E402
from .settings import enable_compilation_cache as enable_compilation_cache  # noqa: E402
from .simulate import compile_ahead as compile_ahead  # noqa: E402
from .simulate import simulate as simulate  # noqa: E402
from .solution import Solution as Solution  # noqa: E402
from .solvers import static_equilibrium as static_equilibrium  # noqa: E402

__version__ = "0.1.0"
