"""The package's layers, checked from its source: no import circle, and no layer importing
one above it (issue 16).

Every ``import`` and ``from … import`` of fourdp's modules counts — at module level, inside
functions (the lazy imports that keep ``studyctl --help`` fast) and under TYPE_CHECKING —
because a lazy import is still a dependency: it only moves the moment it is paid.
"""

from __future__ import annotations

import ast
import importlib
import sys
from pathlib import Path

import pytest

import fourdp

PACKAGE = Path(fourdp.__file__).parent

#: lowest first. A module may import its own layer and the layers below; the README's
#: "Architecture" section draws the same order. ``fourdp`` itself (``__init__``, whose
#: names are lazy, and ``__main__``) sits on top.
LAYERS = [
    ("foundation", {"errors", "config", "atomic", "lazy", "forked", "schema"}),
    ("plugin system", {"plugins"}),
    ("figures", {"viz"}),
    ("materials and stimuli", {"stimuli"}),
    ("FE core", {"fe"}),
    ("model file", {"modelfile"}),
    ("design", {"design"}),
    ("studies and calibration", {"study", "calibration"}),
    ("contours", {"contours"}),
    ("diagnosis", {"diagnose"}),
    ("records", {"records"}),
    ("dashboard", {"dashboard"}),
    ("command line", {"cli"}),
]
RANK = {unit: i for i, (_, units) in enumerate(LAYERS) for unit in units}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imported_modules(name: str, path: Path) -> set[str]:
    """The fourdp modules ``name`` imports anywhere in its file (a name imported from a
    package counts as its submodule when it is one)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            # `from pkg import submodule` uses the submodule; `from pkg import name`, pkg
            targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in MODULES else source
                       for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target.startswith("fourdp") and target != name:
                found.add(target)
    return found


GRAPH = {name: imported_modules(name, path) for name, path in MODULES.items()}


def unit(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and parts[1] != "__main__" else "fourdp"


def test_every_unit_has_a_layer():
    """A new top-level module or package must be placed in the layer order."""
    missing = sorted({unit(m) for m in MODULES} - set(RANK) - {"fourdp"})
    assert not missing, f"add {missing} to LAYERS"


def test_no_layer_imports_a_layer_above_it():
    upward = [f"{a} ({LAYERS[RANK[unit(a)]][0]}) imports {b} ({LAYERS[RANK[unit(b)]][0]})"
              for a, targets in sorted(GRAPH.items()) if unit(a) != "fourdp"
              for b in sorted(targets) if unit(b) != "fourdp" and RANK[unit(b)] > RANK[unit(a)]]
    assert not upward, "\n".join(upward)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycles_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circle_between_modules():
    found = cycles(GRAPH)
    assert not found, "\n".join(" <-> ".join(c) for c in found)


def test_the_graph_sees_lazy_imports():
    """The walk counts an import inside a function (the CLI loads the FE core lazily)."""
    assert "fourdp.modelfile" in GRAPH["fourdp.cli.app"]


@pytest.mark.parametrize("old, new", sorted(fourdp.MOVED.items()))
def test_a_moved_module_imports_from_its_old_path(old, new):
    """A user's plugin or script written against an old module path keeps working."""
    sys.modules.pop(old, None)          # another test may have imported it already
    with pytest.warns(DeprecationWarning, match=new):
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)


def test_every_package_is_installed():
    """A non-editable install ships only the packages pyproject.toml lists (the dashboard
    was missing once): the list is every package under src/fourdp."""
    import tomllib
    listed = tomllib.loads((PACKAGE.parents[1] / "pyproject.toml").read_text())["tool"][
        "setuptools"]["packages"]
    found = {module_name(p.parent / "__init__.py") for p in PACKAGE.rglob("__init__.py")}
    assert set(listed) - {"fourdp_plugins"} == found
