"""DXF drawings (ezdxf; R12 to R2018) read into a :class:`laminate.drawing.Drawing`.

Layers (case-insensitive): ``OUTLINE`` (also ``0``, ``CUT``, ``BODY``) outline and
holes, ``HOLE`` holes, ``HINGE`` (also ``FOLD``, ``JOINT``) hinge lines, ``MOUNTAIN``
and ``VALLEY`` hinge lines with a fold sense, ``RIVET`` rivet circles.  A file whose
entities all sit on layer ``0`` is read by colour instead, as foldable_robotics users
draw: ACI 1 (red) mountain, 5 (blue) valley, 3 (green) hole, any other colour outline.
LINE, LWPOLYLINE, POLYLINE, ARC, CIRCLE, ELLIPSE and SPLINE are geometry (curves
flattened to within 0.01 mm, circles kept), TEXT and MTEXT on any layer name the
face they stand in; block references are exploded.  Units from ``$INSUNITS``.
"""

from __future__ import annotations

from pathlib import Path

import ezdxf
from ezdxf import bbox, recover
from ezdxf.math import OCS

from laminate.drawing import Drawing, Round, Stroke, Text
from laminate.errors import DesignError
from laminate.io.drawing import FLATTEN, LAYERS

#: ``$INSUNITS`` codes read, with mm per drawing unit.
INSUNITS = {1: ("in", 25.4), 4: ("mm", 1.0), 5: ("cm", 10.0), 6: ("m", 1000.0)}
_GEOMETRY = ("LINE", "LWPOLYLINE", "POLYLINE", "ARC", "CIRCLE", "ELLIPSE", "SPLINE")
_COLOUR_KIND = {1: ("hinge", "mountain"), 5: ("hinge", "valley"), 3: ("hole", "")}


def _entities(layout):
    """Every entity of ``layout`` with block references exploded (recursively)."""
    for e in layout:
        if e.dxftype() == "INSERT":
            yield from _entities(e.virtual_entities())
        else:
            yield e


def _where(e) -> str:
    try:
        box = bbox.extents([e])
        if box.has_data:
            c = box.center
            return f"{e.dxftype()} on layer {e.dxf.layer} at ({c.x:.3f}, {c.y:.3f})"
    except Exception:  # noqa: BLE001 - a location is a courtesy; the message stands without it
        pass
    return f"{e.dxftype()} on layer {e.dxf.layer}"


def _colour(e, doc) -> int:
    c = e.dxf.get("color", 256)
    if c in (0, 256):  # BYBLOCK / BYLAYER
        layer = doc.layers.get(e.dxf.layer) if doc.layers.has_entry(e.dxf.layer) else None
        c = abs(layer.color) if layer is not None else 7
    return c


def read(path: Path) -> Drawing:
    """The drawing in the DXF file ``path``."""
    src = str(path)
    try:
        doc = ezdxf.readfile(path)
    except (ezdxf.DXFStructureError, ezdxf.DXFError, UnicodeDecodeError, ValueError):
        # A damaged or odd file (some CAD exports): ezdxf's recover mode reads what it can.
        try:
            doc, _ = recover.readfile(path)
        except (ezdxf.DXFStructureError, ezdxf.DXFError, OSError, UnicodeDecodeError, ValueError) as exc:
            raise DesignError(f"{src}: not a readable DXF file ({' '.join(str(exc).split())[:120]})") from None
    except OSError as exc:
        if exc.errno is not None:
            raise DesignError(f"{src}: cannot read ({exc.strerror})") from None
        # ezdxf says "not a DXF file" as an IOError without errno.
        raise DesignError(f"{src}: not a readable DXF file ({' '.join(str(exc).split())[:120]})") from None
    code = doc.header.get("$INSUNITS", 0)
    notes: list[str] = []
    if code in (0, None):
        scale = 1.0
        notes.append(f"{src}: no $INSUNITS (or 0, unitless): read as mm")
    elif code in INSUNITS:
        scale = INSUNITS[code][1]
    else:
        raise DesignError(f"{src}: unknown units: $INSUNITS = {code} (read: 1 in, 4 mm, 5 cm, 6 m, 0 unitless = mm)")

    entities = list(_entities(doc.modelspace()))
    drawn = [e for e in entities if e.dxftype() not in ("TEXT", "MTEXT")]
    by_colour = bool(drawn) and all(e.dxf.layer.upper() == "0" for e in drawn)
    sagitta = FLATTEN / scale
    strokes: list[Stroke] = []
    circles: list[Round] = []
    texts: list[Text] = []

    def mm(v) -> tuple[float, float]:
        return (float(v[0]) * scale, float(v[1]) * scale)

    for e in entities:
        kind_t = e.dxftype()
        if kind_t in ("TEXT", "MTEXT"):
            text = e.plain_text() if kind_t == "MTEXT" else e.plain_text()
            p = e.dxf.insert
            if kind_t == "TEXT":
                p = OCS(e.dxf.extrusion).to_wcs(p)
            texts.append(Text(text, mm(p), f"{kind_t} on layer {e.dxf.layer}"))
            continue
        layer = e.dxf.layer.upper()
        if by_colour:
            kind, sense = _COLOUR_KIND.get(_colour(e, doc), ("outline", ""))
        elif layer in LAYERS:
            kind, sense = LAYERS[layer]
        else:
            continue  # dimensions, title blocks, notes: not the design's
        if kind_t not in _GEOMETRY or (kind_t == "POLYLINE" and not e.is_2d_polyline):
            raise DesignError(f"{src}: unsupported entity {_where(e)} (design layers take LINE, LWPOLYLINE, "
                              f"POLYLINE, ARC, CIRCLE, ELLIPSE, SPLINE, TEXT, MTEXT)")
        where = f"{kind_t} on layer {e.dxf.layer}"
        if kind_t == "CIRCLE":
            c = OCS(e.dxf.extrusion).to_wcs(e.dxf.center)
            d = 2.0 * float(e.dxf.radius) * scale
            if kind == "hinge":
                raise DesignError(f"{src}: a CIRCLE cannot be a hinge line ({_where(e)})")
            circles.append(Round(mm(c), d, kind, where))
            continue
        if kind == "rivet":
            raise DesignError(f"{src}: rivets are circles; {_where(e)} is not one")
        if kind_t == "LINE":
            pts = [mm(e.dxf.start), mm(e.dxf.end)]
        else:
            from ezdxf import path as dxfpath

            pts = [mm(v) for v in dxfpath.make_path(e).flattening(sagitta)]
        if len(pts) >= 2:
            strokes.append(Stroke(tuple(pts), kind, False, sense, None, where))
    return Drawing(tuple(strokes), tuple(circles), tuple(texts), src, tuple(notes))
