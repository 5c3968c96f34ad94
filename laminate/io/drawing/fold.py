"""FOLD files (1.0 to 1.2, JSON) read into a :class:`laminate.drawing.Drawing`.

``vertices_coords`` and ``edges_vertices`` give the crease pattern; ``edges_assignment``
says what each edge is: ``B`` boundary (outline; boundary loops inside it are holes),
``M`` / ``V`` hinges with a fold sense, ``F`` / ``U`` hinges, ``C`` a cut through every
layer, ``J`` (a join in the triangulation) nothing.  ``edges_foldAngle`` (degrees), where
not zero, sets the hinge's ``range_deg`` by its magnitude; ``faces_vertices`` with
``faces_laminate:name`` name the bodies.  ``laminate:rivets`` and
``laminate:rivet_diameter`` (what :mod:`laminate.io.fold` writes) are rivets.
Units from ``frame_unit``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import LineString, Polygon
from shapely.strtree import STRtree

from laminate.drawing import Drawing, Round, Stroke, Text
from laminate.errors import DesignError
from laminate.io.reader import read_text

#: ``frame_unit`` values read, with mm per unit (``unit``: unitless, read as mm).
FRAME_UNITS = {"unit": 1.0, "mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "pt": 25.4 / 72, "um": 1e-3, "nm": 1e-6}
_ASSIGN = {"B": ("outline", ""), "C": ("hole", ""), "M": ("hinge", "mountain"), "V": ("hinge", "valley"),
           "F": ("hinge", ""), "U": ("hinge", ""), "J": None}


def _num(src: str, where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise DesignError(f"{src}: {where} must be a number, got {str(v)[:40]}")
    return float(v)


def read(path: Path) -> Drawing:
    """The drawing in the FOLD file ``path``."""
    src = str(path)
    try:
        data = json.loads(read_text(path))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DesignError(f"{src}: not a FOLD (JSON) file: {exc}") from None
    if not isinstance(data, dict):
        raise DesignError(f"{src}: not a FOLD file (the JSON is not an object)")
    if "vertices_coords" not in data:
        raise DesignError(f"{src}: the FOLD file has no vertices_coords")
    unit = data.get("frame_unit", "unit")
    if unit not in FRAME_UNITS:
        raise DesignError(f"{src}: unknown units: frame_unit \"{unit}\" (use {', '.join(FRAME_UNITS)})")
    scale = FRAME_UNITS[unit]
    notes = (f"{src}: frame_unit \"unit\" (unitless): read as mm",) if unit == "unit" else ()

    coords = data["vertices_coords"]
    if not isinstance(coords, list):
        raise DesignError(f"{src}: vertices_coords must be a list of [x, y] points")
    verts = []
    for i, c in enumerate(coords):
        if not isinstance(c, list) or len(c) not in (2, 3):
            raise DesignError(f"{src}: vertex {i} must be [x, y] or [x, y, z], got {str(c)[:40]}")
        xyz = [_num(src, f"vertex {i}", v) for v in c]
        if len(xyz) == 3 and abs(xyz[2]) > 1e-9:
            raise DesignError(f"{src}: vertex {i} has z = {xyz[2]:g}: the frame is folded; export the flat crease "
                              f"pattern")
        verts.append((xyz[0] * scale, xyz[1] * scale))

    edges = data.get("edges_vertices", [])
    assign = data.get("edges_assignment", ["U"] * len(edges))
    angles = data.get("edges_foldAngle", [None] * len(edges))
    for key, arr in (("edges_vertices", edges), ("edges_assignment", assign), ("edges_foldAngle", angles)):
        if not isinstance(arr, list) or len(arr) != len(edges):
            raise DesignError(f"{src}: {key} must be a list with one entry per edge ({len(edges)})")
    strokes = []
    for i, (ev, a, ang) in enumerate(zip(edges, assign, angles)):
        if (not isinstance(ev, list) or len(ev) != 2
                or not all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k < len(verts) for k in ev)):
            raise DesignError(f"{src}: edge {i} must be two vertex indices below {len(verts)}, got {str(ev)[:40]}")
        if a not in _ASSIGN:
            raise DesignError(f"{src}: edge {i} has assignment {str(a)[:10]!r} (use B, M, V, F, U, C or J)")
        if _ASSIGN[a] is None:
            continue
        kind, sense = _ASSIGN[a]
        rng = None
        if kind == "hinge" and ang is not None:
            deg = abs(_num(src, f"edge {i} foldAngle", ang))
            rng = deg if deg > 0 else None
        p, q = verts[ev[0]], verts[ev[1]]
        strokes.append(Stroke((p, q), kind, False, sense, rng, f"edge {i} ({a})"))

    texts = []
    faces = data.get("faces_vertices", [])
    # A FOLD face is one vertex cycle; a body's holes are boundary loops inside it, so a
    # name goes to a point of the face outside those loops.
    loops = [Polygon(g.exterior) for g in shapely.get_parts(shapely.polygonize(
        [LineString(s.points) for s in strokes if s.kind in ("outline", "hole")]))]
    loop_tree = STRtree(loops) if loops else None
    names = data.get("faces_laminate:name", [])
    if names and (not isinstance(faces, list) or len(names) != len(faces)):
        raise DesignError(f"{src}: faces_laminate:name must have one entry per face ({len(faces)})")
    for i, (fv, name) in enumerate(zip(faces, names)):
        if not name:
            continue
        if not isinstance(fv, list) or len(fv) < 3 or not all(isinstance(k, int) and 0 <= k < len(verts) for k in fv):
            raise DesignError(f"{src}: face {i} must list at least three vertex indices")
        poly = Polygon([verts[k] for k in fv])
        if not poly.is_valid:
            raise DesignError(f"{src}: face {i} ('{name}') is not a simple polygon")
        if loop_tree is not None:
            inner = [loops[j] for j in loop_tree.query(poly, predicate="contains_properly")]
            if inner:
                poly = poly.difference(shapely.union_all(inner))
        p = poly.representative_point()
        texts.append(Text(str(name), (p.x, p.y), f"face {i}"))

    circles = []
    rivets = data.get("laminate:rivets", [])
    if rivets:
        d = _num(src, "laminate:rivet_diameter", data.get("laminate:rivet_diameter")) * scale
        for i, r in enumerate(rivets):
            if not isinstance(r, list) or len(r) != 2:
                raise DesignError(f"{src}: laminate:rivets entry {i} must be [x, y]")
            circles.append(Round((_num(src, f"rivet {i}", r[0]) * scale, _num(src, f"rivet {i}", r[1]) * scale),
                                 d, "rivet", f"rivet {i}"))
    return Drawing(tuple(strokes), tuple(circles), tuple(texts), src, notes)
