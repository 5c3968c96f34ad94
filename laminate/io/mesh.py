"""3D preview meshes: one solid per body and layer, folded states, GLB and STL, collisions.

Every layer's device material (what the released device keeps of it) is split by
body (:meth:`laminate.Build.body_device`: the flexible material in a hinge gap is
split at the hinge line) and extruded with manifold3d between the layer's faces,
holes included, so every solid is a closed, oriented 2-manifold.

Folded states move each body rigidly (:mod:`laminate.fold.tree`).  With the ``"arc"``
hinge model the flexible material of each free flexure is bent along the arc too
(cut out with a box over its half of the strip, refined, mapped point by point and
united again with the rest); rigid and adhesive layers never reach into the free
flexure, so they only move.  Layers off the flexible mid-plane stretch or shrink
in the bend, as the real sheet does, so their volume changes by ``-w phi / L`` of
the bent part (``w`` the layer's height over the mid-plane).  With the ``"pin"`` model, and for poses given as
rotations (:func:`posed_solids`, the spherical five-bar), the flexible halves
move with their bodies: near a folded hinge they overlap one another, which the
collision check ignores for hinged pairs.

Exporters return bytes: GLB (one node per solid named ``body/layer``, one
material per laminate material, coordinates in metres as glTF requires) and
binary STL (everything, mm).

>>> from laminate.design.parse import design_from_mapping
>>> from laminate.manufacture.process import build
>>> d = design_from_mapping({"name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
...                {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> b = build(d)
>>> solids = flat_solids(b)
>>> len(solids), solids[0].name
(14, 'a/rigid-bottom')
>>> expected = sum(lb.device.area * lb.layer.thickness for lb in b.layers)
>>> abs(sum(s.volume for s in solids) - expected) < 1e-6 * expected
True
>>> to_glb(solids)[:4]
b'glTF'
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import manifold3d
import numpy as np
import shapely
import trimesh
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from laminate.fold.mechanism import Mechanism
from laminate.fold.solve import FoldState
from laminate.fold.tree import FoldTree, HingeAxis, Model, bend, check_angles, fold_transforms, fold_tree
from laminate.geometry import polygons, shape_from_corner, union_rows
# The files of solids (GLB, STL) and the manifest's summary are laminate.io.meshfile's,
# re-exported here, where callers have always found them.
from laminate.io.meshfile import GLTF_SCALE, scene, summary, to_glb, to_stl
from laminate.layup import flexible_mid_plane
from laminate.manufacture.values import Build
from laminate.tolerance import TOL, Tolerance



@dataclass(frozen=True, slots=True, eq=False)
class Solid:
    """One body's share of one layer, as a closed manifold in mm."""

    body: str
    layer: str
    layer_index: int
    role: str
    material: str
    color: str
    thickness: float
    manifold: manifold3d.Manifold = field(repr=False)
    density: float | None = None  # g/cm^3, the layer's own material's (None: it gives none)

    @property
    def name(self) -> str:
        """``body/layer``, the GLB node name."""
        return f"{self.body}/{self.layer}"

    @property
    def volume(self) -> float:
        """mm^3."""
        return float(self.manifold.volume())

    def trimesh(self) -> trimesh.Trimesh:
        """The solid as a :class:`trimesh.Trimesh` (mm)."""
        mesh = self.manifold.to_mesh64()
        return trimesh.Trimesh(
            vertices=np.asarray(mesh.vert_properties, dtype=float)[:, :3],
            faces=np.asarray(mesh.tri_verts, dtype=np.int64),
            process=False,
        )

    def moved(self, manifold: manifold3d.Manifold) -> Solid:
        """The same body and layer with another shape."""
        return Solid(self.body, self.layer, self.layer_index, self.role, self.material, self.color,
                     self.thickness, manifold, self.density)


@dataclass(frozen=True, slots=True)
class Collision:
    """Two bodies whose solids overlap by ``volume`` mm^3 in some pose.

    ``layers`` names the overlapping layer pairs (layer of the first body, of the second).
    """

    bodies: tuple[str, str]
    volume: float
    layers: tuple[tuple[str, str], ...]


# --------------------------------------------------------------------------- solids


def _contours(geom: BaseGeometry) -> list[np.ndarray]:
    """The rings of a polygonal region as manifold3d takes them (positive fill rule:
    exteriors counter-clockwise, holes clockwise, as shapely orients them), unclosed."""
    contours = []
    for poly in polygons(shapely.orient_polygons(geom)):
        for ring in (poly.exterior, *poly.interiors):
            contours.append(np.ascontiguousarray(shapely.get_coordinates(ring)[:-1]))
    return contours


def _cross_section(contours: Sequence[np.ndarray]) -> manifold3d.CrossSection:
    """A manifold3d cross-section of :func:`_contours`."""
    # Positive is the fill rule of manifold3d 3.x's default and 4.x's only one (4.0 dropped FillRule).
    fill_rule = getattr(manifold3d, "FillRule", None)
    if fill_rule is not None:
        return manifold3d.CrossSection(list(contours), fill_rule.Positive)
    return manifold3d.CrossSection(list(contours))


def extrude(geom: BaseGeometry, z0: float, z1: float, cache: dict | None = None) -> manifold3d.Manifold:
    """The prism over ``geom`` (polygons with holes) from ``z0`` to ``z1``, mm.

    With ``cache`` (the caller's dict), a region of a shape met before (its rings the same
    to ``TOL.merge`` up to a translation: a tessellation's repeated panels) is that prism
    moved, not extruded again.
    """
    if geom.is_empty or not polygons(geom):
        return manifold3d.Manifold()
    contours = _contours(geom)
    if cache is None:
        return manifold3d.Manifold.extrude(_cross_section(contours), z1 - z0).translate((0.0, 0.0, z0))
    lo, rel = shape_from_corner(np.concatenate(contours))
    key = (z1 - z0, tuple(len(c) for c in contours), rel)
    if key not in cache:
        cache[key] = manifold3d.Manifold.extrude(_cross_section([c - lo for c in contours]), z1 - z0)
    return cache[key].translate((float(lo[0]), float(lo[1]), z0))


def body_shares(build: Build, layer_index: int, names: Sequence[str]) -> list[BaseGeometry]:
    """:meth:`laminate.Build.body_device` of every body in ``names`` for one layer, at once.

    A layer's device is a few pieces, one of which (a flexible layer: the whole sheet)
    may hold every body; intersecting each outline with that piece would walk the whole
    sheet per body, quadratic in a big tessellation.  A piece is its shell less its holes
    (disjoint, inside it), so a body's share is its outline cut by the shells it meets,
    less the holes it meets, each found by a spatial index: work near the body only.
    """
    pieces = np.asarray(polygons(build.layers[layer_index].device), dtype=object)
    out: list[BaseGeometry] = [Polygon()] * len(names)
    if not len(pieces) or not len(names):
        return out
    outlines = np.asarray([build.outlines[n] for n in names], dtype=object)
    shells = shapely.polygons(shapely.get_exterior_ring(pieces))
    oi, si = shapely.STRtree(shells).query(outlines, predicate="intersects")
    cut = shapely.intersection(outlines[oi], shells[si])
    rings, owner = shapely.get_rings(pieces, return_index=True)
    first = np.r_[0, np.flatnonzero(np.diff(owner)) + 1]  # each piece's exterior ring comes first
    inner = np.setdiff1d(np.arange(len(rings)), first)
    holes = shapely.polygons(rings[inner])
    by_body: dict[int, list] = {}
    for o, c in zip(oi.tolist(), cut):
        by_body.setdefault(o, []).append(c)
    gone: dict[int, list] = {}
    if len(holes):
        ho, hi = shapely.STRtree(holes).query(outlines, predicate="intersects")
        for o, h in zip(ho.tolist(), hi.tolist()):
            gone.setdefault(o, []).append(holes[h])
    keys = sorted(by_body)
    kept = union_rows([by_body[k] for k in keys])
    lost = union_rows([gone.get(k, []) for k in keys])
    for k, a, b in zip(keys, kept, lost):
        out[k] = a if b.is_empty else a.difference(b)
    return out


#: Width a slit is cut with in the solids (mm) when the kerf is narrower: a laser's own
#: kerf, about what it removes, and wide enough for a preview to show the slit.
SLIT_WIDTH = 0.1


def _slit_cutters(build: Build) -> dict[tuple[str, int], BaseGeometry]:
    """What each body's slits take out of each layer they cut, as strips ``max(kerf,
    SLIT_WIDTH)`` wide (the release's slits cut every layer)."""
    width = max(build.kerf, SLIT_WIDTH)
    every = tuple(range(len(build.layers)))
    strips: dict[tuple[str, int], list[BaseGeometry]] = {}
    for sl in build.slits:
        strip = shapely.buffer(shapely.linestrings(sl.path.points), 0.5 * width, cap_style="flat")
        for i in sl.layers or every:
            strips.setdefault((sl.body, i), []).append(strip)
    return {k: shapely.union_all(v) for k, v in strips.items()}


def flat_solids(build: Build, tol: Tolerance = TOL) -> tuple[Solid, ...]:
    """Every body's share of every layer, flat, stacked from z = 0; empty shares are left out.

    A body's share is what the layer keeps of it: its per-layer cuts taken out, nothing
    on a layer it is not on; its slits are cut :data:`SLIT_WIDTH` (or the kerf) wide in
    the layers they cut.  Solids come body by body (design order), each body's layers
    bottom first.
    """
    bounds = build.design.layup.z_bounds()
    names = [b.name for b in build.design.bodies]
    shares = [body_shares(build, lb.index, names) for lb in build.layers]
    slit_cuts = _slit_cutters(build) if build.slits else {}
    prisms: dict = {}  # the prisms made, by shape: a sheet of repeated panels extrudes each shape once
    out = []
    for k, name in enumerate(names):
        for lb in build.layers:
            share = shares[lb.index][k]
            if (name, lb.index) in slit_cuts:
                share = share.difference(slit_cuts[name, lb.index])
            if share.area <= tol.area:
                continue
            z0, z1 = bounds[lb.index]
            m = lb.layer.material
            out.append(Solid(name, lb.layer.name, lb.index, lb.layer.role, m.name, m.color,
                             lb.layer.thickness, extrude(share, z0, z1, prisms), m.density))
    return tuple(out)


def _affine(t: np.ndarray) -> list[list[float]]:
    """A 4x4 motion as manifold3d's 3x4 matrix."""
    return np.asarray(t, dtype=float)[:3, :].tolist()


def posed_solids(solids: Sequence[Solid], motions: Mapping[str, np.ndarray]) -> tuple[Solid, ...]:
    """Each solid moved rigidly by its body's 4x4 motion (bodies not named stay put)."""
    return tuple(s.moved(s.manifold.transform(_affine(motions[s.body]))) if s.body in motions else s
                 for s in solids)


def _strip_box(axis: HingeAxis, s0: float, s1: float, z0: float, z1: float) -> manifold3d.Manifold:
    """The box over the hinge segment between ``s0`` and ``s1`` across it (world frame)."""
    d, n = np.asarray(axis.direction), np.asarray(axis.normal)
    o = np.array([axis.origin[0], axis.origin[1], 0.0]) + s0 * n
    frame = np.column_stack([d, n, [0.0, 0.0, 1.0], o + np.array([0.0, 0.0, z0])])  # (t, s, z), det +1
    return manifold3d.Manifold.cube((axis.length, s1 - s0, z1 - z0)).transform(frame.tolist())


def _bend_segments(axis: HingeAxis, phi: float, tol: Tolerance) -> int:
    """Pieces per half-strip so the bent faces stay within ``tol.chord`` of the arc."""
    radius = axis.gap / abs(phi)
    # The largest angle a chord may span at this radius: 2 acos(1 - chord / r), written stably.
    step = 4.0 * math.asin(math.sqrt(min(1.0, tol.chord / (2.0 * radius))))
    return max(2, math.ceil(0.5 * abs(phi) / step))


def folded_solids(
    build: Build,
    angles: Mapping[str, float],
    root: str | None = None,
    model: Model = "arc",
    tol: Tolerance = TOL,
    solids: Sequence[Solid] | None = None,
) -> tuple[Solid, ...]:
    """The solids of ``build`` folded by ``angles`` (hinge name -> radians) from ``root``.

    Raises
    ------
    laminate.DesignError
        For a loop of hinges, an unknown hinge or root, or an angle beyond a hinge's range.
    """
    tree = fold_tree(build, root)
    check_angles(tree, angles, tol)
    flat = flat_solids(build, tol) if solids is None else tuple(solids)
    motions = fold_transforms(tree, angles, model)
    if model == "pin":
        return posed_solids(flat, motions)
    return tuple(_fold_arc(s, tree, angles, motions, tol) if s.role == "flexible" else
                 s.moved(s.manifold.transform(_affine(motions[s.body]))) for s in flat)


def solved_solids(flat: Sequence[Solid], mech: Mechanism, state: FoldState, tol: Tolerance = TOL
                  ) -> tuple[Solid, ...]:
    """The flat solids posed as a solved fold (:func:`laminate.fold.solve.solve_fold`).

    Under the pin model every body moves rigidly; under the arc model each hinge's
    flexible half-strips bend along the arc from their parent body's pose (loop joints
    too: a closed pose puts both of a loop joint's bodies where the arc needs them).
    """
    if state.model == "pin":
        return posed_solids(flat, state.poses)
    axes = tuple(j.axis for j in mech.joints if j.kind == "hinge")
    tree = FoldTree(state.root or "", mech.bodies, axes, mech.mid_plane)
    return tuple(_fold_arc(s, tree, state.angles, state.poses, tol) if s.role == "flexible" else
                 s.moved(s.manifold.transform(_affine(state.poses[s.body]))) for s in flat)


def _fold_arc(solid: Solid, tree: FoldTree, angles: Mapping[str, float],
              motions: Mapping[str, np.ndarray], tol: Tolerance) -> Solid:
    """A flexible solid with its hinge half-strips bent along the arcs, the rest moved rigidly."""
    rest = solid.manifold
    # A box through the whole layer and past both faces, so its cut faces are never coplanar.
    z0, z1 = rest.bounding_box()[2] - solid.thickness, rest.bounding_box()[5] + solid.thickness
    pieces = []
    for ax in tree.axes:
        phi = float(angles.get(ax.name, 0.0))
        if solid.body not in (ax.parent, ax.child) or abs(phi) <= tol.angle:
            continue  # a flat hinge: nothing to bend
        half = 0.5 * ax.gap
        s0, s1 = (-half, 0.0) if solid.body == ax.parent else (0.0, half)
        box = _strip_box(ax, s0, s1, z0, z1)
        piece = rest ^ box
        if piece.is_empty():
            continue
        rest = rest - box
        outer = np.asarray(motions[ax.parent])

        def warp(p: np.ndarray, ax: HingeAxis = ax, phi: float = phi, outer: np.ndarray = outer) -> np.ndarray:
            q = bend(ax, phi, p, tol)
            return q @ outer[:3, :3].T + outer[:3, 3]

        pieces.append(piece.refine(_bend_segments(ax, phi, tol)).warp_batch(warp))
    moved = rest.transform(_affine(motions[solid.body]))
    if not pieces:
        return solid.moved(moved)
    return solid.moved(manifold3d.Manifold.batch_boolean([moved, *pieces], manifold3d.OpType.Add))


# --------------------------------------------------------------------------- collisions


def _box_overlap(a: tuple, b: tuple) -> float:
    """Volume of the intersection of two bounding boxes (xmin, ymin, zmin, xmax, ymax, zmax)."""
    return math.prod(max(0.0, min(a[i + 3], b[i + 3]) - max(a[i], b[i])) for i in range(3))


def _near_bodies(boxes: Sequence[Sequence[tuple]], limit: float) -> list[tuple[int, int]]:
    """The pairs ``(i, j)``, ``i < j`` in order, of bodies whose bounding boxes (each
    the hull of its solids' ``boxes``) share more than ``limit`` mm^3: no other pair's
    solids can overlap by more.  A 2D tree finds the boxes that meet in plan, so a
    sheet of hundreds of panels asks a few per panel, not every pair."""
    import shapely

    if len(boxes) < 2:
        return []
    per = [np.asarray(b, dtype=float).reshape(-1, 6) for b in boxes]
    hull = np.array([np.concatenate([b[:, :3].min(axis=0), b[:, 3:].max(axis=0)]) for b in per])
    plans = shapely.box(hull[:, 0], hull[:, 1], hull[:, 3], hull[:, 4])
    i, j = shapely.STRtree(plans).query(plans)  # (envelopes that meet)
    keep = i < j
    i, j = i[keep], j[keep]
    side = np.minimum(hull[i, 3:], hull[j, 3:]) - np.maximum(hull[i, :3], hull[j, :3])
    near = np.prod(np.maximum(side, 0.0), axis=1) > limit
    order = np.lexsort((j[near], i[near]))
    return list(zip(i[near][order].tolist(), j[near][order].tolist()))


def default_min_volume(solids: Sequence[Solid], tol: Tolerance = TOL) -> float:
    """Overlaps below this (mm^3) are contact, not collision: ``tol.area`` through the
    thinnest layer, far above the rounding of faces that merely touch."""
    thinnest = min((s.thickness for s in solids), default=tol.merge)
    return tol.area * max(thinnest, tol.merge)


def collisions(
    solids: Sequence[Solid],
    hinged: Iterable[tuple[str, str]] = (),
    min_volume: float | None = None,
    tol: Tolerance = TOL,
    skip: Iterable[tuple[str, str]] = (),
    allowance: Callable[[str, str], manifold3d.Manifold] | None = None,
) -> tuple[Collision, ...]:
    """Pairs of bodies whose solids overlap by more than ``min_volume`` mm^3.

    For a ``hinged`` pair the flexible solids are not compared with one another:
    they are one sheet across the hinge, split at the hinge line, and a rigid pose
    of the two halves overlaps near the hinge without any real collision.  Every
    other pair of layers counts.  Pairs in ``skip`` are not checked at all.
    ``allowance(a, b)``, where given, is space whose overlap of ``a`` and ``b``
    does not count (:func:`pin_allowance`); it is asked only of pairs that overlap.
    """
    limit = default_min_volume(solids, tol) if min_volume is None else min_volume
    pairs = {frozenset(p) for p in hinged}
    skipped = {frozenset(p) for p in skip}
    by_body: dict[str, list[Solid]] = {}
    for s in solids:
        by_body.setdefault(s.body, []).append(s)
    names = list(by_body)
    box = {id(s): s.manifold.bounding_box() for s in solids}
    out = []
    for i, j in _near_bodies([[box[id(s)] for s in by_body[n]] for n in names], limit):
        a, b = names[i], names[j]
        if frozenset((a, b)) in skipped:
            continue
        skip_flex = frozenset((a, b)) in pairs
        total, where = 0.0, []
        for sa in by_body[a]:
            for sb in by_body[b]:
                if skip_flex and sa.role == "flexible" and sb.role == "flexible":
                    continue
                # Solids whose boxes share less than the limit cannot overlap by more.
                if _box_overlap(box[id(sa)], box[id(sb)]) <= limit:
                    continue
                both = sa.manifold ^ sb.manifold
                v = float(both.volume())
                if v > limit and allowance is not None:
                    v = float((both - allowance(a, b)).volume())
                if v > limit:
                    total += v
                    where.append((sa.layer, sb.layer))
        if where:
            out.append(Collision((a, b), total, tuple(where)))
    return tuple(out)


@dataclass(frozen=True, slots=True, eq=False)
class BodyShape:
    """One body's layers united: ``rigid`` (rigid and adhesive layers) and ``flexible``.

    For checking many poses (a workspace sweep): unite once, then move and intersect.
    """

    body: str
    rigid: manifold3d.Manifold = field(repr=False)
    flexible: manifold3d.Manifold = field(repr=False)

    def moved(self, motion: np.ndarray) -> BodyShape:
        m = _affine(motion)
        return BodyShape(self.body, self.rigid.transform(m), self.flexible.transform(m))


def body_shapes(solids: Sequence[Solid]) -> dict[str, BodyShape]:
    """The :class:`BodyShape` of every body of ``solids``."""
    groups: dict[str, tuple[list, list]] = {}
    for s in solids:
        groups.setdefault(s.body, ([], []))[s.role == "flexible"].append(s.manifold)

    def unite(ms: list) -> manifold3d.Manifold:
        if not ms:
            return manifold3d.Manifold()
        return ms[0] if len(ms) == 1 else manifold3d.Manifold.batch_boolean(ms, manifold3d.OpType.Add)

    return {b: BodyShape(b, unite(r), unite(f)) for b, (r, f) in groups.items()}


def shape_collisions(
    shapes: Mapping[str, BodyShape], hinged: Iterable[tuple[str, str]] = (), limit: float = 0.0,
    skip: Iterable[tuple[str, str]] = (),
) -> tuple[tuple[tuple[str, str], float], ...]:
    """``((body, body), volume)`` for every pair of bodies overlapping by more than ``limit`` mm^3.

    The same rules as :func:`collisions` (hinged pairs' flexible layers are not
    compared, ``skip`` pairs not at all), body against body rather than layer by layer.
    """
    pairs = {frozenset(p) for p in hinged}
    skipped = {frozenset(p) for p in skip}
    names = list(shapes)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if frozenset((a, b)) in skipped:
                continue
            sa, sb = shapes[a], shapes[b]
            checks = [(sa.rigid, sb.rigid), (sa.rigid, sb.flexible), (sa.flexible, sb.rigid)]
            if frozenset((a, b)) not in pairs:
                checks.append((sa.flexible, sb.flexible))
            total = 0.0
            for x, y in checks:
                if x.is_empty() or y.is_empty() or _box_overlap(x.bounding_box(), y.bounding_box()) <= limit:
                    continue
                total += float((x ^ y).volume())
            if total > limit:
                out.append(((a, b), total))
    return tuple(out)


def pin_allowance(build: Build, state: FoldState) -> Callable[[str, str], manifold3d.Manifold]:
    """Where a pin pose is not to be believed, for :func:`collisions`' ``allowance``.

    A pin turns each body about its hinge line at the flexible mid-plane; the real
    sheet bends along the gap (the arc the gap is sized for), which puts the body up
    to a laminate's thickness elsewhere near the hinge.  So around the axis of every
    folded hinge of either body, within ``gap / 2`` plus the laminate's thickness of
    it, an overlap is the pin's, not the design's: the pop-up box's walls, erected
    on pins, met by 0.21 mm along each corner where under the arc they just touch.
    Panels stacked into each other far from their hinges still count.
    """
    mid = flexible_mid_plane(build.design.layup)
    reach = build.design.layup.thickness
    by_body: dict[str, list[int]] = {}
    for i, h in enumerate(build.hinges):
        for n in h.bodies:
            by_body.setdefault(n, []).append(i)
    zones: dict[int, manifold3d.Manifold] = {}

    def zone(i: int) -> manifold3d.Manifold:
        if i not in zones:
            h = build.hinges[i]
            pose = np.asarray(state.poses[h.bodies[0]], dtype=float)
            (x0, y0), (x1, y1) = h.line.coords[0], h.line.coords[-1]
            p0 = (pose @ np.array([x0, y0, mid, 1.0]))[:3]
            p1 = (pose @ np.array([x1, y1, mid, 1.0]))[:3]
            zones[i] = _around(p0, p1, 0.5 * h.gap + reach)
        return zones[i]

    def allowance(a: str, b: str) -> manifold3d.Manifold:
        folded = [i for n in (a, b) for i in by_body.get(n, ())
                  if abs(state.angles.get(build.hinges[i].name, 0.0)) > 1e-9]
        if not folded:
            return manifold3d.Manifold()
        return manifold3d.Manifold.batch_boolean([zone(i) for i in dict.fromkeys(folded)], manifold3d.OpType.Add)

    return allowance


def _around(p0: np.ndarray, p1: np.ndarray, r: float, segments: int = 48) -> manifold3d.Manifold:
    """A round bar of radius ``r`` (its polygon outside the circle) along ``p0``-``p1``,
    reaching ``r`` past both ends."""
    v = p1 - p0
    length = float(np.linalg.norm(v))
    u = v / length
    outer = r / math.cos(math.pi / segments)  # the polygon's sides touch the circle, never cut into it
    bar = manifold3d.Manifold.cylinder(length + 2 * r, outer, outer, segments).translate((0.0, 0.0, -r))
    # The rotation taking +z to u (Rodrigues), then the move to p0.
    z = np.array([0.0, 0.0, 1.0])
    k = np.cross(z, u)
    sin, cos = float(np.linalg.norm(k)), float(z @ u)
    if sin < 1e-12:
        rot = np.eye(3) if cos > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = k / sin
        kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        rot = np.eye(3) + sin * kx + (1.0 - cos) * kx @ kx
    return bar.transform(np.hstack([rot, p0[:, None]]).tolist())


def fold_collisions(solids: Sequence[Solid], build: Build, state: FoldState,
                    min_volume: float | None = None, tol: Tolerance = TOL) -> tuple[Collision, ...]:
    """The collision check of a solved fold, as ``laminate preview`` and ``laminate
    view`` make it: bodies that form one flexible sheet (:func:`sheet_pairs`) do not
    compare their flexible layers; under the pin model hinged pairs are held to their
    range by the solver instead of checked solid against solid (a pin folds the rigid
    layers of a real gap into each other near the hinge), and overlaps near folded
    hinges are the pin's (:func:`pin_allowance`)."""
    sheet = sheet_pairs(build)
    if state.model != "pin":
        return collisions(solids, sheet, min_volume, tol)
    return collisions(solids, sheet, min_volume, tol, skip=hinged_pairs(build), allowance=pin_allowance(build, state))


def hinged_pairs(build: Build) -> tuple[tuple[str, str], ...]:
    """The body pairs joined by a hinge."""
    return tuple(h.bodies for h in build.hinges)


def sheet_pairs(build: Build) -> tuple[tuple[str, str], ...]:
    """The body pairs whose flexible layers are one sheet: every hinged pair, and
    every pair whose outlines meet elsewhere, as the panels around a tessellation's
    vertex meet at its corner.

    Passed as ``hinged`` to :func:`collisions`, their flexible solids are not
    compared: folded, panels that share a corner overlap there by the sheet's
    thickness (the pin model turns each about the vertex at the mid-plane) though
    the sheet only bends.  Their rigid layers still are; the rigid material is cut
    back from every hinge, so a real collision of two such panels shows there.
    """
    import shapely

    names = list(build.outlines)
    geoms = [build.outlines[n] for n in names]
    i, j = shapely.STRtree(geoms).query(geoms, predicate="intersects")
    out = list(hinged_pairs(build))
    seen = {frozenset(p) for p in out}
    for a, b in zip(i.tolist(), j.tolist()):
        pair = frozenset((names[a], names[b]))
        if a < b and pair not in seen:
            seen.add(pair)
            out.append((names[a], names[b]))
    return tuple(out)


__all__ = [
    "BodyShape",
    "Collision",
    "GLTF_SCALE",
    "SLIT_WIDTH",
    "Solid",
    "collisions",
    "body_shapes",
    "default_min_volume",
    "extrude",
    "body_shares",
    "flat_solids",
    "fold_collisions",
    "folded_solids",
    "hinged_pairs",
    "pin_allowance",
    "posed_solids",
    "scene",
    "shape_collisions",
    "sheet_pairs",
    "solved_solids",
    "summary",
    "to_glb",
    "to_stl",
]
