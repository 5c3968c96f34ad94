"""SVG cut files for lasers that take no DXF (Glowforge, LightBurn and Epilog users).

The same contours as the DXF files, at true size: ``width`` and ``height`` in mm and a
``viewBox`` in mm (the point ``(x, y)`` mm is drawn at ``(x, -y)``, so up stays up),
hairline (0.01 mm) red strokes for cuts, blue for alignment holes, no fill on any
cut; round holes as ``<circle>``, slits as open ``<path>``s; engraved labels as
black-filled ``<text>``.  Each
kind sits in an Inkscape layer (``CUT``, ``ALIGN``, ``ENGRAVE``), as in the DXF.
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import escape

from laminate.errors import DesignError
from laminate.geometry import Circle, Polyline, Ring
from laminate.manufacture.values import Build, Label

HAIRLINE = 0.01  # mm
COLOURS = {"CUT": "#ff0000", "ALIGN": "#0000ff"}


def _f(v: float) -> str:
    return repr(round(float(v), 6) + 0.0)


def _cut(item: Ring | Circle | Polyline, colour: str) -> str:
    style = f'fill="none" stroke="{colour}" stroke-width="{HAIRLINE}"'
    if isinstance(item, Circle):
        return f'<circle cx="{_f(item.center[0])}" cy="{_f(-item.center[1])}" r="{_f(item.radius)}" {style}/>'
    d = "M " + " L ".join(f"{_f(x)} {_f(-y)}" for x, y in item.points) + ("" if isinstance(item, Polyline) else " Z")
    return f'<path d="{d}" {style}/>'


def _label(label: Label) -> str:
    from laminate.design.bounds import label_char_problem

    bad = label_char_problem(label.text)
    if bad is not None:  # XML cannot hold it: refused, never a cut file no reader opens
        raise DesignError(f"label {label.text[:40]!r}: {bad}")
    x, y = label.position
    return (f'<text x="{_f(x)}" y="{_f(-y)}" font-size="{_f(label.height)}" font-family="sans-serif" '
            f'fill="#000000" stroke="none">{escape(label.text)}</text>')


def document(build: Build, cuts: list[Ring | Circle], labels: list[Label], slits: tuple[Polyline, ...] = ()) -> str:
    """One SVG cut file: the sheet edge, ``cuts`` and ``slits`` on CUT, the pin holes on
    ALIGN, ``labels`` on ENGRAVE."""
    xs = [p[0] for p in build.sheet_cut.points]
    ys = [p[1] for p in build.sheet_cut.points]
    x0, y0, x1, y1 = min(xs), min(ys), max(xs), max(ys)
    w, h = x1 - x0, y1 - y0
    groups = {
        "CUT": [_cut(c, COLOURS["CUT"]) for c in (*cuts, *slits)],
        "ALIGN": [_cut(c, COLOURS["ALIGN"]) for c in build.alignment_cuts],
        "ENGRAVE": [_label(t) for t in labels],
    }
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<svg xmlns="http://www.w3.org/2000/svg" xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" '
           f'width="{_f(w)}mm" height="{_f(h)}mm" viewBox="{_f(x0)} {_f(-y1)} {_f(w)} {_f(h)}">',
           f"<title>{escape(build.design.name)}</title>"]
    for name, items in groups.items():
        out.append(f'<g inkscape:groupmode="layer" inkscape:label="{name}" id="{name.lower()}">')
        out += items
        out.append("</g>")
    out.append("</svg>")
    return "\n".join(out) + "\n"


def svg_name(dxf_name: str) -> str:
    """``NN-layer.svg`` for ``NN-layer.dxf``."""
    return dxf_name[: -len(".dxf")] + ".svg" if dxf_name.endswith(".dxf") else dxf_name + ".svg"


def render(build: Build) -> dict[str, bytes]:
    """Every SVG cut file of ``build`` by path relative to the output folder."""
    out = {
        f"layers/{svg_name(layer.file_name)}": document(build, [build.sheet_cut, *layer.cuts], list(layer.labels),
                                                        layer.slits)
        for layer in build.layers
    }
    out["release.svg"] = document(build, [build.sheet_cut, *build.release_cuts], list(build.release_labels),
                                  build.release_slits)
    return {k: v.encode("utf-8") for k, v in out.items()}


def write(build: Build, folder: str | os.PathLike[str]) -> list[Path]:
    """Save every SVG cut file of ``build`` into ``folder`` (each replaced whole, through the
    one writer: never through a link; ``laminate build`` writes a whole folder instead)."""
    from laminate.io.folder import write_into

    folder = Path(folder)
    return [write_into(folder, rel, data) for rel, data in render(build).items()]


__all__ = ["COLOURS", "HAIRLINE", "document", "render", "svg_name", "write"]
