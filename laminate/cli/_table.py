"""The commands' summary tables, printed without importing rich when it would add nothing.

A table of short plain cells going to a file or a pipe is, in rich's hands, fixed
text: rich's default table (heavy head box, one space of padding, each column as wide
as its widest cell), its title centred above and its caption below, word-wrapped to
the table's width.  Importing rich and running its layout engine for that costs a
small ``laminate build`` a tenth of its time, so :func:`print_tables` writes that
text itself when :func:`plain_text` can say exactly what rich would print, and gives
the table to rich in every other case: a terminal (colours, fitting the window),
text rich would read as markup (``[``) or emoji (``:name:``), anything but printable
ASCII, a table wider than the 1000 columns :func:`laminate.cli._common.console` gives
off a terminal, an encoding that makes rich draw ASCII boxes.  A test holds the text
equal to rich's for random tables.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, TextIO

#: The width rich is given off a terminal (see ``laminate.cli._common.console``).
PLAIN_WIDTH = 1000

_SAFE = re.compile(r"[ -Z\\-~]*")  # printable ASCII without "[" (rich's markup)
_WORDS = re.compile(r"\s*\S+\s*")  # rich._wrap.words


@dataclass(frozen=True)
class TableSpec:
    """One table: its title, column headers and rows of text cells (rich's defaults)."""

    title: str | None
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str | None = None
    caption_justify: Literal["left", "center"] = "center"


def _safe(text: str) -> bool:
    """Whether rich would print ``text`` as it is: no markup, no emoji codes, one cell a character."""
    return _SAFE.fullmatch(text) is not None and text.count(":") < 2


def _wrap(text: str, width: int, justify: str) -> list[str]:
    """``text`` word-wrapped to ``width`` and justified the way rich's ``Text`` does it
    (rich._wrap.divide_line, Text.rstrip_end and Lines.justify; ASCII: a cell a character)."""
    breaks: list[int] = []
    used = 0
    for match in _WORDS.finditer(text):
        start, word = match.start(), match.group()
        length = len(word.rstrip())
        if width - used >= length:
            used += len(word)
        elif length > width:  # folded across lines
            pieces = [word[i:i + width] for i in range(0, len(word), width)]
            for piece in pieces[:-1]:
                if start:
                    breaks.append(start)
                start += len(piece)
            if start:
                breaks.append(start)
            used = len(pieces[-1])
        elif used and start:
            breaks.append(start)
            used = len(word)
    edges = [0, *breaks, len(text)]
    out = []
    for a, b in zip(edges, edges[1:]):
        line = text[a:b]
        if len(line) > width:  # trailing spaces past the width go
            line = line[:width] + line[width:].rstrip()
        if justify == "center":
            line = line.rstrip()[:width]
            line = " " * ((width - len(line)) // 2) + line
            line += " " * (width - len(line))
        else:
            line = line[:width].ljust(width)
        out.append(line)
    return out


def plain_text(table: TableSpec, width: int = PLAIN_WIDTH) -> str | None:
    """The text rich prints for ``table`` on a non-terminal console ``width`` columns
    wide, or None when that takes rich's own layout (see the module's docstring)."""
    cells = [table.columns, *table.rows]
    texts = [c for row in cells for c in row]
    texts += [t for t in (table.title, table.caption) if t is not None]
    if not table.columns or any(len(row) != len(table.columns) for row in table.rows) or \
            not all(_safe(t) for t in texts):
        return None
    widths = [max(len(row[i]) for row in cells) for i in range(len(table.columns))]
    total = sum(widths) + 3 * len(widths) + 1
    if total > width:
        return None

    def rule(left: str, fill: str, mid: str, right: str) -> str:
        return left + mid.join(fill * (w + 2) for w in widths) + right

    def row(edge: str, values: Sequence[str]) -> str:
        return edge + edge.join(f" {v.ljust(w)} " for v, w in zip(values, widths)) + edge

    out: list[str] = []
    if table.title:  # (rich prints no empty title or caption)
        out += _wrap(table.title, total, "center")
    out += [rule("┏", "━", "┳", "┓"), row("┃", table.columns), rule("┡", "━", "╇", "┩")]
    out += [row("│", r) for r in table.rows]
    out.append(rule("└", "─", "┴", "┘"))
    if table.caption:
        out += _wrap(table.caption, total, table.caption_justify)
    return "\n".join(out) + "\n"


def _plain_stream(stream: TextIO) -> bool:
    """Whether rich, on ``stream``, would print no styles and draw unicode boxes
    (rich.console.Console.is_terminal, read the same way, without importing rich)."""
    if "ipykernel" in sys.modules or getattr(sys.stdin, "__module__", "").startswith("idlelib"):
        return False  # rich has its own ways there
    encoding = (getattr(stream, "encoding", None) or "utf-8").lower()
    if not encoding.startswith("utf"):
        return False
    compatible = os.environ.get("TTY_COMPATIBLE", "")
    if compatible in ("0", "1"):
        return compatible == "0"
    if os.environ.get("FORCE_COLOR") is not None:
        return os.environ["FORCE_COLOR"] == ""
    isatty = getattr(stream, "isatty", None)
    try:
        return isatty is not None and not isatty()
    except ValueError:  # a closed stream: rich says "not a terminal" too
        return True


def rich_table(table: TableSpec) -> Any:
    """``table`` as a ``rich.table.Table``."""
    from rich.table import Table

    out = Table(title=table.title, caption=table.caption, caption_justify=table.caption_justify)
    for col in table.columns:
        out.add_column(col)
    for r in table.rows:
        out.add_row(*r)
    return out


def print_tables(tables: Sequence[TableSpec]) -> None:
    """Print ``tables`` on stdout as rich would (:func:`plain_text` when it can)."""
    stream = sys.stdout
    if _plain_stream(stream):
        texts = [plain_text(t) for t in tables]
        if all(t is not None for t in texts):
            stream.write("".join(texts))  # type: ignore[arg-type]
            stream.flush()
            return
    from laminate.cli._common import console

    con = console()
    for t in tables:
        con.print(rich_table(t))
