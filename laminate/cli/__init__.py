"""The ``laminate`` command.

Commands live in per-area modules of this package (``build``, ``study``, ``preview``),
each defining ``register(app)``.  They import only the core at top level, never
the I/O layer or plotting, so ``laminate --help`` always works and is fast.
"""

from __future__ import annotations

import importlib
from typing import Annotated

import typer
import typer.core

from laminate.cli._common import CONTEXT, PlainCommand, PlainGroup

app = typer.Typer(
    name="laminate",
    help="Laminate designs to laser-ready cut files, hinge studies and 3D previews.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings=CONTEXT,
    cls=PlainGroup,
)

_AREAS = ("build", "study", "preview", "exchange", "view", "materials")

for _name in _AREAS:
    try:
        _module = importlib.import_module(f"{__name__}.{_name}")
    except ModuleNotFoundError as exc:  # an area not written yet
        if exc.name != f"{__name__}.{_name}":
            raise
        continue
    _module.register(app)

for _info in app.registered_commands:  # -h and plain help placeholders on every command
    if _info.cls in (None, typer.core.TyperCommand):
        _info.cls = PlainCommand


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("laminate-spm")
        except PackageNotFoundError:
            v = "unknown"
        typer.echo(f"laminate {v}")
        raise typer.Exit()


@app.callback()
def _root(
    show_version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                               help="Print the tool version and exit.")] = False,
) -> None:
    """Laminate designs to laser-ready cut files, hinge studies and 3D previews."""


def main() -> None:
    """Console entry point."""
    app()
