"""SVG drawings (svgelements) read into a :class:`laminate.drawing.Drawing`.

Element by element: inside an Inkscape layer (``<g inkscape:groupmode="layer">``)
whose label names a DXF design layer (OUTLINE, HOLE, HINGE, MOUNTAIN, ...), the layer
decides what the element is; anywhere else its stroke colour does, in Origami
Simulator's convention: ``#000`` outline, ``#f00`` mountain, ``#00f`` valley, ``#0f0``
cut (holes), ``#ff0`` and ``#f0f`` ignored; a mountain or valley stroke's opacity
sets ``range_deg = 180 x opacity``.  Elements without a stroke are ignored (a note
counts them).  Paths (every command, transforms applied), lines, polylines,
polygons, rects, circles, ellipses; ``<text>`` names the face it stands in.

The SVG point ``(x, y)`` in user units is ``(x s, -y s)`` mm, ``s`` the mm per user
unit from ``width``/``height`` against the ``viewBox``: the drawing keeps its look.
"""

from __future__ import annotations

import math
from pathlib import Path
from xml.etree import ElementTree

from laminate.drawing import Drawing, Round, Stroke, Text
from laminate.errors import DesignError
from laminate.io.drawing import FLATTEN, LAYERS
from laminate.io.reader import stream as read_stream

PX = 25.4 / 96.0  # mm per CSS px: svgelements reports coordinates in px at 96 ppi
_INK = "{http://www.inkscape.org/namespaces/inkscape}"
_COLOURS = {
    "#000000": ("outline", ""), "#ff0000": ("hinge", "mountain"), "#0000ff": ("hinge", "valley"),
    "#00ff00": ("hole", ""), "#ffff00": None, "#ff00ff": None,
}
_UNITS = {"mm": 1.0, "cm": 10.0, "in": 25.4, "pt": 25.4 / 72, "pc": 25.4 / 6, "px": PX, "": PX, "q": 0.25}


def _length(src: str, what: str, text: str | None) -> float:
    import re

    if text is None:
        raise DesignError(f"{src}: the SVG has no {what}, so its size in mm is unknown; give the <svg> "
                          f"width and height with units (e.g. width=\"120mm\") and a viewBox")
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([a-zA-Z%]*)\s*", text)
    if not m or m.group(2).lower() not in _UNITS:
        raise DesignError(f"{src}: unknown units: {what} = \"{text}\" (use mm, cm, in, pt, pc or px)")
    try:
        v = float(m.group(1)) * _UNITS[m.group(2).lower()]
    except ValueError:
        raise DesignError(f"{src}: {what} = \"{text}\" is not a length") from None
    if not (v > 0 and math.isfinite(v)):
        raise DesignError(f"{src}: {what} = \"{text}\" must be positive")
    return v


def _opacity(value) -> float:
    try:
        v = float(str(value).strip().rstrip("%")) / (100.0 if str(value).strip().endswith("%") else 1.0)
    except ValueError:
        return 1.0
    return min(max(v, 0.0), 1.0) if math.isfinite(v) else 1.0


def _frame(path: Path) -> tuple[float, float, float, float, float]:
    """``(s, x0, y0, vw, vh)``: mm per user unit, the viewBox origin and size (user
    units; size 0 without a viewBox)."""
    src = str(path)
    try:
        root = ElementTree.parse(read_stream(path)).getroot()
    except (ElementTree.ParseError, OSError, UnicodeDecodeError) as exc:
        raise DesignError(f"{src}: not an SVG file ({exc})") from None
    if not root.tag.endswith("svg"):
        raise DesignError(f"{src}: not an SVG file (root element <{root.tag}>)")
    w = _length(src, "width", root.get("width"))
    h = _length(src, "height", root.get("height"))
    vb = root.get("viewBox")
    if vb is None:
        return PX, 0.0, 0.0, 0.0, 0.0
    try:
        x0, y0, vw, vh = (float(v) for v in vb.replace(",", " ").split())
    except ValueError:
        raise DesignError(f"{src}: viewBox \"{vb}\" must be four numbers") from None
    if not (vw > 0 and vh > 0):
        raise DesignError(f"{src}: viewBox \"{vb}\" has no size")
    sx, sy = w / vw, h / vh
    if abs(sx - sy) > 1e-6 * max(sx, sy):
        raise DesignError(f"{src}: width/height ({w:g} x {h:g} mm) and viewBox ({vw:g} x {vh:g}) differ in "
                          f"aspect, so the drawing would be stretched; make them agree")
    return sx, x0, y0, vw, vh


def _flatten(shape, tol_px: float) -> list[list[tuple[float, float]]]:
    """The shape's subpaths as point lists in px, curves flattened to ``tol_px``."""
    from ezdxf.path import Path as DxfPath
    from svgelements import Arc, Close, CubicBezier, Line, Move, Path, QuadraticBezier

    out: list[list[tuple[float, float]]] = []
    cur: DxfPath | None = None

    def flush() -> None:
        if cur is not None and len(cur):
            out.append([(v.x, v.y) for v in cur.flattening(tol_px)])

    for seg in Path(shape):
        if isinstance(seg, Move):
            flush()
            cur = DxfPath((seg.end.x, seg.end.y))
        elif cur is None:
            cur = DxfPath((seg.start.x, seg.start.y))
        if isinstance(seg, (Line, Close)):
            if seg.end is not None and seg.start != seg.end:
                cur.line_to((seg.end.x, seg.end.y))
        elif isinstance(seg, QuadraticBezier):
            cur.curve3_to((seg.end.x, seg.end.y), (seg.control.x, seg.control.y))
        elif isinstance(seg, CubicBezier):
            cur.curve4_to((seg.end.x, seg.end.y), (seg.control1.x, seg.control1.y), (seg.control2.x, seg.control2.y))
        elif isinstance(seg, Arc):
            # Cubic pieces of at most 30 deg stay within ~1e-6 r of the arc.
            n = max(1, math.ceil(abs(seg.sweep) / (math.pi / 6)))
            for c in seg.as_cubic_curves(arc_required=n):
                cur.curve4_to((c.end.x, c.end.y), (c.control1.x, c.control1.y), (c.control2.x, c.control2.y))
    flush()
    return out


def read(path: Path) -> Drawing:
    """The drawing in the SVG file ``path``."""
    from svgelements import SVG, Circle, Shape
    from svgelements import Text as SvgText

    src = str(path)
    s, x0, y0, vw, vh = _frame(path)
    try:
        svg = SVG.parse(read_stream(path), reify=True, ppi=96.0)
    except Exception as exc:  # noqa: BLE001 - svgelements raises many types on bad input
        raise DesignError(f"{src}: not a readable SVG file ({' '.join(str(exc).split())[:120]})") from None

    # svgelements reports px through its own (rounded) unit factors: undo its viewport
    # scale exactly, then apply ours, so coordinates come out exact to rounding.
    fx = float(svg.width) / vw if vw else 1.0
    fy = float(svg.height) / vh if vh else 1.0

    def mm(x: float, y: float) -> tuple[float, float]:
        return ((x / fx + x0) * s, -(y / fy + y0) * s)

    strokes: list[Stroke] = []
    circles: list[Round] = []
    texts: list[Text] = []
    unstroked = 0
    tol_px = FLATTEN / s * fx
    for e in svg.elements():
        if isinstance(e, SvgText):
            from svgelements import Point

            p = Point(e.x, e.y) * e.transform
            texts.append(Text(str(e.text or ""), mm(p.x, p.y), "<text>"))
            continue
        if not isinstance(e, Shape):
            continue
        label = str(e.values.get(f"{_INK}label", "")).upper()
        is_layer = e.values.get(f"{_INK}groupmode") == "layer"
        ident = e.values.get("id")
        tag = type(e).__name__.lower().replace("simpleline", "line")
        name = f"<{tag}{f' id={ident!r}' if ident else ''}>"
        rng = None
        if is_layer and label in LAYERS:
            kind, sense = LAYERS[label]
            name += f" in layer {label}"
        else:
            stroke = e.stroke
            if stroke is None or stroke.value is None:
                unstroked += 1
                continue
            hexrgb = stroke.hexrgb.lower()
            if hexrgb not in _COLOURS:
                box = e.bbox()
                at = f" at {mm(box[0], box[1])}" if box else ""
                raise DesignError(f"{src}: {name}{at} has stroke {hexrgb}, which means nothing here (use #000 "
                                  f"outline, #f00 mountain, #00f valley, #0f0 cut, or an Inkscape layer named "
                                  f"OUTLINE, HINGE, ...)")
            if _COLOURS[hexrgb] is None:
                continue
            kind, sense = _COLOURS[hexrgb]
            # The attributes as written: svgelements' colour alpha is rounded to 8 bits.
            opacity = _opacity(e.values.get("stroke-opacity")) * _opacity(e.values.get("opacity"))
            if kind == "hinge" and opacity < 1.0 - 1e-3:
                rng = 180.0 * opacity
        if isinstance(e, Circle) and abs(e.rx - e.ry) <= 1e-9 * max(abs(e.rx), 1.0):
            if kind == "hinge":
                raise DesignError(f"{src}: a circle cannot be a hinge line ({name})")
            circles.append(Round(mm(e.cx, e.cy), 2.0 * e.rx / fx * s, kind, name))
            continue
        if kind == "rivet":
            raise DesignError(f"{src}: rivets are circles; {name} is not one")
        for pts in _flatten(e, tol_px):
            if len(pts) >= 2:
                strokes.append(Stroke(tuple(mm(x, y) for x, y in pts), kind, False, sense, rng, name))
    notes = (f"{src}: {unstroked} element(s) without a stroke ignored",) if unstroked else ()
    return Drawing(tuple(strokes), tuple(circles), tuple(texts), src, notes)
