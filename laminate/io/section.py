"""Cross-sections of a built laminate along a line: ``section.png`` and ``section.svg``.

popupCAD's cross-section operation: the quickest way to see that a pocket sits in the
layers meant, that a hinge gap clears the rigid layers and that a slit goes through.
:func:`section_of` cuts every layer's device material (:class:`~laminate.Build`) with
the line, giving each layer's spans of material along it, and marks where the line
crosses a hinge line, a slit, a hole, a per-layer cut and each body.  :func:`layout`
turns that into shapes in picture coordinates, which :func:`section_png` (Pillow) and
:func:`section_svg` (text) draw alike.

The picture: distance along the line across, height up; every layer to one vertical
scale (exaggerated over the horizontal one by the factor the title gives, a laminate
being a thousandth of its length), coloured by its material as in the overview; a
slit is a red line through the layers it cuts; hinge lines, holes and cuts are named
below, bodies above.

>>> from laminate.design.parse import design_from_mapping
>>> from laminate.manufacture.process import build
>>> d = design_from_mapping({"name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
...                {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> s = section_of(build(d), ((0, 10), (40, 10)))
>>> [len(lay.spans) for lay in s.layers]   # the rigid and adhesive layers broken at the hinge gap
[2, 2, 1, 1, 1, 2, 2]
>>> [(m.kind, m.label) for m in s.marks]
[('body', 'a'), ('body', 'b'), ('hinge', 'a-b')]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry

from laminate.design.layers import cut_layers
from laminate.errors import DesignError
from laminate.geometry import Circle, Point2
from laminate.manufacture.values import Build

Span = tuple[float, float]


@dataclass(frozen=True, slots=True)
class LayerSection:
    """One layer along the line: its faces (mm over the bottom face) and its spans of
    material (mm along the line from its start)."""

    index: int
    name: str
    material: str
    role: str
    color: str
    z0: float
    z1: float
    spans: tuple[Span, ...]


@dataclass(frozen=True, slots=True)
class Mark:
    """Something the line crosses: a ``body``, ``hinge`` line, ``slit``, ``hole`` or ``cut``,
    over ``span`` (mm along the line; a point for a line it crosses) in ``layers``."""

    kind: str
    label: str
    span: Span
    layers: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Section:
    """A build cut along the line from ``start`` to ``end`` (mm)."""

    design: str
    start: Point2
    end: Point2
    length: float
    thickness: float
    layers: tuple[LayerSection, ...]
    marks: tuple[Mark, ...]


def _spans(line: LineString, geom: BaseGeometry) -> tuple[Span, ...]:
    """The stretches of ``line`` inside ``geom``, as distances along it, in order."""
    if geom.is_empty or not line.intersects(geom):
        return ()
    inter = line.intersection(geom)
    out = []
    for part in getattr(inter, "geoms", [inter]):
        if isinstance(part, LineString) and part.length > 1e-9:
            a, b = (line.project(Point(part.coords[0])), line.project(Point(part.coords[-1])))
            out.append((min(a, b), max(a, b)))
    out.sort()
    merged: list[list[float]] = []
    for a, b in out:
        if merged and a <= merged[-1][1] + 1e-9:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return tuple((a, b) for a, b in merged)


def _crossings(line: LineString, other: LineString) -> list[float]:
    """Where ``line`` crosses ``other``, as distances along ``line``."""
    inter = line.intersection(other)
    if inter.is_empty:
        return []
    pts = [p for p in getattr(inter, "geoms", [inter])]
    return sorted(line.project(p.representative_point()) for p in pts)


def section_of(build: Build, ends: tuple[Point2, Point2]) -> Section:
    """The section of ``build`` along the line between ``ends`` (mm).

    Raises
    ------
    DesignError
        If the line has no length or does not cross the device.
    """
    (x0, y0), (x1, y1) = ends
    length = math.hypot(x1 - x0, y1 - y0)
    if not length > 1e-6:
        raise DesignError(f"--line ({x0:g}, {y0:g})-({x1:g}, {y1:g}) has no length")
    line = LineString([ends[0], ends[1]])
    d = build.design
    if not line.intersects(build.footprint):
        bx0, by0, bx1, by1 = build.footprint.bounds
        raise DesignError(f"--line ({x0:g}, {y0:g})-({x1:g}, {y1:g}) does not cross the device (it spans x "
                          f"{bx0:g}..{bx1:g}, y {by0:g}..{by1:g} mm)")
    bounds = d.layup.z_bounds()
    layers = tuple(
        LayerSection(lb.index, lb.layer.name, lb.layer.material.name, lb.layer.role, lb.layer.material.color,
                     bounds[lb.index][0], bounds[lb.index][1], _spans(line, lb.device))
        for lb in build.layers)
    every = tuple(range(len(build.layers)))
    marks: list[Mark] = []
    for body in d.bodies:
        for span in _spans(line, build.outlines[body.name]):
            marks.append(Mark("body", body.name, span, every))
    for h in build.hinges:
        for s in _crossings(line, h.line):
            marks.append(Mark("hinge", h.name, (s, s), every))
    for sl in build.slits:
        for s in _crossings(line, LineString(sl.path.points)):
            marks.append(Mark("slit", f"slit {sl.body}/{sl.index}", (s, s), sl.layers or every))
    for body in d.bodies:
        for j, hole in enumerate(body.holes):
            for span in _spans(line, hole):
                marks.append(Mark("hole", f"hole {body.name}/{j}", span, every))
        for j, cut in enumerate(body.cuts):
            for span in _spans(line, cut.outline):
                marks.append(Mark("cut", f"cut {body.name}/{j}", span, cut_layers(d.layup, body, cut)))
    for r in build.rivets:
        for span in _spans(line, Circle(r.center, r.diameter).polygon(build.tol)):
            marks.append(Mark("hole", f"rivet {r.body}", span, every))
    return Section(d.name, (float(x0), float(y0)), (float(x1), float(y1)), length, d.layup.thickness, layers,
                   tuple(marks))


# ------------------------------------------------------------------ the picture

@dataclass(frozen=True, slots=True)
class Shape:
    """One thing to draw, in picture pixels (y down): a filled ``rect`` (x0, y0, x1, y1),
    a ``line`` (x0, y0, x1, y1) of ``width``, or ``text`` at (x, y) anchored as ``anchor``
    (Pillow's two letters: left/middle/right, ascender/middle/descender)."""

    kind: str
    xy: tuple[float, ...]
    color: str
    text: str = ""
    width: float = 1.0
    anchor: str = "la"
    size: float = 12.0


_W, _LEFT, _RIGHT, _TOP = 1400.0, 190.0, 90.0, 70.0  # picture width and margins, px
_STACK = 220.0  # the laminate's height on the picture, px (at most)
_RED, _GREY = "#e00000", "#555555"


def _rows(marks: Sequence[Mark], x_of: Callable[[float], float], size: float) -> list[int]:
    """A row for each mark's label so that no two in one row overlap (greedy, left to right)."""
    ends: list[float] = []
    rows = [0] * len(marks)
    centre = [x_of(0.5 * (m.span[0] + m.span[1])) for m in marks]
    for k in sorted(range(len(marks)), key=lambda k: centre[k]):
        x, half = centre[k], 0.31 * size * len(marks[k].label)
        for r, end in enumerate(ends):
            if x - half > end + 6:
                ends[r] = x + half
                rows[k] = r
                break
        else:
            ends.append(x + half)
            rows[k] = len(ends) - 1
    return rows


def layout(section: Section) -> tuple[float, float, list[Shape]]:
    """Width, height (px) and shapes of the section's picture."""
    sx = (_W - _LEFT - _RIGHT) / section.length  # px per mm along the line
    sz = min(_STACK / section.thickness, max(sx, 40.0 * sx))  # px per mm of height
    stretch = sz / sx
    bodies = [m for m in section.marks if m.kind == "body"]
    below = [m for m in section.marks if m.kind != "body"]
    rows_up = _rows(bodies, lambda s: _LEFT + s * sx, 13.0)
    rows_down = _rows(below, lambda s: _LEFT + s * sx, 12.0)
    top = _TOP + 18.0 * (max(rows_up, default=0) + 1) + 10.0
    stack = section.thickness * sz
    base = top + stack  # the bottom face, px
    height = base + 30.0 + 16.0 * (max(rows_down, default=-1) + 1) + 50.0

    def x_of(s: float) -> float:
        return _LEFT + s * sx

    out: list[Shape] = []
    for lay in section.layers:
        ya, yb = base - lay.z1 * sz, base - lay.z0 * sz
        out.append(Shape("rect", (_LEFT, ya, _W - _RIGHT, yb), "#f4f4f4"))
        for a, b in lay.spans:
            out.append(Shape("rect", (x_of(a), ya, x_of(b), yb), lay.color))
        out.append(Shape("text", (_LEFT - 8.0, 0.5 * (ya + yb)),
                         "#000000", f"{lay.index:02d} {lay.name} {lay.z1 - lay.z0:g}", anchor="rm",
                         size=min(12.0, max(8.0, yb - ya))))
    for m, r in zip(bodies, rows_up):
        xa, xb = x_of(m.span[0]), x_of(m.span[1])
        y = top - 8.0 - 18.0 * r
        out.append(Shape("line", (xa, y + 4.0, xb, y + 4.0), _GREY))
        out.append(Shape("text", (0.5 * (xa + xb), y), "#000000", m.label, anchor="md", size=13.0))
    layer_z = {lay.index: (lay.z0, lay.z1) for lay in section.layers}
    for m, r in zip(below, rows_down):
        xa, xb = x_of(m.span[0]), x_of(m.span[1])
        y = base + 30.0 + 16.0 * r
        zs = [layer_z[i] for i in m.layers]
        ya, yb = base - max(z for _, z in zs) * sz, base - min(z for z, _ in zs) * sz
        if m.kind == "slit":
            out.append(Shape("line", (xa, ya, xa, yb), _RED, width=2.0))
        elif m.kind == "hinge":
            out.append(Shape("line", (xa, top - 4.0, xa, base + 4.0), "#0050c0", width=1.0))
        else:  # a hole or cut: its span under the layers it takes out
            out.append(Shape("line", (xa, ya, xa, yb), _GREY))
            out.append(Shape("line", (xb, ya, xb, yb), _GREY))
        out.append(Shape("line", (0.5 * (xa + xb), base + 2.0, 0.5 * (xa + xb), y - 12.0), "#aaaaaa"))
        colour = {"slit": _RED, "hinge": "#0050c0"}.get(m.kind, "#000000")
        out.append(Shape("text", (0.5 * (xa + xb), y), colour, m.label, anchor="ma", size=12.0))
    (x0, y0), (x1, y1) = section.start, section.end
    title = (f"{section.design}: section from ({x0:g}, {y0:g}) to ({x1:g}, {y1:g}) mm, {section.length:.1f} mm; "
             f"heights x{stretch:.3g} (every layer to one scale)")
    out.append(Shape("text", (0.5 * _W, 18.0), "#000000", title, anchor="ma", size=15.0))
    out.append(Shape("text", (0.5 * _W, 40.0), _GREY,
                     "material per layer in its colour; hinge lines blue, slits red, holes and cuts named below",
                     anchor="ma", size=12.0))
    bar = _nice(section.length)
    yb = height - 24.0
    out.append(Shape("line", (_LEFT, yb, _LEFT + bar * sx, yb), "#000000", width=2.0))
    out.append(Shape("text", (_LEFT + bar * sx + 8.0, yb), "#000000", f"{bar:g} mm", anchor="lm", size=12.0))
    zbar = _nice(5 * section.thickness)
    zx = _W - _RIGHT + 20.0  # the height bar, in the right margin
    out.append(Shape("line", (zx, base, zx, base - zbar * sz), "#000000", width=2.0))
    out.append(Shape("text", (zx + 6.0, base - 0.5 * zbar * sz), "#000000", f"{zbar:g} mm", anchor="lm",
                     size=12.0))
    return _W, height, out


def _nice(span: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) near a fifth of ``span``."""
    raw = max(span / 5.0, 1e-9)
    p = 10.0 ** math.floor(math.log10(raw))
    return next(m * p for m in (1.0, 2.0, 5.0, 10.0) if m * p >= raw)


def section_png(section: Section, scale: int = 2) -> bytes:
    """The section as a PNG (drawn at ``scale`` times its size and halved: antialiasing)."""
    from PIL import Image, ImageDraw, ImageFont

    from laminate.io.picture import png_bytes

    width, height, shapes = layout(section)
    img = Image.new("RGB", (round(width * scale), round(height * scale)), "white")
    draw = ImageDraw.Draw(img)
    fonts: dict[float, object] = {}
    for sh in shapes:
        xy = [v * scale for v in sh.xy]
        if sh.kind == "rect":
            draw.rectangle(xy, fill=sh.color)
        elif sh.kind == "line":
            draw.line(xy, fill=sh.color, width=max(1, round(sh.width * scale)))
        else:
            font = fonts.get(sh.size)
            if font is None:
                font = fonts[sh.size] = ImageFont.load_default(size=round(sh.size * scale))
            draw.text((xy[0], xy[1]), sh.text, fill=sh.color, font=font, anchor=sh.anchor)  # type: ignore[arg-type]
    return png_bytes(img.reduce(scale), 96)


def section_svg(section: Section) -> bytes:
    """The section as an SVG of the same shapes."""
    from xml.sax.saxutils import escape

    width, height, shapes = layout(section)
    anchor = {"l": "start", "m": "middle", "r": "end"}
    baseline = {"a": "hanging", "m": "central", "d": "text-after-edge"}
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:g}" height="{height:g}" '
           f'viewBox="0 0 {width:g} {height:g}" font-family="sans-serif">',
           f"<title>{escape(section.design)}: section</title>",
           f'<rect x="0" y="0" width="{width:g}" height="{height:g}" fill="#ffffff"/>']
    for sh in shapes:
        if sh.kind == "rect":
            x0, y0, x1, y1 = sh.xy
            out.append(f'<rect x="{x0:.3f}" y="{y0:.3f}" width="{x1 - x0:.3f}" height="{y1 - y0:.3f}" '
                       f'fill="{sh.color}"/>')
        elif sh.kind == "line":
            x0, y0, x1, y1 = sh.xy
            out.append(f'<line x1="{x0:.3f}" y1="{y0:.3f}" x2="{x1:.3f}" y2="{y1:.3f}" stroke="{sh.color}" '
                       f'stroke-width="{sh.width:g}"/>')
        else:
            x, y = sh.xy
            out.append(f'<text x="{x:.3f}" y="{y:.3f}" font-size="{sh.size:g}" fill="{sh.color}" '
                       f'text-anchor="{anchor[sh.anchor[0]]}" dominant-baseline="{baseline[sh.anchor[1]]}">'
                       f'{escape(sh.text)}</text>')
    out.append("</svg>")
    return ("\n".join(out) + "\n").encode("utf-8")


def section_record(section: Section) -> dict[str, object]:
    """The section as a JSON-able dict (mm), for the output folder's manifest."""
    return {
        "design": section.design,
        "line": [list(section.start), list(section.end)],
        "length": section.length,
        "layers": [{"index": lay.index, "name": lay.name, "role": lay.role, "z": [lay.z0, lay.z1],
                    "spans": [list(s) for s in lay.spans]} for lay in section.layers],
        "marks": [{"kind": m.kind, "label": m.label, "span": list(m.span),
                   "layers": [section.layers[i].name for i in m.layers]} for m in section.marks],
    }


__all__ = ["LayerSection", "Mark", "Section", "Shape", "layout", "section_of", "section_png", "section_record",
           "section_svg"]
