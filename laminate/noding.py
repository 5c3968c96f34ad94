"""Drawn segments made into one planar graph, robustly, whatever order the file lists them.

CAD programs round coordinates (Illustrator writes three decimals): a crease end lands
0.0003 mm beside a third crease, three creases that meet in one point cross in three
points a hair apart, two collinear lines overlap a little.  Read exactly, each leaves a
sliver face or a stub that no ``--snap`` cures.  :func:`snapped_segments` makes every
point closer than the snap one point, in rounds:

1. every end of a segment and every crossing of two segments (found by shapely's exact
   noding, :func:`shapely.union_all`) is a point; points chained within ``snap`` of one
   another are one cluster, represented by its smallest point (so exact input stays
   exact);
2. every segment's ends move to their representatives; an end no other segment shares
   that lies within ``snap`` of another segment lands on it (a crease drawn a hair short
   of, or past, the outline ends on it, and the outline stays straight); every segment is
   split at the representative of every point within ``snap`` of it (T-junctions,
   overlaps, crossings);
3. the pieces are noded again: a round ends the work when that finds no new crossing
   (at most :data:`ROUNDS` rounds; a last one splits at exact crossings only).

The spatial queries go through shapely's STRtree, so the work grows as n log n.

>>> from laminate.drawn import Drawing, Stroke
>>> a = Stroke(((0, 0), (10, 0), (10, 10), (0, 10)), "outline", closed=True)
>>> h = Stroke(((5, 0.0003), (5, 10)), "hinge")
>>> sorted(p for p, q, s in snapped_segments(Drawing((a, h), (), ()), 0.001) if s == 1)
[(5.0, 0.0)]
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.strtree import STRtree

from laminate.geometry import Point2, component_labels

if TYPE_CHECKING:
    from laminate.drawn import Drawing

#: Rounds of cluster-and-split before the last, exact, one.
ROUNDS = 4


def clusters(points: np.ndarray, snap: float) -> np.ndarray:
    """For every point, the index of its cluster's representative (points chained
    within ``snap`` of one another), the lexicographically smallest point of the cluster."""
    n = len(points)
    if n == 0:
        return np.arange(0)
    geoms = shapely.points(points)
    left, right = STRtree(geoms).query(geoms, predicate="dwithin", distance=snap)
    keep = left < right
    roots = np.array(component_labels(n, zip(left[keep].tolist(), right[keep].tolist())))
    # Representative: the smallest point (x, then y) of each cluster, so exact input stays exact.
    order = np.lexsort((points[:, 1], points[:, 0]))
    first = np.full(n, -1)
    seen = roots[order]
    _, at = np.unique(seen, return_index=True)
    first[seen[at]] = order[at]
    return first[roots]


def _segments(drawing: Drawing) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every stroke's segments: ends ``a``, ``b`` (n x 2) and the stroke index of each."""
    a, b, src = [], [], []
    for i, s in enumerate(drawing.strokes):
        pts = list(s.points)
        if s.closed and len(pts) > 2:
            pts.append(pts[0])
        a.extend(pts[:-1])
        b.extend(pts[1:])
        src.extend([i] * (len(pts) - 1))
    return (np.asarray(a, dtype=float).reshape(-1, 2), np.asarray(b, dtype=float).reshape(-1, 2),
            np.asarray(src, dtype=int))


def _crossings(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Points where the segments cross or touch that are not already an end of one."""
    if not len(a):
        return np.zeros((0, 2))
    noded = shapely.union_all(shapely.linestrings(np.stack([a, b], axis=1)))
    coords = np.unique(shapely.get_coordinates(noded), axis=0)
    ends = np.unique(np.vstack([a, b]), axis=0)
    known = {tuple(p) for p in ends.tolist()}
    new = [p for p in coords.tolist() if tuple(p) not in known]
    return np.asarray(new, dtype=float).reshape(-1, 2)


def _split(a: np.ndarray, b: np.ndarray, src: np.ndarray, points: np.ndarray, target: np.ndarray,
           near: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every segment split at ``target[k]`` for each ``points[k]`` within ``near`` of it
    (strictly between its ends, in order along it)."""
    n = len(a)
    if not n or not len(points):
        return a, b, src
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    li, pi = STRtree(shapely.points(points)).query(lines, predicate="dwithin", distance=near)
    if not len(li):
        return a, b, src
    d = b - a
    length2 = np.einsum("ij,ij->i", d, d)
    t_at = target[pi]
    # Where each target lies along its segment (0 at a, 1 at b); only strictly inside.
    t = np.einsum("ij,ij->i", t_at - a[li], d[li]) / np.where(length2[li] > 0, length2[li], 1.0)
    same = np.all(t_at == a[li], axis=1) | np.all(t_at == b[li], axis=1)
    ok = (t > 0) & (t < 1) & ~same & (length2[li] > 0)
    li, t, t_at = li[ok], t[ok], t_at[ok]
    if not len(li):
        return a, b, src
    order = np.lexsort((t, li))
    li, t_at = li[order], t_at[order]
    cuts: dict[int, list[np.ndarray]] = {}
    for i, p in zip(li.tolist(), t_at):
        cuts.setdefault(i, []).append(p)
    na, nb, ns = [], [], []
    for i in range(n):
        if i not in cuts:
            na.append(a[i])
            nb.append(b[i])
            ns.append(src[i])
            continue
        chain = [a[i], *cuts[i], b[i]]
        for u, v in zip(chain, chain[1:]):
            na.append(u)
            nb.append(v)
            ns.append(src[i])
    return np.asarray(na), np.asarray(nb), np.asarray(ns, dtype=int)


def _land(a: np.ndarray, b: np.ndarray, snap: float) -> tuple[np.ndarray, np.ndarray]:
    """Ends that no other segment shares, moved onto the nearest other segment within
    ``snap`` (the point of it nearest the end), unless that point is one of its ends."""
    n = len(a)
    if not n:
        return a, b
    pts = np.vstack([a, b])
    _, inverse, counts = np.unique(pts, axis=0, return_inverse=True, return_counts=True)
    dangling = np.flatnonzero(counts[inverse.reshape(-1)] == 1)
    if not len(dangling):
        return a, b
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    probe = shapely.points(pts[dangling])
    qi, si = STRtree(lines).query(probe, predicate="dwithin", distance=snap)
    other = si != dangling[qi] % n
    qi, si = qi[other], si[other]
    if not len(qi):
        return a, b
    dist = shapely.distance(probe[qi], lines[si])
    order = np.lexsort((dist, qi))
    qi, si = qi[order], si[order]
    first = np.concatenate([[True], qi[1:] != qi[:-1]])
    qi, si = qi[first], si[first]
    at = shapely.line_interpolate_point(lines[si], shapely.line_locate_point(lines[si], probe[qi]))
    q = shapely.get_coordinates(at)
    on_end = np.all(q == a[si], axis=1) | np.all(q == b[si], axis=1)
    a, b = a.copy(), b.copy()
    for k, p in zip(dangling[qi[~on_end]].tolist(), q[~on_end]):
        if k < n:
            a[k] = p
        else:
            b[k - n] = p
    return a, b


def _round(a: np.ndarray, b: np.ndarray, src: np.ndarray, extra: np.ndarray, snap: float,
           land: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One round: cluster ends and ``extra`` points, move ends (and land loose ones when
    ``land``), split at the clusters."""
    n = len(a)
    pts = np.vstack([a, b, extra])
    rep = pts[clusters(pts, snap)]
    a, b = rep[:n], rep[n:2 * n]
    keep = np.any(a != b, axis=1)
    a, b, src = a[keep], b[keep], src[keep]
    if land:
        a, b = _land(a, b, snap)
        pts = np.vstack([a, b, rep[2 * n:]])
        rep = pts
    return _split(a, b, src, pts, rep, snap)


def snapped_segments(drawing: Drawing, snap: float) -> list[tuple[Point2, Point2, int]]:
    """The drawing's segments ``(p, q, stroke index)`` as one planar graph: ends and
    crossings within ``snap`` of one another one point, every segment split where a
    point lies within ``snap`` of it, zero-length segments dropped, and duplicates
    dropped within a kind (a hinge drawn over a contour keeps both)."""
    a, b, src = _segments(drawing)
    extra = np.zeros((0, 2))
    for k in range(ROUNDS):
        a, b, src = _round(a, b, src, extra, snap, land=k == 0)
        extra = _crossings(a, b)
        if not len(extra):
            break
    else:
        # Crossings the rounds left (clusters that keep chaining): split at them exactly.
        a, b, src = _split(a, b, src, extra, extra, 1e-9 * max(1.0, float(np.abs(extra).max())))
    out: list[tuple[Point2, Point2, int]] = []
    seen: set[tuple[Point2, Point2, bool]] = set()
    strokes = drawing.strokes
    for (ax, ay), (bx, by), s in zip(a.tolist(), b.tolist(), src.tolist()):
        u, v = (ax, ay), (bx, by)
        if u == v:
            continue
        key = ((u, v) if u <= v else (v, u)) + (strokes[s].kind == "hinge",)
        if key in seen:
            continue
        seen.add(key)
        out.append((u, v, s))
    return out


__all__ = ["ROUNDS", "clusters", "snapped_segments"]
