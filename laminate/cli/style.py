"""How every command of both tools, ``laminate`` and ``spm``, presents itself.

One help layout for both: typer's plain (non-Rich) screens, ``Usage:`` then the
description, ``Arguments`` and ``Options`` (and ``Commands`` for a group) as click
lays them out, with click's classic placeholders (``--out DIR``, ``--rate FLOAT``,
``DESIGN``; never ``<path>``, ``<list[str]>`` or ``{NAME}``); a flag shows none.
``-h`` is ``--help`` everywhere, ``--version`` prints ``TOOL VERSION``, and a usage
error is one line on stderr (:mod:`laminate.cli._usage`).  Plain-typed values are
made without pydantic (:mod:`laminate.cli._common`).

``spm`` depends on ``laminate``, never the other way, so the piece lives here; only
typer is imported at top level (this module loads for ``--help``).

>>> placeholder_of(float), placeholder_of(list[str]), placeholder_of(bool)
('FLOAT', 'TEXT', None)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, get_args, get_origin

import typer
from typer import _click as click
from typer.core import TyperArgument, TyperCommand, TyperGroup, TyperOption

from laminate.cli._common import _runtime_param
from laminate.cli._usage import OneLineErrors

#: ``-h`` as well as ``--help`` on every command of both tools.
HELP_NAMES = ["-h", "--help"]
CONTEXT: dict[str, Any] = {"help_option_names": HELP_NAMES}

_NAMES: dict[Any, str] = {int: "INTEGER", float: "FLOAT", str: "TEXT", Path: "PATH"}


def placeholder_of(annotation: Any) -> str | None:
    """Click's classic placeholder of a parameter annotated ``annotation`` (``None``: a flag)."""
    if get_origin(annotation) is list and get_args(annotation):
        annotation = get_args(annotation)[0]
    args = [a for a in get_args(annotation) if a is not type(None)]
    if args and len(args) == 1:  # Optional[X]
        annotation = args[0]
    if annotation is bool:
        return None
    return _NAMES.get(annotation, getattr(annotation, "__name__", "TEXT").upper())


def _placeholder(param: Any) -> str | None:
    desc = getattr(param, "type_descriptor", None)
    if desc is None:  # a typer without type descriptors: its own placeholder is plain already
        return getattr(getattr(param, "type", None), "name", "VALUE").upper()
    if desc.is_choice:
        return "[" + "|".join(str(getattr(c, "value", c)) for c in desc.choices or ()) + "]"
    if desc.is_path or desc.is_file:
        kind = desc.path_type.upper() if desc.is_path and desc.path_type else "PATH"
        return kind if kind in ("FILE", "DIRECTORY", "FILENAME") else "PATH"
    return placeholder_of(desc.annotation)


class _PlainArgument(TyperArgument):
    get_runtime_param = _runtime_param


class _PlainOption(TyperOption):
    get_runtime_param = _runtime_param


def _plain(params: Sequence[Any]) -> None:
    """Plain values (no pydantic) and click's classic placeholders for ``params``."""
    for p in params:
        if type(p) is TyperArgument:
            p.__class__ = _PlainArgument
        elif type(p) is TyperOption:
            p.__class__ = _PlainOption
        if isinstance(p, TyperOption) and p.metavar is None and not (p.is_flag or p.count):
            p.metavar = _placeholder(p)
        elif isinstance(p, TyperArgument) and p.metavar is None and p.name:
            p.metavar = p.name.upper()  # as help shows it, so errors name it the same way


def _argument_name(param: TyperArgument) -> str:
    name = param.metavar or (param.name or "").upper()
    if param.nargs != 1:
        name += "..."
    return name if param.required else f"[{name}]"


class _PlainHelp:
    """Plain help for a command's or group's parameters and its help option."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["rich_markup_mode"] = None
        super().__init__(*args, **kwargs)
        _plain(self.params)  # type: ignore[attr-defined]

    def get_help_option(self, ctx: Any) -> Any:
        opt = super().get_help_option(ctx)  # type: ignore[misc]
        if opt is not None:
            _plain([opt])
        return opt


class PlainCommand(_PlainHelp, TyperCommand):
    """A command of either tool: plain help (see the module docstring)."""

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


class PlainGroup(OneLineErrors, _PlainHelp, TyperGroup):
    """A group of either tool: plain help; usage errors are one line (:mod:`laminate.cli._usage`)."""


def make_group(name: str, help: str) -> typer.Typer:
    """An empty group of tool ``name`` in the house style, with its ``--version``: ``NAME VERSION``
    (the installed package's)."""

    def show(value: bool) -> None:
        if value:
            from laminate import __version__  # = the installed metadata's (a test checks; see io.manifest)

            typer.echo(f"{name} {__version__}")
            raise typer.Exit()

    def root(show_version: bool = False) -> None:
        pass

    root.__doc__ = help
    # (an object, not a string: typer reads the signature and this module's annotations are lazy)
    root.__annotations__ = {"show_version": Annotated[bool, typer.Option(
        "--version", callback=show, is_eager=True, help="Print the tool's version and exit.")], "return": None}
    out = typer.Typer(
        name=name,
        help=help,
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        context_settings=CONTEXT,
        cls=PlainGroup,
        rich_markup_mode=None,
    )
    out.callback()(root)
    return out


def plain_commands(app: typer.Typer) -> None:
    """Every command and group registered on ``app`` (and its subgroups) in the house style."""
    for cmd in app.registered_commands:
        if cmd.cls in (None, TyperCommand):
            cmd.cls = PlainCommand
    for group in app.registered_groups:
        sub = group.typer_instance
        if sub is not None:
            sub.rich_markup_mode = None
            if group.cls in (None, TyperGroup) or isinstance(group.cls, typer.models.DefaultPlaceholder):
                group.cls = PlainGroup
            if isinstance(sub.info.cls, typer.models.DefaultPlaceholder) or sub.info.cls in (None, TyperGroup):
                sub.info.cls = PlainGroup
            plain_commands(sub)
