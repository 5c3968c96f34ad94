"""From a drawing (strokes, circles and texts, any format) to a design mapping.

The formats in :mod:`laminate.io.drawing` (DXF, SVG, FOLD) read a file into a
:class:`Drawing`: polylines already flattened to mm, each marked as outline, hole
or hinge, circles, and texts.  :func:`design_mapping` applies the one set of rules:

- segments whose ends lie within ``snap`` are joined (and an end within ``snap``
  of another segment lands on it); duplicate and zero-length segments are dropped;
- the outline and hole contours are closed (else an error says where the gap is
  and what ``snap`` would close it); a point is material when an odd number of
  contours enclose it, so contours inside the outline are holes;
- hinge lines split the material into faces (shapely's polygonize), each face is
  a body, and each hinge line between two faces is a hinge of those bodies;
- a text inside a face names it; otherwise ``body-1``, ``body-2``, ... by centroid
  (lowest y, then lowest x);
- outline and hole circles inside the material are round holes, rivet circles are
  rivets (their diameter is the design's rivet diameter).

The result is the TOML-shaped mapping :func:`laminate.design_from_mapping` reads.

>>> sq = lambda x0, x1: Stroke(((x0, 0), (x1, 0), (x1, 10), (x0, 10)), "outline", closed=True)
>>> d = Drawing((sq(0, 20), Stroke(((10, 0), (10, 10)), "hinge")), (), (Text("palm", (2, 2)),), "<d>")
>>> m = design_mapping(d)
>>> [b["name"] for b in m["bodies"]], m["hinges"][0]["bodies"]
(['palm', 'body-1'], ['body-1', 'palm'])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.strtree import STRtree

from laminate.errors import DesignError
from laminate.geometry import Point2
from laminate.limits import check_snap
from laminate.tolerance import DEFAULT_SNAP, TOL, Tolerance
#: What a stroke or a circle is.
KINDS = ("outline", "hole", "hinge", "rivet")


@dataclass(frozen=True, slots=True)
class Stroke:
    """A drawn polyline in mm, curves already flattened.

    ``kind`` is ``"outline"`` (outline and hole contours), ``"hole"`` or ``"hinge"``;
    a hinge may carry a fold ``sense`` and a ``range_deg``; ``where`` describes the
    entity for messages (e.g. ``"LINE on layer HINGE"``).
    """

    points: tuple[Point2, ...]
    kind: str
    closed: bool = False
    sense: str = ""
    range_deg: float | None = None
    where: str = ""


@dataclass(frozen=True, slots=True)
class Round:
    """A drawn circle: centre and diameter (mm); ``kind`` outline, hole or rivet."""

    center: Point2
    diameter: float
    kind: str
    where: str = ""


@dataclass(frozen=True, slots=True)
class Text:
    """A text entity: its string and insertion point (mm)."""

    text: str
    position: Point2
    where: str = ""


@dataclass(frozen=True, slots=True)
class Drawing:
    """Everything a drawing file holds that makes a design, in mm."""

    strokes: tuple[Stroke, ...]
    circles: tuple[Round, ...]
    texts: tuple[Text, ...]
    source: str = "<drawing>"
    notes: tuple[str, ...] = ()


def _p(p: Sequence[float]) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def _snap_hint(width: float) -> str:
    """A ``--snap`` value just above ``width``, in two significant figures."""
    if width <= 0:
        return "0.001"
    e = math.floor(math.log10(width)) - 1
    return f"{math.ceil(width * 1.05 / 10**e) * 10**e:.{max(0, -e)}f}"


class _Segments:
    """Segments as arrays: ends ``a``, ``b`` (n x 2), stroke index, kind flags."""

    def __init__(self, drawing: Drawing) -> None:
        a, b, src = [], [], []
        for i, s in enumerate(drawing.strokes):
            pts = list(s.points)
            if s.closed and len(pts) > 2:
                pts.append(pts[0])
            for p, q in zip(pts, pts[1:]):
                a.append(p)
                b.append(q)
                src.append(i)
        self.a = np.asarray(a, dtype=float).reshape(-1, 2)
        self.b = np.asarray(b, dtype=float).reshape(-1, 2)
        self.src = np.asarray(src, dtype=int)


def _clusters(points: np.ndarray, snap: float) -> np.ndarray:
    """For every point, the index of its cluster's representative (points chained
    within ``snap`` of one another), the lexicographically smallest point of the cluster."""
    n = len(points)
    parent = np.arange(n)
    if n == 0:
        return parent
    geoms = shapely.points(points)
    left, right = STRtree(geoms).query(geoms, predicate="dwithin", distance=snap)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in zip(left.tolist(), right.tolist()):
        if i < j:
            ri, rj = find(i), find(j)
            if ri != rj:
                parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(n)])
    # Representative: the smallest point (x, then y) of each cluster, so exact input stays exact.
    order = np.lexsort((points[:, 1], points[:, 0]))
    rep = np.full(n, -1)
    for i in order.tolist():
        r = roots[i]
        if rep[r] < 0:
            rep[r] = i
    return rep[roots]


def snapped_segments(drawing: Drawing, snap: float) -> list[tuple[Point2, Point2, int]]:
    """The drawing's segments ``(p, q, stroke index)``: ends within ``snap`` joined, an
    end within ``snap`` of another segment landed on it (which is split there),
    zero-length and duplicate segments dropped."""
    seg = _Segments(drawing)
    n = len(seg.a)
    pts = np.vstack([seg.a, seg.b]) if n else np.zeros((0, 2))
    rep = _clusters(pts, snap)
    ends = pts[rep]
    a, b = ends[:n], ends[n:]
    keep = np.any(a != b, axis=1)
    # Ends that only one segment uses may land on another segment's interior (T-junction).
    ids = rep.copy()
    counts = np.bincount(ids, minlength=len(pts))
    dangling = [k for k in range(len(pts)) if counts[ids[k]] == 1 and keep[k % n]] if n else []
    lines = shapely.linestrings(np.stack([a, b], axis=1)) if n else np.array([])
    inserts: dict[int, list[Point2]] = {}
    if dangling:
        tree = STRtree(lines)
        probe = shapely.points(ends[dangling])
        hit_in, hit_seg = tree.query(probe, predicate="dwithin", distance=snap)
        best: dict[int, tuple[float, int]] = {}
        for qi, si in zip(hit_in.tolist(), hit_seg.tolist()):
            k = dangling[qi]
            if si == k % n or not keep[si]:
                continue
            d = float(shapely.distance(probe[qi], lines[si]))
            if qi not in best or d < best[qi][0]:
                best[qi] = (d, si)
        for qi, (_, si) in best.items():
            k = dangling[qi]
            line = lines[si]
            q = shapely.line_interpolate_point(line, shapely.line_locate_point(line, probe[qi]))
            qx, qy = float(shapely.get_x(q)), float(shapely.get_y(q))
            pa, pb = tuple(a[si]), tuple(b[si])
            if (qx, qy) in (pa, pb):
                continue
            inserts.setdefault(si, []).append((qx, qy))
            if k < n:
                a[k] = (qx, qy)
            else:
                b[k - n] = (qx, qy)
    out: list[tuple[Point2, Point2, int]] = []
    seen: set[tuple[Point2, Point2, bool]] = set()
    for i in range(n):
        if not keep[i]:
            continue
        p, q = (float(a[i, 0]), float(a[i, 1])), (float(b[i, 0]), float(b[i, 1]))
        chain = [p]
        if i in inserts:
            dx, dy = q[0] - p[0], q[1] - p[1]
            chain += sorted(set(inserts[i]), key=lambda r: (r[0] - p[0]) * dx + (r[1] - p[1]) * dy)
        chain.append(q)
        for u, v in zip(chain, chain[1:]):
            if u == v:
                continue
            # Duplicates drop within a kind; a hinge drawn over a contour keeps both.
            key = ((u, v) if u <= v else (v, u)) + (drawing.strokes[int(seg.src[i])].kind == "hinge",)
            if key in seen:
                continue
            seen.add(key)
            out.append((u, v, int(seg.src[i])))
    return out


def _open_ends(segs: list[tuple[Point2, Point2, int]]) -> list[Point2]:
    deg: dict[Point2, int] = {}
    for p, q, _ in segs:
        deg[p] = deg.get(p, 0) + 1
        deg[q] = deg.get(q, 0) + 1
    return sorted(p for p, d in deg.items() if d == 1)


def _open_outline_error(source: str, ends: list[Point2], snap: float) -> DesignError:
    if len(ends) >= 2:
        arr = np.asarray(ends)
        d = np.hypot(arr[:, None, 0] - arr[None, :, 0], arr[:, None, 1] - arr[None, :, 1])
        np.fill_diagonal(d, np.inf)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        w = float(d[i, j])
        return DesignError(
            f"{source}: the outline does not close: a gap of {w:.4g} mm between {_p(ends[i])} and {_p(ends[j])} "
            f"(--snap {snap:g}; --snap {_snap_hint(w)} would close it)"
        )
    return DesignError(f"{source}: the outline does not close: an open end at {_p(ends[0])}")


def _material_test(rings: list[Polygon]):
    """A function telling, for an array of points, which lie inside an odd number of ``rings``."""
    tree = STRtree(rings) if rings else None

    def inside(points: np.ndarray) -> np.ndarray:
        if tree is None or len(points) == 0:
            return np.zeros(len(points), dtype=bool)
        idx, _ = tree.query(shapely.points(points), predicate="within")
        return np.bincount(idx, minlength=len(points)) % 2 == 1

    return inside


def _faces(lines: list[LineString]) -> tuple[list[Polygon], Any]:
    noded = shapely.union_all(lines)
    return list(shapely.get_parts(shapely.polygonize([noded]))), noded


def design_mapping(drawing: Drawing, snap: float = DEFAULT_SNAP, tol: Tolerance = TOL) -> dict[str, Any]:
    """The ``bodies``, ``hinges`` and ``rivets`` of a design mapping from ``drawing``.

    Raises
    ------
    DesignError
        One line naming the file and where (mm): an open outline, a hinge line that
        does not separate two faces, two names in a face or one name in two faces,
        rivets of different diameters, no outline at all.
    """
    src = drawing.source
    check_snap(snap, src)
    segs = snapped_segments(drawing, snap)
    strokes = drawing.strokes
    boundary = [(p, q) for p, q, s in segs if strokes[s].kind in ("outline", "hole")]
    hinge_segs = [(p, q, s) for p, q, s in segs if strokes[s].kind == "hinge"]
    circles = [c for c in drawing.circles if c.kind in ("outline", "hole")]
    rivets = [c for c in drawing.circles if c.kind == "rivet"]
    if not boundary and not circles:
        raise DesignError(f"{src}: no outline: draw the outline as closed contours on layer OUTLINE (or CUT, BODY, 0)")
    ends = _open_ends([(p, q, 0) for p, q in boundary])
    if ends:
        raise _open_outline_error(src, ends, snap)

    def circle_ring(c: Round) -> Polygon:
        from laminate.geometry import Circle

        return Circle(c.center, c.diameter).polygon(tol)

    # Material: inside an odd number of drawn contours.  Circles inside the material
    # are round holes; any other circle is a contour of its own (a round body).
    b_lines = [LineString([p, q]) for p, q in boundary]
    b_faces, _ = _faces(b_lines) if b_lines else ([], None)
    rings = [Polygon(f.exterior) for f in b_faces]
    inside = _material_test(rings)
    centers = np.asarray([c.center for c in circles], dtype=float).reshape(-1, 2)
    in_rings = inside(centers).astype(int) if rings else np.zeros(len(circles), dtype=int)
    # Circles inside circles (a hole in a round body) count towards the depth too.
    if len(circles) > 1:
        r = np.asarray([0.5 * c.diameter for c in circles])
        dist = np.hypot(centers[:, None, 0] - centers[None, :, 0], centers[:, None, 1] - centers[None, :, 1])
        in_rings = in_rings + np.sum(dist + r[:, None] < r[None, :], axis=1)
    holes_mask = in_rings % 2 == 1
    holes_mask |= np.array([c.kind == "hole" for c in circles], dtype=bool)
    round_holes = [c for c, h in zip(circles, holes_mask) if h]
    contour_circles = [c for c, h in zip(circles, holes_mask) if not h]
    if contour_circles:
        rings += [circle_ring(c) for c in contour_circles]
        b_lines += [circle_ring(c).exterior for c in contour_circles]
        inside = _material_test(rings)

    h_lines = [LineString([p, q]) for p, q, _ in hinge_segs]
    faces, noded = _faces(b_lines + h_lines)
    reps = np.asarray([f.representative_point().coords[0] for f in faces], dtype=float).reshape(-1, 2)
    material = inside(reps)
    bodies = [f for f, m in zip(faces, material) if m]
    if not bodies:
        raise DesignError(f"{src}: the outline encloses no material")
    cent = [b.centroid for b in bodies]
    order = sorted(range(len(bodies)), key=lambda i: (round(cent[i].y, 6), round(cent[i].x, 6)))
    bodies = [bodies[i] for i in order]
    body_tree = STRtree(bodies)

    def face_of(p: Point2) -> int | None:
        hits = body_tree.query(Point(p), predicate="within")
        return int(hits[0]) if len(hits) else None

    names = _names(drawing, bodies, face_of)
    hinges = _hinges(drawing, hinge_segs, noded, bodies, body_tree, names, src)

    rivet_d = None
    body_rivets: list[list[list[float]]] = [[] for _ in bodies]
    for c in rivets:
        if rivet_d is not None and abs(c.diameter - rivet_d) > 1e-6:
            raise DesignError(f"{src}: rivets of two diameters, {rivet_d:g} mm and {c.diameter:g} mm (at "
                              f"{_p(c.center)}); a design has one rivet diameter")
        rivet_d = c.diameter if rivet_d is None else rivet_d
        k = face_of(c.center)
        if k is None:
            raise DesignError(f"{src}: the rivet at {_p(c.center)} is not inside any body")
        body_rivets[k].append([c.center[0], c.center[1]])
    body_holes: list[list[Any]] = [[] for _ in bodies]
    for k, f in enumerate(bodies):
        for ring in f.interiors:
            body_holes[k].append([[x, y] for x, y in ring.coords[:-1]])
    for c in round_holes:
        k = face_of(c.center)
        if k is None:
            raise DesignError(f"{src}: the circle at {_p(c.center)} (diameter {c.diameter:g} mm) is in no body")
        body_holes[k].append({"center": [c.center[0], c.center[1]], "diameter": c.diameter})

    out_bodies = []
    for k, f in enumerate(bodies):
        entry: dict[str, Any] = {"name": names[k], "outline": [[x, y] for x, y in f.exterior.coords[:-1]]}
        if body_holes[k]:
            entry["holes"] = body_holes[k]
        if body_rivets[k]:
            entry["rivets"] = body_rivets[k]
        out_bodies.append(entry)
    mapping: dict[str, Any] = {"bodies": out_bodies, "hinges": hinges}
    if rivet_d is not None:
        mapping["rivets"] = {"diameter": rivet_d, "head_diameter": 2.0 * rivet_d}
    return mapping


def _names(drawing: Drawing, bodies: list[Polygon], face_of) -> list[str]:
    src = drawing.source
    given: dict[int, Text] = {}
    where_of: dict[str, int] = {}
    for t in drawing.texts:
        name = t.text.strip()
        if not name:
            continue
        k = face_of(t.position)
        if k is None:
            continue  # titles and notes outside the device name nothing
        face = _p(bodies[k].representative_point().coords[0])
        if k in given and given[k].text.strip() != name:
            raise DesignError(f"{src}: two names in one face: '{given[k].text.strip()}' at {_p(given[k].position)} and "
                              f"'{name}' at {_p(t.position)}, in the face around {face}")
        if name in where_of and where_of[name] != k:
            other = _p(bodies[where_of[name]].representative_point().coords[0])
            raise DesignError(f"{src}: the name '{name}' is in two faces, around {other} and around {face}")
        given[k] = t
        where_of[name] = k
    names, taken, n = [], set(where_of), 0
    for k in range(len(bodies)):
        if k in given:
            names.append(given[k].text.strip())
            continue
        n += 1
        while f"body-{n}" in taken:
            n += 1
        names.append(f"body-{n}")
    return names


def _hinges(drawing: Drawing, hinge_segs, noded, bodies, body_tree, names, src) -> list[dict[str, Any]]:
    if not hinge_segs:
        return []
    strokes = drawing.strokes
    h_lines = [LineString([p, q]) for p, q, _ in hinge_segs]
    h_tree = STRtree(h_lines)
    chains = list(shapely.get_parts(shapely.line_merge(shapely.union_all(h_lines))))
    c_tree = STRtree(chains)
    pieces = [g for g in shapely.get_parts(noded) if g.length > 0]
    mids = shapely.line_interpolate_point(np.asarray(pieces, dtype=object), 0.5, normalized=True)
    eps = 1e-7
    pi, hi = h_tree.query(mids, predicate="dwithin", distance=eps)
    hinge_of: dict[int, int] = {}
    for i, j in zip(pi.tolist(), hi.tolist()):
        hinge_of.setdefault(i, j)
    fi, fj = body_tree.query(mids, predicate="dwithin", distance=eps)
    adjacent: dict[int, set[int]] = {}
    for i, j in zip(fi.tolist(), fj.tolist()):
        adjacent.setdefault(i, set()).add(j)
    pairs: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for i in sorted(hinge_of):
        faces = adjacent.get(i, set())
        if len(faces) != 2:
            hits = c_tree.query(mids[i], predicate="dwithin", distance=eps)
            chain = chains[int(hits[0])] if len(hits) else h_lines[hinge_of[i]]
            c = chain.coords
            what = "stops inside a face" if len(faces) == 1 and bodies[next(iter(faces))].contains(mids[i]) else (
                "runs along the outline" if len(faces) == 1 else "lies outside the outline")
            raise DesignError(f"{src}: the hinge line from {_p(c[0])} to {_p(c[-1])} does not separate two faces "
                              f"(it {what} near {_p(mids[i].coords[0])})")
        a, b = sorted(faces)
        pairs.setdefault((a, b), []).append((i, hinge_segs[hinge_of[i]][2]))
    out = []
    for (a, b), members in sorted(pairs.items()):
        senses = {strokes[s].sense for _, s in members} - {""}
        ranges = {strokes[s].range_deg for _, s in members} - {None}
        pair = f"'{names[a]}' and '{names[b]}'"
        if len(senses) > 1:
            raise DesignError(f"{src}: the hinge between {pair} is drawn both mountain and valley")
        if len(ranges) > 1:
            raise DesignError(f"{src}: the hinge between {pair} is drawn with ranges "
                              f"{', '.join(f'{r:g}' for r in sorted(ranges))} deg; draw it with one")
        # The pair in alphabetical order, so the default name (first-second) reads the same way for
        # every hinge: floor-wall-e beside floor-wall-s, not wall-s-floor (a fold's sign does not
        # depend on the order: positive closes the top faces either way).
        entry: dict[str, Any] = {"bodies": sorted([names[a], names[b]]),
                                 "range_deg": next(iter(ranges)) if ranges else 180.0}
        if senses:
            entry["sense"] = next(iter(senses))
        out.append(entry)
    return sorted(out, key=lambda h: h["bodies"])


def merge_sidecar(sidecar: dict[str, Any], drawn: dict[str, Any], source: str, scale: float = 1.0) -> dict[str, Any]:
    """A design mapping: the sidecar's process parameters, the drawing's geometry.

    ``[[hinges]]`` of the sidecar override drawn hinges matched by body pair (either
    order) or by ``name``; ``[rivets]`` fills in what the drawing does not fix (the
    hole diameter comes from the drawn rivet circles).  ``scale`` is the sidecar's
    ``units``: drawn geometry (mm) is given in them so the mapping reads as one unit.
    """
    if "bodies" in sidecar:
        raise DesignError(f"{source}: give the bodies in the drawing or in [[bodies]], not both")
    out = {k: v for k, v in sidecar.items() if k not in ("drawing", "hinges", "rivets")}

    def sc(v: float) -> float:
        return v if scale == 1.0 else v / scale

    def pts(seq):
        return [[sc(x), sc(y)] for x, y in seq]

    bodies = []
    for b in drawn["bodies"]:
        e = {"name": b["name"], "outline": pts(b["outline"])}
        if "holes" in b:
            e["holes"] = [{"center": pts([h["center"]])[0], "diameter": sc(h["diameter"])} if isinstance(h, dict)
                          else pts(h) for h in b["holes"]]
        if "rivets" in b:
            e["rivets"] = pts(b["rivets"])
        bodies.append(e)
    out["bodies"] = bodies

    rivets = dict(sidecar.get("rivets", {}))
    if "rivets" in drawn:
        d = sc(drawn["rivets"]["diameter"])
        if "diameter" in rivets and abs(float(rivets["diameter"]) - d) > 1e-9:
            raise DesignError(f"{source}: [rivets] diameter {rivets['diameter']:g} differs from the drawn rivet "
                              f"circles ({d:g}); leave it out, the drawing sets it")
        rivets["diameter"] = d
        rivets.setdefault("head_diameter", 2.0 * d)
    if rivets:
        out["rivets"] = rivets

    hinges = [dict(h) for h in drawn["hinges"]]
    overrides = sidecar.get("hinges", [])
    if not isinstance(overrides, list):
        raise DesignError(f"{source}: [[hinges]] must be a list of tables")
    for i, o in enumerate(overrides):
        if not isinstance(o, dict):
            raise DesignError(f"{source}: hinge {i} must be a table")
        match = _match(hinges, o)
        if match is None:
            known = ", ".join(f"{h['bodies'][0]}/{h['bodies'][1]}" for h in hinges) or "none"
            what = f"bodies {o['bodies']}" if "bodies" in o else f"name {o.get('name')!r}"
            raise DesignError(f"{source}: hinge {i} ({what}) matches no hinge of the drawing (hinges: {known})")
        # The override's body order wins: it sets the default name (first-second) and the
        # direction of the hinge line.
        match.update(o)
    out["hinges"] = hinges
    return out


def _match(hinges: list[dict[str, Any]], override: dict[str, Any]) -> dict[str, Any] | None:
    pair = override.get("bodies")
    for h in hinges:
        if pair is not None and isinstance(pair, list) and sorted(pair) == sorted(h["bodies"]):
            return h
        if pair is None and "name" in override:
            default = f"{h['bodies'][0]}-{h['bodies'][1]}"
            if override["name"] in (h.get("name"), default):
                return h
    return None


def drawing_of(design, tol: Tolerance = TOL) -> Drawing:
    """The drawing of ``design`` (a :class:`laminate.Design`): the inverse of
    :func:`design_mapping`, what the FOLD export and the round-trip tests draw.

    The outline is the footprint's contours, body holes are contours inside it (round
    ones circles), every hinge line a hinge stroke with its sense and range, every
    body's name a text inside it, every rivet a rivet circle.
    """
    from laminate.design.lines import hinge_line
    from laminate.geometry import polygons, round_hole
    from laminate.manufacture.footprint import footprint_of

    outlines, footprint = footprint_of(design, tol)
    strokes: list[Stroke] = []
    for poly in polygons(footprint):
        for ring in (poly.exterior, *poly.interiors):
            strokes.append(Stroke(tuple(ring.coords[:-1]), "outline", True, where="outline"))
    circles: list[Round] = []
    texts: list[Text] = []
    for body in design.bodies:
        for hole in body.holes:
            c = round_hole(hole, tol)
            if c is not None:
                circles.append(Round(c.center, c.diameter, "outline", f"hole of {body.name}"))
            else:
                strokes.append(Stroke(tuple(hole.exterior.coords[:-1]), "outline", True, where=f"hole of {body.name}"))
        solid = Polygon(body.outline.exterior, [h.exterior for h in body.holes])
        p = solid.representative_point() if solid.is_valid else body.outline.representative_point()
        texts.append(Text(body.name, (p.x, p.y), f"name of {body.name}"))
        circles.extend(Round(r, design.rivets.diameter, "rivet", f"rivet of {body.name}") for r in body.rivets)
    for h in design.hinges:
        line = hinge_line(design, h, tol)
        strokes.append(Stroke(tuple(line.coords), "hinge", False, h.sense, round(math.degrees(h.range_rad), 9), h.name))
    return Drawing(tuple(strokes), tuple(circles), tuple(texts), design.name)


__all__ = [
    "DEFAULT_SNAP", "Drawing", "KINDS", "Round", "Stroke", "Text", "design_mapping", "drawing_of", "merge_sidecar",
    "snapped_segments",
]
