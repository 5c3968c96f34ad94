"""Small pieces the commands of both tools share: values of the plain types (``str``,
``int``, ``float``, ``bool``, ``Path``, lists of them) turned from text without pydantic,
the one-line error (:func:`fail`), an OSError as one line, and a console whose tables
are not cut to 80 columns when output goes to a file or a pipe.  How commands present
themselves (help, ``-h``, ``--version``) is :mod:`laminate.cli.style`; the option shapes
both tools share are :mod:`laminate.cli.options`.  Only typer is imported here."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, get_args, get_origin

import typer

# ------------------------------------------------------------------ values without pydantic
#
# typer 0.29 turns every parameter's text into its value with a pydantic TypeAdapter:
# importing pydantic and building the adapters is a fifth of a small ``laminate build``.
# For the plain types below, whose conversion is one call, the value is made here; any
# other annotation or option, and any text not in the unambiguous forms below (where
# typer's answer might differ, or it has an error to give), goes to typer's own
# coercion, so values and error messages are typer's.  A test holds the two equal.

_SLOW = object()  # "let typer decide"
_INT = re.compile(r"[+-]?[0-9]{1,18}")
_FLOAT = re.compile(r"[+-]?(?:[0-9]{1,30}(?:\.[0-9]{0,30})?|\.[0-9]{1,30})(?:[eE][+-]?[0-9]{1,3})?")


def _leaf(kind: type, value: Any) -> Any:
    """``value`` (text from the command line, or the default) as ``kind``, or ``_SLOW``."""
    t = type(value)
    if kind is str:
        return value if t is str else _SLOW
    if kind is bool:  # a flag's default (None when unset); text ("yes", "1") is typer's
        return value if t is bool else _SLOW
    if kind is float:
        if t is float:
            return value
        return float(value) if t is str and _FLOAT.fullmatch(value) else _SLOW
    if kind is int:
        if t is int:
            return value
        return int(value) if t is str and _INT.fullmatch(value) else _SLOW
    if kind is Path:
        if t is str and value and "\x00" not in value:
            return Path(value)
        return value if t is Path or isinstance(value, Path) else _SLOW
    return _SLOW


def _plain_kind(descriptor: Any) -> tuple[type, bool] | None:
    """``(leaf type, is a list)`` when the parameter's value can be made by :func:`_leaf`."""
    info = descriptor.parameter_info
    if info.parser is not None or getattr(info, "click_type", None) is not None or \
            info.min is not None or info.max is not None or descriptor.file_annotation is not None:
        return None
    ann, is_list = descriptor.annotation, False
    if get_origin(ann) is list and len(get_args(ann)) == 1:
        ann, is_list = get_args(ann)[0], True
    if ann is Path:
        return ann, is_list
    if ann in (str, int, float, bool) and not (info.allow_dash or info.path_type is not None or info.resolve_path):
        return ann, is_list  # (path options would make typer treat a str as a path)
    return None


class _PlainValue:
    """The coercion of one parameter of a plain type; typer's own for everything else."""

    def __init__(self, kind: type, is_list: bool, descriptor: Any) -> None:
        self.kind, self.is_list, self.descriptor = kind, is_list, descriptor
        self._typer: Any = None

    def coerce(self, value: Any, param: Any, ctx: Any) -> Any:
        multi = param.multiple or param.nargs == -1
        if value is None:
            return () if multi else None
        out: Any = _SLOW
        if self.is_list and multi and isinstance(value, (list, tuple)):
            items = [_leaf(self.kind, v) for v in value]
            out = _SLOW if any(v is _SLOW for v in items) else items
        elif not self.is_list and not multi:
            out = _leaf(self.kind, value)
        if out is not _SLOW and self.kind is Path:
            out = self._path(out, param, ctx)
        if out is _SLOW:
            return self.typer().coerce(value, param=param, ctx=ctx)
        return out

    def _path(self, value: Any, param: Any, ctx: Any) -> Any:
        """typer's checks of a path (exists, file_okay, ...) on a value that is a Path
        already; ``_SLOW`` when they fail, so that typer gives its own message."""
        from typer._click.exceptions import BadParameter
        from typer._param_types import coerce_cli_path

        info = self.descriptor.parameter_info
        kind = info.path_type if info.path_type is not None else Path
        try:
            if isinstance(value, list):
                return [coerce_cli_path(v, info, path_type=kind, param=param, ctx=ctx) for v in value]
            return coerce_cli_path(value, info, path_type=kind, param=param, ctx=ctx)
        except BadParameter:
            return _SLOW

    def typer(self) -> Any:
        """typer's own coercion for this parameter (pydantic; built on first need)."""
        if self._typer is None:
            from typer._coercion import build_runtime_param

            self._typer = build_runtime_param(self.descriptor)
        return self._typer


def _runtime_param(self: Any) -> Any:
    """``get_runtime_param`` of the parameters below: plain-typed values skip pydantic
    (see :class:`_PlainValue`); the rest is typer's."""
    if self._runtime_param is None:
        kind = _plain_kind(self.type_descriptor)
        if kind is None:
            from typer._coercion import build_runtime_param

            self._runtime_param = build_runtime_param(self.type_descriptor)
        else:
            self._runtime_param = _PlainValue(kind[0], kind[1], self.type_descriptor)
    return self._runtime_param


def fail(message: str) -> typer.Exit:
    """Print ``error: message`` (one line) on stderr; the exit to raise (status 2)."""
    typer.echo("error: " + " ".join(str(message).split()), err=True)
    return typer.Exit(2)


def warn_or_fail(warnings: list[str], strict: bool) -> None:
    """Each warning as one ``warning:`` line on stderr; with ``--strict`` one ``error:`` line of them all, exit 2."""
    if warnings and strict:
        raise fail("; ".join(warnings) + " (--strict)")
    for w in warnings:
        typer.echo("warning: " + " ".join(str(w).split()), err=True)


def warn_unused_snap(design: Path, snap: float) -> None:
    """A one-line ``warning:`` on stderr for each drawing option (``--snap``,
    ``--drawing-units``, ``--drawing-scale``) given for a design that reads no drawing (a
    Python design, a TOML design without ``drawing = ...``): it changes nothing there,
    which the user who typed it would want to know; the command goes on."""
    from typer._click.core import ParameterSource
    from typer._click.globals import get_current_context

    ctx = get_current_context(silent=True)
    if ctx is None:
        return
    given = [name for name in ("snap", "drawing_units", "drawing_scale") if name in ctx.params
             and ctx.get_parameter_source(name) in (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT)]
    if not given:
        return
    from laminate.loading import DRAWING_SUFFIXES, reads_drawing

    if reads_drawing(design):
        return
    kinds = ", ".join(DRAWING_SUFFIXES[:-1]) + " and " + DRAWING_SUFFIXES[-1]
    for name in given:
        if name == "snap":
            typer.echo(f"warning: --snap {snap:g} mm ignored: {design} reads no drawing "
                       f"(--snap joins segment ends in {kinds} drawings)", err=True)
        else:
            flag = "--" + name.replace("_", "-")
            typer.echo(f"warning: {flag} {ctx.params[name]:g} ignored: {design} reads no drawing" if name ==
                       "drawing_scale" else f"warning: {flag} {ctx.params[name]} ignored: {design} reads no drawing",
                       err=True)


def echo_notes(notes) -> None:
    """A drawing's notes on stderr, one line each (``note: ...``; warnings as they are)."""
    for note in notes:
        typer.echo(note if str(note).startswith("warning: ") else f"note: {note}", err=True)


def json_text(value: Any, indent: int | None = None) -> str:
    """``value`` as JSON for stdout: a non-finite number is ``null``, never ``NaN`` (which is not
    JSON); see :func:`laminate.io.jsontext.dumps`."""
    from laminate.io.jsontext import dumps

    return dumps(value, indent=indent)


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


def significant(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant figures, as a volume or an overlap is printed: a tiny figure
    is not rounded to nothing, a large one keeps its whole digits.

    >>> significant(1e-05), significant(0.012345), significant(12.345), significant(12345.6), significant(0.0)
    ('1e-05', '0.0123', '12.3', '12346', '0')
    """
    return f"{x:.0f}" if abs(x) >= 10**digits else f"{x:.{digits}g}"


def plural(n: int, word: str) -> str:
    """``1 hinge``, ``2 hinges``.

    >>> plural(1, "hinge"), plural(0, "body"), plural(3, "layer")
    ('1 hinge', '0 bodies', '3 layers')
    """
    if n == 1:
        return f"{n} {word}"
    return f"{n} {word[:-1]}ies" if word.endswith("y") else f"{n} {word}s"
