"""The package's layers (docs/architecture.md), read from its imports with ``ast``.

Every import counts, at module level or inside a function (a lazy import is still a
dependency); only ``if TYPE_CHECKING:`` blocks are left out.  The rules:

* foundation (errors, margins, linalg, registry, schema, files, kernels/) imports only itself;
* model imports the foundation;
* law imports the model;
* planning imports the law;
* sim imports the model, and of the law only its protocol (``flatforce.law.protocol``);
* view imports sim, planning, law, model, never the application (it never parses a config);
* app imports everything; it is the only layer that imports ``yaml``;
* no import cycle between modules.

The checker runs on the installed package and, to show that it can fail, on temporary copies
with a deliberate upward import and a deliberate cycle.
"""

from __future__ import annotations

import ast
import functools
import shutil
from pathlib import Path

import flatforce

PACKAGE = Path(flatforce.__file__).parent

FOUNDATION = {"errors", "margins", "linalg", "registry", "schema", "files", "kernels"}
LAYERS = ("foundation", "model", "law", "planning", "sim", "view", "app")
#: layer → the layers it may import (itself included)
ALLOWED = {
    "foundation": {"foundation"},
    "model": {"foundation", "model"},
    "law": {"foundation", "model", "law"},
    "planning": {"foundation", "model", "law", "planning"},
    "sim": {"foundation", "model", "sim"},  # + flatforce.law.protocol, below
    "view": {"foundation", "model", "law", "planning", "sim", "view"},
    "app": set(LAYERS),
}
#: single modules a layer may import beyond its layers
EXTRA = {"sim": {"flatforce.law.protocol"}}
#: third-party modules only some layers may import
ONLY = {"yaml": {"app"}}


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name → file, for every module of the package at ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def layer(module: str) -> str | None:
    """The layer of a module of the package (None for the package root and ``__main__``)."""
    parts = module.split(".")
    if len(parts) < 2 or parts[1] == "__main__":
        return None
    return "foundation" if parts[1] in FOUNDATION else parts[1]


def _type_checking_nodes(tree) -> set[int]:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    return skip


def imports(module: str, path: Path, known: set[str]) -> list[tuple[int, str]]:
    """(line, imported name) of every import in a module: package modules resolved to their
    dotted names (``from . import x`` to the submodule x when there is one), others by name."""
    return list(_imports_of(module, path.name == "__init__.py", path.read_text(), frozenset(known)))


@functools.lru_cache(maxsize=None)
def _imports_of(module: str, init: bool, text: str, known: frozenset) -> tuple:
    """:func:`imports` of a module's source ``text`` (parsed once per source: the tests below
    check copies of the package that differ in one file)."""
    tree = ast.parse(text, filename=module)
    skip = _type_checking_nodes(tree)
    package = module.split(".") if init else module.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            if not node.level and not target.startswith(PACKAGE_NAME):
                out.append((node.lineno, target))
                continue
            if target in known and node.module is not None:
                out.append((node.lineno, target))
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in known:
                    out.append((node.lineno, sub))
                elif node.module is None or target not in known:
                    out.append((node.lineno, target))
    return tuple(out)


PACKAGE_NAME = "flatforce"


def violations(root: Path) -> list[str]:
    """Every import against the layer rules and every import cycle, one line each."""
    mods = modules(root)
    known = set(mods)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    problems = []
    for mod, path in mods.items():
        src_layer = layer(mod)
        rel = path.relative_to(root.parent)
        for line, name in imports(mod, path, known):
            top = name.split(".")[0]
            if top != PACKAGE_NAME:
                if top in ONLY and src_layer not in ONLY[top]:
                    problems.append(f"{rel}:{line}: {mod} ({src_layer}) imports {top}, which only {sorted(ONLY[top])} may")
                continue
            if name in known:
                graph[mod].add(name)
            dst_layer = layer(name)
            if src_layer is None or dst_layer is None:
                if dst_layer is None and src_layer is not None:
                    problems.append(f"{rel}:{line}: {mod} ({src_layer}) imports the package root {name}")
                continue
            if dst_layer not in ALLOWED[src_layer] and name not in EXTRA.get(src_layer, set()):
                problems.append(f"{rel}:{line}: {mod} ({src_layer}) imports {name} ({dst_layer}): "
                                f"{src_layer} may import {sorted(ALLOWED[src_layer] | EXTRA.get(src_layer, set()))}")  # fmt: skip
    problems += [f"import cycle among {', '.join(c)}" for c in cycles(graph)]
    return problems


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (or a module that imports
    itself), by Tarjan's algorithm; each as the sorted list of its modules."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_package_keeps_its_layers_and_has_no_import_cycle():
    assert violations(PACKAGE) == []


def test_every_module_belongs_to_a_layer():
    for mod in modules(PACKAGE):
        assert layer(mod) in (None, *LAYERS), f"{mod} is in no layer of docs/architecture.md"


def test_each_layer_says_what_it_may_import():
    for name in ("model", "law", "planning", "sim", "view", "app"):
        doc = ast.get_docstring(ast.parse((PACKAGE / name / "__init__.py").read_text()))
        assert doc and "May import" in doc, f"flatforce/{name}/__init__.py does not say what it may import"


def _copy(tmp_path) -> Path:
    root = tmp_path / PACKAGE_NAME
    shutil.copytree(PACKAGE, root, ignore=shutil.ignore_patterns("__pycache__"))
    return root


def test_an_upward_import_is_caught(tmp_path):
    """A deliberate bad import, in a copy of the package: the model reaching up into the
    application, a lazy one inside a function."""
    root = _copy(tmp_path)
    robot = root / "model" / "robot.py"
    robot.write_text(robot.read_text() + "\n\ndef _bad():\n    from ..app.config import load_config\n\n    return load_config\n")
    found = violations(root)
    assert "flatforce.model.robot (model) imports flatforce.app.config (app)" in found[0], found
    assert found[1:] == ["import cycle among flatforce.app.config, flatforce.model.robot"], found  # app imports robot


def test_the_simulator_may_see_only_the_controller_protocol(tmp_path):
    root = _copy(tmp_path)
    sim = root / "sim" / "recorder.py"
    sim.write_text(sim.read_text().replace("import numpy as np\n", "import numpy as np\n\nfrom ..law.controller import FlatController  # noqa\n", 1))
    found = violations(root)
    assert any("flatforce.sim.recorder (sim) imports flatforce.law.controller (law)" in f for f in found), found


def test_yaml_outside_the_application_is_caught(tmp_path):
    root = _copy(tmp_path)
    viz = root / "view" / "plotting.py"
    viz.write_text("import yaml  # noqa\n" + viz.read_text())
    found = violations(root)
    assert any("flatforce.view.plotting (view) imports yaml" in f for f in found), found


def test_an_import_cycle_is_caught(tmp_path):
    """Two modules of one layer importing each other: allowed by the layers, refused as a cycle."""
    root = _copy(tmp_path)
    gains = root / "law" / "gains.py"
    gains.write_text(gains.read_text() + "\n\ndef _cycle():\n    from .controller import FlatController\n\n    return FlatController\n")
    found = violations(root)
    assert found == ["import cycle among flatforce.law.controller, flatforce.law.gains"], found
