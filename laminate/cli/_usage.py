"""One-line usage errors for a typer group: shared by ``laminate`` and ``spm``.

A usage error that click or typer raises itself (an unknown option or command, a
value of the wrong type, a missing argument) is one line on stderr, ``error: ...``
naming the option and the value given, with exit status 2 and no traceback, like
every other bad input; ``--help`` and the help shown for no arguments are the
group's own (rich or plain).  ``spm`` depends on ``laminate``, never the other way,
so the piece lives here.

Only typer at top level (this module loads for ``laminate --version``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import typer
from typer import _click as click


class OneLineErrors:
    """Mixin for a :class:`typer.core.TyperGroup`: standalone ``main`` prints usage errors in one line."""

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, **extra: Any) -> Any:  # fmt: skip
        main = super().main  # type: ignore[misc]
        if not standalone_mode:
            return main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.exceptions.NoArgsIsHelpError as exc:  # the command alone: its help (rich help printed it already)
            text = exc.format_message()
            if text:
                typer.echo(text)
            sys.exit(2)
        except click.exceptions.ClickException as exc:
            sys.exit(one_line(exc))
        except typer.Abort:
            typer.echo("error: aborted", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


def one_line(exc: click.exceptions.ClickException) -> int:
    """Print ``exc`` as ``error: ...`` on one line of stderr (with the text typer refused); its exit status."""
    msg = " ".join(exc.format_message().split())
    cause = exc.__cause__
    errors = getattr(cause, "errors", None)
    if callable(errors):  # typer coerces through pydantic, whose error keeps the offending text
        try:
            got = errors()[0].get("input")
        except (IndexError, TypeError, AttributeError):  # pragma: no cover - another pydantic shape
            got = None
        if got is not None:
            msg = f"{msg} (got {got!r})"
    ctx = getattr(exc, "ctx", None)
    hint = f" (see '{ctx.command_path} -h')" if ctx is not None and isinstance(exc, click.exceptions.UsageError) else ""
    typer.echo(f"error: {msg}{hint}", err=True)
    return exc.exit_code
