"""The ``laminate`` command.

Commands live in per-area modules of this package (``build``, ``study``, ``preview``),
each defining ``register(app)``.  They import only typer at top level, never the
core, the I/O layer or plotting, so ``laminate --help`` always works and is fast.

``laminate NAME ...`` imports and registers only the area that defines ``NAME``
(:data:`COMMANDS`); ``laminate --help``, an unknown name and :data:`app` (what tests
and ``CliRunner`` use) have every area.
"""

from __future__ import annotations

import gc
import importlib
import os
import sys
from collections.abc import Sequence
from typing import Any

import typer

_HELP = "Laminate designs to laser-ready cut files, hinge studies and 3D previews."

#: The area module of each command, in the order ``laminate --help`` lists them.
#: (A test checks it against what each area's ``register`` adds.)
COMMANDS: dict[str, str] = {
    "build": "build", "validate": "build", "layups": "build",
    "hinge-study": "study",
    "preview": "preview",
    "import": "exchange", "export": "exchange",
    "view": "view",
    "section": "section",
    "materials": "materials",
}
AREAS = tuple(dict.fromkeys(COMMANDS.values()))


def make_app(areas: Sequence[str] = AREAS) -> typer.Typer:
    """The ``laminate`` group with the commands of ``areas`` (modules of this package)."""
    # (here, not at the top: ``spm`` imports this package for :mod:`.style` alone)
    from laminate.cli.style import make_group, plain_commands

    out = make_group("laminate", _HELP)
    for name in areas:
        importlib.import_module(f"{__name__}.{name}").register(out)
    plain_commands(out)  # -h and plain help on every command
    return out


def areas_for(args: Sequence[str]) -> tuple[str, ...]:
    """The areas ``laminate ARGS`` needs: the one defining the command named, or all.

    The group's own options (``--version``, ``-h``) take no value, so the command is
    the first argument; after one of them, the group answers (help lists every command).

    >>> areas_for(["build", "designs/chain.py"]), areas_for(["--version"]), len(areas_for(["-h", "build"]))
    (('build',), (), 7)
    """
    if args and args[0] in COMMANDS:
        return (COMMANDS[args[0]],)
    if args and args[0] == "--version":  # eager: answered before any command is looked up
        return ()
    return AREAS


def __getattr__(name: str) -> Any:
    if name == "app":  # every command; made on first use (``main`` makes only what it needs)
        global app
        app = make_app()
        return app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Areas whose commands run for a moment and end: their process runs without the cyclic
#: garbage collector.  A build makes some hundred thousand objects and few cycles; the
#: collector's passes over them were a tenth of ``laminate build designs/chain.py
#: --param n=100`` (110 ms of 0.9 s) and freed next to nothing (peak memory of a 20x20
#: Miura sheet: 98 MB with it, 99 MB without).  Long-running commands keep it.
NO_GC_AREAS = frozenset({"build"})

#: What those commands' process also sets, unless the user has: OpenBLAS starts a thread
#: per core as numpy loads, for matrix work a build never does (its numerics are
#: shapely's and small arrays); alone, numpy loads 20-60 ms sooner on two busy cores.
#: Read by OpenBLAS when it loads, and put back when the command ends.
SHORT_LIVED_ENV = {"OPENBLAS_NUM_THREADS": "1"}


def main() -> None:
    """Console entry point."""
    areas = areas_for(sys.argv[1:])
    if not (areas and set(areas) <= NO_GC_AREAS and gc.isenabled()):
        make_app(areas)()
        return
    added = [k for k in SHORT_LIVED_ENV if k not in os.environ]
    os.environ.update({k: SHORT_LIVED_ENV[k] for k in added})
    gc.disable()
    try:
        make_app(areas)()
    finally:
        gc.enable()
        for k in added:
            os.environ.pop(k, None)
