"""Hostile drawings (issue 20, bounded imports): the table of hostile cases for the readers.

A drawing is untrusted input.  Every case is a small generated file that asks for
unbounded work or holds a malformed value, run through the real CLI: exit status 2, one
line on stderr starting ``error:`` that matches the case's pattern, no traceback, nothing
written (the same check as :mod:`tests.laminate.test_hostile`).  The cases whose values
are NaN or infinite also run as their own process, where a numpy or shapely
RuntimeWarning would reach the terminal (pytest keeps warnings from an in-process run).
How fast and how small the big ones stay is measured by ``bench/bench_hostile_import.py``.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Callable

import ezdxf
import pytest
from typer.testing import CliRunner

from laminate.cli import app

from .test_hostile import LAMINATE, check, tree

SQUARE = [(0, 0), (40, 0), (40, 20), (0, 20)]


def dxf(draw: Callable, units: int = 4, version: str = "R2010") -> Callable[[Path], Path]:
    """A builder of a DXF that ``draw(doc)`` fills."""

    def make(folder: Path) -> Path:
        doc = ezdxf.new(version)
        doc.header["$INSUNITS"] = units
        draw(doc)
        path = folder / "bad.dxf"
        doc.saveas(path)
        return path

    return make


def dxf_text(draw: Callable, old: str, new: str) -> Callable[[Path], Path]:
    """A DXF as ezdxf writes it, then one value replaced in its text (what ezdxf would not write)."""

    def make(folder: Path) -> Path:
        path = dxf(draw)(folder)
        text = path.read_text()
        assert old in text
        path.write_text(text.replace(old, new, 1))
        return path

    return make


def text_file(name: str, body: str) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = folder / name
        path.write_text(body)
        return path

    return make


def svg(body: str, size: str = 'width="100mm" height="100mm" viewBox="0 0 100 100"') -> Callable[[Path], Path]:
    return text_file("bad.svg", f'<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" '
                                f'{size}>{body}</svg>')


def fold(doc: dict) -> Callable[[Path], Path]:
    return text_file("bad.fold", json.dumps(doc))


def sidecar(toml: str) -> Callable[[Path], Path]:
    """A sidecar TOML beside a good drawing (a pair of squares hinged)."""

    def make(folder: Path) -> Path:
        def draw(doc):
            msp = doc.modelspace()
            msp.add_lwpolyline(SQUARE, close=True, dxfattribs={"layer": "OUTLINE"})
            msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "HINGE"})

        dxf(draw)(folder).rename(folder / "pair.dxf")
        path = folder / "bad.toml"
        path.write_text('name = "pair"\nlayup = "paper"\ndrawing = "pair.dxf"\n' + toml)
        return path

    return make


def square(doc, layer: str = "OUTLINE") -> None:
    doc.modelspace().add_lwpolyline(SQUARE, close=True, dxfattribs={"layer": layer})


def nested_inserts(levels: int):
    """Block B0 holds two lines; block Bk two INSERTs of B(k-1): 2^(levels+1) lines from one INSERT."""

    def draw(doc):
        b = doc.blocks.new("B0")
        b.add_line((0, 0), (1, 0), dxfattribs={"layer": "OUTLINE"})
        b.add_line((1, 0), (1, 1), dxfattribs={"layer": "OUTLINE"})
        for k in range(1, levels + 1):
            b = doc.blocks.new(f"B{k}")
            b.add_blockref(f"B{k - 1}", (0, 0))
            b.add_blockref(f"B{k - 1}", (0, 0))
        doc.modelspace().add_blockref(f"B{levels}", (0, 0))

    return draw


def self_insert(doc) -> None:
    b = doc.blocks.new("LOOP")
    b.add_line((0, 0), (1, 0))
    b.add_blockref("LOOP", (1, 0))
    doc.modelspace().add_blockref("LOOP", (0, 0))


def big_minsert(doc) -> None:
    b = doc.blocks.new("DOT")
    b.add_circle((0, 0), 0.5, dxfattribs={"layer": "HOLE"})
    square(doc)
    ref = doc.modelspace().add_blockref("DOT", (5, 5))
    ref.grid(size=(10_000, 10_000), spacing=(1, 1))


def arc(radius: float):
    def draw(doc):
        square(doc)
        doc.modelspace().add_arc((0, 0), radius, 0, 90, dxfattribs={"layer": "OUTLINE"})

    return draw


def ellipse(doc) -> None:
    square(doc)
    doc.modelspace().add_ellipse((0, 0), major_axis=(1e8, 0), ratio=0.5, dxfattribs={"layer": "OUTLINE"})


def far_spline(doc) -> None:
    square(doc)
    doc.modelspace().add_spline([(0, 0), (1e12, 1e12), (-1e12, 1e12), (40, 0)], dxfattribs={"layer": "OUTLINE"})


def bad_spline(doc) -> None:
    square(doc)
    s = doc.modelspace().add_spline(dxfattribs={"layer": "OUTLINE", "degree": 3})
    s.control_points = [(0, 0), (1, 1)]  # a cubic needs four


def bulge(doc) -> None:
    doc.modelspace().add_lwpolyline([(0, 0, 0.0), (40, 0, 0.123), (40, 20, 0.0), (0, 20, 0.0)], format="xyb",
                                    close=True, dxfattribs={"layer": "OUTLINE"})


def scaled_insert(doc) -> None:
    b = doc.blocks.new("SQ")
    b.add_lwpolyline(SQUARE, close=True, dxfattribs={"layer": "OUTLINE"})
    doc.modelspace().add_blockref("SQ", (0, 0), dxfattribs={"xscale": 1.2345678})


def line_1234(doc) -> None:
    square(doc)
    doc.modelspace().add_line((0, 10), (1234.5, 10), dxfattribs={"layer": "HINGE"})


def truncated_binary(folder: Path) -> Path:
    doc = ezdxf.new("R2010")
    square(doc)
    path = folder / "bad.dxf"
    doc.saveas(path, fmt="bin")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def uses(levels: int) -> str:
    """SVG ``<use>`` doubling at each level: 2^levels lines from 1.5 kB."""
    defs = '<line id="u0" x1="0" y1="0" x2="10" y2="0" stroke="#000"/>'
    defs += "".join(f'<g id="u{k}"><use href="#u{k - 1}"/><use xlink:href="#u{k - 1}"/></g>' for k in range(1, levels + 1))
    return f'<defs>{defs}</defs><use href="#u{levels}"/>'


DEEP_JSON = '{"vertices_coords": ' + "[" * 100_000 + "]" * 100_000 + "}"
RECT = '<rect x="0" y="0" width="40" height="20" stroke="#000" fill="none"/>'

#: id -> (the file's builder, extra CLI arguments, pattern the one stderr line matches)
CASES: dict[str, tuple[Callable[[Path], Path], list[str], str]] = {
    # entity expansion, counted before it happens
    "dxf-insert-nesting-25-levels": (dxf(nested_inserts(25)), [], r"its entities once block references are expanded: "
                                     r"67108864 is more than the limit of 200000 \(entities per drawing\)"),
    "dxf-block-inserts-itself": (dxf(self_insert), [], r"block 'LOOP' inserts itself"),
    "dxf-minsert-10000-by-10000": (dxf(big_minsert), [], r"100000001 is more than the limit of 200000"),
    "svg-use-nesting-25-levels": (svg(uses(25)), [], r"its elements once every <use> is expanded: \d+ is more than the "
                                  r"limit of 200000 \(entities per drawing\)"),
    "svg-use-refers-to-its-ancestor": (svg('<g id="a"><use href="#a"/></g>'), [], r"a <use> refers to an element that "
                                       r"contains it \(id 'a'\)"),
    # curves of any size: refused by the bed limit before they are flattened
    "dxf-arc-radius-1e300": (dxf(arc(1e300)), [], r"1e\+300 mm from the origin, beyond the 10000 mm a laser bed holds"),
    "dxf-ellipse-1e8": (dxf(ellipse), [], r"1e\+08 mm from the origin, beyond the 10000 mm"),
    "dxf-spline-control-points-1e12": (dxf(far_spline), [], r"\de\+12 mm from the origin, beyond the 10000 mm"),
    "svg-cubic-control-points-1e12": (svg(RECT + '<path d="M 0 0 C 1e12 1e12 -1e12 1e12 40 0" stroke="#000" '
                                      'fill="none"/>'), [], r"from the origin, beyond the 10000 mm a laser bed holds"),
    "svg-arc-radius-1e300": (svg(RECT + '<path d="M 0 0 A 1e300 1e300 0 0 1 40 0" stroke="#000" fill="none"/>'),
                             [], r"beyond the 10000 mm a laser bed holds|not a finite number"),
    "dxf-metres-by-default": (dxf(lambda doc: square(doc), units=6), [],
                              r"read with \$INSUNITS = 6 \(m\): 40000 mm from the origin, beyond the 10000 mm a laser "
                              r"bed holds; if it is drawn in mm, give --drawing-units mm$"),
    "dxf-drawing-scale-too-big": (dxf(lambda doc: square(doc)), ["--drawing-scale", "1000"],
                                  r"x --drawing-scale 1000: 40000 mm from the origin"),
    # malformed values: one line each
    "dxf-nan-coordinate": (dxf_text(line_1234, "1234.5", "nan"), [], r"LINE on layer HINGE has a coordinate nan, which "
                           r"is not a finite number"),
    "dxf-inf-coordinate": (dxf_text(line_1234, "1234.5", "inf"), [], r"LINE on layer HINGE has a coordinate inf"),
    "dxf-nan-bulge": (dxf_text(bulge, "0.123", "nan"), [], r"LWPOLYLINE on layer OUTLINE (has a coordinate nan|cannot be "
                      r"read)"),
    "dxf-nan-insert-scale": (dxf_text(scaled_insert, "1.2345678", "nan"), [], r"the INSERT of block 'SQ' has a coordinate "
                             r"nan, which is not a finite number"),
    "dxf-degenerate-spline": (dxf(bad_spline), [], r"SPLINE on layer OUTLINE cannot be read \(.*\); a malformed or "
                              r"degenerate entity"),
    "dxf-truncated-binary": (truncated_binary, [], r"not a readable DXF file"),
    "dxf-unknown-units": (dxf(lambda doc: square(doc), units=99), [], r"unknown units: \$INSUNITS = 99"),
    "svg-root-in-another-namespace": (text_file("bad.svg", '<svg xmlns="http://example.com/not-svg" width="10mm" '
                                                'height="10mm"><rect width="5" height="5" stroke="#000"/></svg>'), [],
                                      r"not an SVG file \(the root element is <svg> in namespace "
                                      r"http://example.com/not-svg, not <svg> in http://www\.w3\.org/2000/svg\)"),
    "svg-root-not-svg": (text_file("bad.svg", "<html><body/></html>"), [], r"the root element is <html>"),
    "svg-nan-viewbox": (svg(RECT, 'width="10mm" height="10mm" viewBox="0 0 nan 10"'), [],
                        r"viewBox = \"0 0 nan 10\" has a value that is not a finite number"),
    "svg-inf-viewbox": (svg(RECT, 'width="10mm" height="10mm" viewBox="0 0 inf 10"'), [],
                        r"viewBox = \"0 0 inf 10\" has a value that is not a finite number"),
    "svg-nan-transform-scale": (svg(f'<g transform="scale(nan)">{RECT}</g>'), [], r'<g> transform = "scale\(nan\)" has '
                                r"a value that is not a finite number"),
    "svg-overflowing-transform-scale": (svg(f'<g transform="scale(1e400)">{RECT}</g>'), [],
                                        r'<g> transform = "scale\(1e400\)" has a value that is not a finite number'),
    "svg-infinite-width": (svg(RECT, 'width="1e400mm" height="10mm" viewBox="0 0 10 10"'), [],
                           r'<svg> width = "1e400mm" has a value that is not a finite number'),
    "svg-not-xml": (text_file("bad.svg", "<svg"), [], r"not an SVG file"),
    "fold-frame-unit-list": (fold({"frame_unit": ["mm"], "vertices_coords": [[0, 0]]}), [],
                             r"frame_unit must be a string, got \['mm'\]"),
    "fold-assignments-dicts": (fold({"frame_unit": "mm", "vertices_coords": [[0, 0], [1, 0]], "edges_vertices": [[0, 1]],
                                     "edges_assignment": [{"B": 1}]}), [], r"edge 0 has assignment \{'B': 1\}"),
    "fold-faces-vertices-5": (fold({"frame_unit": "mm", "vertices_coords": [[0, 0]], "faces_vertices": 5}), [],
                              r"faces_vertices must be a list, got 5"),
    "fold-integer-of-5000-digits": (text_file("bad.fold", '{"frame_unit": "mm", "vertices_coords": [[' + "9" * 5000
                                              + ', 0]]}'), [], r"not a FOLD \(JSON\) file: .*digits"),
    "fold-integer-of-4000-digits": (text_file("bad.fold", '{"frame_unit": "mm", "vertices_coords": [[' + "9" * 4000
                                              + ', 0]]}'), [], r"vertex 0 must be a finite number, got an integer of "
                                                               r"4000 digits"),
    "fold-nested-100000-deep": (text_file("bad.fold", DEEP_JSON), [], r"not a FOLD \(JSON\) file: nested too deep"),
    "fold-nan-coordinate": (text_file("bad.fold", '{"frame_unit": "mm", "vertices_coords": [[NaN, 0]]}'), [],
                            r"vertex 0 must be a finite number, got nan"),
    "fold-edge-index-bool": (fold({"frame_unit": "mm", "vertices_coords": [[0, 0], [1, 0]],
                                   "edges_vertices": [[True, 1]]}), [], r"edge 0 must be two vertex indices below 2"),
    "fold-vertex-of-four": (fold({"frame_unit": "mm", "vertices_coords": [[0, 0, 0, 0]]}), [],
                            r"vertex 0 must be \[x, y\] or \[x, y, z\] like the others"),
    # sidecars
    "sidecar-units-list": (sidecar('units = ["mm"]\n'), [], r"units \['mm'\] unknown"),
    "sidecar-rivets-5": (sidecar("rivets = 5\n"), [], r"\[rivets\] must be a table, got 5"),
    "sidecar-bodies-list": (sidecar('bodies = [1, "x"]\n'), [], r"give the bodies in the drawing or in \[\[bodies\]\], "
                            r"not both"),
    "sidecar-unknown-key": (sidecar('drawing_unit = "mm"\n'), [], r"unknown key 'drawing_unit' in the design \(allowed: "
                            r".*drawing, drawing_units, drawing_scale, drawing_styles\)"),
    "sidecar-drawing-units-ft": (sidecar('drawing_units = "ft"\n'), [], r"drawing_units 'ft' unknown \(use one of mm, "
                                 r"cm, m, in, pt, px\)"),
    "sidecar-drawing-scale-string": (sidecar('drawing_scale = "2"\n'), [], r"drawing_scale 2 must be a positive number"),
    "sidecar-drawing-styles-bad-kind": (sidecar('[drawing_styles]\ndims = "delete"\n'), [],
                                        r"\[drawing_styles\] 'dims' = 'delete': use one of outline, cut, hole"),
    "sidecar-drawing-styles-5": (sidecar("drawing_styles = 5\n"), [], r"\[drawing_styles\] must be a table"),
    "toml-drawing-units-without-a-drawing": (text_file("bad.toml", 'name = "x"\nlayup = "paper"\ndrawing_units = "mm"\n'
                                                    '[[bodies]]\nname = "a"\noutline = [[0, 0], [1, 0], [1, 1]]\n'),
                                          [], r'bad\.toml: drawing_units is for a design that names its drawing'),
    # the command line
    "cli-drawing-units-ft": (dxf(lambda doc: square(doc)), ["--drawing-units", "ft"],
                             r"--drawing-units 'ft' unknown \(use one of mm, cm, m, in, pt, px\)"),
    "cli-drawing-scale-nan": (dxf(lambda doc: square(doc)), ["--drawing-scale", "nan"],
                              r"--drawing-scale nan must be a positive number"),
    "cli-drawing-scale-zero": (dxf(lambda doc: square(doc)), ["--drawing-scale", "0"],
                               r"--drawing-scale 0 must be a positive number"),
}

#: Cases run in their own process too: NaN and infinity are where RuntimeWarnings come from.
IN_PROCESS_OF_THEIR_OWN = ("dxf-nan-coordinate", "dxf-nan-bulge", "dxf-arc-radius-1e300", "svg-nan-transform-scale",
                           "svg-arc-radius-1e300", "fold-nan-coordinate")


#: Every case through ``build``, but every third through ``validate`` (both commands, across the table).
RUNS = [(case, "validate" if i % 3 == 2 else "build") for i, case in enumerate(sorted(CASES))]


@pytest.mark.parametrize("case, command", RUNS, ids=[f"{c}-{m}" for c, m in RUNS])
def test_hostile_drawing_is_one_line_exit_2_nothing_written(case, command, tmp_path, monkeypatch):
    make, extra, pattern = CASES[case]
    path = make(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = tree(tmp_path)
    r = CliRunner().invoke(app, [command, path.name, *extra])
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    check(r.exit_code, r.stderr, r.stdout, pattern, before, tree(tmp_path))


@pytest.mark.parametrize("case", IN_PROCESS_OF_THEIR_OWN)
def test_hostile_drawing_prints_no_runtime_warning_before_its_error_line(case, tmp_path):
    make, extra, pattern = CASES[case]
    path = make(tmp_path)
    before = tree(tmp_path)
    r = subprocess.run([LAMINATE, "build", path.name, *extra], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert "Warning" not in r.stderr, r.stderr
    check(r.returncode, r.stderr, r.stdout, pattern, before, tree(tmp_path))


def test_campaign_of_hostile_drawings_is_held():
    assert len(CASES) >= 40
