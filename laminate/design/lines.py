"""Hinge lines: the straight edge two hinged bodies share.

>>> from laminate.design.parse import design_from_mapping
>>> d = design_from_mapping({
...     "name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
...                {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> hinge_line(d, d.hinges[0]).coords[:]
[(20.0, 0.0), (20.0, 20.0)]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from laminate.design.values import Design, Hinge
from laminate.errors import DesignError
from laminate.geometry import Point2, distance_to_line_through, shared_edge, shared_edges
from laminate.tolerance import TOL, Tolerance


def _fmt(p: Point2) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def hinge_lines(design: Design, tol: Tolerance = TOL,
                known: Mapping[tuple[str, str], BaseGeometry] | None = None) -> list[LineString]:
    """:func:`hinge_line` of every hinge of ``design``, in order, the shared edges
    found for all hinges at once (shapely's array functions).

    ``known`` gives the :func:`~laminate.geometry.shared_edge` of pairs ``(first,
    second)`` found already (validation finds those of touching bodies); the lines are
    remembered on the design per tolerance.

    Raises
    ------
    DesignError
        As :func:`hinge_line`, for the first hinge whose bodies share no one straight edge.
    """
    if not design.hinges:
        return []
    cached = design._lines_for
    if cached is not None and cached[0] == tol:
        return list(cached[1])
    known = known or {}
    edges = np.empty(len(design.hinges), dtype=object)
    todo = []
    for k, h in enumerate(design.hinges):
        found = known.get(tuple(h.bodies))  # (a Python design may give a list)
        if found is None:
            todo.append(k)
        else:
            edges[k] = found
    if todo:
        edges[todo] = shared_edges([design.body(design.hinges[k].bodies[0]).outline for k in todo],
                                   [design.body(design.hinges[k].bodies[1]).outline for k in todo], tol)
    a = [design.body(h.bodies[0]).outline for h in design.hinges]
    b = [design.body(h.bodies[1]).outline for h in design.hinges]
    # Every edge's kind and vertices in array calls; each hinge is then checked in
    # order, as :func:`hinge_line` checks one, and the chords are made together.
    plain = (shapely.get_type_id(edges) == 1) & ~shapely.is_empty(edges)  # one LineString
    coords, owner = shapely.get_coordinates(edges, return_index=True)
    starts = np.searchsorted(owner, np.arange(len(edges) + 1)).tolist()
    pts = coords.tolist()
    ends = []
    for k, (h, ea, eb, edge, ok) in enumerate(zip(design.hinges, a, b, edges, plain.tolist())):
        if not ok:
            _hinge_line(h, ea, eb, edge, tol)  # raises the error that names the hinge
        ends.append(_chord_ends(h, pts[starts[k]:starts[k + 1]], tol))
    lines = shapely.linestrings(np.asarray(ends, dtype=float)).tolist()
    object.__setattr__(design, "_lines_for", (tol, tuple(lines)))
    return lines


def hinge_line(design: Design, hinge: Hinge, tol: Tolerance = TOL) -> LineString:
    """The straight segment two hinged bodies share.

    Raises
    ------
    DesignError
        If the bodies share no edge, or the shared edge is not one straight segment.
    """
    a, b = design.body(hinge.bodies[0]).outline, design.body(hinge.bodies[1]).outline
    return _hinge_line(hinge, a, b, shared_edge(a, b, tol), tol)


def _hinge_line(hinge: Hinge, a: Polygon, b: Polygon, edge: BaseGeometry, tol: Tolerance) -> LineString:
    if edge.is_empty:
        raise DesignError(
            f"hinge {hinge.name}: the bodies share no edge "
            f"(they are {a.distance(b):.3f} mm apart; a hinge line is an edge both outlines contain)"
        )
    if edge.geom_type != "LineString":
        parts = len(edge.geoms)
        raise DesignError(f"hinge {hinge.name}: the shared boundary is {parts} separate pieces, not one edge")
    return LineString(_chord_ends(hinge, list(edge.coords), tol))


def _chord_ends(hinge: Hinge, coords: Sequence[Sequence[float]], tol: Tolerance) -> tuple[Point2, Point2]:
    """The ends of a shared edge (its vertices ``coords``), which must lie on one straight line."""
    p0, p1 = tuple(coords[0]), tuple(coords[-1])
    worst = max(distance_to_line_through(p, p0, p1) for p in coords)
    if worst > 10 * tol.merge:
        raise DesignError(
            f"hinge {hinge.name}: the shared edge bends ({worst:.3f} mm off the straight line "
            f"{_fmt(p0)}-{_fmt(p1)}); a hinge line must be straight"
        )
    return p0, p1


__all__ = ["hinge_line", "hinge_lines"]
