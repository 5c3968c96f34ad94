"""The project's modules import one another without a cycle (the house style's arrows
only point down: cli -> io -> core, control -> identification -> kinematics).

Every module of ``laminate`` and ``spm_mechanism`` is read with :mod:`ast`, not
imported: its imports at the top, inside functions and under ``if TYPE_CHECKING:``
all count (a cycle through a function-level import is still two modules that each
need the other), relative imports resolved against the module's package.  An import
of a package's ``__init__`` by a module inside that package does not count: every
submodule runs its parents' ``__init__`` first, and an ``__init__`` that re-exports
its submodules would otherwise make a cycle of every package.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("laminate", "spm_mechanism")


def module_files(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    """Every module under ``root/<package>`` by dotted name (a package by its own name,
    for its ``__init__.py``)."""
    out = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _imported_names(tree: ast.AST, package: str) -> list[str]:
    """The dotted names every import statement in ``tree`` (at any depth) asks for:
    ``from a import b`` asks for ``a`` and, were it a module, ``a.b``; relative names are
    resolved against ``package`` (the importing module's package)."""
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - (node.level - 1)]
                base = ".".join([*parts, base] if base else parts)
            names += [base, *(f"{base}.{alias.name}" for alias in node.names)]
    return names


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Which of ``modules`` each one imports (the edges of the import graph), less
    imports of itself and of the ``__init__`` of a package it is inside."""
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for wanted in _imported_names(ast.parse(path.read_text(encoding="utf-8"), str(path)), package):
            while wanted and wanted not in modules:  # ``a.b.func`` is module ``a.b``
                wanted = wanted.rpartition(".")[0]
            if not wanted or wanted == name:
                continue
            if modules[wanted].name == "__init__.py" and name.startswith(wanted + "."):
                continue  # a parent package's __init__: run first anyway
            graph[name].add(wanted)
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected sets of two or more modules (each a cycle or several
    cycles sharing modules), each sorted, in sorted order: Tarjan's algorithm, with an
    explicit stack (no recursion limit to meet)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, edges = work[-1]
            nxt = next(edges, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                elif nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return sorted(found)


def cycle_path(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """One shortest loop through ``component[0]`` inside ``component``, as the modules
    in import order with the first repeated at the end (``a -> b -> a``)."""
    first, inside = component[0], set(component)
    came_from: dict[str, str] = {}
    frontier = [first]
    while frontier:
        following = []
        for node in frontier:
            for nxt in sorted(graph[node] & inside):
                if nxt == first:
                    path = [node]
                    while path[-1] != first:
                        path.append(came_from[path[-1]])
                    return [*reversed(path), first]
                if nxt not in came_from:
                    came_from[nxt] = node
                    following.append(nxt)
        frontier = following
    raise ValueError(f"{component} is not strongly connected")


def describe(graph: dict[str, set[str]], cycles: list[list[str]]) -> str:
    return "\n".join(f"import cycle among {', '.join(c)}: {' -> '.join(cycle_path(graph, c))}" for c in cycles)


def test_the_project_modules_import_one_another_without_a_cycle():
    graph = import_graph(module_files(ROOT, PACKAGES))
    assert len(graph) > 50  # the packages were found
    cycles = import_cycles(graph)
    assert not cycles, describe(graph, cycles)


# ------------------------------------------------------------------ the helpers, on a package made here


def _package(root: Path, files: dict[str, str]) -> dict[str, set[str]]:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return import_graph(module_files(root, ("pkg",)))


def test_a_top_level_cycle_and_a_relative_one_are_found(tmp_path):
    graph = _package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/a.py": "from pkg import b\n",          # pkg.b, a module, through its package
        "pkg/b.py": "from .a import thing\n",       # relative, level 1
        "pkg/sub/__init__.py": "",
        "pkg/sub/c.py": "from ..d import f\n",      # relative, level 2
        "pkg/d.py": "import pkg.sub.c as c\n",
        "pkg/e.py": "import pkg.a\n",               # imports into a cycle, not part of it
    })
    assert graph["pkg.a"] == {"pkg.b"} and graph["pkg.sub.c"] == {"pkg.d"}
    assert import_cycles(graph) == [["pkg.a", "pkg.b"], ["pkg.d", "pkg.sub.c"]]
    assert cycle_path(graph, ["pkg.a", "pkg.b"]) == ["pkg.a", "pkg.b", "pkg.a"]
    assert "pkg.d -> pkg.sub.c -> pkg.d" in describe(graph, import_cycles(graph))


def test_a_cycle_through_a_function_or_type_checking_import_is_found(tmp_path):
    graph = _package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/f.py": "def g():\n    from pkg.h import z\n    return z\n",
        "pkg/h.py": "import pkg.f\nz = 1\n",
        "pkg/t1.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.t2 import T\n",
        "pkg/t2.py": "from pkg.t3 import U\nT = int\n",
        "pkg/t3.py": "import pkg.t1\nU = int\n",
    })
    cycles = import_cycles(graph)
    assert cycles == [["pkg.f", "pkg.h"], ["pkg.t1", "pkg.t2", "pkg.t3"]]
    assert cycle_path(graph, cycles[1]) == ["pkg.t1", "pkg.t2", "pkg.t3", "pkg.t1"]


def test_a_package_init_imported_by_its_own_submodules_is_no_cycle(tmp_path):
    graph = _package(tmp_path, {
        "pkg/__init__.py": "from pkg.a import A\nfrom .sub import B\n",   # re-exports
        "pkg/a.py": "import pkg\nfrom pkg import sub\nA = 1\n",            # the parent, and a sibling package
        "pkg/sub/__init__.py": "from pkg.sub.b import B\n",
        "pkg/sub/b.py": "from pkg import A\nfrom . import c\nB = A\n",      # grandparent's name; a sibling
        "pkg/sub/c.py": "import os\nimport pkg.sub\n",                      # outside modules are not nodes
    })
    assert graph["pkg"] == {"pkg.a", "pkg.sub"} and graph["pkg.sub.b"] == {"pkg.sub.c"}
    assert graph["pkg.a"] == {"pkg.sub"} and graph["pkg.sub.c"] == set()
    assert import_cycles(graph) == []
