"""The layout of ``spm_mechanism``: one concern per package, and imports that only point down.

The rules are the ``May import`` sentences of each part's docstring (a subpackage's
``__init__``, a top-level module's own docstring); :data:`ALLOWED` is the same table as
data, and the tests hold the code and the docstrings to it.  Every import counts: at the
top of a module, inside a function, under ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import spm_mechanism

ROOT = Path(spm_mechanism.__file__).resolve().parent
LAMINATE = "laminate"  # the laminate core: not a part of spm_mechanism, but who may import it is a rule too

#: What each part of spm_mechanism may import, besides itself and the bare package (whose
#: ``__init__`` holds a docstring and the version).  Rows top to bottom as in the package docstring.
ALLOWED: dict[str, frozenset[str]] = {
    "cli": frozenset({"studies", "report", "speed", "control", "identification", "sim", "plants", "hardware", "flat_pattern", "pattern",
                      "mjcf", "dataset", "kinematics", "files", LAMINATE}),
    "studies": frozenset({"control", "identification", "plants", "kinematics", "pattern", "dataset", "files",
                          LAMINATE}),
    "report": frozenset({"speed", "control", "identification", "sim", "hardware", "kinematics", "dataset", "files"}),
    # the speed table (issue 25) runs the loops on the simulators, as report does; report shows it
    "speed": frozenset({"control", "identification", "sim", "hardware", "kinematics", "dataset"}),
    "control": frozenset({"identification", "hardware", "kinematics", "dataset", "files"}),
    "identification": frozenset({"plants", "kinematics", "dataset", "files"}),
    "sim": frozenset({"hardware", "plants", "kinematics"}),
    "plants": frozenset({"kinematics", "dataset"}),
    "hardware": frozenset({"kinematics", "files"}),
    "flat_pattern": frozenset({"kinematics", LAMINATE}),
    "pattern": frozenset({"kinematics", LAMINATE}),
    "mjcf": frozenset({"kinematics", LAMINATE}),
    "dataset": frozenset({"kinematics", "files"}),
    "kinematics": frozenset(),
    # files: spm's reads and writes, through laminate's one reader and one writer (laminate.io.reader, .folder)
    "files": frozenset({LAMINATE}),
}  # fmt: skip

#: Subpackages whose ``__init__`` is a docstring and nothing else (importing one costs nothing).
DOCSTRING_ONLY = ("kinematics", "hardware", "plants", "identification", "control", "studies")
MAX_TOP_MODULES = 8


def module_name(path: Path) -> str:
    parts = ("spm_mechanism",) + path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def imported(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every module ``source`` imports, at any depth of the tree (absolute names; ``from a import b`` gives
    ``a`` and ``a.b``, which may be a module or a name in ``a``)."""
    package = module if is_package else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
    return out


def part(module: str) -> str | None:
    """The part of spm_mechanism ``module`` belongs to (``laminate`` for the laminate core; None: elsewhere)."""
    names = module.split(".")
    if names[0] == LAMINATE:
        return LAMINATE
    if names[0] != "spm_mechanism" or len(names) == 1:
        return None
    return names[1]


def graph() -> dict[str, set[str]]:
    """Module -> the spm_mechanism modules and laminate modules it imports."""
    mods = modules()
    out: dict[str, set[str]] = {}
    for name, path in mods.items():
        deps = set()
        for dep in imported(path.read_text(encoding="utf-8"), name, path.name == "__init__.py"):
            while dep and dep not in mods and not dep.startswith(LAMINATE):
                dep = dep.rpartition(".")[0]  # a name imported from a module: the module
            if dep and dep != name:
                deps.add(dep)
        out[name] = deps
    return out


def violations(g: dict[str, set[str]]) -> list[str]:
    """``module -> import`` for every import whose part the module's part may not import."""
    bad = []
    for mod, deps in sorted(g.items()):
        here = part(mod)
        for dep in sorted(deps):
            there = part(dep)
            if here is None or there is None or there == here:
                continue
            if there not in ALLOWED.get(here, frozenset()):
                bad.append(f"{mod} -> {dep} ({here} may not import {there})")
    return bad


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected sets of two or more spm_mechanism modules (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in g.get(v, ()):
            if w not in g:
                continue
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            strong(v)
    return out


def parts_on_disk() -> set[str]:
    return {p.name for p in ROOT.iterdir() if (p / "__init__.py").exists()} | {
        p.stem for p in ROOT.glob("*.py") if p.name != "__init__.py"
    }


def docstring_rule(p: str) -> frozenset[str]:
    """The parts a part's docstring says it may import (its ``May import ...`` sentence; none: nothing)."""
    path = ROOT / p / "__init__.py" if (ROOT / p).is_dir() else ROOT / f"{p}.py"
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    m = re.search(r"\bmay import (.*?)(?:\.(?:\s|$)|;)", " ".join(doc.split()), flags=re.IGNORECASE)
    if m is None:
        return frozenset()
    if m.group(1).startswith("any part"):
        return frozenset(parts_on_disk() - {p}) | {LAMINATE}
    words = set(re.findall(r"[a-z_]+", m.group(1)))
    return frozenset(words & (parts_on_disk() | {LAMINATE}))


def test_every_import_points_where_its_rules_allow() -> None:
    assert violations(graph()) == []


def test_the_rules_name_every_part_and_only_parts() -> None:
    assert set(ALLOWED) == parts_on_disk()
    for p, allowed in ALLOWED.items():
        assert allowed <= parts_on_disk() | {LAMINATE}, p
        assert p not in allowed


@pytest.mark.parametrize("p", sorted(ALLOWED))
def test_docstrings_state_the_rules_of_the_table(p: str) -> None:
    assert docstring_rule(p) == ALLOWED[p]


def test_the_rules_point_down() -> None:
    # the table itself has no cycle: arrows only point down
    g = {p: set(allowed) - {LAMINATE} for p, allowed in ALLOWED.items()}
    assert cycles(g) == []


def test_no_import_cycle_among_the_modules() -> None:
    g = {m: {d for d in deps if d.startswith("spm_mechanism")} for m, deps in graph().items()}
    assert cycles(g) == []


def test_at_most_eight_modules_at_the_top() -> None:
    top = sorted(p.name for p in ROOT.glob("*.py"))
    assert len(top) <= MAX_TOP_MODULES, top


@pytest.mark.parametrize("p", DOCSTRING_ONLY)
def test_subpackage_init_holds_a_docstring_only(p: str) -> None:
    body = ast.parse((ROOT / p / "__init__.py").read_text(encoding="utf-8")).body
    assert len(body) == 1 and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
    assert isinstance(body[0].value.value, str)


def test_imports_are_found_at_every_depth() -> None:
    source = (
        "from typing import TYPE_CHECKING\n"
        "from spm_mechanism.kinematics import five_bar\n"
        "if TYPE_CHECKING:\n"
        "    from spm_mechanism.control.tracking import TrackResult\n"
        "def f():\n"
        "    import spm_mechanism.studies.study\n"
        "    from ..plants import plant\n"
    )
    found = imported(source, "spm_mechanism.hardware.servo")
    assert {"spm_mechanism.kinematics.five_bar", "spm_mechanism.control.tracking",
            "spm_mechanism.studies.study", "spm_mechanism.plants.plant"} <= found  # fmt: skip


def test_a_forbidden_or_circular_import_is_reported() -> None:
    g = {
        "spm_mechanism.kinematics.five_bar": {"spm_mechanism.control.tracking"},
        "spm_mechanism.control.tracking": {"spm_mechanism.kinematics.five_bar", "laminate.geometry"},
    }
    assert violations(g) == [
        "spm_mechanism.control.tracking -> laminate.geometry (control may not import laminate)",
        "spm_mechanism.kinematics.five_bar -> spm_mechanism.control.tracking (kinematics may not import control)",
    ]
    assert cycles(g) == [["spm_mechanism.control.tracking", "spm_mechanism.kinematics.five_bar"]]
