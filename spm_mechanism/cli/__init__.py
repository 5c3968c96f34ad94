"""The ``spm`` command.

Each area of the stack registers its own commands from its own module in this
package (``kinematics``, ``hardware``, ``control``); a module imports only typer at
top level and the heavy parts inside its commands, so ``spm --help`` is fast.
"""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    name="spm",
    help="Kinematics, simulators, servo/mocap I/O, identification and control of the laminated SPM.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Modules that define ``register(app: typer.Typer) -> None``.
_AREAS = ("kinematics", "hardware", "control", "preview", "export")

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
