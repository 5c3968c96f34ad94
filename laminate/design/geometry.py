"""The geometric rules of a design: shapes, contacts, hinge lines and what lies near them.

The last stage of :func:`laminate.design.validation.validate`, run once the bounds
(:mod:`laminate.design.bounds`) hold: every value is then of its type, within its
limits, and every hinge names two bodies of the design.  Each ``check_*`` raises a
:class:`~laminate.errors.DesignError` for the first rule it finds broken, checking in
design order, so the first fault of a design is the one reported.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry
from shapely.strtree import STRtree

from laminate.design.layers import body_layers
from laminate.design.lines import hinge_lines
from laminate.design.values import Body, Design, Mount, RivetSpec
from laminate.errors import DesignError
from laminate.geometry import Point2, shared_edges
from laminate.limits import LIMITS
from laminate.tolerance import Tolerance


def _fmt(p: Point2) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def check_body_shapes(design: Design, tol: Tolerance) -> None:
    """Every outline is a simple polygon with area; its holes are simple and inside it; its
    rivets' holes lie inside it and clear of its holes."""
    valid, area, inside, edge = _body_facts(design.bodies)
    at = 0
    for k, body in enumerate(design.bodies):
        n = len(body.rivets)
        _check_body(body, design.rivets_of(body), tol, (valid[k], area[k], inside[at:at + n], edge[at:at + n]))
        at += n


def _body_facts(bodies: Sequence[Body]) -> tuple[list[bool], list[float], list[bool], list[float]]:
    """What :func:`_check_body` asks of every body, in array calls: whether each outline
    is valid, its area, and for every rivet (in body order) whether the outline contains
    it and its distance to the outline's edge."""
    outlines = np.asarray([b.outline for b in bodies], dtype=object)
    valid = shapely.is_valid(outlines)
    owner = np.asarray([k for k, b in enumerate(bodies) for _ in b.rivets], dtype=int)
    points = shapely.points(np.asarray([p for b in bodies for p in b.rivets], dtype=float).reshape(-1, 2))
    # Rivets are asked of valid outlines only (an invalid one is reported before its rivets).
    ok = valid[owner]
    inside = np.zeros(len(owner), dtype=bool)
    edge = np.zeros(len(owner))
    inside[ok] = shapely.contains(outlines[owner[ok]], points[ok])
    edge[ok] = shapely.distance(shapely.get_exterior_ring(outlines[owner[ok]]), points[ok])
    return valid.tolist(), shapely.area(outlines).tolist(), inside.tolist(), edge.tolist()


def _check_body(body: Body, spec: RivetSpec, tol: Tolerance,
                facts: tuple[bool, float, Sequence[bool], Sequence[float]]) -> None:
    """The rules of one body; ``facts`` (valid, area, rivets inside, rivets' distances to
    the edge) as :func:`_body_facts` gives them."""
    outline = body.outline
    valid, area, inside, edge = facts
    if not valid:
        reason = shapely.is_valid_reason(outline)
        raise DesignError(f"body '{body.name}': outline is not a simple polygon ({reason})")
    if area <= tol.area:
        raise DesignError(f"body '{body.name}': outline has no area ({area:g} mm^2)")
    for j, hole in enumerate(body.holes):
        if not hole.is_valid:
            raise DesignError(f"body '{body.name}': hole {j} is not a simple polygon ({shapely.is_valid_reason(hole)})")
        outside = hole.difference(outline).area
        if outside > tol.area or hole.exterior.distance(outline.exterior) <= tol.merge:
            raise DesignError(
                f"body '{body.name}': hole {j} is not inside the outline "
                f"({outside:.3f} mm^2 outside, {hole.exterior.distance(outline.exterior):.3f} mm from the edge)"
            )
    r = 0.5 * spec.diameter
    for p, within, dist in zip(body.rivets, inside, edge):
        pt = Point(p)
        if not within or dist < r - tol.merge:
            raise DesignError(
                f"body '{body.name}': rivet at {_fmt(p)} (diameter {spec.diameter:g} mm) is not inside the body "
                f"({dist:.3f} mm from its outline)"
            )
        for j, hole in enumerate(body.holes):
            if hole.distance(pt) < r - tol.merge:
                raise DesignError(f"body '{body.name}': rivet at {_fmt(p)} falls in hole {j}")


def check_contacts(design: Design, tol: Tolerance) -> dict[tuple[str, str], BaseGeometry]:
    """No two bodies overlap, and bodies that share an edge are hinged, unless one of them
    is on some layers only and the two share a layer (which then continues across the
    edge: a flexible tail on its neighbour).

    Returns the shared edge of every touching pair ``(first, second)`` in design order,
    for :func:`check_hinge_lines` (the hinges' edges are among them).
    """
    hinged = {frozenset(h.bodies) for h in design.hinges}
    # Overlaps and contacts, pairwise through a spatial index.
    outlines = [b.outline for b in design.bodies]
    tree = STRtree(outlines)
    left, right = tree.query(outlines, predicate="intersects")
    pairs = [(i, j) for i, j in zip(left.tolist(), right.tolist()) if i < j]
    partial = [k for k, b in enumerate(design.bodies) if b.partial]
    if partial:
        # A body on some layers only may meet another where a corner lies on its edge
        # (a tail on a link's side): a hair off it, as rounding puts it, still meets it.
        near_l, near_r = tree.query([outlines[k] for k in partial], predicate="dwithin", distance=10 * tol.merge)
        found = {(min(partial[i], j), max(partial[i], j)) for i, j in zip(near_l.tolist(), near_r.tolist())
                 if partial[i] != j}
        pairs = sorted(set(pairs) | found)
    # Overlaps and shared edges of all touching pairs in array calls; checked in the
    # order the pairs come, so the first rule broken is the one reported.
    shapes = np.asarray(outlines, dtype=object)
    pi = np.asarray([p[0] for p in pairs], dtype=int)
    pj = np.asarray([p[1] for p in pairs], dtype=int)
    overlaps = shapely.area(shapely.intersection(shapes[pi], shapes[pj])).tolist() if pairs else []
    edges = shared_edges(list(shapes[pi]), list(shapes[pj]), tol)
    for (i, j), overlap, edge in zip(pairs, overlaps, edges):
        a, b = design.bodies[i], design.bodies[j]
        if overlap > tol.area:
            raise DesignError(f"bodies '{a.name}' and '{b.name}' overlap by {overlap:.3f} mm^2")
        if not edge.is_empty and frozenset((a.name, b.name)) not in hinged:
            if not (a.partial or b.partial):
                raise DesignError(
                    f"bodies '{a.name}' and '{b.name}' touch along {edge.length:.3f} mm but have no hinge; "
                    f"add a [[hinges]] entry for them or move them apart"
                )
            if not set(body_layers(design.layup, a)) & set(body_layers(design.layup, b)):
                raise DesignError(
                    f"bodies '{a.name}' and '{b.name}' touch along {edge.length:.3f} mm but share no layer and "
                    f"have no hinge, so nothing joins them; give them a layer in common, a hinge, or move them apart"
                )
    return {(design.bodies[i].name, design.bodies[j].name): e for (i, j), e in zip(pairs, edges)}


def check_hinge_lines(design: Design, tol: Tolerance,
                      known: Mapping[tuple[str, str], BaseGeometry]) -> list[LineString]:
    """Every hinge's bodies share one straight edge; the hinge lines, in design order.

    ``known``: the shared edges :func:`check_contacts` found (the same order of the two
    bodies as a hinge names them), so they are not found again.
    """
    return hinge_lines(design, tol, known)


def check_castellations(design: Design, lines: Sequence[LineString]) -> None:
    """A castellated hinge's pitch makes no more castellations along its line than the limit."""
    for hinge, line in zip(design.hinges, lines):
        if hinge.kind == "castellated":
            segments = max(1, round(line.length / hinge.pitch))
            if segments > LIMITS.hinge_segments:
                raise DesignError(
                    f"hinge {hinge.name}: pitch_mm {hinge.pitch:g} makes {segments} castellations along its "
                    f"{line.length:.3f} mm line, more than the limit of {LIMITS.hinge_segments} (segments per "
                    f"hinge); use a pitch of at least {line.length / LIMITS.hinge_segments:.4g} mm")


def check_rivets_clear_of_hinges(design: Design, lines: Sequence[LineString], needs: Sequence[float],
                                 tol: Tolerance) -> None:
    """No rivet head of a hinged body reaches into its hinge's gap.

    ``lines`` and ``needs``: every hinge's line and required gap, in design order.
    """
    # Each rivet's distance to every hinge line of its body, in one call; checked in order below.
    line_of: list[int] = []
    rivet_xy: list[Point2] = []
    for k, hinge in enumerate(design.hinges):
        for n in hinge.bodies:
            line_of.extend([k] * len(design.body(n).rivets))
            rivet_xy.extend(design.body(n).rivets)
    near = (shapely.distance(np.asarray(lines, dtype=object)[line_of],
                             shapely.points(np.asarray(rivet_xy, dtype=float))).tolist() if rivet_xy else [])
    at = 0
    for hinge, need in zip(design.hinges, needs):
        gap = need if hinge.gap is None else hinge.gap  # hinge_gap_of
        for n in hinge.bodies:
            spec = design.rivets_of(design.body(n))
            keep = 0.5 * gap + 0.5 * spec.head_diameter
            rivets = design.body(n).rivets
            for p, d in zip(rivets, near[at:at + len(rivets)]):
                if d < keep - tol.merge:
                    raise DesignError(
                        f"body '{n}': rivet at {_fmt(p)} is {d:.3f} mm from hinge {hinge.name}; its head "
                        f"({spec.head_diameter:g} mm) would reach into the {gap:.3f} mm gap "
                        f"(keep it at least {keep:.3f} mm away)"
                    )
            at += len(rivets)


def check_mounts(design: Design, tol: Tolerance) -> None:
    """Mounts name a body, a line of length, an axis direction, and a driver no hinge uses."""
    hinges = {h.name for h in design.hinges}
    drivers: dict[str, Mount] = {}
    bodies = {b.name for b in design.bodies}
    for m in design.mounts:
        where = f"mount {m.driver}"
        if m.body not in bodies:
            raise DesignError(f"{where}: no body named '{m.body}' (bodies: {', '.join(bodies)})")
        (x0, y0), (x1, y1) = m.line
        if math.hypot(x1 - x0, y1 - y0) <= tol.merge:
            raise DesignError(f"{where}: its line {_fmt(m.line[0])}-{_fmt(m.line[1])} has no length")
        norm = math.sqrt(sum(c * c for c in m.direction))
        if norm <= tol.merge:
            raise DesignError(f"{where}: direction {list(m.direction)} has no length")
        if m.up is not None:
            u = m.up
            cross = (u[1] * m.direction[2] - u[2] * m.direction[1], u[2] * m.direction[0] - u[0] * m.direction[2],
                     u[0] * m.direction[1] - u[1] * m.direction[0])
            if math.sqrt(sum(c * c for c in cross)) <= 1e-6 * norm * max(math.sqrt(sum(c * c for c in u)), tol.merge):
                raise DesignError(f"{where}: up {list(u)} is parallel to the axis direction {list(m.direction)}")
        if m.driver in drivers:
            raise DesignError(f"mounts on '{drivers[m.driver].body}' and '{m.body}' are both named '{m.driver}'")
        if m.driver in hinges:
            raise DesignError(f"{where}: a hinge has that name too; name the mount driver = \"...\"")
        drivers[m.driver] = m


def check_connected(design: Design, welds: Sequence[tuple[str, str]] = ()) -> None:
    """The released device must be one piece: every body reachable through hinges and
    ``welds`` (bodies on some layers only joined to a neighbour along an edge)."""
    adjacency: dict[str, set[str]] = {b.name: set() for b in design.bodies}
    for a, b in (*(h.bodies for h in design.hinges), *welds):
        adjacency[a].add(b)
        adjacency[b].add(a)
    start = design.bodies[0].name
    seen, todo = {start}, [start]
    while todo:
        for nxt in adjacency[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    if len(seen) != len(adjacency):
        rest = [n for n in adjacency if n not in seen]
        raise DesignError(
            f"the released device would fall apart: bodies {', '.join(repr(n) for n in rest)} "
            f"are not joined by hinges to '{start}'"
        )


__all__ = ["check_body_shapes", "check_castellations", "check_connected", "check_contacts", "check_hinge_lines",
           "check_mounts", "check_rivets_clear_of_hinges"]
