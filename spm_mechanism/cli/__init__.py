"""The ``spm`` command.

Each area of the stack registers its own commands from its own module in this
package (``kinematics``, ``hardware``, ``control``); a module imports only typer at
top level and the heavy parts inside its commands, so ``spm --help`` is fast.
May import any part of spm_mechanism; none imports it.
"""

from __future__ import annotations

import importlib

import typer
from typer.core import TyperCommand, TyperGroup

from spm_mechanism.cli._plain import CONTEXT, PlainCommand, PlainGroup, version_callback

app = typer.Typer(
    name="spm",
    help="Kinematics, simulators, servo/mocap I/O, identification and control of the laminated SPM.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=PlainGroup,
    context_settings=CONTEXT,
    rich_markup_mode=None,
)


@app.callback()
def _spm(
    version: bool = typer.Option(False, "--version", is_eager=True, callback=version_callback,
                                 help="Print the tool's version and exit."),
) -> None:
    """Kinematics, simulators, servo/mocap I/O, identification and control of the laminated SPM."""


# Modules that define ``register(app: typer.Typer) -> None``.
_AREAS = ("kinematics", "hardware", "control", "preview", "study", "export")

for _name in _AREAS:
    importlib.import_module(f"{__name__}.{_name}").register(app)


def _plain(t: typer.Typer) -> None:
    """Every command and group of ``t``: plain help and one-line errors (:mod:`._plain`)."""
    for cmd in t.registered_commands:
        if cmd.cls in (None, TyperCommand):
            cmd.cls = PlainCommand
    for group in t.registered_groups:
        sub = group.typer_instance
        if sub is not None:
            sub.rich_markup_mode = None
            if group.cls in (None, TyperGroup) or isinstance(group.cls, typer.models.DefaultPlaceholder):
                group.cls = PlainGroup
            _plain(sub)


_plain(app)


def _terminated(signum: int, frame: object) -> None:
    # SIGTERM unwinds like Ctrl-C: every temporary file or folder is removed on the way out.
    raise SystemExit(128 + signum)


def main() -> None:
    """Console entry point (SIGTERM exits through the same clean-up as an error)."""
    import signal

    signal.signal(signal.SIGTERM, _terminated)
    app()
