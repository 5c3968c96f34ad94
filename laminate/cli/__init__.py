"""The ``laminate`` command.

Commands live in per-area modules of this package (``build``, ``study``, ``preview``),
each defining ``register(app)``.  They import only the core at top level, never
the I/O layer or plotting, so ``laminate --help`` always works and is fast.
"""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    name="laminate",
    help="Laminate designs to laser-ready cut files, hinge studies and 3D previews.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_AREAS = ("build", "study", "preview", "exchange", "materials")

for _name in _AREAS:
    try:
        _module = importlib.import_module(f"{__name__}.{_name}")
    except ModuleNotFoundError as exc:  # an area not written yet
        if exc.name != f"{__name__}.{_name}":
            raise
        continue
    _module.register(app)


def main() -> None:
    """Console entry point."""
    app()
