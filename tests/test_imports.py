"""jflex's modules import only their own layer and the layers below, without cycles.

Every module of the package is parsed (ast, nothing is imported) and its jflex imports are
collected: top level and inside functions, relative ones resolved against the module's
package. ``from pkg import name`` counts as an import of the submodule ``pkg.name`` where
that is a module, else of ``pkg`` itself. Imports under ``if TYPE_CHECKING:`` do not run,
so they take no part in the cycle check; they still must respect the layers. A package
``__init__`` importing its own submodules is an edge like any other (a cycle only where a
submodule imports the package back). ``jflex/__init__.py`` is exempt from the layers (it
re-exports the public API); a module importing ``jflex`` itself sits at least as high as
the highest layer ``jflex/__init__.py`` imports.
"""

from __future__ import annotations

import ast
import fnmatch
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "jflex"

# Layers, lowest first: a module may import its own layer and those below. A pattern names
# a module and, for a package, everything in it.
LAYERS: dict[str, tuple[str, ...]] = {
    "base": (
        "jflex._arrays",
        "jflex._checks",
        "jflex._math",
        "jflex._results",
        "jflex._cache",
        "jflex._lapack",
        "jflex._xla_flags",
        "jflex._threads",
        "jflex._internals",
        "jflex._ahead",
        "jflex.settings",
    ),
    "fem": ("jflex.fem",),
    "mbs": ("jflex.mbs",),
    "solvers": ("jflex.solvers",),
    # geometry only needs fem and mbs; it is placed with the solution it draws
    "simulate": ("jflex.simulate", "jflex.solution", "jflex.geometry"),
    # examples build models and call solvers.static_equilibrium (the manipulator's
    # initial state): they sit above the solvers, beside the studies
    "studies": ("jflex.studies", "jflex.examples"),
    # results reads/writes an example's result files, so it sits above the examples;
    # plotting imports no jflex module but is an output, drawn by animation
    "outputs": ("jflex.results", "jflex.plotting", "jflex.animation", "jflex.vtk"),
    "runner": ("jflex.runner*", "jflex.reproduce", "jflex.sweep"),
    "cli": ("jflex.cli",),
}
EXEMPT = {"jflex"}  # jflex/__init__.py

# Temporary allowances for violations that other work in progress removes; the lead empties
# this after merging: {(importer, imported): reason}.
KNOWN_VIOLATIONS: dict[tuple[str, str], str] = {}


def module_name(path: Path, root: Path) -> str:
    """``jflex.fem.beam`` for ``<root>/jflex/fem/beam.py``, ``jflex.fem`` for its
    ``__init__.py``."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules(root: Path) -> dict[str, Path]:
    """Every module of the package in `root`, by dotted name."""
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def _type_checking_blocks(tree: ast.AST) -> set[int]:
    """ids of the nodes under ``if TYPE_CHECKING:`` / ``if typing.TYPE_CHECKING:``."""
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else getattr(test, "attr", None)
            if name == "TYPE_CHECKING":
                for child in node.body:
                    inside.update(id(n) for n in ast.walk(child))
    return inside


def imports(source: str, name: str, is_package: bool, known: set[str]) -> list[tuple[str, bool]]:
    """The jflex modules `source` (module `name`) imports, each with whether it runs (False
    under ``TYPE_CHECKING``). `known`: the package's module names, to tell a submodule
    from a name defined in a package's ``__init__``."""
    root = name.split(".")[0]
    package = name if is_package else name.rpartition(".")[0]
    tree = ast.parse(source)
    typing_only = _type_checking_blocks(tree)
    out = []
    for node in ast.walk(tree):
        runs = id(node) not in typing_only
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level - 1 >= len(base):
                    raise ValueError(f"{name}: relative import above the package")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [
                f"{module}.{a.name}" if f"{module}.{a.name}" in known else module
                for a in node.names
            ]
        else:
            continue
        for target in targets:
            if target == root or target.startswith(root + "."):
                # `import jflex.fem.beam` and `from jflex.fem.beam import X` name the
                # deepest module that exists
                while target not in known and "." in target:
                    target = target.rpartition(".")[0]
                out.append((target, runs))
    return out


def import_graph(root: Path) -> dict[str, list[tuple[str, bool]]]:
    """``{module: [(imported module, runs)]}`` for every module of the package in `root`."""
    mods = modules(root)
    known = set(mods)
    return {
        name: imports(p.read_text(), name, p.name == "__init__.py", known)
        for name, p in mods.items()
    }


def layer_of(name: str, layers: dict[str, tuple[str, ...]] = LAYERS) -> int | None:
    """The index of `name`'s layer (the most specific pattern wins), None if unplaced."""
    best = None
    for i, patterns in enumerate(layers.values()):
        for pattern in patterns:
            if fnmatch.fnmatchcase(name, pattern) or fnmatch.fnmatchcase(name, pattern + ".*"):
                if best is None or len(pattern) > best[0]:
                    best = (len(pattern), i)
    return None if best is None else best[1]


def cycles(graph: dict[str, list[tuple[str, bool]]]) -> list[list[str]]:
    """The import cycles (strongly connected components, runtime imports only)."""
    edges = {m: sorted({t for t, runs in ts if runs and t != m}) for m, ts in graph.items()}
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def layer_violations(
    graph: dict[str, list[tuple[str, bool]]],
    layers: dict[str, tuple[str, ...]] = LAYERS,
    exempt: set[str] = EXEMPT,
) -> list[str]:
    """Each import of a higher layer, and each module no layer places, as a message."""
    names = list(layers)
    placed = {m: layer_of(m, layers) for m in graph}
    for m in exempt:  # importing the package itself pulls in what its __init__ imports
        levels = [placed[t] for t, _ in graph.get(m, ()) if placed.get(t) is not None]
        placed[m] = max(levels, default=0)
    out = []
    for m, targets in sorted(graph.items()):
        if m in exempt:
            continue
        if placed[m] is None:
            out.append(f"{m}: in no layer (add it to LAYERS)")
            continue
        for t, _ in sorted(set(targets)):
            if placed.get(t) is not None and placed[t] > placed[m]:
                out.append(
                    f"{m} ({names[placed[m]]}) imports {t} ({names[placed[t]]})"
                    + (" (jflex/__init__ pulls in that layer)" if t in exempt else "")
                )
    return out


def _known(message: str) -> bool:
    return any(
        message.startswith(f"{a} (") and f" imports {b} (" in message for a, b in KNOWN_VIOLATIONS
    )


# --- the package itself ----------------------------------------------------------------


@pytest.fixture(scope="module")
def graph():
    return import_graph(PACKAGE)


def test_every_module_is_read(graph):
    assert {"jflex", "jflex.fem.beam", "jflex.simulate", "jflex.cli"} <= set(graph)
    assert ("jflex.fem.ffr", True) in graph["jflex.fem.beam"]  # `from . import ffr`


def test_no_import_cycles(graph):
    assert cycles(graph) == []


def test_layers(graph):
    assert [v for v in layer_violations(graph) if not _known(v)] == []


def test_known_violations_are_still_violations(graph):
    """An allowance that no longer matches a violation must be removed."""
    found = layer_violations(graph)
    for a, b in KNOWN_VIOLATIONS:
        assert any(v.startswith(f"{a} (") and f" imports {b} (" in v for v in found), (a, b)


# --- the checker, on synthetic packages ------------------------------------------------


def _package(tmp_path: Path, files: dict[str, str]) -> dict[str, list[tuple[str, bool]]]:
    root = tmp_path / "jflex"
    for rel, source in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(source)
    return import_graph(root)


_CLEAN = {
    "__init__.py": "from . import fem, mbs\nfrom .mbs import Model\n",
    "_math.py": "",
    "fem/__init__.py": "from .beam import Beam\n",
    "fem/beam.py": "from .. import _math\nfrom . import shape\n",
    "fem/shape.py": "",
    "mbs/__init__.py": "from .model import Model\n",
    "mbs/model.py": "from ..fem import beam\nfrom jflex.fem.shape import N\n",
    "solvers/__init__.py": "",
    "solvers/static.py": "import jflex.mbs.model\n",
    "cli.py": "import jflex\n",
}


def test_a_clean_package_passes(tmp_path):
    g = _package(tmp_path, _CLEAN)
    assert g["jflex.fem.beam"] == [("jflex._math", True), ("jflex.fem.shape", True)]
    assert g["jflex.mbs.model"] == [("jflex.fem.beam", True), ("jflex.fem.shape", True)]
    assert cycles(g) == [] and layer_violations(g) == []


@pytest.mark.parametrize(
    "importer, source, message",
    [
        (
            "fem/shape.py",
            "from ..mbs import model\n",
            "jflex.fem.shape (fem) imports jflex.mbs.model (mbs)",
        ),
        (
            "fem/shape.py",
            "def f():\n    from jflex.solvers import static\n",
            "imports jflex.solvers.static (solvers)",
        ),
        (
            "mbs/model.py",
            "import jflex.simulate\n",
            "jflex.mbs.model (mbs) imports jflex.simulate (simulate)",
        ),
        ("solvers/static.py", "from .. import studies\n", "imports jflex.studies (studies)"),
        ("solvers/static.py", "from jflex.cli import main\n", "imports jflex.cli (cli)"),
        (
            "mbs/model.py",
            "import jflex\n",
            "imports jflex (studies) (jflex/__init__ pulls in that layer)",
        ),
        (
            "fem/shape.py",
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..mbs import Model\n",
            "imports jflex.mbs (mbs)",
        ),
        ("mystery.py", "", "jflex.mystery: in no layer"),
    ],
)
def test_a_forbidden_import_fails(tmp_path, importer, source, message):
    files = dict(
        _CLEAN, **{"simulate.py": "", "studies/__init__.py": "", "examples/__init__.py": ""}
    )
    files["__init__.py"] += "from . import examples\n"
    files[importer] = files.get(importer, "") + source
    violations = layer_violations(_package(tmp_path, files))
    assert any(message in v for v in violations), violations


def test_a_cycle_fails(tmp_path):
    files = dict(_CLEAN, **{"fem/shape.py": "from .beam import Beam\n"})
    assert cycles(_package(tmp_path, files)) == [["jflex.fem.beam", "jflex.fem.shape"]]


def test_a_submodule_importing_its_package_back_is_a_cycle(tmp_path):
    files = dict(_CLEAN, **{"fem/shape.py": "from . import Beam\n"})
    assert ["jflex.fem", "jflex.fem.beam", "jflex.fem.shape"] in cycles(_package(tmp_path, files))


def test_a_type_checking_import_is_no_cycle(tmp_path):
    files = dict(_CLEAN)
    files["fem/shape.py"] = "import typing\nif typing.TYPE_CHECKING:\n    from .beam import Beam\n"
    g = _package(tmp_path, files)
    assert ("jflex.fem.beam", False) in g["jflex.fem.shape"] and cycles(g) == []


def test_import_jflex_leaves_the_heavy_optional_libraries_for_later():
    """`import jflex` (every process, the CLI's too) does not import diffrax, optimistix,
    matplotlib or meshio: the runs, studies and outputs that need them import them."""
    import subprocess
    import sys

    heavy = ("diffrax", "optimistix", "matplotlib", "meshio")
    code = f"import sys, jflex; print(' '.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == []
