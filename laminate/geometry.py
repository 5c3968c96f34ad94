"""Small pure helpers over shapely: circles, strips, reflections, clean rings.

>>> from shapely.geometry import LineString
>>> strip = hinge_strip(LineString([(0, 0), (10, 0)]), 2.0)
>>> round(strip.area, 9)
20.0
>>> reflect_point((1.0, 2.0), LineString([(0, 0), (10, 0)]))
(1.0, -2.0)
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
import shapely.errors
from shapely.geometry import LinearRing, LineString, MultiPolygon, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.strtree import STRtree

from laminate.tolerance import TOL, Tolerance

Point2 = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Circle:
    """A round hole: centre (mm) and diameter (mm)."""

    center: Point2
    diameter: float

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    def polygon(self, tol: Tolerance = TOL) -> Polygon:
        """The circle as a polygon whose chord error is under ``tol.chord``: the
        vertices shapely's ``buffer`` would give, made directly (several times faster)."""
        if self.radius <= 0:
            return Point(self.center).buffer(self.radius)
        return circle_polygons([self], tol)[0]

    def offset(self, distance: float) -> "Circle":
        """The circle grown (or shrunk, for negative ``distance``) radially."""
        return Circle(self.center, self.diameter + 2.0 * distance)


def shape_from_corner(points: np.ndarray, tol: Tolerance = TOL) -> tuple[np.ndarray, bytes]:
    """The corner of ``points``' box (n, d: any dimension) and the points measured from it
    in steps of ``tol.merge``, as bytes: equal bytes are one shape up to a translation
    (a tessellation's copies of a panel differ in their last bits).

    >>> a = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> shape_from_corner(a)[1] == shape_from_corner(a + [17.25, -3.0 + 1e-12])[1]
    True
    """
    lo = points.min(axis=0) if len(points) else np.zeros(points.shape[1] if points.ndim == 2 else 0)
    return lo, np.round((points - lo) / tol.merge).astype(np.int64).tobytes()


@functools.lru_cache(maxsize=256)
def _unit_circle(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Cosines and sines of ``n`` steps clockwise from +x (closed), the quadrant
    points exact, as shapely's ``buffer`` gives them (a hinge line through them
    meets a vertex).  Read-only: shared by every circle of ``n`` segments."""
    t = np.linspace(0.0, -2.0 * math.pi, n + 1)
    t[-1] = 0.0
    c, s = np.cos(t), np.sin(t)
    q = n // 4
    c[[q, 2 * q, 3 * q]], s[[q, 2 * q, 3 * q]] = (0.0, -1.0, 0.0), (-1.0, 0.0, 1.0)
    c.flags.writeable = s.flags.writeable = False
    return c, s


def circle_polygons(circles: Sequence[Circle], tol: Tolerance = TOL) -> list[Polygon]:
    """:meth:`Circle.polygon` of many circles (positive radius), made in one go per
    segment count: the same vertices, bit for bit, without a numpy round per circle."""
    out: list[Polygon | None] = [None] * len(circles)
    groups: dict[int, list[int]] = {}
    for k, circle in enumerate(circles):
        groups.setdefault(4 * tol.quad_segs(circle.radius), []).append(k)
    for n, ks in groups.items():
        c, s = _unit_circle(n)
        centers = np.asarray([circles[k].center for k in ks], dtype=float)
        radii = np.asarray([circles[k].radius for k in ks], dtype=float)[:, None]
        xy = np.stack([centers[:, :1] + radii * c, centers[:, 1:] + radii * s], axis=2)
        for k, poly in zip(ks, shapely.polygons(xy)):
            out[k] = poly
    return out  # type: ignore[return-value]


def crossing_circle_polygons(circles: Sequence[Circle], tol: Tolerance = TOL) -> list[Polygon]:
    """:func:`circle_polygons` of ``circles``, each with a vertex added wherever it crosses
    another of them: the same two points, bit for bit, in both polygons.

    A circle's polygon is inscribed in it, short of its rim by up to ``tol.chord`` between
    vertices whose directions are fixed in the sheet's frame.  Two circles overlapping by
    less than that gave polygons that met or not as the design happened to be turned: one
    cut-out or two for the same design.  With the crossing points on both, two circles
    that overlap by more than ``tol.merge`` give polygons that share at least the chord
    between those points, so they are one cut-out wherever the design lies, as the exact
    circles are.  Each polygon still lies in its circle and contains the circle's own
    :meth:`Circle.polygon` (a lone hole cut as a CIRCLE removes no less than its polygon
    did).  Circles within ``tol.merge`` of touching, and nested ones, gain no vertex.

    >>> a, b = crossing_circle_polygons([Circle((0.0, 0.0), 4.0), Circle((3.996, 0.0), 4.0)])
    >>> a.union(b).geom_type, len(a.exterior.coords) - len(Circle((0.0, 0.0), 4.0).polygon().exterior.coords)
    ('Polygon', 2)
    """
    polys = circle_polygons(circles, tol)
    if len(circles) < 2:
        return polys
    xy = np.asarray([c.center for c in circles], dtype=float)
    r = np.asarray([c.radius for c in circles], dtype=float)
    boxes = shapely.box(xy[:, 0] - r, xy[:, 1] - r, xy[:, 0] + r, xy[:, 1] + r)
    i, j = STRtree(boxes).query(boxes, predicate="intersects")
    i, j = i[i < j], j[i < j]
    d = np.hypot(xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1])
    crossing = (d < r[i] + r[j] - tol.merge) & (d > np.abs(r[i] - r[j]) + tol.merge)
    if not crossing.any():
        return polys
    # Each pair in the order of its circles' values, not of their places in ``circles``: the
    # same two circles give the same points bit for bit in any list that holds them.
    pairs = [(p, q) if (circles[p].center, circles[p].radius) <= (circles[q].center, circles[q].radius) else (q, p)
             for p, q in zip(i[crossing].tolist(), j[crossing].tolist())]
    i, j = np.asarray(pairs, dtype=int).T
    d = d[crossing]
    # The two crossing points of each pair: along the line of centres a distance ``a``
    # from circle i's centre, then ``h`` either side of it.
    u = (xy[j] - xy[i]) / d[:, None]
    a = (d * d + r[i] * r[i] - r[j] * r[j]) / (2.0 * d)
    h = np.sqrt(np.maximum(r[i] * r[i] - a * a, 0.0))
    base = xy[i] + a[:, None] * u
    side = np.stack([-u[:, 1], u[:, 0]], axis=1) * h[:, None]
    points: dict[int, list[np.ndarray]] = {}
    for k, (ik, jk) in enumerate(zip(i.tolist(), j.tolist())):
        pair = np.stack([base[k] + side[k], base[k] - side[k]])
        points.setdefault(ik, []).append(pair)
        points.setdefault(jk, []).append(pair)
    out = list(polys)
    for k, extra in points.items():
        out[k] = _with_rim_points(polys[k], circles[k], np.concatenate(extra))
    return out


def _with_rim_points(poly: Polygon, circle: Circle, extra: np.ndarray) -> Polygon:
    """``poly`` (a :func:`circle_polygons` polygon: ``n`` vertices clockwise from +x)
    with the points ``extra`` of its circle's rim inserted in their places along it."""
    ring = shapely.get_coordinates(poly.exterior)[:-1]
    n = len(ring)
    # Where each point falls along the ring: vertex k is at k, a point between k and k + 1.
    at = (-np.arctan2(extra[:, 1] - circle.center[1], extra[:, 0] - circle.center[0]) % (2.0 * math.pi)) \
        * (n / (2.0 * math.pi))
    order = np.argsort(np.concatenate([np.arange(n, dtype=float), at]), kind="stable")
    xy = np.concatenate([ring, extra])[order]
    return Polygon(np.concatenate([xy, xy[:1]]))


@dataclass(frozen=True, slots=True)
class Ring:
    """A closed cut contour: vertices in order, the first not repeated at the end."""

    points: tuple[Point2, ...]

    @property
    def length(self) -> float:
        p = np.asarray(self.points + self.points[:1])
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


@dataclass(frozen=True, slots=True)
class Polyline:
    """An open cut path (a slit): vertices in order, the ends not joined."""

    points: tuple[Point2, ...]

    @property
    def length(self) -> float:
        p = np.asarray(self.points)
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


def polygons(geom: BaseGeometry) -> list[Polygon]:
    """The polygons of ``geom`` (a Polygon, MultiPolygon or collection), empty ones dropped."""
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        # The parts in one array call (``geom.geoms`` makes them one Python round trip each).
        parts = shapely.get_parts(geom)
        return parts[~shapely.is_empty(parts)].tolist()
    return [g for part in getattr(geom, "geoms", []) for g in polygons(part)]


def drop_slivers(geom: BaseGeometry, tol: Tolerance = TOL) -> BaseGeometry:
    """``geom`` without the polygons (and polygon holes) whose area is below ``tol.area``:
    the needles rounding leaves where cut edges meet at a point.

    >>> from shapely.geometry import box
    >>> drop_slivers(box(0, 0, 1, 1).union(box(2, 0, 2 + 1e-9, 1))).area
    1.0
    """
    parts = polygons(geom)
    if not parts:
        return Polygon()
    arr = np.asarray(parts, dtype=object)
    # Areas and hole counts for all polygons at once; only polygons with holes are walked.
    areas = shapely.area(arr)
    counts = shapely.get_num_interior_rings(arr)
    keep = []
    for poly, area, count in zip(parts, areas.tolist(), counts.tolist()):
        if area <= tol.area:
            continue
        if count:
            rings = shapely.get_interior_ring(poly, np.arange(count))
            big = shapely.area(shapely.polygons(rings)) > tol.area
            if not big.all():
                poly = Polygon(poly.exterior, list(rings[big]))
        keep.append(poly)
    if len(keep) == 1:
        return keep[0]
    return shapely.multipolygons(keep) if keep else Polygon()


def split_needles(geom: BaseGeometry, tol: Tolerance = TOL) -> BaseGeometry:
    """``geom`` with every polygon that a needle joins split into the pieces it joins.

    Where an overlay's edge runs along another's to the last bits (a hinge strip's end
    along a body's side where the other body goes on past the hinge line), the
    difference can keep a needle of 1e-16 mm between them that joins two pieces into
    one polygon: two links' rigid material came out as one piece, and an island so
    joined would be taken for held.  Such a polygon's minimum clearance is below
    ``tol.merge``; snap-rounding it to a grid a thousandth of that (vertices move by
    less than 1e-9 mm) collapses the needle.  A polygon that this leaves in one
    piece, and every other polygon, is returned as it was.

    >>> from shapely.geometry import Polygon
    >>> joined = Polygon([(0, 0), (1, 0), (1, 0.5), (2, 0.5), (2, 0), (3, 0), (3, 1), (2, 1),
    ...                   (2, 0.5 + 1e-15), (1, 0.5 + 1e-15), (1, 1), (0, 1)])
    >>> [round(p.area, 6) for p in polygons(split_needles(joined))]
    [1.0, 1.0]
    """
    parts = polygons(geom)
    if not parts:
        return geom
    # A needle is in an exterior, or between it and a hole (a gap that should reach the
    # outline at both ends came out a hole of the two pieces joined around it).  The
    # exteriors' clearance and the holes' distance to them, not the whole polygons'
    # clearance: the rivet holes' many vertices would make that the costliest step of
    # a long chain's build.
    arr = np.asarray(parts, dtype=object)
    exteriors = shapely.get_exterior_ring(arr)
    thin = shapely.minimum_clearance(shapely.polygons(exteriors)) < tol.merge
    rings, owner = shapely.get_rings(arr, return_index=True)
    inner = np.ones(len(rings), dtype=bool)
    inner[np.searchsorted(owner, np.arange(len(arr)))] = False  # each polygon's first ring is its exterior
    if inner.any():
        shapely.prepare(exteriors)
        near = shapely.dwithin(exteriors[owner[inner]], rings[inner], tol.merge)
        thin[owner[inner][near]] = True
        shapely.destroy_prepared(exteriors)
    thin = np.flatnonzero(thin)
    pieces: dict[int, list[Polygon]] = {}
    for k in thin.tolist():
        try:
            snapped = shapely.set_precision(parts[k], 1e-3 * tol.merge)
        except shapely.errors.GEOSException:
            continue
        split = [q for q in polygons(snapped) if q.area > tol.area]
        if len(split) > 1:
            pieces[k] = split
    if not pieces:
        return geom
    out = [q for k, p in enumerate(parts) for q in pieces.get(k, [p])]
    return shapely.multipolygons(out)


def held_by(pieces: Sequence[BaseGeometry], web: BaseGeometry, tol: Tolerance = TOL) -> np.ndarray:
    """Which of ``pieces`` reach ``web`` (the footprint's outline), within ``tol.merge``.

    A piece's edge along the outline is made by an overlay and can lie a few bits
    inside it, where an exact ``intersects`` says no (a link of a rotated chain was
    taken for an island and given a bridge and a relief it did not need).

    >>> from shapely.geometry import box
    >>> held_by([box(0, 1e-15, 1, 1), box(0, 2, 1, 3)], box(0, 0, 5, 5).exterior.intersection(box(-1, -1, 6, 0.5)))
    array([ True, False])
    """
    return shapely.dwithin(np.asarray(pieces, dtype=object), web, tol.merge)


def hinge_strip(line: LineString, gap: float) -> Polygon:
    """The rectangle of width ``gap`` centred on the straight segment ``line``."""
    return line.buffer(0.5 * gap, cap_style="flat", join_style="mitre")


def rects_along(v: np.ndarray, u: np.ndarray, a0: np.ndarray, a1: np.ndarray, c0: np.ndarray,
                c1: np.ndarray) -> np.ndarray:
    """Rectangles in line frames, made in one go: for each row, along ``[a0, a1]`` on the
    unit vector ``u`` from the point ``v``, across ``[c0, c1]`` on ``u``'s left normal.

    >>> import numpy as np
    >>> r = rects_along(np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([0.0]), np.array([10.0]),
    ...                 np.array([-1.0]), np.array([1.0]))
    >>> float(r[0].area)
    20.0
    """
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)
    corners = [v + a[:, None] * u + c[:, None] * n for a, c in ((a0, c0), (a1, c0), (a1, c1), (a0, c1), (a0, c0))]
    return shapely.polygons(np.stack(corners, axis=1))


def line_ends(lines: Sequence[LineString]) -> tuple[np.ndarray, np.ndarray]:
    """The first and the last vertex of each of ``lines`` (non-empty), as two ``(n, 2)``
    arrays read in one call (``line.coords[0]`` costs a shapely round trip a line).

    >>> a, b = line_ends([LineString([(0, 0), (1, 0), (2, 5)])])
    >>> a.tolist(), b.tolist()
    ([[0.0, 0.0]], [[2.0, 5.0]])
    """
    coords, owner = shapely.get_coordinates(np.asarray(lines, dtype=object), return_index=True)
    k = np.arange(len(lines))
    return coords[np.searchsorted(owner, k)], coords[np.searchsorted(owner, k, side="right") - 1]


def reflect_point(p: Point2, line: LineString) -> Point2:
    """Mirror image of ``p`` across the infinite line through ``line``'s ends."""
    (x0, y0), (x1, y1) = line.coords[0], line.coords[-1]
    dx, dy = x1 - x0, y1 - y0
    t = ((p[0] - x0) * dx + (p[1] - y0) * dy) / (dx * dx + dy * dy)
    fx, fy = x0 + t * dx, y0 + t * dy
    return (2.0 * fx - p[0], 2.0 * fy - p[1])


def distance_to_line(p: Point2, line: LineString) -> float:
    """Distance from ``p`` to the infinite line through ``line``'s ends."""
    return distance_to_line_through(p, line.coords[0], line.coords[-1])


def distance_to_line_through(p: Sequence[float], a: Sequence[float], b: Sequence[float]) -> float:
    """Distance from ``p`` to the infinite line through the points ``a`` and ``b``."""
    (x0, y0), (x1, y1) = a, b
    return abs((x1 - x0) * (p[1] - y0) - (y1 - y0) * (p[0] - x0)) / math.hypot(x1 - x0, y1 - y0)


def clean_ring(coords: Sequence[Sequence[float]], tol: Tolerance = TOL) -> tuple[Point2, ...]:
    """Vertices of a closed ring without the closing repeat, duplicate points or
    collinear middle points, so no zero-length or overlapping segment remains."""
    if isinstance(coords, np.ndarray):
        pts = list(map(tuple, coords[:, :2].tolist()))
    else:
        pts = [(float(x), float(y)) for x, y, *_ in coords]
    if len(pts) > 1 and math.dist(pts[0], pts[-1]) <= tol.merge:
        pts.pop()
    out: list[Point2] = []
    for p in pts:
        if not out or math.dist(out[-1], p) > tol.merge:
            out.append(p)
    if len(out) > 1 and math.dist(out[0], out[-1]) <= tol.merge:
        out.pop()
    # One pass with a stack (linear in the ring's size): drop a point while it is
    # collinear with its neighbours; then the same at the seam where the ring closes.
    def flat(a: Point2, b: Point2, c: Point2) -> bool:
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        return abs(cross) <= tol.merge * max(math.dist(a, c), tol.merge)

    stack: list[Point2] = []
    for p in out:
        while len(stack) >= 2 and flat(stack[-2], stack[-1], p):
            stack.pop()
        stack.append(p)
    ring = deque(stack)
    while len(ring) > 3:
        if flat(ring[-2], ring[-1], ring[0]):
            ring.pop()
        elif flat(ring[-1], ring[0], ring[1]):
            ring.popleft()
        else:
            break
    out = list(ring)
    return tuple(out)


def rings_of(geom: BaseGeometry, tol: Tolerance = TOL) -> list[Ring]:
    """Every exterior and interior ring of the polygons in ``geom`` as clean :class:`Ring`."""
    out: list[Ring] = []
    for poly in polygons(geom):
        for ring in (poly.exterior, *poly.interiors):
            pts = clean_ring(shapely.get_coordinates(ring), tol)
            if len(pts) >= 3:
                out.append(Ring(pts))
    return out


def shared_edge(a: Polygon, b: Polygon, tol: Tolerance = TOL) -> BaseGeometry:
    """The part of the two outlines' boundaries that they share (lines; points dropped)."""
    # Snap both ways: a's segments take b's nearby vertices (T-junctions), then b
    # takes a's, so edges that coincide up to rounding intersect as lines.
    snap = tol.merge * 10
    a2 = shapely.snap(a.exterior, b.exterior, snap)
    b2 = shapely.snap(b.exterior, a2, snap)
    common = a2.intersection(b2)
    lines = [g for g in getattr(common, "geoms", [common]) if isinstance(g, LineString) and g.length > tol.merge]
    if not lines:
        return LineString()
    return shapely.line_merge(shapely.union_all(lines))


def shared_edges(a: Sequence[Polygon], b: Sequence[Polygon], tol: Tolerance = TOL) -> list[BaseGeometry]:
    """:func:`shared_edge` of each pair ``(a[i], b[i])``, the snapping and overlay done
    for all pairs at once."""
    if not a:
        return []
    snap = tol.merge * 10
    ea = shapely.get_exterior_ring(np.asarray(a, dtype=object))
    eb = shapely.get_exterior_ring(np.asarray(b, dtype=object))
    a2 = shapely.snap(ea, eb, snap)
    b2 = shapely.snap(eb, a2, snap)
    out: list[BaseGeometry] = []
    for common in shapely.intersection(a2, b2):
        lines = [g for g in getattr(common, "geoms", [common]) if isinstance(g, LineString) and g.length > tol.merge]
        if not lines:
            out.append(LineString())
        elif len(lines) == 1:
            out.append(lines[0])
        else:
            out.append(shapely.line_merge(shapely.union_all(lines)))
    return out


def union_rows(groups: Sequence[Sequence[BaseGeometry]]) -> list[BaseGeometry]:
    """``[shapely.union_all(g) for g in groups]``, with one call per group size:
    ``union_all`` along an axis runs the same GEOS union per row as a call per group
    would (the same result, bit for bit) without a Python round trip per group.

    >>> from shapely.geometry import box
    >>> [g.area for g in union_rows([[box(0, 0, 2, 2), box(1, 1, 3, 3)], [box(0, 0, 1, 1)]])]
    [7.0, 1.0]
    """
    out: list[BaseGeometry] = [Polygon()] * len(groups)
    by_size: dict[int, list[int]] = {}
    for k, g in enumerate(groups):
        by_size.setdefault(len(g), []).append(k)
    for size, ks in by_size.items():
        rows = np.empty((len(ks), size), dtype=object)
        for r, k in enumerate(ks):
            rows[r, :] = list(groups[k])
        for k, g in zip(ks, shapely.union_all(rows, axis=1)):
            out[k] = g
    return out


def component_labels(n: int, pairs: Iterable[tuple[int, int]]) -> list[int]:
    """For each of ``n`` items, the smallest index of its connected component, the
    items joined by ``pairs`` (and through them, transitively): union-find with path halving.

    >>> component_labels(5, [(1, 3), (3, 4)])
    [0, 1, 2, 1, 1]
    """
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in pairs:
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    return [find(i) for i in range(n)]


def union(geoms: Iterable[BaseGeometry],
          memo: dict[tuple[int, ...], tuple[list[BaseGeometry], BaseGeometry]] | None = None) -> BaseGeometry:
    """Union of many polygonal geometries (empty input gives an empty polygon).

    Only the groups of mutually overlapping inputs go through an overlay; the
    many disjoint ones (rivet and clearance holes) are collected as they are,
    which keeps a build near-linear in the number of features.  ``memo`` keeps
    each overlapping group's union by its members (the same objects in the same
    order), for calls that share groups (a build's layers share their holes).

    >>> from shapely.geometry import box
    >>> union([box(0, 0, 2, 2), box(1, 1, 3, 3), box(5, 5, 6, 6)]).area
    8.0
    """
    geoms = [g for g in geoms if not g.is_empty]
    if len(geoms) < 2:
        return geoms[0] if geoms else Polygon()
    tree = STRtree(geoms)
    left, right = tree.query(geoms, predicate="intersects")
    groups: dict[int, list[BaseGeometry]] = {}
    for label, g in zip(component_labels(len(geoms), zip(left.tolist(), right.tolist())), geoms):
        groups.setdefault(label, []).append(g)
    members_of = list(groups.values())
    several = [k for k, members in enumerate(members_of) if len(members) > 1]
    merged: list[BaseGeometry] = [members[0] for members in members_of]
    if memo is not None:
        hits = {k: memo.get(tuple(map(id, members_of[k]))) for k in several}
        for k, hit in hits.items():
            if hit is not None:
                merged[k] = hit[1]
        several = [k for k in several if hits[k] is None]
    for k, g in zip(several, union_rows([members_of[k] for k in several])):
        merged[k] = g
        if memo is not None:  # the members are kept too, so their ids stay theirs
            memo[tuple(map(id, members_of[k]))] = (members_of[k], g)
    parts: list[Polygon] = []
    for g in merged:
        parts.extend(polygons(g))
    if len(parts) == 1:
        return parts[0]
    return shapely.multipolygons(parts)


def round_hole(poly: Polygon, tol: Tolerance = TOL) -> Circle | None:
    """The :class:`Circle` whose polygon ``poly`` is (a round hole drawn as a circle,
    or read back from one), else ``None``.

    >>> round_hole(Circle((3.0, 4.0), 2.0).polygon()).diameter
    2.0
    >>> round_hole(Polygon([(0, 0), (1, 0), (1, 1), (0, 1)])) is None
    True
    """
    pts = np.asarray(poly.exterior.coords[:-1], dtype=float)
    if len(pts) < 16 or poly.interiors:
        return None
    c = pts.mean(axis=0)
    r = np.hypot(*(pts - c).T)
    if float(np.ptp(r)) > 1e-9 * max(1.0, float(r.mean())):
        return None
    circle = Circle((float(c[0]), float(c[1])), round(2.0 * float(r.mean()), 9))
    same = circle.polygon(tol)
    if len(same.exterior.coords) != len(poly.exterior.coords):
        return None
    return circle if same.normalize().equals_exact(poly.normalize(), 1e-7) else None


def as_ring_polygon(points: Sequence[Sequence[float]]) -> Polygon:
    """A polygon from a list of ``[x, y]`` points (either winding), oriented counter-clockwise."""
    return shapely.geometry.polygon.orient(Polygon([(float(x), float(y)) for x, y in points]), 1.0)


def as_ring_polygons(rings: Sequence[Sequence[Sequence[float]]]) -> list[Polygon]:
    """:func:`as_ring_polygon` of many point lists (at least 3 points each), made in
    array calls, one per point count: the same polygons, vertex for vertex.

    >>> [p.area for p in as_ring_polygons([[(0, 0), (0, 1), (1, 0)], [(0, 0), (2, 0), (2, 2), (0, 2)]])]
    [0.5, 4.0]
    """
    out: list[Polygon | None] = [None] * len(rings)
    by_count: dict[int, list[int]] = {}
    for k, pts in enumerate(rings):
        by_count.setdefault(len(pts), []).append(k)
    for ks in by_count.values():
        xy = np.asarray([rings[k] for k in ks], dtype=float)  # (polygons, points, 2)
        for k, poly in zip(ks, shapely.orient_polygons(shapely.polygons(xy)).tolist()):
            out[k] = poly
    return out  # type: ignore[return-value]


__all__ = [
    "Circle",
    "LinearRing",
    "Polyline",
    "Point2",
    "Ring",
    "as_ring_polygon",
    "as_ring_polygons",
    "circle_polygons",
    "clean_ring",
    "component_labels",
    "crossing_circle_polygons",
    "distance_to_line",
    "distance_to_line_through",
    "drop_slivers",
    "hinge_strip",
    "line_ends",
    "polygons",
    "rects_along",
    "reflect_point",
    "round_hole",
    "shape_from_corner",
    "rings_of",
    "shared_edge",
    "shared_edges",
    "split_needles",
    "union",
    "union_rows",
]
