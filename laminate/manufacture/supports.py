"""Bridges and vertex reliefs: holding islands that hinge gaps cut free.

A panel hinged on every side (every interior panel of a tessellation, the middle
panel of a pop-up) keeps, in each rigid and adhesive layer, an *island* of
material that touches nothing once its first pass is cut: it would fall out
before lamination.  A **bridge** is a strip of ``bridge_width`` left across a
hinge gap near one end of the hinge line (a *vertex*), joining the island to a
neighbour; a **vertex relief** is a round hole through the whole laminate,
centred on the vertex and cut with the release, just large enough to remove
every bridge there with ``relief_margin`` to spare.

The bridges chosen are a spanning forest over the islands rooted at the held
material (the web and every island joined to it): a breadth-first search from
the web, so each island hangs by the shortest chain of bridges there is and the
count is the least possible (one per island).  Among equally short choices the
bridges of one ring of the search go to as few vertices as a greedy cover finds,
those that already carry a relief first, so reliefs are shared; ties are broken
by bodies and hinges, so a design turned or moved gets the same bridges.

The work is vectorised over candidate bridges (shapely's array functions), so a
sheet of thousands of panels stays near-linear.

>>> import math
>>> relief_diameter([(2.0, 0.5, 3.0)], 0.2) == 2 * (math.hypot(2.5, 1.5) + 0.2)
True
"""

from __future__ import annotations

import heapq
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.strtree import STRtree

from laminate.errors import DesignError
from laminate.geometry import Point2, held_by, polygons, rects_along
from laminate.tolerance import TOL, Tolerance


@dataclass(frozen=True, slots=True)
class Bridge:
    """A strip of rigid and adhesive material left across a hinge gap in the first pass.

    Attributes
    ----------
    vertex:
        The hinge end it sits at (the centre of its relief), mm.
    bodies:
        The hinge's two bodies, which the bridge joins until the release.
    hinge:
        The hinge's name.
    width:
        Along the hinge line, mm.
    start:
        Distance from the vertex along the hinge line to the bridge's near side, mm.
    geometry:
        The strip across the gap (``width`` along the line, the gap across it).
    """

    vertex: Point2
    bodies: tuple[str, str]
    hinge: str
    width: float
    start: float
    gap: float
    direction: Point2  # unit vector from the vertex along the hinge line
    geometry: Polygon


@dataclass(frozen=True, slots=True)
class Relief:
    """A round hole through the laminate at a vertex, cut with the release."""

    center: Point2
    diameter: float


@dataclass(frozen=True, slots=True)
class HingeSite:
    """What the bridge choice needs of a hinge: its ends, gap and bodies (indices)."""

    name: str
    bodies: tuple[int, int]
    start: Point2
    end: Point2
    gap: float
    host: bool  # simple hinges host bridges; castellated ones do not


def relief_diameter(bridges: Sequence[tuple[float, float, float]], margin: float) -> float:
    """Diameter of the relief that removes bridges given as ``(start, width, gap)``
    at one vertex, with ``margin`` to spare: each bridge's far corner is at
    ``hypot(start + width, gap / 2)`` from the vertex."""
    return 2.0 * (max(math.hypot(s + w, 0.5 * g) for s, w, g in bridges) + margin)


_rects = rects_along


@dataclass(frozen=True, slots=True)
class _Candidates:
    """Every bridge that could be placed, one per (hinge end), with what it joins."""

    site: np.ndarray      # hinge index
    vertex: np.ndarray    # (k, 2)
    direction: np.ndarray  # (k, 2) unit, from the vertex along the hinge
    start: np.ndarray     # along distance of the near side
    gap: np.ndarray
    comp_a: np.ndarray    # device component joined on the first body's side (-1: none)
    comp_b: np.ndarray
    valid: np.ndarray     # bool


def _candidates(sites: Sequence[HingeSite], comps: np.ndarray, comp_body: np.ndarray, width: float,
                tol: Tolerance) -> _Candidates:
    """Place a bridge at each end of every hosting hinge, just past where both
    bodies' material begins along the gap, and check that it reaches material on
    both sides for its whole width."""
    hosts = [k for k, s in enumerate(sites) if s.host]
    k_n = 2 * len(hosts)
    site = np.repeat(np.asarray(hosts, dtype=np.int64), 2)
    p0 = np.asarray([sites[k].start for k in hosts], dtype=float).reshape(-1, 2)
    p1 = np.asarray([sites[k].end for k in hosts], dtype=float).reshape(-1, 2)
    vertex = np.empty((k_n, 2))
    other = np.empty((k_n, 2))
    vertex[0::2], other[0::2] = p0, p1
    vertex[1::2], other[1::2] = p1, p0
    span = other - vertex
    length = np.hypot(span[:, 0], span[:, 1])
    u = span / length[:, None]
    gap = np.asarray([sites[k].gap for k in site], dtype=float)
    body_a = np.asarray([sites[k].bodies[0] for k in site], dtype=np.int64)
    body_b = np.asarray([sites[k].bodies[1] for k in site], dtype=np.int64)
    delta = max(0.05, 20 * tol.merge)  # how deep the probe reaches into each side's material

    empty = _Candidates(site, vertex, u, np.zeros(k_n), gap, np.full(k_n, -1), np.full(k_n, -1),
                        np.zeros(k_n, dtype=bool))
    if k_n == 0 or len(comps) == 0:
        return empty
    half = 0.5 * gap + delta
    band = _rects(vertex, u, np.zeros(k_n), 0.5 * length, -half, half)
    tree = STRtree(comps)
    ci, ki = tree.query(band, predicate="intersects")
    owner = comp_body[ki]
    mine = (owner == body_a[ci]) | (owner == body_b[ci])
    ci, ki, owner = ci[mine], ki[mine], owner[mine]
    pieces = shapely.intersection(band[ci], comps[ki])
    coords, idx = shapely.get_coordinates(pieces, return_index=True)
    if len(coords) == 0:
        return empty
    rel = coords - vertex[ci[idx]]
    along = np.einsum("ij,ij->i", rel, u[ci[idx]])
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)
    across = np.einsum("ij,ij->i", rel, nrm[ci[idx]])
    t_pair = np.full(len(ci), np.inf)
    np.minimum.at(t_pair, idx, along)
    s_pair = np.zeros(len(ci))
    np.add.at(s_pair, idx, across)
    is_a = owner == body_a[ci]
    # Per candidate and side: the component whose material starts nearest the vertex.
    t_a, t_b = np.full(k_n, np.inf), np.full(k_n, np.inf)
    comp_a, comp_b = np.full(k_n, -1), np.full(k_n, -1)
    side_a, side_b = np.zeros(k_n), np.zeros(k_n)
    order = np.argsort(-t_pair)  # later writes win: the smallest t last
    for p in order:
        c = ci[p]
        if is_a[p]:
            t_a[c], comp_a[c], side_a[c] = t_pair[p], ki[p], np.sign(s_pair[p])
        else:
            t_b[c], comp_b[c], side_b[c] = t_pair[p], ki[p], np.sign(s_pair[p])
    start = np.maximum(t_a, t_b) + delta
    valid = (comp_a >= 0) & (comp_b >= 0) & (side_a * side_b < 0) & (start + width <= 0.5 * length)
    start = np.where(np.isfinite(start), start, 0.0)
    # The probe strips just beyond the gap on each side must be material all along.
    for comp, side in ((comp_a, side_a), (comp_b, side_b)):
        ok = np.flatnonzero(valid)
        if len(ok) == 0:
            break
        c0 = np.where(side[ok] > 0, 0.5 * gap[ok], -0.5 * gap[ok] - delta)
        probe = _rects(vertex[ok], u[ok], start[ok], start[ok] + width, c0, c0 + delta)
        got = shapely.area(shapely.intersection(probe, comps[comp[ok]]))
        valid[ok[got < 0.98 * width * delta]] = False
    return _Candidates(site, vertex, u, start, gap, comp_a, comp_b, valid)


def _vertex_key(p: np.ndarray, tol: Tolerance) -> tuple[int, int]:
    q = 100 * tol.merge
    return (round(float(p[0]) / q), round(float(p[1]) / q))


def _fewest_vertices(offers: dict[int, list[int]], keys: Sequence[tuple[int, int]],
                     rank: dict[int, tuple], used: set[tuple[int, int]]) -> dict[int, int]:
    """One bridge (a candidate) for each island in ``offers``, on as few vertices as
    a greedy cover finds: the vertex serving the most islands still waiting goes next,
    one in ``used`` before one that is not; ties by the islands' and candidates'
    order.  ``used`` gains the vertices taken."""
    serve: dict[tuple[int, int], dict[int, int]] = defaultdict(dict)  # vertex -> {island: candidate}
    for island, options in offers.items():
        for c in sorted(options):
            serve[keys[c]].setdefault(island, c)
    order = {v: min(rank[i] for i in isl) for v, isl in serve.items()}
    first = {v: min(isl.values()) for v, isl in serve.items()}
    heap = [(v not in used, -len(isl), order[v], first[v], v) for v, isl in serve.items()]
    heapq.heapify(heap)
    picks: dict[int, int] = {}
    while heap and len(picks) < len(offers):
        fresh, neg, _, _, v = heapq.heappop(heap)
        waiting = {i: c for i, c in serve[v].items() if i not in picks}
        if not waiting:
            continue
        if len(waiting) != -neg:  # stale: some of its islands went to another vertex
            heapq.heappush(heap, (fresh, -len(waiting), min(rank[i] for i in waiting), min(waiting.values()), v))
            continue
        picks.update(waiting)
        used.add(v)
    return picks


def choose_bridges(
    sites: Sequence[HingeSite],
    body_names: Sequence[str],
    device: BaseGeometry,
    boundary: BaseGeometry,
    width: float,
    used_vertices: set[tuple[int, int]] | None = None,
    tol: Tolerance = TOL,
    outlines: Sequence[Polygon] = (),
    layer: str = "",
) -> list[Bridge]:
    """The fewest bridges that join every loose island of one layer to the web.

    Parameters
    ----------
    sites:
        The design's hinges (bodies as indices into ``body_names`` and ``outlines``).
    device:
        The layer's device material after its first pass (without bridges, or with
        the bridges chosen so far): a piece that touches ``boundary`` (the
        footprint's outline) is held by the web, every other piece is loose.
    used_vertices:
        Vertices that already carry bridges (preferred); updated in place.
    layer:
        The layer, as an error names it (``layer 'rigid-bottom' (00)``).

    Raises
    ------
    DesignError
        If an island cannot be reached by any bridge (every hinge around it too
        short for a bridge, castellated, or holes where the bridge would go).
    """
    used = used_vertices if used_vertices is not None else set()
    comps = np.asarray(polygons(device), dtype=object)
    if len(comps) == 0:
        return []
    held_mask = held_by(comps, boundary, tol)
    if held_mask.all():
        return []
    # Which body each device piece belongs to; the held pieces are one node, the web.
    outline_tree = STRtree(list(outlines))
    reps = shapely.point_on_surface(comps)
    ri, oi = outline_tree.query(reps, predicate="within")
    comp_body = np.full(len(comps), -1)
    comp_body[ri] = oi
    held = -1
    comp_piece = np.where(held_mask, held, np.arange(len(comps)))
    rem = [k for k in range(len(comps)) if not held_mask[k]]

    cand = _candidates(sites, comps, comp_body, width, tol)
    node_a = np.where(cand.comp_a >= 0, comp_piece[np.maximum(cand.comp_a, 0)], -1)
    node_b = np.where(cand.comp_b >= 0, comp_piece[np.maximum(cand.comp_b, 0)], -1)
    edges: dict[int, list[tuple[int, int]]] = defaultdict(list)  # piece -> [(other piece, candidate)]
    for c in np.flatnonzero(cand.valid & (node_a != node_b)):
        edges[int(node_a[c])].append((int(node_b[c]), int(c)))
        edges[int(node_b[c])].append((int(node_a[c]), int(c)))

    # Breadth first from the web: shortest chains, one bridge per island.  Within one
    # ring of the search the bridges go to as few vertices as will serve it (each
    # vertex carrying a bridge costs a relief), vertices with a relief already first.
    # Every tie is broken by the islands' bodies and the hinges' order, never by the
    # order GEOS returns the pieces in: that changes as the sheet is turned or moved,
    # and so would the bridges.
    rank = {k: (int(comp_body[k]), -round(float(shapely.area(comps[k])), 6), k) for k in rem}
    keys = [_vertex_key(v, tol) for v in cand.vertex]
    seen = {held}
    frontier = [held]
    chosen: list[int] = []
    while frontier:
        offers: dict[int, list[int]] = defaultdict(list)
        for node in frontier:
            for other, c in edges.get(node, ()):
                if other not in seen:
                    offers[other].append(c)
        picks = _fewest_vertices(offers, keys, rank, used)
        chosen.extend(picks[k] for k in sorted(picks, key=rank.__getitem__))
        seen.update(picks)
        frontier = sorted(picks, key=rank.__getitem__)
    if len(seen) < len(rem) + 1:
        lost = [k for k in rem if k not in seen]
        first = min(lost, key=lambda k: (int(comp_body[k]) if comp_body[k] >= 0 else 1 << 30, k))
        b = int(comp_body[first])
        at = shapely.point_on_surface(comps[first])
        where = f"{layer}: " if layer else ""
        more = f" ({len(lost)} such islands)" if len(lost) > 1 else ""
        raise DesignError(
            f"{where}body '{body_names[b] if b >= 0 else '(none)'}': an island of {float(comps[first].area):.3f} mm^2 "
            f"at ({at.x:.3f}, {at.y:.3f}) is cut free by hinge gaps and holes, and no hinge end around it has room "
            f"for a {width:g} mm bridge{more} (castellated hinges and hinges shorter than twice the bridge's reach "
            f"hold none); make [sheet] bridge_width smaller, the hinge gaps narrower, or leave part of its outline "
            f"free of hinges"
        )

    if not chosen:
        return []
    sel = np.asarray(chosen)
    v, u, g, t = cand.vertex[sel], cand.direction[sel], cand.gap[sel], cand.start[sel]
    geoms = _rects(v, u, t, t + width, -0.5 * g, 0.5 * g)
    out = []
    for k, c in enumerate(chosen):
        s = sites[int(cand.site[c])]
        out.append(Bridge((float(v[k, 0]), float(v[k, 1])), (body_names[s.bodies[0]], body_names[s.bodies[1]]),
                          s.name, width, float(t[k]), float(g[k]), (float(u[k, 0]), float(u[k, 1])), geoms[k]))
    return out


def bridge_cutters(bridges: Sequence[Bridge], reach: float = 1e-3) -> list[Polygon]:
    """What to take out of the hinge gaps for ``bridges``: each bridge, reaching
    ``reach`` beyond the gap's edges on both sides (into the islands, which are
    material anyway) so no hairline of gap is left between bridge and island."""
    if not bridges:
        return []
    v = np.asarray([b.vertex for b in bridges], dtype=float)
    u = np.asarray([b.direction for b in bridges], dtype=float)
    t = np.asarray([b.start for b in bridges], dtype=float)
    w = np.asarray([b.width for b in bridges], dtype=float)
    h = 0.5 * np.asarray([b.gap for b in bridges], dtype=float) + reach
    return list(_rects(v, u, t, t + w, -h, h))


def reliefs_for(bridges: Sequence[Bridge], margin: float, tol: Tolerance = TOL) -> list[Relief]:
    """One relief per vertex that carries bridges, just large enough for all of them."""
    at: dict[tuple[int, int], list[Bridge]] = defaultdict(list)
    for b in bridges:
        at[_vertex_key(np.asarray(b.vertex), tol)].append(b)
    # The chord tolerance on top: a relief drawn as a polygon still covers the corners.
    return [
        Relief(group[0].vertex, relief_diameter([(b.start, b.width, b.gap) for b in group], margin + tol.chord))
        for group in at.values()
    ]


__all__ = ["Bridge", "HingeSite", "Relief", "bridge_cutters", "choose_bridges", "relief_diameter", "reliefs_for"]
