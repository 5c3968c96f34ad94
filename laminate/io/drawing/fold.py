"""FOLD files (1.0 to 1.2, JSON) read into a :class:`laminate.drawing.Drawing`.

``vertices_coords`` and ``edges_vertices`` give the crease pattern; ``edges_assignment``
says what each edge is (any case): ``B`` boundary (outline; boundary loops inside it are
holes), ``M`` / ``V`` hinges with a fold sense, ``F`` / ``U`` hinges without one, ``C``
a cut through every layer (closed: a hole; open: a slit), ``J`` (a join, e.g. of a
triangulation) nothing, so the faces it parts are one body.  Without
``edges_assignment``, an edge on the pattern's outer or inner border is ``B`` and the
sign of its ``edges_foldAngle`` says the rest (FOLD's: positive valley, negative
mountain); without ``edges_vertices``, the edges of ``faces_vertices`` are the pattern.
``edges_foldAngle`` (degrees), where not zero, sets the hinge's ``range_deg`` by its
magnitude; ``faces_vertices`` with ``faces_laminate:name`` name the bodies.
``laminate:rivets`` and ``laminate:rivet_diameter`` (what :mod:`laminate.io.fold`
writes) are rivets.

A 3D frame whose vertices lie in one plane (Origami Simulator writes flat patterns in
the x-z plane) is projected onto it, its faces counter-clockwise; a frame that is
truly folded, or says it is a folded form, is refused.  Units from ``frame_unit``; a
file that states none (or ``"unit"``) needs ``--drawing-scale K`` (one unit is K mm)
or ``--drawing-units``.  Every field is checked for its type before it is used.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.strtree import STRtree

from laminate.drawing import Drawing, DrawingOptions, Round, Stroke, Text
from laminate.errors import DesignError
from laminate.io.drawing import check_extents, count_limit, factor
from laminate.io.reader import read_text
from laminate.limits import LIMITS

#: ``frame_unit`` values read, with mm per unit (``unit``: unitless).
FRAME_UNITS = {"unit": None, "mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "pt": 25.4 / 72, "um": 1e-3,
               "nm": 1e-6}
_ASSIGN = {"B": ("outline", ""), "C": ("cut", ""), "M": ("hinge", "mountain"), "V": ("hinge", "valley"),
           "F": ("hinge", ""), "U": ("hinge", ""), "J": None}


def _open(path: Path) -> Any:
    """The JSON in ``path``: the one place this reader opens its file."""
    src = str(path)
    try:
        text = read_text(path)
    except UnicodeDecodeError as exc:
        raise DesignError(f"{src}: not a FOLD (JSON) file: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise DesignError(f"{src}: cannot read ({exc.strerror or exc})") from None
    try:
        return json.loads(text)
    except RecursionError:
        raise DesignError(f"{src}: not a FOLD (JSON) file: nested too deep to read") from None
    except ValueError as exc:  # JSONDecodeError, and integers beyond Python's digit limit
        raise DesignError(f"{src}: not a FOLD (JSON) file: {' '.join(str(exc).split())[:120]}") from None


def _shown(v: Any) -> str:
    text = repr(v) if not isinstance(v, int) or abs(v) < 10**30 else f"an integer of {len(str(abs(v)))} digits"
    return text if len(text) <= 40 else text[:37] + "..."


def _num(src: str, where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise DesignError(f"{src}: {where} must be a number, got {_shown(v)}")
    try:
        f = float(v)
    except OverflowError:
        f = math.inf
    if not math.isfinite(f):
        raise DesignError(f"{src}: {where} must be a finite number, got {_shown(v)}")
    return f


def _list(src: str, data: dict[str, Any], key: str, n: int | None = None) -> list[Any] | None:
    """``data[key]`` if it is a list (of ``n`` entries when given), ``None`` when absent."""
    if key not in data:
        return None
    v = data[key]
    if not isinstance(v, list):
        raise DesignError(f"{src}: {key} must be a list, got {_shown(v)}")
    if n is not None and len(v) != n:
        raise DesignError(f"{src}: {key} must have one entry per edge ({n}), got {len(v)}")
    return v


def _indices(src: str, where: str, v: Any, n: int, least: int) -> list[int]:
    if (not isinstance(v, list) or len(v) < least
            or not all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k < n for k in v)):
        what = "two vertex indices" if least == 2 else f"at least {least} vertex indices"
        raise DesignError(f"{src}: {where} must be {what} below {n}, got {_shown(v)}")
    return v


def _vertices(src: str, data: dict[str, Any]) -> np.ndarray:
    """``vertices_coords`` as an n x 2 array in the frame's own numbers: 2D as given,
    3D projected onto the plane the vertices lie in (refused when they do not)."""
    coords = _list(src, data, "vertices_coords")
    if coords is None:
        frames = " (the frames of file_frames are not read)" if "file_frames" in data else ""
        raise DesignError(f"{src}: the FOLD file has no vertices_coords{frames}")
    count_limit(src, len(coords), "vertices_coords", LIMITS.drawing_entities, "entities per drawing")
    dims = {len(c) if isinstance(c, list) else -1 for c in coords}
    if not coords or len(dims) != 1 or dims - {2, 3}:
        bad = next((i, c) for i, c in enumerate(coords) if not isinstance(c, list) or len(c) not in (2, 3)) \
            if dims - {2, 3} else (0, coords[0] if coords else None)
        raise DesignError(f"{src}: vertex {bad[0]} must be [x, y] or [x, y, z] like the others, got {_shown(bad[1])}")
    xyz = np.asarray([[_num(src, f"vertex {i}", v) for v in c] for i, c in enumerate(coords)], dtype=float)
    if xyz.shape[1] == 2:
        return xyz
    return _projected(src, data, xyz)


def _projected(src: str, data: dict[str, Any], xyz: np.ndarray) -> np.ndarray:
    """3D vertices onto their plane; a coordinate plane is dropped exactly."""
    extent = float(np.ptp(xyz, axis=0).max()) if len(xyz) else 0.0
    tol = 1e-6 * max(extent, 1e-12)
    flat = [k for k in (2, 1, 0) if float(np.ptp(xyz[:, k])) <= tol]
    if flat:
        k = flat[0]
        a, b = ((k + 1) % 3, (k + 2) % 3)
        uv = xyz[:, [a, b]].copy()
    else:
        centre = xyz.mean(axis=0)
        _, _, vt = np.linalg.svd(xyz - centre)
        normal = vt[2]
        off = np.abs((xyz - centre) @ normal)
        worst = int(np.argmax(off))
        if off[worst] > tol:
            raise DesignError(f"{src}: the frame is folded (vertex {worst} lies {off[worst]:.3g} off the plane of the "
                              f"others); export the flat crease pattern")
        uv = (xyz - centre) @ vt[:2].T
    faces = data.get("faces_vertices")
    if isinstance(faces, list) and faces:
        # FOLD's faces go counter-clockwise: seen from behind, mirror.
        area = 0.0
        for fv in faces:
            if isinstance(fv, list) and len(fv) >= 3 and all(isinstance(i, int) and 0 <= i < len(uv) for i in fv):
                p = uv[fv]
                area += float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
        if area < 0:
            uv[:, 1] = -uv[:, 1]
    return uv


def _unit(src: str, data: dict[str, Any]) -> str:
    """``frame_unit`` if it is one FOLD names (``unit`` when absent)."""
    unit = data.get("frame_unit", "unit")
    if not isinstance(unit, str):
        raise DesignError(f"{src}: frame_unit must be a string, got {_shown(unit)}")
    if unit not in FRAME_UNITS:
        raise DesignError(f"{src}: unknown units: frame_unit \"{unit[:20]}\" (use {', '.join(FRAME_UNITS)}; or give "
                          f"--drawing-units)")
    return unit


def _units(src: str, data: dict[str, Any], verts: np.ndarray, options: DrawingOptions) -> tuple[float, str]:
    unit = _unit(src, data)
    stated = FRAME_UNITS[unit]
    if stated is None and options.units is None and options.scale is None:
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        said = "no frame_unit" if "frame_unit" not in data else "frame_unit \"unit\""
        raise DesignError(f"{src}: {said}: the coordinates have no units (they span ({lo[0]:.4g}, {lo[1]:.4g}) to "
                          f"({hi[0]:.4g}, {hi[1]:.4g})); give --drawing-scale K (one unit is K mm) or --drawing-units")
    said = f"--drawing-units {options.units}" if options.units else (f"frame_unit \"{unit}\"" if stated else "1 mm")
    if options.scale is not None:
        said += f" x --drawing-scale {options.scale:g}"
    return factor(stated, options), said


def _edges(src: str, data: dict[str, Any], n_verts: int) -> tuple[list[list[int]], list[str], list[Any], bool]:
    """Edges, assignments and fold angles, each checked; ``derived`` when the
    assignments are to be worked out (the file gives none)."""
    edges = _list(src, data, "edges_vertices")
    faces = _faces(src, data, n_verts)
    if edges is None:
        if not faces:
            raise DesignError(f"{src}: the FOLD file has neither edges_vertices nor faces_vertices")
        # The pattern is the faces' edges: one face's is boundary, two faces' a crease.
        seen: dict[frozenset[int], int] = {}
        for fv in faces:
            for a, b in zip(fv, fv[1:] + fv[:1]):
                seen[frozenset((a, b))] = seen.get(frozenset((a, b)), 0) + 1
        pairs = [sorted(e) for e in seen]
        return pairs, ["B" if seen[frozenset(e)] == 1 else "U" for e in pairs], [None] * len(pairs), False
    count_limit(src, len(edges), "edges_vertices", LIMITS.drawing_entities, "entities per drawing")
    for i, ev in enumerate(edges):
        if (not isinstance(ev, list) or len(ev) != 2
                or not all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k < n_verts for k in ev)):
            raise DesignError(f"{src}: edge {i} must be two vertex indices below {n_verts}, got {_shown(ev)}")
    assign = _list(src, data, "edges_assignment", len(edges))
    angles = _list(src, data, "edges_foldAngle", len(edges)) or [None] * len(edges)
    if assign is None:
        return edges, [], angles, True
    out = []
    for i, a in enumerate(assign):
        if not isinstance(a, str) or a.upper() not in _ASSIGN:
            raise DesignError(f"{src}: edge {i} has assignment {_shown(a)} (use B, M, V, F, U, C or J)")
        out.append(a.upper())
    return edges, out, angles, False


def _faces(src: str, data: dict[str, Any], n_verts: int) -> list[list[int]]:
    faces = _list(src, data, "faces_vertices") or []
    count_limit(src, len(faces), "faces_vertices", LIMITS.drawing_entities, "entities per drawing")
    return [_indices(src, f"face {i}", fv, n_verts, 3) for i, fv in enumerate(faces)]


def _derived(verts: np.ndarray, edges: list[list[int]], angles: list[Any], src: str) -> list[str]:
    """Assignments of a file that gives none: boundary where the edge lies on the
    border of the faces the edges enclose, else by the fold angle's sign."""
    lines = [LineString([verts[a], verts[b]]) for a, b in edges]
    region = shapely.union_all(list(shapely.get_parts(shapely.polygonize([shapely.union_all(lines)]))))
    border = region.boundary
    out = []
    for i, line in enumerate(lines):
        if border.distance(line.interpolate(0.5, normalized=True)) <= 1e-9 * max(1.0, line.length):
            out.append("B")
            continue
        ang = angles[i]
        deg = 0.0 if ang is None else _num(src, f"edge {i} foldAngle", ang)
        out.append("V" if deg > 0 else "M" if deg < 0 else "U")
    return out


def read(path: Path, options: DrawingOptions = DrawingOptions()) -> Drawing:
    """The drawing in the FOLD file ``path``."""
    src = str(path)
    data = _open(path)
    if not isinstance(data, dict):
        raise DesignError(f"{src}: not a FOLD file (the JSON is not an object)")
    classes = data.get("frame_classes", [])
    if isinstance(classes, list) and "foldedForm" in classes:
        raise DesignError(f"{src}: the frame is a folded form (frame_classes foldedForm); export the crease pattern")
    _unit(src, data)
    raw = _vertices(src, data)
    edges, assign, angles, derive = _edges(src, data, len(raw))
    scale, said = _units(src, data, raw, options)
    if len(raw):
        check_extents(src, tuple(raw.min(axis=0)), tuple(raw.max(axis=0)), scale, said)
    verts = [(float(x) * scale, float(y) * scale) for x, y in raw]
    if derive:
        assign = _derived(np.asarray(verts).reshape(-1, 2), edges, angles, src)
    if not any(a in ("B", "C") for a in assign):
        raise DesignError(f"{src}: the crease pattern has no boundary: no edge is assigned B (or C); "
                          f"edges_assignment says what each edge is")
    strokes = []
    for i, (ev, a, ang) in enumerate(zip(edges, assign, angles)):
        if _ASSIGN[a] is None:
            continue
        kind, sense = _ASSIGN[a]
        rng = None
        if kind == "hinge" and ang is not None:
            deg = abs(_num(src, f"edge {i} foldAngle", ang))
            rng = deg if deg > 0 else None
        strokes.append(Stroke((verts[ev[0]], verts[ev[1]]), kind, False, sense, rng, f"edge {i} ({a})"))
    texts = _names(src, data, verts, strokes)
    return Drawing(tuple(strokes), _rivets(src, data, scale), tuple(texts), src)


def _names(src: str, data: dict[str, Any], verts: list[tuple[float, float]], strokes: list[Stroke]) -> list[Text]:
    """A text inside each named face (outside the boundary loops inside it)."""
    names = _list(src, data, "faces_laminate:name")
    if not names:
        return []
    faces = _faces(src, data, len(verts))
    if len(names) != len(faces):
        raise DesignError(f"{src}: faces_laminate:name must have one entry per face ({len(faces)})")
    # A FOLD face is one vertex cycle; a body's holes are boundary loops inside it, so a
    # name goes to a point of the face outside those loops.
    loops = [Polygon(g.exterior) for g in shapely.get_parts(shapely.polygonize(
        [LineString(s.points) for s in strokes if s.kind in ("outline", "cut", "hole")]))]
    loop_tree = STRtree(loops) if loops else None
    texts = []
    for i, (fv, name) in enumerate(zip(faces, names)):
        if not name:
            continue
        if not isinstance(name, str):
            raise DesignError(f"{src}: faces_laminate:name entry {i} must be a string, got {_shown(name)}")
        poly = Polygon([verts[k] for k in fv])
        if not poly.is_valid:
            raise DesignError(f"{src}: face {i} ('{name[:40]}') is not a simple polygon")
        if loop_tree is not None:
            inner = [loops[j] for j in loop_tree.query(poly, predicate="contains_properly")]
            if inner:
                poly = poly.difference(shapely.union_all(inner))
        p = poly.representative_point()
        texts.append(Text(name, (p.x, p.y), f"face {i}"))
    return texts


def _rivets(src: str, data: dict[str, Any], scale: float) -> tuple[Round, ...]:
    rivets = _list(src, data, "laminate:rivets")
    if not rivets:
        return ()
    d = _num(src, "laminate:rivet_diameter", data.get("laminate:rivet_diameter")) * scale
    out = []
    for i, r in enumerate(rivets):
        if not isinstance(r, list) or len(r) != 2:
            raise DesignError(f"{src}: laminate:rivets entry {i} must be [x, y], got {_shown(r)}")
        out.append(Round((_num(src, f"rivet {i}", r[0]) * scale, _num(src, f"rivet {i}", r[1]) * scale), d, "rivet",
                         f"rivet {i}"))
    return tuple(out)
