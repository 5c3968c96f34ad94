"""From a design to what the laser cuts: first-pass layers, alignment holes, release.

The process is the paper's: every layer is cut on its own (the *first pass*), the
layers are stacked on alignment pins and bonded, and one *release* cut through the
laminate frees the device.

- A first pass removes, inside the device footprint, what that layer does not
  keep: hinge gaps (rigid and adhesive layers only; the flexible layers stay
  continuous across hinges), body holes, rivet holes and clearance holes (every
  layer).  Nothing else is cut, so every island of device material stays held by
  the web around the device and each layer is one piece.
- The release cut follows the footprint's outline, so it never crosses device
  material and the freed device carries no support material.
- With a kerf, every contour moves half a kerf towards the scrap side, so parts
  come out at their drawn size.

>>> from laminate.design.validation import design_from_mapping
>>> d = design_from_mapping({"name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
...                {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> b = build(d)
>>> rigid, flex = b.layers[0], b.layers[3]
>>> round(rigid.device.area, 3) == round(800 - 20 * b.hinges[0].gap, 3), round(flex.device.area, 3)
(True, 800.0)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.strtree import STRtree

from laminate.manufacture.clearance import ClearanceHole, clearance_holes
from laminate.design.validation import Design, Hinge, hinge_lines, required_gap, validate
from laminate.errors import DesignError
from laminate.geometry import (
    Circle, Point2, Ring, circle_polygons, drop_slivers, held_by, line_ends, polygons, rects_along, rings_of, round_hole,
    split_needles, union, union_rows,
)
from laminate.layup import Layer, flexible_mid_plane
from laminate.tolerance import TOL, Tolerance

if TYPE_CHECKING:
    from laminate.manufacture.supports import Bridge, Relief

# Castellated hinges (laminate.hinges) and bridges with their reliefs (laminate.supports)
# are imported where a design has them: most builds need neither, and making their
# dataclasses costs every start a few milliseconds.

Cut = Ring | Circle


@dataclass(frozen=True, slots=True)
class Label:
    """Text engraved on a layer: lower-left corner and cap height, mm."""

    text: str
    position: Point2
    height: float


@dataclass(frozen=True, slots=True)
class HingeReport:
    """A hinge as built: its line, the gap cut, and the gap its range needs (mm)."""

    bodies: tuple[str, str]
    line: LineString
    gap: float
    range_rad: float
    required_gap: float
    kind: str = "simple"
    name: str = ""  # the design hinge's name; empty: ``first-second``

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, "name", f"{self.bodies[0]}-{self.bodies[1]}")


@dataclass(frozen=True, slots=True)
class RivetHole:
    """A rivet of ``body``: a hole of ``diameter`` through every layer."""

    body: str
    center: Point2
    diameter: float


@dataclass(frozen=True, slots=True)
class LayerBuild:
    """One material layer after its first pass.

    Attributes
    ----------
    device:
        What this layer keeps in the released device.
    removed:
        What the first pass removes (inside the footprint), at drawn size.
    remaining:
        The layer sheet after its first pass: one polygon, device still held by the web.
    cuts:
        The first pass's cut contours (kerf applied); the sheet edge and the
        alignment holes are in :class:`Build`.
    """

    index: int
    layer: Layer
    device: BaseGeometry
    removed: BaseGeometry
    remaining: Polygon
    cuts: tuple[Cut, ...]
    labels: tuple[Label, ...]

    @property
    def file_name(self) -> str:
        """``NN-<layer name>.dxf``."""
        return f"{self.index:02d}-{self.layer.name}.dxf"


@dataclass(frozen=True, slots=True)
class Build:
    """Everything the laser and the press need, computed without touching files."""

    design: Design
    kerf: float
    sheet: Polygon
    footprint: Polygon
    sheet_cut: Ring
    alignment_holes: tuple[Circle, ...]
    alignment_cuts: tuple[Circle, ...]
    layers: tuple[LayerBuild, ...]
    release_cuts: tuple[Cut, ...]
    release_labels: tuple[Label, ...]
    hinges: tuple[HingeReport, ...]
    rivets: tuple[RivetHole, ...]
    clearance_holes: tuple[ClearanceHole, ...]
    outlines: Mapping[str, Polygon]
    tol: Tolerance = TOL
    bridges: tuple[Bridge, ...] = ()
    reliefs: tuple[Relief, ...] = ()

    def body_device(self, body: str, layer_index: int) -> BaseGeometry:
        """The share of layer ``layer_index``'s device material inside ``body``'s outline."""
        return self.layers[layer_index].device.intersection(self.outlines[body])

    @property
    def device(self) -> BaseGeometry:
        """The released device seen from above: the union of every layer's device material.

        Every layer loses the through-holes and reliefs and the rigid and adhesive
        layers lose the hinge gaps as well, so that union is a flexible layer's
        device (the flexible layers keep the most)."""
        flex = [lb.device for lb in self.layers if lb.layer.role == "flexible"]
        if flex and all(lb.device.area <= flex[0].area + self.tol.area for lb in self.layers):
            return drop_slivers(flex[0], self.tol)
        return drop_slivers(union(layer.device for layer in self.layers), self.tol)


# --------------------------------------------------------------------------- features


def _alignment_holes(sheet: Polygon, margin: float, diameter: float) -> tuple[Circle, ...]:
    """Three pin holes in the web, placed so that no flip or turn of the sheet maps
    the pattern onto itself: two bottom corners and one top hole a third of the way
    along (a flipped or turned layer does not fit the pins)."""
    x0, y0, x1, y1 = sheet.bounds
    a = 0.5 * margin
    return (
        Circle((x0 + a, y0 + a), diameter),
        Circle((x1 - a, y0 + a), diameter),
        Circle((x0 + (x1 - x0) / 3.0, y1 - a), diameter),
    )


@dataclass(frozen=True, slots=True)
class _Feature:
    geometry: Polygon
    circle: Circle | None  # set when the feature is a full round hole
    what: str = "a cut-out"  # how an error names it


def _named_features(features: Sequence[_Feature], hits: Sequence[int]) -> str:
    """How an error names the features ``hits`` of one cut-out."""
    return " and ".join(dict.fromkeys(features[h].what for h in hits)) or "a cut-out"


def _cuts(removed: BaseGeometry, features: list[_Feature], kerf: float, tol: Tolerance) -> tuple[Cut, ...]:
    """Cut contours of ``removed``: a CIRCLE where a component is one round hole."""
    geoms = [f.geometry for f in features]
    tree = STRtree(geoms)
    out: list[Cut] = []
    comps = polygons(removed)
    # One bulk query: the hits of component k are found[1][starts[k]:starts[k + 1]], in
    # the order a query of that component alone gives.
    found = tree.query(np.asarray(comps, dtype=object), predicate="intersects")
    starts = np.searchsorted(found[0], np.arange(len(comps) + 1)).tolist()
    hit_lists = found[1].tolist()
    for k, comp in enumerate(comps):
        hits = hit_lists[starts[k]:starts[k + 1]]
        circles = [features[h].circle for h in hits]
        # One round hole, or the same hole twice (two rivet heads landing on one spot).
        if circles and all(c is not None for c in circles) and all(
            math.dist(c.center, circles[0].center) <= tol.merge and abs(c.diameter - circles[0].diameter) <= tol.merge
            for c in circles
        ):
            if circles[0].diameter - kerf <= tol.merge:
                what = _named_features(features, hits)
                raise DesignError(
                    f"kerf {kerf:g} mm closes {what} (diameter {circles[0].diameter:g} mm); the kerf must be "
                    f"smaller than the smallest hole: use a smaller --kerf")
            out.append(circles[0].offset(-0.5 * kerf))
            continue
        shrunk = comp.buffer(-0.5 * kerf, join_style="mitre") if kerf > 0 else comp
        if shrunk.is_empty or len(polygons(shrunk)) != 1:
            x, y = comp.representative_point().coords[0]
            how = "closes" if shrunk.is_empty else "splits"
            what = _named_features(features, hits)
            raise DesignError(
                f"kerf {kerf:g} mm {how} {what} (the cut-out at ({x:.3f}, {y:.3f}) is narrower than the kerf "
                f"somewhere); the kerf must be smaller than the smallest feature: use a smaller --kerf"
            )
        out.extend(rings_of(shrunk, tol))
    return tuple(out)


def _islands_error(design: Design, index: int, lay: Layer, remaining: BaseGeometry,
                   sheet: Polygon, outlines: Mapping[str, Polygon]) -> DesignError:
    boundary = sheet.exterior
    loose = [p for p in polygons(remaining) if not p.intersects(boundary)]
    names = _bodies_in(design, outlines, loose)
    what = ", ".join(f"'{n}'" for n in names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
    return DesignError(
        f"layer '{lay.name}' ({index:02d}): the {lay.role} material of body {what or 'an island'} is cut free by "
        f"hinge gaps and holes and would fall out before lamination ({len(loose)} loose piece(s)); leave part of "
        f"its outline free of hinges so it stays joined to the web, drop a hinge, or set [sheet] supports = "
        f"\"bridges\""
    )


def _at(p: Point2) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def _areas_within(geom: BaseGeometry, shapes: Sequence[Polygon]) -> np.ndarray:
    """Area of ``geom`` inside each of ``shapes``: the pieces of ``geom`` are disjoint,
    so each shape meets only the few a spatial index finds, not all of ``geom``
    (one overlay of the whole layer per body is quadratic in a long chain)."""
    comps = np.asarray(polygons(geom), dtype=object)
    out = np.zeros(len(shapes))
    if len(comps) == 0 or len(shapes) == 0:
        return out
    shapes_arr = np.asarray(shapes, dtype=object)
    si, ci = STRtree(comps).query(shapes_arr, predicate="intersects")
    np.add.at(out, si, shapely.area(shapely.intersection(shapes_arr[si], comps[ci])))
    return out


def _check_rigid_left(design: Design, index: int, lay: Layer, device: BaseGeometry,
                      outlines: Mapping[str, Polygon], reports: Sequence[HingeReport], tol: Tolerance) -> None:
    """Every body keeps some rigid material: a gap wider than the body makes it an empty link."""
    names = [b.name for b in design.bodies]
    shapes = np.asarray([outlines[n] for n in names], dtype=object)
    # A body that holds a whole piece of the material (more than ``tol.area``) keeps
    # some: a predicate says so, and only the other bodies need their overlay.
    comps = np.asarray(polygons(device), dtype=object)
    held = np.zeros(len(names), dtype=bool)
    if len(comps) and len(shapes):
        si, ci = STRtree(comps).query(shapes, predicate="contains")
        held[si[shapely.area(comps)[ci] > tol.area]] = True
    rest = np.flatnonzero(~held).tolist()
    areas = _areas_within(device, [shapes[k] for k in rest])
    for name, area in zip([names[k] for k in rest], areas):
        if area <= tol.area:
            gaps = [f"{r.name} {r.gap:.3f} mm" for r in reports if name in r.bodies]
            raise DesignError(
                f"body '{name}': the hinge gaps ({', '.join(gaps) or 'none'}) and holes leave it no rigid material "
                f"in layer '{lay.name}' ({index:02d}; {outlines[name].area:.3f} mm^2 outline); make the body "
                f"larger or the gaps narrower")


def _bodies_in(design: Design, outlines: Mapping[str, Polygon], pieces: Sequence[BaseGeometry]) -> list[str]:
    """Names of the bodies that hold material of ``pieces``, in the order met."""
    names = list(outlines)
    tree = STRtree([outlines[n] for n in names])
    out: list[str] = []
    for piece in pieces:
        for k in tree.query(piece, predicate="intersects"):
            if names[k] not in out and piece.intersection(outlines[names[k]]).area > 1e-3:
                out.append(names[k])
    return out


def _sheet_less(sheet: Polygon, cut: BaseGeometry, tol: Tolerance) -> BaseGeometry:
    """``sheet`` less ``cut``, needles dropped: what a layer keeps after its first pass.

    When every polygon of ``cut`` is free of holes and lies strictly inside the sheet
    (the usual case: no island), the answer is the sheet with those outlines as holes,
    made directly: the polygons of a :func:`laminate.geometry.union` meet at most at a
    point, so they are valid holes, and an overlay of the whole sheet (the costliest
    step of a long chain's build) is not needed.  Otherwise the overlay decides.
    """
    parts = np.asarray(polygons(cut), dtype=object)
    if len(parts) and not shapely.get_num_interior_rings(parts).any() and shapely.contains_properly(sheet, parts).all():
        return shapely.polygons(sheet.exterior, holes=shapely.get_exterior_ring(parts))
    return drop_slivers(sheet.difference(cut), tol)


def _minus(geoms: Sequence[BaseGeometry], cutters: Sequence[Polygon]) -> list[BaseGeometry]:
    """Each of ``geoms`` less the ``cutters`` that touch it (a spatial index keeps it local)."""
    if not cutters:
        return list(geoms)
    tree = STRtree(list(cutters))
    out = list(geoms)
    gi, ci = tree.query(list(geoms), predicate="intersects")
    hits: dict[int, list[int]] = {}
    for g, c in zip(gi.tolist(), ci.tolist()):
        hits.setdefault(g, []).append(c)
    if hits:
        gs = list(hits)
        cut = union_rows([[cutters[c] for c in hits[g]] for g in gs])
        less = shapely.difference(np.asarray([out[g] for g in gs], dtype=object), np.asarray(cut, dtype=object))
        for g, geom in zip(gs, less):
            out[g] = geom
    return out


def _minus_union(geom: BaseGeometry, cutters: Sequence[Polygon]) -> BaseGeometry:
    """``geom`` less ``cutters``, touching only the polygons of ``geom`` they reach."""
    if not cutters or geom.is_empty:
        return geom
    parts = polygons(geom)
    cut = [p for p in _minus(parts, cutters)]
    out = [q for p in cut for q in polygons(p)]
    return out[0] if len(out) == 1 else shapely.MultiPolygon(out)


def _hold_islands(design: Design, outlines: Mapping[str, Polygon], reports: Sequence[HingeReport],
                  rigid_sides: Sequence[str], passes: dict, first_pass, footprint: Polygon, loose,
                  tol: Tolerance) -> list[Bridge]:
    """Bridges for every island the rigid and adhesive first passes cut free; the
    same bridges go into every rigid and adhesive layer."""
    from laminate.manufacture.supports import HingeSite, bridge_cutters, choose_bridges

    names = [b.name for b in design.bodies]
    index = {n: k for k, n in enumerate(names)}
    sites = [
        HingeSite(r.name, (index[r.bodies[0]], index[r.bodies[1]]), r.line.coords[0], r.line.coords[-1], r.gap,
                  r.kind == "simple")
        for r in reports
    ]
    width = design.sheet.bridge_width
    bridges: list[Bridge] = []
    used: set[tuple[int, int]] = set()
    for side in rigid_sides:
        _, _, device = passes[side]
        if not loose(device):
            continue
        bridges += choose_bridges(sites, names, device, footprint.exterior, width, used, tol,
                                  [outlines[n] for n in names])
        cutters = bridge_cutters(bridges)
        for s in rigid_sides:
            passes[s] = first_pass(s, cutters)
    return bridges


def _check_reliefs(design: Design, reliefs: Sequence[Relief], geoms: Sequence[Polygon],
                   rivets: Sequence[RivetHole], outlines: Mapping[str, Polygon], passes: dict,
                   tol: Tolerance) -> None:
    """A relief may not cut into a rivet head, or split a body in any layer
    (``passes``: the rigid and adhesive first passes without bridges)."""
    head = design.rivets.head_diameter
    if rivets:
        c = np.asarray([r.center for r in reliefs])
        p = np.asarray([rv.center for rv in rivets])
        reach = 0.5 * (np.asarray([r.diameter for r in reliefs]) + head)
        dist = np.hypot(c[:, None, 0] - p[None, :, 0], c[:, None, 1] - p[None, :, 1])
        hit = np.argwhere(dist < reach[:, None] - tol.merge)
        if len(hit):
            k, j = hit[0]
            r, rv = reliefs[k], rivets[j]
            raise DesignError(
                f"relief at ({r.center[0]:.3f}, {r.center[1]:.3f}) (diameter {r.diameter:.3f} mm) cuts into the "
                f"head ({head:g} mm) of the rivet of body '{rv.body}' at ({rv.center[0]:.3f}, {rv.center[1]:.3f}), "
                f"{dist[k, j]:.3f} mm away; move the rivet at least {reach[k]:.3f} mm from the vertex"
            )
    names = list(outlines)
    shapes = np.asarray([outlines[n] for n in names], dtype=object)
    disks = np.asarray(list(geoms), dtype=object)
    disk_tree = STRtree(disks)
    body_tree = STRtree(shapes)

    def split(pieces: np.ndarray) -> tuple[int, int, int] | None:
        """The first piece the reliefs cut in two or more: (piece, disk, parts)."""
        pi, di = disk_tree.query(pieces, predicate="intersects")
        if len(pi) == 0:
            return None
        order = np.argsort(pi, kind="stable")
        pi, di = pi[order], di[order]
        first = np.r_[0, np.flatnonzero(np.diff(pi)) + 1]
        cutters = union_rows([disks[di[a:b]] for a, b in zip(first, np.r_[first[1:], len(pi)])])
        left = shapely.difference(pieces[pi[first]], np.asarray(cutters, dtype=object))
        parts = [sum(1 for q in polygons(g) if q.area > tol.area) for g in left]
        for k, n in enumerate(parts):
            if n > 1:
                return int(pi[first[k]]), int(di[first[k]]), n
        return None

    checks = [np.asarray(polygons(device), dtype=object) for side, (_, _, device) in passes.items()
              if side != "flexible"]
    checks.append(shapes)  # the flexible layers: each body's whole outline
    for pieces in checks:
        found = split(pieces)
        if found is None:
            continue
        k, d, n = found
        rep = shapely.point_on_surface(pieces[k])
        owner = next((names[b] for b in body_tree.query(rep, predicate="within")), "?")
        r = reliefs[d]
        raise DesignError(
            f"relief at ({r.center[0]:.3f}, {r.center[1]:.3f}) (diameter {r.diameter:.3f} mm) leaves body "
            f"'{owner}' in {n} pieces; make [sheet] bridge_width or relief_margin smaller, or "
            f"the body wider at that vertex"
        )


# --------------------------------------------------------------------------- build


def _strip_with_ends(line: LineString, gap: float, a: Polygon, b: Polygon, tol: Tolerance) -> BaseGeometry:
    """The hinge strip clipped to the two bodies, continued past an end of the line
    where both bodies go on beyond it (an outline that bulges past the hinge line's
    end, like the inner arc of an annular sector, would otherwise leave rigid
    slivers in the gap band that collide when the hinge folds).  Each end's cap
    (``gap / 2`` long) is kept where it holds material of both bodies."""
    return _strips(np.asarray([line.coords[0]], dtype=float), np.asarray([line.coords[-1]], dtype=float),
                   np.asarray([gap], dtype=float), [a], [b], tol)[0]


def _simple_strips(reports: Sequence[HingeReport], a: Sequence[Polygon], b: Sequence[Polygon],
                   tol: Tolerance) -> list[BaseGeometry]:
    """:func:`_strip_with_ends` for many simple hinges at once."""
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
    # vertices, noded by _noded_outlines).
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


def _neighbours(design: Design) -> dict[str, list[str]]:
    """Each body's hinged neighbours."""
    neighbours: dict[str, list[str]] = {b.name: [] for b in design.bodies}
    for h in design.hinges:
        neighbours[h.bodies[0]].append(h.bodies[1])
        neighbours[h.bodies[1]].append(h.bodies[0])
    return neighbours


def _noded_outlines(design: Design, tol: Tolerance) -> dict[str, Polygon]:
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
    """:func:`_noded_outlines` one body at a time, each snapped to its neighbours as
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


def _footprint_of(design: Design, tol: Tolerance) -> tuple[dict[str, Polygon], BaseGeometry]:
    """The noded outlines (:func:`_noded_outlines`) and their union, the footprint.

    Every body is snapped to its neighbours' outlines as drawn, all at once; where two
    hinged bodies' shared ends differ in the last bits both ways, each takes the
    other's and the two still differ (a slit: a generated SPM and a rotated T-junction
    chain were refused as "not one connected outline").  Where the union is not one
    polygon, the bodies are snapped again one after the other (:func:`_noded_in_turn`).
    """
    outlines = _noded_outlines(design, tol)
    footprint = shapely.union_all(list(outlines.values()))
    if footprint.geom_type == "Polygon":
        return outlines, footprint
    turn = _noded_in_turn(design, tol)
    again = shapely.union_all(list(turn.values()))
    return (turn, again) if again.geom_type == "Polygon" else (outlines, footprint)



def build(design: Design, kerf: float = 0.0, tol: Tolerance = TOL) -> Build:
    """Compute every layer's first pass, the alignment holes and the release cut.

    Parameters
    ----------
    design:
        A design (validated here again).
    kerf:
        Laser kerf, mm; every contour moves half of it towards the scrap side.

    Raises
    ------
    DesignError
        If the design breaks a rule, or a layer would not stay one piece.
    """
    if not (kerf >= 0.0 and math.isfinite(kerf)):
        raise DesignError(f"kerf {kerf:g} mm must be zero or positive")
    validate(design, tol)
    if kerf >= design.sheet.alignment_hole_diameter - tol.merge:
        raise DesignError(
            f"kerf {kerf:g} mm closes the alignment holes (diameter {design.sheet.alignment_hole_diameter:g} mm); "
            f"the kerf must be smaller than the smallest hole: use a smaller --kerf")
    spec = design.rivets

    # Noded outlines share their hinge edges vertex for vertex.
    outlines, footprint_geom = _footprint_of(design, tol)
    if footprint_geom.geom_type != "Polygon":
        raise DesignError("the bodies do not form one connected outline; join them by hinges along shared edges")
    footprint: Polygon = footprint_geom
    x0, y0, x1, y1 = footprint.bounds
    m = design.sheet.margin
    sheet = box(x0 - m, y0 - m, x1 + m, y1 + m)
    align = _alignment_holes(sheet, m, design.sheet.alignment_hole_diameter)
    align_geom = union(c.polygon(tol) for c in align)

    # Hinges are keyed by position, never by name, so no hinge can shadow another.
    lines = hinge_lines(design, tol)
    needs = [required_gap(design, h) for h in design.hinges]  # (a layup walk behind a cache keyed by the layup)
    reports = tuple(
        HingeReport(h.bodies, line, need if h.gap is None else h.gap, h.range_rad, need, h.kind, h.name)  # hinge_gap_of
        for h, line, need in zip(design.hinges, lines, needs)
    )

    rivets = tuple(RivetHole(b.name, p, spec.diameter) for b in design.bodies for p in b.rivets)
    clearance = clearance_holes(design, lines, tol)

    through: list[_Feature] = []
    for body in design.bodies:
        # A hole that is a circle's polygon (a drawn circle, a round hole table) cuts as a CIRCLE.
        through.extend(_Feature(h, round_hole(h, tol), f"hole {j} of body '{body.name}'") for j, h in enumerate(body.holes))
    rivet_circles = [Circle(r.center, r.diameter) for r in rivets]
    for r, c, poly in zip(rivets, rivet_circles, circle_polygons(rivet_circles, tol)):
        through.append(_Feature(poly, c, f"the rivet hole of body '{r.body}' at {_at(r.center)}"))
    clear_circles = [Circle(ch.center, ch.diameter) for ch in clearance]
    for ch, c, whole in zip(clearance, clear_circles, circle_polygons(clear_circles, tol)):
        full = ch.geometry.area >= whole.area - tol.area
        through.append(_Feature(whole if full else ch.geometry, c if full else None,
                                f"the clearance hole of body '{ch.body}' at {_at(ch.center)}"))
    # Which removal set each layer takes: flexible layers keep the hinges; rigid and
    # adhesive layers lose the gaps, which for castellated hinges differ below and
    # above the flexible mid-plane.
    mid = flexible_mid_plane(design.layup)
    sides = {
        i: "flexible" if lay.role == "flexible" else ("below" if z1 <= mid else "above")
        for i, (lay, (z0, z1)) in enumerate(zip(design.layup.layers, design.layup.z_bounds()))
    }
    pairs = {i: shapely.union_all([outlines[n] for n in h.bodies])  # castellated hinges' cut-outs are clipped to them
             for i, h in enumerate(design.hinges) if h.kind == "castellated"}

    def gap_region(i: int, h: Hinge, rep: HingeReport, side: str) -> BaseGeometry:
        if h.kind == "castellated":
            from laminate.hinges import castellated_cutout

            region = castellated_cutout(rep.line, rep.gap, side, flex_length=h.flex_length, pitch=h.pitch)
            return region.intersection(pairs[i])
        return _strip_with_ends(rep.line, rep.gap, outlines[h.bodies[0]], outlines[h.bodies[1]], tol)

    # Gap regions per hinge and side; a simple hinge's is the same on both sides.
    gap_cache: dict[tuple[int, str], BaseGeometry] = {}

    simple = [i for i, h in enumerate(design.hinges) if h.kind != "castellated"]

    def gap_of(i: int, side: str) -> BaseGeometry:
        h = design.hinges[i]
        key = (i, side if h.kind == "castellated" else "")
        if key not in gap_cache:
            if h.kind != "castellated" and simple:
                # Every simple hinge's strip at once, the first time one is asked for.
                strips = _simple_strips([reports[k] for k in simple],
                                        [outlines[design.hinges[k].bodies[0]] for k in simple],
                                        [outlines[design.hinges[k].bodies[1]] for k in simple], tol)
                gap_cache.update({(k, ""): g for k, g in zip(simple, strips)})
            else:
                gap_cache[key] = gap_region(i, h, reports[i], side)
        return gap_cache[key]

    unions: dict[tuple[int, ...], tuple[list[BaseGeometry], BaseGeometry]] = {}  # the holes' groups, shared by passes

    def first_pass(side: str, cutters: Sequence[Polygon]) -> tuple[list[_Feature], BaseGeometry, BaseGeometry]:
        feats = list(through)
        if side != "flexible":
            gaps = [gap_of(i, side) for i in range(len(design.hinges))]
            feats += [_Feature(g, None, f"the gap of hinge {h.name}")
                      for h, g in zip(design.hinges, _minus(gaps, cutters))]
        # Every feature lies inside the footprint already (holes and rivets are
        # validated inside their bodies, gaps clipped to theirs).
        removed = drop_slivers(union((f.geometry for f in feats), unions), tol)
        # (split_needles: a gap's end along a body's side can leave a needle joining two pieces)
        device = drop_slivers(split_needles(footprint.difference(removed), tol), tol)
        return feats, removed, device

    def loose(device: BaseGeometry) -> bool:
        """Whether a piece of ``device`` touches nothing of the web (the footprint's outline)."""
        comps = polygons(device)
        return bool(comps) and not held_by(comps, footprint.exterior, tol).all()

    # Below and above the flexible mid-plane differ only where a castellated hinge is.
    same = not any(h.kind == "castellated" for h in design.hinges)
    rigid_sides = sorted({s for s in sides.values() if s != "flexible"})
    if same and len(rigid_sides) > 1:
        sides = {i: (rigid_sides[0] if s != "flexible" else s) for i, s in sides.items()}
        rigid_sides = rigid_sides[:1]
    passes = {side: first_pass(side, ()) for side in sorted(set(sides.values()))}
    bridges: list[Bridge] = []
    unbridged = {s: passes[s] for s in rigid_sides}
    if design.sheet.supports == "bridges" and any(loose(passes[s][2]) for s in rigid_sides):
        bridges = _hold_islands(design, outlines, reports, rigid_sides, passes, first_pass, footprint, loose, tol)
    if bridges:
        from laminate.manufacture.supports import reliefs_for

        reliefs = tuple(reliefs_for(bridges, design.sheet.relief_margin, tol))
    else:
        reliefs = ()
    relief_geoms = [Circle(r.center, r.diameter).polygon(tol) for r in reliefs]
    if reliefs:
        _check_reliefs(design, reliefs, relief_geoms, rivets, outlines, unbridged, tol)

    variants: dict[str, tuple[BaseGeometry, BaseGeometry, BaseGeometry, tuple[Cut, ...]]] = {}
    for side, (feats, removed, device) in passes.items():
        # Needles of no area (where cut edges meet at a point) are not pieces.
        remaining = _sheet_less(sheet, union([removed, align_geom]), tol)
        if remaining.geom_type != "Polygon":
            i = next(i for i, s in sides.items() if s == side)
            raise _islands_error(design, i, design.layup.layers[i], remaining, sheet, outlines)
        cuts = _cuts(removed, feats, kerf, tol) if feats else ()
        freed = _minus_union(device, relief_geoms)
        if side == "flexible" and reliefs and len(polygons(freed)) > len(polygons(device)):
            raise DesignError(
                f"the reliefs ({len(reliefs)}, up to {max(r.diameter for r in reliefs):.3f} mm) cut the flexible "
                f"layers, and with them the released device, into {len(polygons(freed))} pieces; make [sheet] "
                f"bridge_width or relief_margin smaller, or the hinges longer"
            )
        variants[side] = (removed, freed, remaining, cuts)

    label_h = min(0.35 * m, 3.0)
    label_x = sheet.bounds[0] + 0.5 * m + design.sheet.alignment_hole_diameter + label_h
    label_y = sheet.bounds[1] + 0.5 * (m - label_h)
    top_rigid = max(i for i, lay in enumerate(design.layup.layers) if lay.role == "rigid")
    note_labels = tuple(
        Label(str(n["text"]), (float(n["x"]), float(n["y"])), float(n.get("height", label_h)))
        for n in design.notes.get("labels", ())
    )

    layers = []
    checked: set[str] = set()
    for i, lay in enumerate(design.layup.layers):
        removed, device, remaining, cuts = variants[sides[i]]
        if lay.role == "rigid" and sides[i] not in checked:
            checked.add(sides[i])
            _check_rigid_left(design, i, lay, device, outlines, reports, tol)
        if remaining.geom_type != "Polygon":
            raise _islands_error(design, i, lay, remaining, sheet, outlines)
        labels = (Label(f"{i:02d} {lay.name} - {design.name}", (label_x, label_y), label_h),)
        if i == top_rigid:
            labels += note_labels
        layers.append(LayerBuild(i, lay, device, removed, remaining, cuts, labels))

    # The release follows the footprint, less the reliefs that reach its edge;
    # reliefs inside it are round holes of their own.
    inner = [k for k, g in enumerate(relief_geoms) if footprint.contains(g)]
    edge = [g for k, g in enumerate(relief_geoms) if k not in set(inner)]
    freed = footprint.difference(union(edge)) if edge else footprint
    grown = freed.buffer(0.5 * kerf, join_style="mitre") if kerf > 0 else freed
    release = tuple(rings_of(grown, tol)) + tuple(
        Circle(reliefs[k].center, reliefs[k].diameter).offset(-0.5 * kerf) for k in inner)
    sheet_cut = rings_of(sheet.buffer(0.5 * kerf, join_style="mitre") if kerf > 0 else sheet, tol)[0]
    return Build(
        design=design,
        kerf=kerf,
        sheet=sheet,
        footprint=footprint,
        sheet_cut=sheet_cut,
        alignment_holes=align,
        alignment_cuts=tuple(c.offset(-0.5 * kerf) for c in align),
        layers=tuple(layers),
        release_cuts=release,
        release_labels=(Label(f"release - {design.name}", (label_x, label_y), label_h),),
        hinges=reports,
        rivets=rivets,
        clearance_holes=tuple(clearance),
        outlines=MappingProxyType(outlines),
        tol=tol,
        bridges=tuple(bridges),
        reliefs=reliefs,
    )
