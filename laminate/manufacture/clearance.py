"""Clearance holes: where a rivet's head lands when its hinge folds 180 degrees.

A rivet's head stands proud of its body.  Folded flat about a full-range hinge,
the body lies on its neighbour across the hinge, and the head lands at the
rivet's mirror image in the hinge line.  Wherever that head overlaps the
neighbour, the build cuts a clearance hole through the whole laminate.  Only the
part of the head over the neighbour is cut, so a head moving off the
neighbour's edge leaves a hole shrinking to nothing, never a jump.

A head that reaches past the neighbour's far edge also lies over whatever is
beyond it while the rest of the sheet stays flat; that part is not cleared (the
paper's rule is the neighbour, and beyond it the fold state decides).

>>> import laminate
>>> m = {"name": "pair", "layup": "paper", "bodies": [
...     {"name": "a", "outline": [[0, 0], [20, 0], [20, 10], [0, 10]], "rivets": [[5, 5]]},
...     {"name": "b", "outline": [[20, 0], [40, 0], [40, 10], [20, 10]]}],
...     "hinges": [{"bodies": ["a", "b"]}]}
>>> [(h.body, h.center) for h in laminate.build(laminate.design_from_mapping(m)).clearance_holes]
[('b', (35.0, 5.0))]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from laminate.design.values import Design
from laminate.errors import DesignError
from laminate.geometry import Circle, Point2, crossing_circle_polygons, line_ends
from laminate.tolerance import Tolerance


@dataclass(frozen=True, slots=True)
class ClearanceHole:
    """A hole in ``body`` where the head of a rivet of ``rivet_body`` lands at a 180 deg fold."""

    body: str
    center: Point2
    diameter: float
    rivet_body: str
    hinge: str
    geometry: Polygon


def clearance_holes(design: Design, lines: Sequence[LineString], tol: Tolerance) -> list[ClearanceHole]:
    """Every clearance hole of ``design``: each rivet mirrored across each
    full-range hinge of its body, cut from the neighbour where its head overlaps it.

    Raises
    ------
    DesignError
        If a landing head would hit a rivet of the body it lands on.
    """
    # Every rivet mirrored across every full-range hinge of its body, in hinge order,
    # in one go (the reflection is :func:`laminate.geometry.reflect_point`'s arithmetic on arrays).
    cand: list[tuple[int, str, str, Point2]] = []
    for k, hinge in enumerate(design.hinges):
        if hinge.range_rad < math.pi - 1e-6:
            continue  # heads only land on the neighbour at a full 180 deg fold
        for src, dst in (hinge.bodies, hinge.bodies[::-1]):
            for p in design.body(src).rivets:
                cand.append((k, src, dst, p))
    if not cand:
        return []
    p0, p1 = line_ends(lines)
    of = [c[0] for c in cand]
    e = np.concatenate([p0[of], p1[of]], axis=1)  # (x0, y0, x1, y1) of each candidate's hinge line
    pts = np.asarray([c[3] for c in cand], dtype=float)
    dx, dy = e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]
    t = ((pts[:, 0] - e[:, 0]) * dx + (pts[:, 1] - e[:, 1]) * dy) / (dx * dx + dy * dy)
    qx = 2.0 * (e[:, 0] + t * dx) - pts[:, 0]
    qy = 2.0 * (e[:, 1] + t * dy) - pts[:, 1]

    # A head lands where its disc overlaps the neighbour, not only where its centre
    # does: a centre on (or just past) the neighbour's edge still puts up to half a
    # head on it, and which side of the edge rounding puts the centre must not decide
    # whether the hole is cut.
    # (Each rivet's head is its body's: a placed part's rivets keep the part's sizes.)
    head = np.asarray([design.rivets_of(design.body(c[1])).head_diameter for c in cand], dtype=float)
    radius = 0.5 * head
    targets = np.asarray([design.body(c[2]).outline for c in cand], dtype=object)
    heads = shapely.points(qx, qy)
    hc = np.flatnonzero(shapely.distance(targets, heads) < radius - tol.merge)
    if len(hc) == 0:
        return []
    targets = targets[hc]
    inside = shapely.contains_xy(targets, qx[hc], qy[hc])
    inside &= shapely.distance(shapely.get_exterior_ring(targets), heads[hc]) >= radius[hc] + tol.merge
    circles = [Circle((float(qx[c]), float(qy[c])), float(head[c])) for c in hc.tolist()]
    # Heads landing on one spot, or overlapping (from the two neighbours of one body), are one
    # cut-out, as two heads' discs are: their polygons share the circles' crossing points, so
    # whether they meet does not hang on where the polygons' vertices fall as the design turns.
    wholes = crossing_circle_polygons(circles, tol)
    out: list[ClearanceHole] = []
    for c, target, circle, whole, full in zip(hc.tolist(), targets, circles, wholes, inside.tolist()):
        hk, src, dst, p = cand[c]
        hinge, q = design.hinges[hk], circle.center
        apart = 0.5 * (circle.diameter + design.rivets_of(design.body(dst)).head_diameter)
        for r in design.body(dst).rivets:
            if math.dist(q, r) < apart - tol.merge:
                raise DesignError(
                    f"body '{dst}': rivet at ({r[0]:.3f}, {r[1]:.3f}) is {math.dist(q, r):.3f} mm from where "
                    f"the head of the rivet of '{src}' at ({p[0]:.3f}, {p[1]:.3f}) lands when hinge "
                    f"{hinge.name} folds 180 deg; the heads would collide: move one rivet at least "
                    f"{apart:g} mm away from the other's mirror image"
                )
        geom = whole if full else whole.intersection(target)
        if geom.area < tol.area:
            continue  # a graze along the neighbour's edge: nothing to clear
        out.append(ClearanceHole(dst, q, circle.diameter, src, hinge.name, geom))
    return out
