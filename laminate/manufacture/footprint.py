"""The device footprint: the bodies' outlines noded to one another, and their union.

Hinged bodies share their hinge edges vertex for vertex once noded, so the footprint
(what the release cuts around) is one polygon without slits.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from laminate.design.values import Design
from laminate.errors import DesignError
from laminate.geometry import union_rows
from laminate.tolerance import Tolerance


def _neighbours(design: Design) -> dict[str, list[str]]:
    """Each body's hinged neighbours, and the bodies welded to it (met along an edge
    without a hinge: :func:`laminate.design.features.welds_of`)."""
    neighbours: dict[str, list[str]] = {b.name: [] for b in design.bodies}
    welds = design._welds_for[1] if design._welds_for is not None else ()
    for a, b in (*(h.bodies for h in design.hinges), *welds):
        neighbours[a].append(b)
        neighbours[b].append(a)
    return neighbours


def noded_outlines(design: Design, tol: Tolerance) -> dict[str, Polygon]:
    """Body outlines with every hinged neighbour's vertices inserted into their edges.

    Where one body's corner lies on another's edge (a T-junction), rounding can
    leave it a hair off that edge and the union a slit; snapping the edge to the
    corner makes the shared part of the two outlines identical.
    """
    neighbours = _neighbours(design)
    # The same unions and snaps as one body at a time, made in array calls: bodies
    # with k neighbours share one (bodies, k) union along the rows.
    hinged = [b for b in design.bodies if neighbours[b.name]]
    others = np.empty(len(hinged), dtype=object)
    others[:] = union_rows([[design.body(n).outline.exterior for n in neighbours[b.name]] for b in hinged])
    polys = np.asarray([b.outline for b in hinged], dtype=object)
    snapped = shapely.snap(polys, others, 10 * tol.merge)
    good = shapely.is_valid(snapped) & (np.abs(shapely.area(snapped) - shapely.area(polys)) <= tol.area)
    out: dict[str, Polygon] = {b.name: b.outline for b in design.bodies}
    for body, snap, ok in zip(hinged, snapped, good.tolist()):
        if ok:
            out[body.name] = snap
    return out


def _noded_in_turn(design: Design, tol: Tolerance) -> dict[str, Polygon]:
    """:func:`noded_outlines` one body at a time, each snapped to its neighbours as
    already noded, so a shared end is the first body's on both sides."""
    neighbours = _neighbours(design)
    out: dict[str, Polygon] = {b.name: b.outline for b in design.bodies}
    for body in design.bodies:
        if neighbours[body.name]:
            ref = shapely.union_all([out[n].exterior for n in neighbours[body.name]])
            snap = shapely.snap(body.outline, ref, 10 * tol.merge)
            if snap.is_valid and abs(snap.area - body.outline.area) <= tol.area:  # as above
                out[body.name] = snap
    return out


def footprint_of(design: Design, tol: Tolerance) -> tuple[dict[str, Polygon], BaseGeometry]:
    """The noded outlines (:func:`noded_outlines`) and their union, the footprint.

    Every body is snapped to its neighbours' outlines as drawn, all at once; where two
    hinged bodies' shared ends differ in the last bits both ways, each takes the
    other's and the two still differ (a slit: a generated SPM and a rotated T-junction
    chain were refused as "not one connected outline").  Where the union is not one
    polygon, the bodies are snapped again one after the other (:func:`_noded_in_turn`).
    """
    outlines = noded_outlines(design, tol)
    footprint = shapely.union_all(list(outlines.values()))
    if footprint.geom_type == "Polygon":
        return outlines, footprint
    turn = _noded_in_turn(design, tol)
    again = shapely.union_all(list(turn.values()))
    return (turn, again) if again.geom_type == "Polygon" else (outlines, footprint)


def device_footprint(design: Design, tol: Tolerance) -> tuple[dict[str, Polygon], Polygon]:
    """:func:`footprint_of`, which must be one polygon.

    Raises
    ------
    DesignError
        If the bodies' outlines do not join into one.
    """
    outlines, footprint = footprint_of(design, tol)
    if footprint.geom_type != "Polygon":
        raise DesignError("the bodies do not form one connected outline; join them by hinges along shared edges")
    return outlines, footprint  # type: ignore[return-value]


__all__ = ["device_footprint", "footprint_of", "noded_outlines"]
