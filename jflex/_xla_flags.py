"""XLA CPU's element-wise fusion emitters for jflex's programs: the legacy ones.

jaxlib 0.6 brought XLA CPU a second code generator for fused element-wise kernels (the
MLIR "fusion emitters"), on by default; the first (the LLVM IR elemental emitters) stays
behind ``--xla_cpu_use_fusion_emitters=false``. jflex's programs are hundreds of small
fused kernels, and each costs the new emitters a pipeline of MLIR passes at compile time:
with the legacy emitters the paper's examples compile 1.5-2x faster, the largest programs
somewhat faster, and they run at the same speed (benchmarks/RESULTS.md, "Legacy fusion
emitters"). The operations, and the results to round-off, are the same.

:func:`install` appends the flag to ``XLA_FLAGS``, which XLA reads when JAX starts its
backend (the first computation, or ``jax.devices()``), so it acts only where jflex is
imported before that; set your own ``XLA_FLAGS`` before importing jflex, or append to it
afterwards. It leaves ``XLA_FLAGS`` alone where it already names the flag (the user's
choice), where the installed jaxlib is not one of :data:`KNOWN` (XLA aborts the process on
a flag it does not know), or where ``JFLEX_XLA_FUSION_EMITTERS=1`` asks for XLA's own
(:mod:`jflex.settings`), and where libtpu is installed (its XLA, versioned apart from
jaxlib's, parses ``XLA_FLAGS`` as well). The flag travels with the environment to child
processes; a child that imports jflex recognises it by :data:`ADDED` (and drops it under
``JFLEX_XLA_FUSION_EMITTERS=1``), but a child running another jaxlib, one without the
flag, would abort: start it with ``JFLEX_XLA_FUSION_EMITTERS=1`` in the parent.
"""

from __future__ import annotations

import importlib.util
import os

from . import _internals

NAME = "xla_cpu_use_fusion_emitters"
FLAG = f"--{NAME}=false"
# set to FLAG in the environment when jflex appended it: a child process tells jflex's
# token from the user's
ADDED = "JFLEX_XLA_FLAG_ADDED"
# jaxlib releases (first, last, inclusive) whose XLA has the flag, checked in the wheels'
# binaries: 0.5.0 lacks it, 0.6.0, 0.7.0 and 0.10.2 have it; later releases keep XLA's
# default until checked (upstream is removing the legacy emitters)
KNOWN = ("0.6.0", "0.10.2")

# What install() did: "legacy" (flag set), or why XLA's default stays
state = "not installed"


def knows_flag(jaxlib_version: str | None = None) -> bool:
    """Whether `jaxlib_version` (default: the installed jaxlib) is one of :data:`KNOWN`."""
    if jaxlib_version is None:
        jaxlib_version = _internals.installed_version("jaxlib")
    try:
        return _internals.release_between(jaxlib_version, *KNOWN)
    except ValueError:
        return False


def _named(tokens: list[str]) -> list[str]:
    return [t for t in tokens if t == f"--{NAME}" or t.startswith(f"--{NAME}=")]


def install(keep_xla_default: bool = False) -> str:
    """Append :data:`FLAG` to ``XLA_FLAGS`` where it can act (see the module docstring), or
    with `keep_xla_default` drop the one jflex appended in a parent process; returns and
    records in :data:`state` what was done."""
    global state
    tokens = os.environ.get("XLA_FLAGS", "").split()
    ours = os.environ.get(ADDED) == FLAG and FLAG in tokens
    users = [] if ours else _named(tokens)
    started = _internals.backends_started_or_why()
    if isinstance(started, str):
        state = started
    elif users:
        state = f"XLA_FLAGS's ({users[-1]})"
    elif keep_xla_default and ours and started:
        state = "legacy (JAX's backend was started before jflex could drop the flag)"
    elif keep_xla_default:
        if ours:  # a parent jflex appended it: drop exactly that token
            tokens.remove(FLAG)
            os.environ["XLA_FLAGS"] = " ".join(tokens)
            del os.environ[ADDED]
        state = "XLA's (JFLEX_XLA_FUSION_EMITTERS=1)"
    elif ours:
        state = "legacy"  # appended here before, or by a parent process
    elif not knows_flag():
        jaxlib = _internals.installed_version("jaxlib")
        state = f"XLA's (jaxlib {jaxlib} is not known to have {NAME})"
    elif importlib.util.find_spec("libtpu") is not None:
        state = "XLA's (libtpu is installed: its own XLA reads XLA_FLAGS too)"
    elif started:
        state = "XLA's (JAX's backend was started before jflex was imported)"
    else:
        os.environ["XLA_FLAGS"] = " ".join([*tokens, FLAG])
        os.environ[ADDED] = FLAG
        state = "legacy"
    return state
