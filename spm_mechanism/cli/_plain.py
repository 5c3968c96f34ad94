"""How every ``spm`` command presents itself: plain help, ``-h``, one-line usage errors.

Help is typer's plain (non-Rich) layout with click's classic placeholders:
``--out PATH``, ``--hidden INTEGER``, ``DATA.csv`` (no ``<path>``, ``<bool>``,
``<list[str]>`` or ``{NAME}``); a flag shows no placeholder.  A usage error
(unknown option, a value of the wrong type, a missing argument) is one line on
stderr, ``error: ...``, with exit status 2, like every other bad input.

Only typer at top level (this module loads for ``spm --help``); the one-line errors are
shared with ``laminate`` (:mod:`laminate.cli._usage`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import typer
from typer import _click as click
from typer.core import TyperArgument, TyperCommand, TyperGroup, TyperOption

from laminate.cli._usage import OneLineErrors

HELP_NAMES = ["-h", "--help"]
CONTEXT = {"help_option_names": HELP_NAMES}

_NAMES = {int: "INTEGER", float: "FLOAT", str: "TEXT", bool: "BOOLEAN"}


def placeholder(param: Any) -> str:
    """Click's classic placeholder of a typer parameter (``PATH``, ``INTEGER``, ``[a|b]``, ...)."""
    desc = getattr(param, "type_descriptor", None)
    if desc is None:  # a typer without type descriptors: its own placeholder is plain already
        return getattr(getattr(param, "type", None), "name", "VALUE").upper()
    if desc.is_choice:
        return "[" + "|".join(str(getattr(c, "value", c)) for c in desc.choices or ()) + "]"
    if desc.is_path or desc.is_file:
        kind = desc.path_type.upper() if desc.is_path else "FILENAME"
        return kind if kind in ("FILE", "DIRECTORY", "FILENAME") else "PATH"
    ann = desc.annotation
    if desc.is_list:
        args = getattr(ann, "__args__", (str,))
        ann = args[0] if args else str
    return _NAMES.get(ann, getattr(ann, "__name__", "TEXT").upper())


def _argument_name(param: TyperArgument) -> str:
    name = param.metavar or (param.name or "").upper()
    if param.nargs != 1:
        name += "..."
    return name if param.required else f"[{name}]"


def _plain_params(params: Sequence[Any]) -> None:
    for p in params:
        if isinstance(p, TyperOption) and p.metavar is None and not (p.is_flag or p.count):
            p.metavar = placeholder(p)
        elif isinstance(p, TyperArgument) and p.metavar is None and p.name:
            p.metavar = p.name.upper()  # as help shows it, so errors name it the same way


class PlainCommand(TyperCommand):
    """A typer command with plain help placeholders (see the module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["rich_markup_mode"] = None
        super().__init__(*args, **kwargs)
        _plain_params(self.params)

    def collect_usage_pieces(self, ctx: click.Context) -> list[str]:
        rv = [self.options_metavar] if self.options_metavar else []
        rv += [_argument_name(p) for p in self.get_params(ctx) if isinstance(p, TyperArgument)]
        return rv

    def format_options(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        args, opts = [], []
        for p in self.get_params(ctx):
            rec = p.get_help_record(ctx)
            if rec is None:
                continue
            if isinstance(p, TyperArgument):
                args.append((p.metavar or (p.name or "").upper(), rec[1]))
            else:
                opts.append(rec)
        if args:
            with formatter.section("Arguments"):
                formatter.write_dl(args)
        if opts:
            with formatter.section("Options"):
                formatter.write_dl(opts)


class PlainGroup(OneLineErrors, TyperGroup):
    """A typer group whose usage errors are one line (``error: ...``, exit 2; :mod:`laminate.cli._usage`)
    and whose help is plain."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["rich_markup_mode"] = None
        super().__init__(*args, **kwargs)
        _plain_params(self.params)


def version_callback(value: bool) -> None:
    """``--version``: the installed tool's version, from the package metadata."""
    if value:
        from importlib import metadata

        try:
            v = metadata.version("laminate-spm")
        except metadata.PackageNotFoundError:  # running from a source tree that was never installed
            v = "unknown (not installed)"
        typer.echo(f"spm {v}")
        raise typer.Exit(0)
