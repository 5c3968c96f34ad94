"""Hinge strips: the gap a hinge cuts from the rigid and adhesive layers.

A simple hinge's gap is a strip along its line, clipped to its two bodies and continued
past an end where both bodies go on; a castellated hinge's differs below and above the
flexible mid-plane (:func:`laminate.hinges.castellated_cutout`).  :class:`GapRegions`
makes each once for all the first passes of a build.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from laminate.design.values import Design
from laminate.geometry import line_ends, polygons, rects_along, union_rows
from laminate.manufacture.values import HingeReport
from laminate.tolerance import Tolerance


@dataclass(frozen=True, slots=True, eq=False)
class GapRegions:
    """Every hinge's gap region on each side of the flexible mid-plane, made on first use
    (see :func:`gap_region`); ``outlines`` are the noded ones and ``reports`` the hinges
    as built, in design order."""

    design: Design
    outlines: Mapping[str, Polygon]
    reports: Sequence[HingeReport]
    tol: Tolerance
    _made: dict[tuple[int, str], BaseGeometry] = field(default_factory=dict, repr=False)


def gap_region(gaps: GapRegions, i: int, side: str) -> BaseGeometry:
    """The gap of hinge ``i`` in the layers on ``side`` (``"below"`` or ``"above"`` the
    flexible mid-plane).

    A simple hinge's is its strip, the same on both sides, made for every simple hinge
    at once the first time one is asked for; a castellated hinge's is its cut-out for
    that side, clipped to its two bodies.
    """
    design, outlines, tol = gaps.design, gaps.outlines, gaps.tol
    h = design.hinges[i]
    castellated = h.kind == "castellated"
    key = (i, side if castellated else "")
    if key not in gaps._made:
        if not castellated:
            simple = [k for k, g in enumerate(design.hinges) if g.kind != "castellated"]
            strips = simple_strips([gaps.reports[k] for k in simple],
                                   [outlines[design.hinges[k].bodies[0]] for k in simple],
                                   [outlines[design.hinges[k].bodies[1]] for k in simple], tol)
            gaps._made.update({(k, ""): g for k, g in zip(simple, strips)})
        else:
            # Castellated hinges (laminate.hinges) are imported where a design has them.
            from laminate.hinges import castellated_cutout

            rep = gaps.reports[i]
            region = castellated_cutout(rep.line, rep.gap, side, flex_length=h.flex_length, pitch=h.pitch)
            gaps._made[key] = region.intersection(shapely.union_all([outlines[n] for n in h.bodies]))
    return gaps._made[key]


def strip_with_ends(line: LineString, gap: float, a: Polygon, b: Polygon, tol: Tolerance) -> BaseGeometry:
    """The hinge strip clipped to the two bodies, continued past an end of the line
    where both bodies go on beyond it (an outline that bulges past the hinge line's
    end, like the inner arc of an annular sector, would otherwise leave rigid
    slivers in the gap band that collide when the hinge folds).  Each end's cap
    (``gap / 2`` long) is kept where it holds material of both bodies."""
    return _strips(np.asarray([line.coords[0]], dtype=float), np.asarray([line.coords[-1]], dtype=float),
                   np.asarray([gap], dtype=float), [a], [b], tol)[0]


def simple_strips(reports: Sequence[HingeReport], a: Sequence[Polygon], b: Sequence[Polygon],
                  tol: Tolerance) -> list[BaseGeometry]:
    """:func:`strip_with_ends` for many simple hinges at once."""
    if not reports:
        return []
    p0, p1 = line_ends([r.line for r in reports])
    return _strips(p0, p1, np.asarray([r.gap for r in reports], dtype=float), a, b, tol)


def _strips(p0: np.ndarray, p1: np.ndarray, g: np.ndarray, a: Sequence[Polygon], b: Sequence[Polygon],
            tol: Tolerance) -> list[BaseGeometry]:
    """Strips of width ``g`` along ``p0``-``p1`` clipped to bodies ``a`` and ``b``, with
    end caps where both bodies go on (shapely's array functions, no loop per hinge)."""
    span = p1 - p0
    length = np.hypot(span[:, 0], span[:, 1])
    u = span / length[:, None]
    A, B = np.asarray(a, dtype=object), np.asarray(b, dtype=object)
    zero = np.zeros(len(g))
    core = rects_along(p0, u, zero, length, -0.5 * g, 0.5 * g)
    in_a, in_b = shapely.intersection(core, A), shapely.intersection(core, B)
    out = shapely.union(in_a, in_b)
    # The two halves meet along the hinge line, each cut there by its own overlay, so
    # their shared edge can differ in the last bits; GEOS's union of such a pair can
    # then lose a half (a rotated chain left half its gap in the rigid layers).  The
    # halves are disjoint, so the union has their summed area; where it has not, clip
    # the strip to the two bodies' union instead (their shared edge is the same
    # vertices, noded by laminate.manufacture.footprint.noded_outlines).
    lost = np.abs(shapely.area(out) - shapely.area(in_a) - shapely.area(in_b)) > tol.area
    # Or it can keep the two apart, a hairline between them along the line: the gap cut
    # as two contours that both run along the hinge line (a generated SPM).  Meeting
    # there, the halves make no more pieces together than either has alone.
    count = shapely.get_num_geometries
    lost |= count(out) > np.maximum(count(in_a), count(in_b))
    if lost.any():
        out[lost] = shapely.intersection(core[lost], shapely.union(A[lost], B[lost]))
    extra: dict[int, list[tuple[int, BaseGeometry, BaseGeometry]]] = {}  # (end, in a, in b)
    for end, (a0, a1) in enumerate(((-0.5 * g, zero), (length, length + 0.5 * g))):
        cap = rects_along(p0, u, a0, a1, -0.5 * g, 0.5 * g)
        near = np.flatnonzero(shapely.intersects(cap, A) & shapely.intersects(cap, B))
        if len(near) == 0:
            continue
        pa, pb = shapely.intersection(cap[near], A[near]), shapely.intersection(cap[near], B[near])
        cap_area = shapely.area(cap[near])
        for k, qa, qb, ca in zip(near.tolist(), pa, pb, cap_area.tolist()):
            # Each body holds about half the cap where it goes on; a sliver (a drawn edge a
            # hair off straight) is not going on.
            if min(qa.area, qb.area) > max(tol.area, 1e-3 * ca):
                extra.setdefault(k, []).append((end, qa, qb))
    result = list(out)
    rows = [[result[k], *(q for _, qa, qb in caps for q in (qa, qb))] for k, caps in extra.items()]
    for (k, caps), row, geom in zip(extra.items(), rows, union_rows(rows)):
        # As for the halves: a cap meets the strip along the strip's end, each clipped to
        # the bodies by its own overlay, so where a body's edge crosses that end their
        # union can lose a piece (the area is not the sum) or keep a hairline between
        # them (the gap came out as two cut-outs: a turned SPM's link; caps lie against
        # the strip and never add a piece).  Then clip the strip and its caps as one
        # rectangle to the bodies' union.
        if (abs(geom.area - sum(p.area for p in row)) > tol.area
                or len(polygons(geom)) > len(polygons(result[k]))):
            ends = {e for e, _, _ in caps}
            a0 = -0.5 * g[k] if 0 in ends else 0.0
            a1 = length[k] + (0.5 * g[k] if 1 in ends else 0.0)
            rect = rects_along(p0[k:k + 1], u[k:k + 1], np.array([a0]), np.array([a1]),
                               np.array([-0.5 * g[k]]), np.array([0.5 * g[k]]))[0]
            geom = shapely.intersection(rect, shapely.union(A[k], B[k]))
        result[k] = geom
    return result


__all__ = ["GapRegions", "gap_region", "simple_strips", "strip_with_ends"]
