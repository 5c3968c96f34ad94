"""The summary tables ``laminate`` prints without rich (``laminate.cli._table``) are
rich's own text, and rich still prints what the plain writer cannot say exactly."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
from rich.console import Console

from laminate.cli import _table
from laminate.cli._table import TableSpec, plain_text, rich_table

ROOT = Path(__file__).resolve().parents[2]

# Mostly letters, digits and spaces (so most tables are plain), with some of what
# rich reads as markup or emoji, a control character and a wide one.
_CHARS = st.sampled_from(list("abcxyz019 -.()/+,_") * 30 + list("[]:\\\t~é世"))
_CELL = st.text(_CHARS, max_size=14)
_TITLE = st.one_of(st.none(), st.text(_CHARS, max_size=90),
                   st.lists(st.text(st.sampled_from("abcdefghij"), min_size=1, max_size=40), max_size=6).map(" ".join))


@st.composite
def tables(draw) -> TableSpec:
    ncols = draw(st.integers(1, 5))
    columns = tuple(draw(st.lists(_CELL, min_size=ncols, max_size=ncols)))
    rows = draw(st.lists(st.lists(_CELL, min_size=ncols, max_size=ncols).map(tuple), max_size=5))
    return TableSpec(draw(_TITLE), columns, tuple(rows), caption=draw(_TITLE),
                     caption_justify=draw(st.sampled_from(["left", "center"])))


def _rich_text(table: TableSpec, width: int) -> str:
    buf = io.StringIO()
    Console(file=buf, width=width, force_terminal=False).print(rich_table(table))
    return buf.getvalue()


@settings(max_examples=400, deadline=None)
@given(tables(), st.sampled_from([_table.PLAIN_WIDTH, 200, 60, 30, 12]))
def test_plain_text_is_richs_text(table, width):
    text = plain_text(table, width)
    if text is not None:
        assert text == _rich_text(table, width)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.text("abc xyz-0.19", max_size=12), min_size=3, max_size=3).map(tuple), max_size=6),
       st.text("abc xyz-0.19", max_size=300))
def test_plain_cells_are_written_without_rich(rows, title):
    """Short plain cells (all a build summary has) take the plain writer: it is not idle."""
    table = TableSpec(title, ("a", "b", "c"), tuple(rows))
    text = plain_text(table)
    assert text is not None and text == _rich_text(table, _table.PLAIN_WIDTH)


def test_markup_wide_and_too_wide_tables_go_to_rich():
    assert plain_text(TableSpec(None, ("[bold]x[/bold]",), ())) is None
    assert plain_text(TableSpec("a :smile: b", ("x",), ())) is None
    assert plain_text(TableSpec(None, ("世界",), ())) is None
    assert plain_text(TableSpec(None, ("x" * 600, "y" * 600), ())) is None


def test_piped_build_prints_richs_tables_without_importing_rich(tmp_path):
    """``laminate build`` to a pipe: the summary as rich printed it, rich never imported."""
    code = ("import sys; sys.argv = ['laminate', *sys.argv[1:]]\n"
            "import laminate.cli\n"
            "try:\n    laminate.cli.main()\nexcept SystemExit:\n    pass\n"
            "print('rich' in sys.modules)")
    args = ["build", str(ROOT / "designs" / "popup-box.py"), "--out", "o"]
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=tmp_path,
                          check=True, env={**_env(), "TTY_COMPATIBLE": "", "FORCE_COLOR": ""})
    *printed, imported = proc.stdout.splitlines()
    assert imported == "False"

    from laminate.cli.build import summary_tables
    from laminate.loading import load
    from laminate.manufacture.process import build

    tables = summary_tables(build(load(ROOT / "designs" / "popup-box.py", {})))
    assert len(tables) == 3  # layers, hinges, supports (a wrapped title)
    expected = "".join(_rich_text(t, _table.PLAIN_WIDTH) for t in tables) + f"wrote {Path('o')}/\n"
    assert "\n".join(printed) + "\n" == expected


def _env() -> dict[str, str]:
    import os

    return {k: v for k, v in os.environ.items() if k not in ("TTY_COMPATIBLE", "FORCE_COLOR")}


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_stream_is_what_rich_calls_not_a_terminal(monkeypatch):
    """The plain writer is used exactly where rich would print no styles."""
    for compatible in (None, "", "0", "1", "x"):
        for force in (None, "", "1"):
            for stream in (io.StringIO(), _Tty()):
                for name, value in (("TTY_COMPATIBLE", compatible), ("FORCE_COLOR", force)):
                    if value is None:
                        monkeypatch.delenv(name, raising=False)
                    else:
                        monkeypatch.setenv(name, value)
                assert _table._plain_stream(stream) is (not Console(file=stream).is_terminal), (compatible, force)
