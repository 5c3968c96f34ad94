"""The ``spm`` command.

Each area of the stack registers its own commands from its own module in this
package (``kinematics``, ``hardware``, ``control``); a module imports only typer at
top level and the heavy parts inside its commands, so ``spm --help`` is fast.  Help,
``-h``, ``--version`` and usage errors look as ``laminate``'s do
(:mod:`laminate.cli.style`); the option shapes both share are :mod:`laminate.cli.options`.
May import any part of spm_mechanism; none imports it.
"""

from __future__ import annotations

import importlib

from laminate.cli.style import make_group, plain_commands

app = make_group("spm", "Kinematics, simulators, servo/mocap I/O, identification and control of the laminated SPM.")

# Modules that define ``register(app: typer.Typer) -> None``.
_AREAS = ("kinematics", "hardware", "control", "preview", "study", "export")

for _name in _AREAS:
    importlib.import_module(f"{__name__}.{_name}").register(app)

plain_commands(app)


def _terminated(signum: int, frame: object) -> None:
    # SIGTERM unwinds like Ctrl-C: every temporary file or folder is removed on the way out.
    raise SystemExit(128 + signum)


def main() -> None:
    """Console entry point (SIGTERM exits through the same clean-up as an error)."""
    import signal

    signal.signal(signal.SIGTERM, _terminated)
    app()
