"""Closed contours and open cuts of a drawing's planar graph: which strokes close, the
material they bound (the even-odd rule), and the slits (open cuts) each body holds.

Every step that pairs things (circles inside circles, open ends to open ends, points to
the rings around them, slits to bodies) goes through a spatial index (shapely's STRtree,
its nearest-neighbour query for open ends), so a drawing of 30 000 circles or 20 000 open
segments costs n log n, not n x n.

>>> inside = material_test([Polygon([(0, 0), (10, 0), (10, 10), (0, 10)]), Polygon([(4, 4), (6, 4), (6, 6)])])
>>> inside(np.array([[2, 2], [5, 4.5], [15, 5]])).tolist()
[True, False, False]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.strtree import STRtree

from laminate.errors import DesignError
from laminate.geometry import Point2, component_labels

if TYPE_CHECKING:
    from laminate.drawn import Round, Stroke


def _p(p: Sequence[float]) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def _snap_hint(width: float) -> str:
    """A ``--snap`` value just above ``width``, in two significant figures."""
    if width <= 0:
        return "0.001"
    e = math.floor(math.log10(width)) - 1
    return f"{math.ceil(width * 1.05 / 10**e) * 10**e:.{max(0, -e)}f}"


Segment = tuple[Point2, Point2, int]


def _degrees(segs: Sequence[Segment]) -> dict[Point2, int]:
    deg: dict[Point2, int] = {}
    for p, q, _ in segs:
        deg[p] = deg.get(p, 0) + 1
        deg[q] = deg.get(q, 0) + 1
    return deg


def _components(segs: Sequence[Segment]) -> list[list[int]]:
    """The indices of ``segs`` grouped by connected component (shared ends)."""
    first: dict[Point2, int] = {}
    joins = [(i, first.setdefault(v, i)) for i, (p, q, _) in enumerate(segs) for v in (p, q)]
    groups: dict[int, list[int]] = {}
    for i, label in enumerate(component_labels(len(segs), joins)):
        groups.setdefault(label, []).append(i)
    return list(groups.values())


def _open_outline_error(source: str, ends: list[tuple[Point2, str]], snap: float, size: float,
                        others: np.ndarray) -> DesignError:
    """The open outline: the widest of the gaps between each open end and the end
    nearest it (a spatial index, not every pair), and a snap that closes every one,
    unless that snap would be no rounding but a change of the drawing (over 1% of its size)."""
    if len(ends) < 2:
        (p, where), = ends
        near = float(shapely.distance(shapely.points(np.asarray(p)), shapely.points(others)).min()) \
            if len(others) else 0.0
        fix = f"; --snap {_snap_hint(near)} would join it" if 0 < near <= 0.01 * size else ""
        return DesignError(f"{source}: the outline does not close: an open end at {_p(p)} ({where}{fix})")
    # Each end's nearest other end by shapely's STRtree (scipy is no base dependency); ``exclusive``
    # leaves out the end itself (two open ends at one point would have been joined by the noding).
    pts = shapely.points(np.asarray([p for p, _ in ends], dtype=float))
    (src, j), d = STRtree(pts).query_nearest(pts, exclusive=True, all_matches=False, return_distance=True)
    k = int(np.argmax(d))
    w, (a, where), (b, _) = float(d[k]), ends[int(src[k])], ends[int(j[k])]
    what = (f"a gap of {w:.4g} mm between {_p(a)} and {_p(b)}" if len(ends) == 2 else
            f"{len(ends)} open ends, the widest gap {w:.4g} mm between {_p(a)} and {_p(b)}")
    if w > 0.01 * size:
        return DesignError(f"{source}: the outline does not close: {what}, at the end of a {where} (--snap {snap:g}; a "
                           f"gap that wide is no rounding error: close the outline there, or say what those strokes "
                           f"are in the sidecar's [drawing_styles])")
    closes = "would close it" if len(ends) == 2 else "would close every gap"
    return DesignError(f"{source}: the outline does not close: {what} (--snap {snap:g}; --snap {_snap_hint(w)} "
                       f"{closes})")


def material_test(rings: list[Polygon]):
    """A function telling, for an array of points, which lie inside an odd number of
    ``rings`` (the exteriors of the faces the closed contours bound): a contour inside
    another is a hole, two that touch are two parts, as a laser cuts them.  The rings a
    point may lie in come from a spatial index, not every pair."""
    tree = STRtree(rings) if rings else None

    def inside(points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if tree is None or len(points) == 0:
            return np.zeros(len(points), dtype=bool)
        idx, _ = tree.query(shapely.points(points), predicate="within")
        return np.bincount(idx, minlength=len(points)) % 2 == 1

    return inside


def faces_of(lines: list[LineString]) -> tuple[list[Polygon], Any]:
    noded = shapely.union_all(lines)
    return list(shapely.get_parts(shapely.polygonize([noded]))), noded


def contours(src: str, boundary: list[Segment], strokes: Sequence[Stroke],
              snap: float) -> tuple[list[Segment], list[list[Segment]]]:
    """The contour segments that close (bound faces) and the open chains of cut
    strokes (slits).  An open outline or hole stroke is an error naming its gaps."""
    lines = shapely.linestrings(np.asarray([[p, q] for p, q, _ in boundary], dtype=float).reshape(-1, 2, 2))
    _, cut_edges, dangles, _ = shapely.polygonize_full(lines)
    parts = np.concatenate([shapely.get_parts(cut_edges), shapely.get_parts(dangles)])
    xy, at = shapely.get_coordinates(parts, return_index=True)
    loose: set[frozenset] = set()
    for k, pts in enumerate(np.split(xy, np.flatnonzero(np.diff(at)) + 1) if len(at) else []):
        loose.add(frozenset(map(tuple, pts.tolist())))
    if not loose:
        return boundary, []
    closed = [s for s in boundary if frozenset((s[0], s[1])) not in loose]
    open_ = [s for s in boundary if frozenset((s[0], s[1])) in loose]
    deg = _degrees(boundary)
    gaps: dict[Point2, str] = {}
    chains: list[list[Segment]] = []
    for comp in _components(open_):
        segs = [open_[i] for i in comp]
        free = {v: strokes[s].where or strokes[s].kind for p, q, s in segs for v in (p, q) if deg[v] == 1}
        if free and any(strokes[s].kind != "cut" for _, _, s in segs):
            gaps.update(free)  # an outline or a hole left open
        else:
            chains.append(segs)  # a cut stroke left open, or a cut between two contours: a slit
    if gaps:
        xy = np.asarray([v for p, q, _ in boundary for v in (p, q)], dtype=float)
        size = float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))
        end = next(iter(gaps))
        others = np.asarray([v for v in deg if v != end], dtype=float).reshape(-1, 2)
        raise _open_outline_error(src, sorted(gaps.items()), snap, size, others)
    return closed, chains


def circle_depths(circles: list[Round], inside) -> np.ndarray:
    """For every circle, how many contours enclose its centre: drawn rings, and other
    circles containing it (paired through a spatial index, not every pair)."""
    centers = np.asarray([c.center for c in circles], dtype=float).reshape(-1, 2)
    depth = inside(centers).astype(int)
    if len(circles) > 1:
        r = np.asarray([0.5 * c.diameter for c in circles])
        boxes = shapely.box(centers[:, 0] - r, centers[:, 1] - r, centers[:, 0] + r, centers[:, 1] + r)
        i, j = STRtree(boxes).query(boxes, predicate="within")
        keep = i != j
        i, j = i[keep], j[keep]
        dist = np.hypot(*(centers[i] - centers[j]).T)
        inner = dist + r[i] < r[j]
        depth = depth + np.bincount(i[inner], minlength=len(circles))
    return depth


def slits_of(src: str, chains: list[list[Segment]], bodies: list[Polygon], body_tree: STRtree,
           eps: float = 1e-7) -> list[list[list[list[float]]]]:
    """Each body's slits: the cut chains, split where they cross from one body into
    another, as polylines ``[[x, y], ...]``.  A cut outside every body is an error."""
    out: list[list[list[list[float]]]] = [[] for _ in bodies]
    for chain in chains:
        lines = [LineString([p, q]) for p, q, _ in chain]
        mids = shapely.line_interpolate_point(np.asarray(lines, dtype=object), 0.5, normalized=True)
        mi, bi = body_tree.query(mids, predicate="dwithin", distance=eps)
        owners: dict[int, set[int]] = {}
        for m, b in zip(mi.tolist(), bi.tolist()):
            owners.setdefault(m, set()).add(b)
        for m in range(len(lines)):
            if len(owners.get(m, ())) != 1:
                c = shapely.get_coordinates(shapely.line_merge(shapely.union_all(lines)))
                at = f"from {_p(c[0])} to {_p(c[-1])}"
                if m not in owners:
                    raise DesignError(f"{src}: the cut line {at} lies outside the outline near {_p(mids[m].coords[0])}")
                raise DesignError(f"{src}: the cut line {at} parts two faces that no crease joins there (near "
                                  f"{_p(mids[m].coords[0])}); bodies parted by a cut need a gap: draw the cut as a "
                                  f"thin closed hole, or a crease")
        owner = {m: next(iter(o)) for m, o in owners.items()}
        by_body: dict[int, list[LineString]] = {}
        for m, b in sorted(owner.items()):
            by_body.setdefault(b, []).append(lines[m])
        for b, parts in by_body.items():
            merged = shapely.line_merge(shapely.union_all(parts))
            for g in shapely.get_parts(merged):
                out[b].append([[float(x), float(y)] for x, y in g.coords])
    return out


__all__ = ["circle_depths", "contours", "faces_of", "material_test", "slits_of"]
