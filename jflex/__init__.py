"""jflex: a JAX engine for flexible multibody dynamics.

Importing jflex switches JAX to float64 (``jax_enable_x64``): the stiff beam models need it.
Set the environment variable ``JFLEX_FLOAT32=1`` before import to leave JAX's default.
"""

import os as _os

import jax as _jax

if _os.environ.get("JFLEX_FLOAT32", "0") != "1":
    _jax.config.update("jax_enable_x64", True)

from . import fem as fem  # noqa: E402

__version__ = "0.1.0"
