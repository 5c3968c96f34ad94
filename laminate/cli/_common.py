"""Small pieces every ``laminate`` command shares: ``-h``, plain help placeholders
(``DIR``, ``MM``, ``FLOAT`` rather than ``<path>``, ``<list[str]>``, ``{design}``),
the one-line error and a console whose tables are not cut to 80 columns when
output goes to a file or a pipe.  Only typer is imported here."""

from __future__ import annotations

from typing import Any

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup, TyperOption

#: ``-h`` as well as ``--help`` on every command.
CONTEXT: dict[str, Any] = {"help_option_names": ["-h", "--help"]}


_PLAIN = {"str": "TEXT", "int": "INTEGER"}


class _PlainArgument(TyperArgument):
    def display_type_rich(self, ctx: Any) -> str | None:
        return None  # the name column says it already (DESIGN)

    def _usage_display_name(self) -> str:
        name = self.display_name_raw.upper()
        name = name if self.required else f"[{name}]"
        return name + ("..." if self.nargs != 1 else "")


class _PlainOption(TyperOption):
    def display_type_rich(self, ctx: Any) -> str | None:
        if self.metavar is not None:
            return self.metavar
        if self.is_flag or self.count:
            return None
        label = self.display_type(ctx).strip("<>")
        if label.startswith("list[") and label.endswith("]"):
            label = label[5:-1]
        return _PLAIN.get(label, label.upper())


def _plain(params: list[Any]) -> None:
    for p in params:
        if type(p) is TyperArgument:
            p.__class__ = _PlainArgument
        elif type(p) is TyperOption:
            p.__class__ = _PlainOption


class _PlainHelp:
    """Plain placeholders for a command's or group's parameters and its help option."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        _plain(self.params)

    def get_help_option(self, ctx: Any) -> Any:
        opt = super().get_help_option(ctx)
        if opt is not None:
            _plain([opt])
        return opt


class PlainCommand(_PlainHelp, TyperCommand):
    """A typer command whose help shows plain placeholders."""


class PlainGroup(_PlainHelp, TyperGroup):
    """The ``laminate`` group, with the same plain placeholders."""


def fail(message: str) -> typer.Exit:
    """Print ``error: message`` (one line) on stderr; the exit to raise (status 2)."""
    typer.echo("error: " + " ".join(str(message).split()), err=True)
    return typer.Exit(2)


def os_error(exc: OSError, fallback: object = "") -> str:
    """An OSError as ``path: reason``; ``fallback`` names the path when the error does not."""
    where = exc.filename if exc.filename is not None else fallback
    reason = exc.strerror or str(exc)
    return f"{where}: {reason}" if where not in (None, "") else reason


def console(stderr: bool = False) -> Any:
    """A rich console; off a terminal its width is not the 80-column default."""
    from rich.console import Console

    con = Console(stderr=stderr)
    if not con.is_terminal:
        con = Console(stderr=stderr, width=1000)
    return con


def plural(n: int, word: str) -> str:
    """``1 hinge``, ``2 hinges``.

    >>> plural(1, "hinge"), plural(0, "body"), plural(3, "layer")
    ('1 hinge', '0 bodies', '3 layers')
    """
    if n == 1:
        return f"{n} {word}"
    return f"{n} {word[:-1]}ies" if word.endswith("y") else f"{n} {word}s"
