"""SVG drawings (svgelements) read into a :class:`laminate.drawing.Drawing`.

Element by element: a sidecar's ``[drawing_styles]`` first (an Inkscape layer's label,
the stroke colour, ``dashed`` / ``solid``); then, inside an Inkscape layer
(``<g inkscape:groupmode="layer">``) whose label names a design layer (OUTLINE, CUT,
HOLE, HINGE, MOUNTAIN, ...), the layer; anywhere else the stroke colour, in Origami
Simulator's convention: black outline, red mountain, blue valley, green cut (closed:
a hole; open: a slit), magenta an undriven crease and grey a flat one (hinges without
a sense), yellow (facet lines) ignored; a mountain or valley stroke's opacity sets
``range_deg = 180 x opacity``.  Styles are read as a browser reads them (svgelements):
``style=""``, CSS classes, ``rgb()``, ``rgba()``, ``#rrggbbaa``, ``hsl()``, named
colours, ``currentColor``, ``stroke-opacity`` in percent.  Elements without a stroke,
hidden ones (``display:none``, ``visibility:hidden``, a hidden Inkscape layer) and
ignored colours are named with their count in one note.  Paths (every command,
transforms applied), lines, polylines, polygons, rects, circles, ellipses; ``<text>``
names the face it stands in.

The SVG point ``(x, y)`` in user units is ``(x s, -y s)`` mm, ``s`` the mm per user
unit from ``width``/``height`` against the ``viewBox`` (a viewBox alone: CSS px, with a
note), or ``--drawing-units``, times ``--drawing-scale``: the drawing keeps its look.
Before svgelements expands a ``<use>``, what every one expands to is counted against
the limit; every coordinate is checked finite and within the laser bed before any
curve is flattened.
"""

from __future__ import annotations

import io
import math
import re
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from laminate.drawing import Drawing, DrawingOptions, Round, Stroke, Text
from laminate.errors import DesignError
from laminate.io.drawing import (
    FLATTEN, Ignored, check_extents, count_limit, factor, finite, layer_kind, styles_of,
)
from laminate.io.reader import read_bytes
from laminate.limits import LIMITS

PX = 25.4 / 96.0  # mm per CSS px: svgelements reports coordinates in px at 96 ppi
SVG_NS = "http://www.w3.org/2000/svg"
_INK = "{http://www.inkscape.org/namespaces/inkscape}"
_XLINK = "{http://www.w3.org/1999/xlink}href"
_COLOURS: dict[str, tuple[str, str] | None] = {
    "#000000": ("outline", ""), "#ff0000": ("hinge", "mountain"), "#0000ff": ("hinge", "valley"),
    "#00ff00": ("cut", ""), "#ff00ff": ("hinge", ""), "#ffff00": None,
}
_UNITS = {"mm": 1.0, "cm": 10.0, "in": 25.4, "pt": 25.4 / 72, "pc": 25.4 / 6, "px": PX, "": PX, "q": 0.25}
_DEPTH = 256  # elements nested deeper than this are refused (svgelements recurses on them)


def _open(path: Path) -> bytes:
    """The file's bytes: the one place this reader opens its file (ElementTree and
    svgelements both read these)."""
    try:
        return read_bytes(path)
    except OSError as exc:
        raise DesignError(f"{path}: cannot read ({exc.strerror or exc})") from None


def _root(data: bytes, src: str) -> ElementTree.Element:
    try:
        root = ElementTree.fromstring(data)
    except (ElementTree.ParseError, UnicodeDecodeError, ValueError) as exc:
        raise DesignError(f"{src}: not an SVG file ({' '.join(str(exc).split())[:120]})") from None
    if root.tag not in ("svg", f"{{{SVG_NS}}}svg"):
        ns, _, local = root.tag[1:].partition("}") if root.tag.startswith("{") else ("", "", root.tag)
        what = f"<{local}> in namespace {ns}" if ns else f"<{root.tag}>"
        raise DesignError(f"{src}: not an SVG file (the root element is {what}, not <svg> in {SVG_NS})")
    return root


#: Attributes svgelements reads as numbers; one naming NaN or infinity is refused (it
#: would drop the value silently, e.g. ``transform="scale(nan)"``).
_NUMERIC = ("transform", "x", "y", "width", "height", "cx", "cy", "r", "rx", "ry", "x1", "y1", "x2", "y2", "points",
            "d", "viewBox", "stroke-opacity", "opacity")
_NOT_FINITE = re.compile(r"(?<![a-z])(nan|inf|infinity)(?![a-z])", re.IGNORECASE)
_BIG = re.compile(r"[0-9.]+[eE]\+?([0-9]{3,})")


def _check_numbers(root: ElementTree.Element, src: str) -> None:
    """Every numeric attribute free of NaN and infinity, and every style too."""
    for el in root.iter():
        for attr in (*_NUMERIC, "style"):
            value = el.get(attr)
            if value is None:
                continue
            text = value if attr != "style" else ";".join(
                part for part in value.split(";") if part.split(":")[0].strip() in _NUMERIC)
            if _NOT_FINITE.search(text) or any(int(m.group(1)) > 300 for m in _BIG.finditer(text)):
                tag = el.tag.rpartition("}")[2]
                raise DesignError(f"{src}: <{tag}> {attr} = \"{value[:60]}\" has a value that is not a finite number")


def _check_expansion(root: ElementTree.Element, src: str) -> None:
    """What the document expands to once every ``<use>`` is inlined, counted before
    svgelements inlines them (nested uses double at each level), without recursion."""
    ids = {el.get("id"): el for el in root.iter() if el.get("id") is not None}

    def edges(el: ElementTree.Element) -> list[ElementTree.Element]:
        out = list(el)
        if el.tag.rpartition("}")[2] == "use":
            href = el.get("href") or el.get(_XLINK) or ""
            target = ids.get(href[1:]) if href.startswith("#") else None
            if target is not None:
                out.append(target)
        return out

    count: dict[int, int] = {}
    visiting: set[int] = set()
    stack = [(root, iter(edges(root)))]
    visiting.add(id(root))
    while stack:
        if len(stack) > _DEPTH:
            raise DesignError(f"{src}: elements nested more than {_DEPTH} deep (with <use> expanded)")
        el, it = stack[-1]
        nxt = next(it, None)
        if nxt is None:
            count[id(el)] = 1 + sum(count[id(c)] for c in edges(el))
            visiting.discard(id(el))
            stack.pop()
            continue
        if id(nxt) in visiting:
            raise DesignError(f"{src}: a <use> refers to an element that contains it (id '{nxt.get('id')}')")
        if id(nxt) not in count:
            visiting.add(id(nxt))
            stack.append((nxt, iter(edges(nxt))))
    count_limit(src, count[id(root)], "its elements once every <use> is expanded", LIMITS.drawing_entities,
                "entities per drawing")


def _length(src: str, what: str, text: str) -> float:
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([a-zA-Z%]*)\s*", text)
    if not m or m.group(2).lower() not in _UNITS:
        raise DesignError(f"{src}: unknown units: {what} = \"{text[:40]}\" (use mm, cm, in, pt, pc or px; or give "
                          f"--drawing-units)")
    try:
        v = float(m.group(1)) * _UNITS[m.group(2).lower()]
    except ValueError:
        raise DesignError(f"{src}: {what} = \"{text[:40]}\" is not a length") from None
    if not (v > 0 and math.isfinite(v)):
        raise DesignError(f"{src}: {what} = \"{text[:40]}\" must be a positive length")
    return v


def _frame(root: ElementTree.Element, src: str, options: DrawingOptions) -> tuple[float, float, float, float, float,
                                                                                     str, list[str]]:
    """``(s, x0, y0, vw, vh, said, notes)``: mm per user unit, the viewBox origin and
    size (user units; size 0 without a viewBox), what fixed ``s``, and notes."""
    notes: list[str] = []
    vb = root.get("viewBox")
    x0 = y0 = vw = vh = 0.0
    if vb is not None:
        try:
            x0, y0, vw, vh = (float(v) for v in vb.replace(",", " ").split())
        except ValueError:
            raise DesignError(f"{src}: viewBox \"{vb[:60]}\" must be four numbers") from None
        if not all(math.isfinite(v) for v in (x0, y0, vw, vh)):
            raise DesignError(f"{src}: viewBox \"{vb[:60]}\" must be four finite numbers")
        if not (vw > 0 and vh > 0):
            raise DesignError(f"{src}: viewBox \"{vb[:60]}\" has no size")
    w, h = root.get("width"), root.get("height")
    if options.units is not None:
        said = f"--drawing-units {options.units}"
        stated: float | None = None
    elif w is None or h is None or vb is None:
        if w is not None or h is not None:
            for what, text in (("width", w), ("height", h)):
                if text is not None:
                    _length(src, what, text)
        if vb is not None and (w is None or h is None):
            notes.append(f"{src}: a viewBox without width and height: one user unit read as a CSS px "
                         f"(1/96 in; give --drawing-units if it is another)")
        said, stated = "CSS px", PX
    else:
        wmm, hmm = _length(src, "width", w), _length(src, "height", h)
        sx, sy = wmm / vw, hmm / vh
        if abs(sx - sy) > 1e-6 * max(sx, sy):
            raise DesignError(f"{src}: width/height ({wmm:g} x {hmm:g} mm) and viewBox ({vw:g} x {vh:g}) differ in "
                              f"aspect, so the drawing would be stretched; make them agree")
        said, stated = f"width=\"{w}\" over a viewBox {vw:g} wide", sx
    if options.scale is not None:
        said += f" x --drawing-scale {options.scale:g}"
    return factor(stated, options), x0, y0, vw, vh, said, notes


def _segments(shape: Any) -> list[Any]:
    """The shape's path segments (svgelements), transforms applied; a line's two ends directly."""
    from svgelements import Line, Path, SimpleLine

    if isinstance(shape, SimpleLine):  # the commonest element of a crease pattern: no Path to build
        from svgelements import Point

        return [Line(Point(shape.x1, shape.y1), Point(shape.x2, shape.y2))]
    return list(Path(shape))


def _flatten(segments: list[Any], tol_px: float, budget: list[int]) -> list[list[tuple[float, float]]]:
    """A shape's subpaths as point lists in px, curves flattened to ``tol_px`` (ezdxf's
    adaptive flattening), taking from ``budget[0]`` segments."""
    from ezdxf.path import Path as DxfPath
    from svgelements import Arc, Close, CubicBezier, Line, Move, QuadraticBezier

    if all(isinstance(seg, (Move, Line, Close)) for seg in segments):  # straight: no curve to flatten
        runs: list[list[tuple[float, float]]] = []
        run: list[tuple[float, float]] | None = None
        for seg in segments:
            if isinstance(seg, Move) or run is None:
                run = [(seg.end.x, seg.end.y)] if isinstance(seg, Move) else [(seg.start.x, seg.start.y)]
                runs.append(run)
                if isinstance(seg, Move):
                    continue
            if seg.end is not None and seg.start != seg.end:
                run.append((seg.end.x, seg.end.y))
        budget[0] -= sum(len(r) for r in runs)
        return runs
    out: list[list[tuple[float, float]]] = []
    cur: DxfPath | None = None

    def flush() -> None:
        if cur is not None and len(cur):
            pts = []
            for v in cur.flattening(tol_px):
                pts.append((v.x, v.y))
                if len(pts) > budget[0]:
                    break
            budget[0] -= len(pts)
            out.append(pts)

    for seg in segments:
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


def _controls(segments: list[Any]) -> list[float]:
    """Every coordinate that defines a shape (ends and control points, px), before flattening."""
    out: list[float] = []
    for seg in segments:
        for p in (seg.start, seg.end, getattr(seg, "control", None), getattr(seg, "control1", None),
                  getattr(seg, "control2", None)):
            if p is not None:
                out += (p.x, p.y)
        rx = getattr(seg, "rx", None)
        if rx is not None:  # an arc: its radii reach as far as its control points
            out += (seg.center.x + seg.rx, seg.center.y + seg.ry) if seg.center is not None else ()
    return out


def _alpha(raw: Any) -> float:
    """The alpha a colour as written carries (``rgba()``, ``hsla()``, ``#rrggbbaa``, ``#rgba``), else 1."""
    text = str(raw or "").strip().lower()
    m = re.fullmatch(r"(?:rgba?|hsla?)\(([^)]*)\)", text)
    if m:
        parts = [p for p in re.split(r"[\s,/]+", m.group(1)) if p]
        return _opacity(parts[3]) if len(parts) == 4 else 1.0
    if re.fullmatch(r"#[0-9a-f]{8}", text):
        return int(text[7:9], 16) / 255.0
    if re.fullmatch(r"#[0-9a-f]{4}", text):
        return int(text[4] * 2, 16) / 255.0
    return 1.0


def _opacity(value: Any) -> float:
    text = str(value).strip()
    try:
        v = float(text.rstrip("%")) / (100.0 if text.endswith("%") else 1.0)
    except ValueError:
        return 1.0
    return min(max(v, 0.0), 1.0) if math.isfinite(v) else 1.0


def _grey(hexrgb: str) -> bool:
    r, g, b = (int(hexrgb[i:i + 2], 16) for i in (1, 3, 5))
    return r == g == b and 0 < r < 255


def read(path: Path, options: DrawingOptions = DrawingOptions()) -> Drawing:
    """The drawing in the SVG file ``path``."""
    from svgelements import SVG, Circle, Point, Shape
    from svgelements import Text as SvgText

    src = str(path)
    data = _open(path)
    root = _root(data, src)
    _check_numbers(root, src)
    _check_expansion(root, src)
    s, x0, y0, vw, vh, said, notes = _frame(root, src, options)
    try:
        svg = SVG.parse(io.BytesIO(data), reify=True, ppi=96.0, parse_display_none=True)
        elements = list(svg.elements())
    except Exception as exc:  # noqa: BLE001 - svgelements raises many types on bad input
        raise DesignError(f"{src}: not a readable SVG file ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:120]})") from None

    # svgelements reports px through its own (rounded) unit factors: undo its viewport
    # scale exactly, then apply ours, so coordinates come out exact to rounding.
    fx = float(svg.width) / vw if vw else 1.0
    fy = float(svg.height) / vh if vh else 1.0

    def mm(x: float, y: float) -> tuple[float, float]:
        return ((x / fx + x0) * s, -(y / fy + y0) * s)

    styles = styles_of(options.styles)
    ignored = Ignored()
    texts: list[Text] = []
    shapes: list[tuple[Any, str, str, str, float | None]] = []
    lo = [math.inf, math.inf]
    hi = [-math.inf, -math.inf]
    for e in elements:
        if not isinstance(e, (SvgText, Shape)):
            continue
        tag = "text" if isinstance(e, SvgText) else type(e).__name__.lower().replace("simpleline", "line")
        if str(e.values.get("display", "")).lower() == "none":
            ignored.add("hidden (display:none)", tag)
            continue
        if str(e.values.get("visibility", "")).lower() in ("hidden", "collapse"):
            ignored.add("hidden (visibility:hidden)", tag)
            continue
        if isinstance(e, SvgText):
            p = Point(e.x, e.y) * e.transform
            finite(src, "a <text>", (p.x, p.y))
            texts.append(Text(str(e.text or ""), mm(p.x, p.y), "<text>"))
            continue
        meaning, name, rng = _meaning(e, tag, styles, ignored, src, mm)
        if meaning is None:
            continue
        round_ = isinstance(e, Circle) and abs(e.rx - e.ry) <= 1e-9 * max(abs(e.rx), 1.0)
        segments = [] if round_ else _segments(e)
        coords = [e.cx - e.rx, e.cy - e.ry, e.cx + e.rx, e.cy + e.ry] if round_ else _controls(segments)
        finite(src, name, coords)
        if coords:
            xs, ys = coords[0::2], coords[1::2]
            for k, vals in ((0, [v / fx + x0 for v in xs]), (1, [v / fy + y0 for v in ys])):
                lo[k], hi[k] = min(lo[k], *vals), max(hi[k], *vals)
        shapes.append((e, None if round_ else segments, meaning[0], meaning[1], name, rng))
    if shapes and math.isfinite(lo[0]):
        check_extents(src, (lo[0], lo[1]), (hi[0], hi[1]), s, said)
    strokes, circles = _geometry(src, shapes, mm, FLATTEN / s * fx, s / fx)
    return Drawing(tuple(strokes), tuple(circles), tuple(texts), src, (*notes, *ignored.note(src)), (),
                   ignored.summary())


def _geometry(src: str, shapes: list, mm, tol_px: float, mm_per_px: float) -> tuple[list[Stroke], list[Round]]:
    """Strokes and circles in mm, curves flattened within ``tol_px``, the number of
    segments all together bounded by the limit."""
    strokes: list[Stroke] = []
    circles: list[Round] = []
    budget = [LIMITS.drawing_segments]
    for e, segments, kind, sense, name, rng in shapes:
        if segments is None:  # a round circle
            if kind == "hinge":
                raise DesignError(f"{src}: a circle cannot be a hinge line ({name})")
            circles.append(Round(mm(e.cx, e.cy), 2.0 * e.rx * mm_per_px, kind, name))
            continue
        if kind == "rivet":
            raise DesignError(f"{src}: rivets are circles; {name} is not one")
        for pts in _flatten(segments, tol_px, budget):
            if budget[0] < 0:
                raise DesignError(f"{src}: its curves flatten to more than {LIMITS.drawing_segments} segments (the "
                                  f"limit of segments per drawing; within {FLATTEN} mm), at {name}")
            if len(pts) >= 2:
                strokes.append(Stroke(tuple(mm(x, y) for x, y in pts), kind, False, sense, rng, name))
    return strokes, circles


def _meaning(e: Any, tag: str, styles, ignored: Ignored, src: str, mm) -> tuple[tuple[str, str] | None, str,
                                                                               float | None]:
    """What an element is (``(kind, sense)`` or ``None`` when ignored), its name for
    messages, and the hinge range its opacity gives."""
    label = str(e.values.get(f"{_INK}label", ""))
    is_layer = e.values.get(f"{_INK}groupmode") == "layer"
    ident = e.values.get("id")
    name = f"<{tag}{f' id={ident!r}' if ident else ''}>"
    stroke = e.stroke
    hexrgb = None if stroke is None or stroke.value is None else stroke.hexrgb.lower()
    dash = str(e.values.get("stroke-dasharray", "none")).strip().lower()
    found, meaning = styles.lookup(label if is_layer else None, hexrgb, "solid" if dash in ("none", "") else "dashed")
    if found:
        if meaning is None:
            ignored.add("[drawing_styles] ignore", tag)
        return meaning, name, None
    if is_layer and layer_kind(label) is not None:
        return layer_kind(label), f"{name} in layer {label.upper()}", None
    if hexrgb is None:
        ignored.add("no stroke", tag)
        return None, name, None
    if hexrgb in _COLOURS:
        meaning = _COLOURS[hexrgb]
    elif _grey(hexrgb):
        meaning = ("hinge", "")  # a flat crease
    else:
        box = e.bbox()
        at = f" at ({mm(box[0], box[1])[0]:.3f}, {mm(box[0], box[1])[1]:.3f})" if box else ""
        raise DesignError(f"{src}: {name}{at} has stroke {hexrgb}, which means nothing here (use #000 outline, "
                          f"#f00 mountain, #00f valley, #0f0 cut, grey or #f0f flat crease, an Inkscape layer named "
                          f"OUTLINE, HINGE, ..., or say what it is in the sidecar's [drawing_styles])")
    if meaning is None:
        ignored.add(f"stroke {hexrgb}", tag)
        return None, name, None
    rng = None
    if meaning[1]:
        # The opacity as written: svgelements' colour alpha is rounded to 8 bits.
        opacity = (_opacity(e.values.get("stroke-opacity", 1)) * _opacity(e.values.get("opacity", 1))
                   * _alpha(e.values.get("stroke")))
        if opacity < 1.0 - 1e-3:
            rng = 180.0 * opacity
    return meaning, name, rng
