"""DXF drawings (ezdxf; R12 to R2018, ASCII or binary) read into a :class:`laminate.drawing.Drawing`.

Layers (any case, singular or plural; see :data:`laminate.io.drawing.LAYERS`):
``OUTLINE`` (also ``0``, ``BODY``) outline and holes, ``CUT`` cuts (closed: contours;
open: slits), ``HOLE`` holes, ``HINGE`` (also ``FOLD``, ``JOINT``) hinge lines,
``MOUNTAIN`` / ``HINGE_MOUNTAIN`` and ``VALLEY`` / ``HINGE_VALLEY`` hinge lines with a
fold sense, ``RIVET`` rivet circles: foldable_robotics' ``body``, ``joints``, ``cuts``,
``holes``, ``hinge_mountain``, ``hinge_valley`` are among them.  A file whose entities
all sit on layer ``0`` is read by colour instead, as foldable_robotics users draw: ACI 1
(red) mountain, 5 (blue) valley, 3 (green) hole, any other colour outline.  A sidecar's
``[drawing_styles]`` comes before all of it (layer names, ``#rrggbb`` or ``aci:N``
colours, ``dash:LINETYPE``).  Every other layer is ignored, and named with its entity
count in one note.

LINE, LWPOLYLINE, POLYLINE, ARC, CIRCLE, ELLIPSE and SPLINE are geometry (curves
flattened to within 0.01 mm, circles kept), TEXT and MTEXT on any layer name the face
they stand in.  Block references (``INSERT``, ``MINSERT`` arrays) are expanded through
ezdxf's ``multi_insert`` and ``virtual_entities``, what is drawn on layer ``0`` inside a
block taking the reference's layer, after their count is checked against the limit
(:data:`laminate.limits.LIMITS`); every coordinate is checked finite and within the
laser bed before any curve is flattened.  Units from ``$INSUNITS`` (``--drawing-units``
overrides them, ``--drawing-scale`` multiplies).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import ezdxf
from ezdxf import recover
from ezdxf.math import OCS, Vec3

from laminate.drawing import Drawing, DrawingOptions, Round, Stroke, Text
from laminate.errors import DesignError
from laminate.io.drawing import (
    FLATTEN, Ignored, check_extents, count_limit, factor, finite, hinge_like, layer_kind, styles_of,
)
from laminate.limits import LIMITS

#: ``$INSUNITS`` codes read exactly, with their name and mm per drawing unit (others: ezdxf's table).
INSUNITS = {1: ("in", 25.4), 4: ("mm", 1.0), 5: ("cm", 10.0), 6: ("m", 1000.0)}
_GEOMETRY = ("LINE", "LWPOLYLINE", "POLYLINE", "ARC", "CIRCLE", "ELLIPSE", "SPLINE")
_COLOUR_KIND = {1: ("hinge", "mountain"), 5: ("hinge", "valley"), 3: ("hole", "")}


def _open(path: Path) -> Any:
    """The ezdxf document in ``path``: the one place this reader opens its file.

    ezdxf reads ASCII and binary DXF; a damaged file goes through its recover mode,
    and whatever still fails (a truncated binary file raises struct or index errors
    deep inside) is one line."""
    src = str(path)
    try:
        try:
            return ezdxf.readfile(path)
        except (ezdxf.DXFStructureError, ezdxf.DXFError, UnicodeDecodeError, ValueError):
            # A damaged or odd file (some CAD exports): ezdxf's recover mode reads what it can.
            return recover.readfile(path)[0]
    except OSError as exc:
        if exc.errno is not None:
            raise DesignError(f"{src}: cannot read ({exc.strerror})") from None
        # ezdxf says "not a DXF file" as an IOError without errno.
        raise DesignError(f"{src}: not a readable DXF file ({' '.join(str(exc).split())[:120]})") from None
    except Exception as exc:  # noqa: BLE001 - ezdxf raises many types on a broken file
        raise DesignError(f"{src}: not a readable DXF file ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:120]})") from None


def _units(doc: Any, src: str, options: DrawingOptions) -> tuple[float, str, list[str]]:
    """mm per drawing unit, what fixed it (for messages) and the notes it earns."""
    code = doc.header.get("$INSUNITS", 0)
    notes: list[str] = []
    if options.units is not None:
        said = f"--drawing-units {options.units}"
        stated = None
    elif code in (0, None):
        said, stated = "no $INSUNITS (mm)", None
        notes.append(f"{src}: no $INSUNITS (or 0, unitless): read as mm")
    else:
        try:
            name, stated = INSUNITS.get(code) or (ezdxf.units.unit_name(code).lower(),
                                                  ezdxf.units.conversion_factor(code, ezdxf.units.MM))
        except (ValueError, KeyError, TypeError):
            raise DesignError(f"{src}: unknown units: $INSUNITS = {code} (read: 1 in, 4 mm, 5 cm, 6 m, "
                              f"0 unitless = mm; or give --drawing-units)") from None
        said = f"$INSUNITS = {code} ({name})"
        if code == 6:
            notes.append(f"{src}: $INSUNITS = 6: one drawing unit is 1 m (ezdxf.new() writes metres unless told "
                         f"otherwise; give --drawing-units mm if it is drawn in mm)")
    if options.scale is not None:
        said += f" x --drawing-scale {options.scale:g}"
    return factor(stated, options), said, notes


def _check_expansion(doc: Any, src: str) -> None:
    """Count what the modelspace's block references expand to, before expanding them:
    an INSERT of a block of n entities is n, a MINSERT array rows x columns times that,
    nested blocks multiply (a file of 26 kB can ask for 2^25)."""
    memo: dict[str, int] = {}

    def block(name: str, stack: tuple[str, ...]) -> int:
        if name in memo:
            return memo[name]
        if name in stack:
            raise DesignError(f"{src}: block '{name}' inserts itself (through {' > '.join(stack)})")
        if len(stack) >= LIMITS.block_depth:
            raise DesignError(f"{src}: block references nested more than {LIMITS.block_depth} deep "
                              f"({' > '.join(stack[:3])} > ...)")
        definition = doc.blocks.get(name)
        n = 0 if definition is None else sum(entity(e, (*stack, name)) for e in definition)
        memo[name] = n
        return n

    def entity(e: Any, stack: tuple[str, ...]) -> int:
        if e.dxftype() != "INSERT":
            return 1
        d = e.dxf
        finite(src, f"the INSERT of block '{d.name}'", (*d.insert, d.get("xscale", 1), d.get("yscale", 1),
                                                       d.get("zscale", 1), d.get("rotation", 0),
                                                       d.get("row_spacing", 0), d.get("column_spacing", 0)))
        return max(1, e.mcount) * block(d.name, stack)

    total = sum(entity(e, ()) for e in doc.modelspace())
    count_limit(src, total, "its entities once block references are expanded", LIMITS.drawing_entities,
                "entities per drawing")


def _array(insert: Any) -> Iterator[Any]:
    """The INSERTs of a MINSERT array (ezdxf's ``multi_insert``), rows or columns of zero
    spacing made one first (ezdxf would walk them all to find the one place)."""
    if insert.mcount <= 1:
        yield insert
        return
    grid = insert.copy()
    if not grid.dxf.row_spacing:
        grid.dxf.row_count = 1
    if not grid.dxf.column_spacing:
        grid.dxf.column_count = 1
    yield from grid.multi_insert()


def _expanded(entities: Any, layer: str | None = None) -> Iterator[tuple[Any, str]]:
    """``(entity, layer)`` for every entity, block references expanded: what a block
    draws on layer ``0`` takes the layer of the reference that places it."""
    for e in entities:
        own = e.dxf.layer
        here = layer if (layer is not None and own == "0") else own
        if e.dxftype() == "INSERT":
            for one in _array(e):
                yield from _expanded(one.virtual_entities(), here)
        else:
            yield e, here


def _colour(e: Any, doc: Any) -> int:
    c = e.dxf.get("color", 256)
    if c in (0, 256):  # BYBLOCK / BYLAYER
        layer = doc.layers.get(e.dxf.layer) if doc.layers.has_entry(e.dxf.layer) else None
        c = abs(layer.color) if layer is not None else 7
    return c


def _rgb(e: Any, doc: Any) -> str:
    """The entity's colour as ``#rrggbb`` (true colour, else its ACI colour's)."""
    from ezdxf.colors import aci2rgb

    rgb = e.rgb if e.dxf.hasattr("true_color") else aci2rgb(_colour(e, doc))
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def _linetype(e: Any, doc: Any) -> str:
    lt = e.dxf.get("linetype", "BYLAYER")
    if lt.upper() == "BYLAYER" and doc.layers.has_entry(e.dxf.layer):
        lt = doc.layers.get(e.dxf.layer).dxf.get("linetype", "CONTINUOUS")
    return lt


class _Kinds:
    """What each entity is: the user's styles, then the layer conventions (or, in a
    file drawn all on layer 0, the colour convention); the rest is tallied as ignored."""

    def __init__(self, doc: Any, options: DrawingOptions, by_colour: bool) -> None:
        self.doc, self.styles, self.by_colour = doc, styles_of(options.styles), by_colour
        self.ignored = Ignored()

    def __call__(self, e: Any, layer: str) -> tuple[str, str] | None:
        if self.styles:
            colour = _rgb(e, self.doc)
            found, meaning = self.styles.lookup(layer, colour, None)
            if not found:
                found, meaning = self.styles.lookup(None, f"aci:{_colour(e, self.doc)}", None)
            if not found:
                lt = _linetype(e, self.doc)
                found, meaning = self.styles.lookup(None, None, lt)
                if not found and lt.upper() not in ("CONTINUOUS", "BYBLOCK", "BYLAYER"):
                    found, meaning = self.styles.lookup(None, None, "dashed")
            if found:
                if meaning is None:
                    self.ignored.add(f"layer '{layer}' ([drawing_styles])", e.dxftype())
                return meaning
        if self.by_colour:
            return _COLOUR_KIND.get(_colour(e, self.doc), ("outline", ""))
        meaning = layer_kind(layer)
        if meaning is None:
            self.ignored.add(f"layer '{layer}'", e.dxftype(), hinge_like(layer))
        return meaning


def _where(e: Any, layer: str, at: tuple[float, float] | None = None) -> str:
    text = f"{e.dxftype()} on layer {layer}"
    return text if at is None else f"{text} at ({at[0]:.3f}, {at[1]:.3f})"


def _centre(e: Any) -> tuple[float, float] | None:
    """The middle of an entity's extents, for a message (``None`` when it has none)."""
    try:
        from ezdxf import bbox

        box = bbox.extents([e], fast=True)
        return (box.center.x, box.center.y) if box.has_data else None
    except Exception:  # noqa: BLE001 - a location is a courtesy; the message stands without it
        return None


def _controls(e: Any, src: str, layer: str) -> tuple[str, Any, list[tuple[float, float]]]:
    """What an entity is drawn by, before any flattening: ``("line", None, ends)``,
    ``("circle", None, [centre, (radius, 0)])``, ``("curve", None, extents)`` (an ARC
    or ELLIPSE, its path made later) or ``("path", path, control points)``, every
    number checked finite."""
    t = e.dxftype()
    try:
        if t == "LINE":
            pts = [(e.dxf.start.x, e.dxf.start.y), (e.dxf.end.x, e.dxf.end.y)]
            kind, path = "line", None
        elif t == "CIRCLE":
            c = OCS(e.dxf.extrusion).to_wcs(e.dxf.center)
            pts = [(c.x, c.y), (float(e.dxf.radius), 0.0)]
            kind, path = "circle", None
        elif t in ("ARC", "ELLIPSE"):
            # What bounds the curve, from its definition: its path is made only once
            # that is known to fit the bed (ezdxf's arithmetic overflows on a radius of 1e300).
            c = e.dxf.center
            r = float(e.dxf.radius) if t == "ARC" else float(Vec3(e.dxf.major_axis).magnitude)
            finite(src, _where(e, layer), (c.x, c.y, r))
            pts = [(c.x - r, c.y - r), (c.x + r, c.y + r)]
            kind, path = "curve", None
        else:
            from ezdxf import path as dxfpath

            path = dxfpath.make_path(e)
            pts = [(v.x, v.y) for v in path.control_vertices()]
            kind = "path"
    except DesignError:
        raise
    except Exception as exc:  # noqa: BLE001 - ezdxf's construction tools raise many types on bad values
        raise DesignError(f"{src}: {_where(e, layer)} cannot be read ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:80]}); a malformed or degenerate entity") from None
    finite(src, _where(e, layer), (v for p in pts for v in p))
    return kind, path, pts


def read(path: Path, options: DrawingOptions = DrawingOptions()) -> Drawing:
    """The drawing in the DXF file ``path``."""
    src = str(path)
    doc = _open(path)
    scale, said, notes = _units(doc, src, options)
    _check_expansion(doc, src)
    try:
        entities = list(_expanded(doc.modelspace()))
    except DesignError:
        raise
    except Exception as exc:  # noqa: BLE001 - a block reference ezdxf cannot expand (missing block, bad scale)
        raise DesignError(f"{src}: a block reference cannot be expanded ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:80]})") from None
    drawn = [(e, layer) for e, layer in entities if e.dxftype() not in ("TEXT", "MTEXT")]
    kinds = _Kinds(doc, options, bool(drawn) and all(layer.upper() == "0" for _, layer in drawn))
    texts: list[Text] = []
    parts: list[tuple[Any, str, tuple[str, str], str, Any, list[tuple[float, float]]]] = []
    for e, layer in entities:
        t = e.dxftype()
        if t in ("TEXT", "MTEXT"):
            p = e.dxf.insert
            if t == "TEXT":
                p = OCS(e.dxf.extrusion).to_wcs(p)
            finite(src, _where(e, layer), (p.x, p.y))
            texts.append(Text(e.plain_text(), (p.x, p.y), _where(e, layer)))
            continue
        meaning = kinds(e, layer)
        if meaning is None:
            continue  # dimensions, title blocks, notes: not the design's
        if t not in _GEOMETRY or (t == "POLYLINE" and not e.is_2d_polyline):
            raise DesignError(f"{src}: unsupported entity {_where(e, layer, _centre(e))} (design layers take LINE, LWPOLYLINE, "
                              f"POLYLINE, ARC, CIRCLE, ELLIPSE, SPLINE, TEXT, MTEXT)")
        kind, path_, pts = _controls(e, src, layer)
        if kind == "circle" and not pts[1][0] > 0:
            raise DesignError(f"{src}: {_where(e, layer, pts[0])} has radius {pts[1][0]:g}: a circle needs a "
                              f"positive one")
        if kind == "circle" and meaning[0] == "hinge":
            raise DesignError(f"{src}: a CIRCLE cannot be a hinge line ({_where(e, layer)})")
        if kind != "circle" and meaning[0] == "rivet":
            raise DesignError(f"{src}: rivets are circles; {_where(e, layer)} is not one")
        parts.append((e, layer, meaning, kind, path_, pts))
    _check_reach(src, parts, texts, scale, said)
    strokes, circles = _geometry(src, parts, scale)
    texts = [Text(t.text, (t.position[0] * scale, t.position[1] * scale), t.where) for t in texts]
    return Drawing(tuple(strokes), tuple(circles), tuple(texts), src, (*notes, *kinds.ignored.note(src)),
                   tuple(kinds.ignored.hinge_like), kinds.ignored.summary())


def _check_reach(src: str, parts: list, texts: list[Text], scale: float, said: str) -> None:
    """The extents of the design's entities (control points, circles by centre and
    radius) against the laser bed, before anything is flattened."""
    xs: list[float] = []
    ys: list[float] = []
    for _, _, _, kind, _, pts in parts:
        if kind == "circle":
            (cx, cy), (r, _) = pts
            xs += [cx - r, cx + r]
            ys += [cy - r, cy + r]
        else:
            xs += [p[0] for p in pts]
            ys += [p[1] for p in pts]
    if xs:
        check_extents(src, (min(xs), min(ys)), (max(xs), max(ys)), scale, said)


def _geometry(src: str, parts: list, scale: float) -> tuple[list[Stroke], list[Round]]:
    """Strokes and circles in mm, curves flattened within :data:`FLATTEN` mm, the
    number of segments all together bounded by the limit."""
    sagitta = FLATTEN / scale
    budget = LIMITS.drawing_segments
    strokes: list[Stroke] = []
    circles: list[Round] = []
    for e, layer, (kind, sense), how, path_, pts in parts:
        where = f"{e.dxftype()} on layer {layer}"
        if how == "circle":
            (cx, cy), (r, _) = pts
            circles.append(Round((cx * scale, cy * scale), 2.0 * r * scale, kind, where))
            continue
        if how == "line":
            flat = pts
        else:
            if path_ is None:  # an ARC or ELLIPSE, known now to fit the bed
                from ezdxf import path as dxfpath

                path_ = dxfpath.make_path(e)
            flat = []
            for v in path_.flattening(sagitta):
                flat.append((v.x, v.y))
                if len(flat) > budget:
                    break
        budget -= len(flat)
        if budget < 0:
            raise DesignError(f"{src}: its curves flatten to more than {LIMITS.drawing_segments} segments (the "
                              f"limit of segments per drawing; within {FLATTEN} mm), at {_where(e, layer)}")
        if len(flat) >= 2:
            strokes.append(Stroke(tuple((x * scale, y * scale) for x, y in flat), kind, False, sense, None, where))
    return strokes, circles
