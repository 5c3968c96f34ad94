"""First-pass layers: what each layer's own cut removes inside the device footprint.

Every layer loses the through-cuts (body holes, rivet and clearance holes); the rigid
and adhesive layers lose the hinge gaps as well, which for castellated hinges differ
below and above the flexible mid-plane.  So a build has at most three first passes
(its *sides*: ``"below"``, ``"above"``, ``"flexible"``), each shared by the layers of
that side; :func:`first_pass` makes one, :func:`finish_passes` cuts its contours and
the sheet around it, and :func:`layer_builds` gives each layer its pass.  A design
with per-layer geometry (cuts, bodies on some layers only, first-pass slits) splits a
side's layers further by what else they lose (:mod:`laminate.manufacture.layered`);
each pass is then named ``"<side>/<layer>"``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.strtree import STRtree

from laminate.design.layers import body_layers
from laminate.design.values import Design
from laminate.errors import DesignError
from laminate.geometry import (
    Circle, Point2, crossing_circle_polygons, drop_slivers, held_by, polygons, round_hole, split_needles, union,
    union_rows,
)
from laminate.layup import flexible_mid_plane
from laminate.manufacture.clearance import ClearanceHole
from laminate.manufacture.cuts import Feature, cut_contours
from laminate.manufacture.layer_checks import check_rigid_left, islands_error, loose_pieces
from laminate.manufacture.layered import side_of
from laminate.manufacture.strips import GapRegions, gap_region
from laminate.manufacture.values import Cut, HingeReport, Label, LayerBuild, RivetHole, ScrapIsland, SlitCut
from laminate.tolerance import Tolerance

if TYPE_CHECKING:
    from laminate.manufacture.supports import Relief


def _at(p: Point2) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def through_features(design: Design, rivets: Sequence[RivetHole], clearance: Sequence[ClearanceHole],
                     tol: Tolerance) -> list[Feature]:
    """What every layer's first pass removes: body holes, rivet holes and clearance holes."""
    through: list[Feature] = []
    for body in design.bodies:
        # A hole that is a circle's polygon (a drawn circle, a round hole table) cuts as a CIRCLE.
        through.extend(Feature(h, round_hole(h, tol), f"hole {j} of body '{body.name}'")
                       for j, h in enumerate(body.holes))
    # Circles that cross are one cut-out wherever the design lies (crossing_circle_polygons).
    # The clearance holes' wholes are those clearance_holes clipped, but for a rim point a
    # head grazing its neighbour (dropped there) may have added: a full one cuts the circle.
    rivet_circles = [Circle(r.center, r.diameter) for r in rivets]
    for r, c, poly in zip(rivets, rivet_circles, crossing_circle_polygons(rivet_circles, tol)):
        through.append(Feature(poly, c, f"the rivet hole of body '{r.body}' at {_at(r.center)}"))
    clear_circles = [Circle(ch.center, ch.diameter) for ch in clearance]
    for ch, c, whole in zip(clearance, clear_circles, crossing_circle_polygons(clear_circles, tol)):
        full = ch.geometry.area >= whole.area - tol.area
        through.append(Feature(whole if full else ch.geometry, c if full else None,
                               f"the clearance hole of body '{ch.body}' at {_at(ch.center)}"))
    return through


def scrap_islands(finished: Mapping[str, Finished], sides: Mapping[int, str]) -> tuple[ScrapIsland, ...]:
    """The scrap every side's pass cuts free, with the layers that cut it."""
    out = []
    for side, done in finished.items():
        layers = tuple(i for i, s in sides.items() if s == side)
        for piece in done.scrap:
            c = piece.representative_point()
            out.append(ScrapIsland((float(c.x), float(c.y)), float(piece.area), layers))
    return tuple(out)


def layer_sides(design: Design) -> tuple[dict[int, str], list[str]]:
    """Which first pass each layer takes (layer index -> side), and the rigid and adhesive
    sides among them: ``"flexible"`` for flexible layers, else ``"below"`` or ``"above"``
    the flexible mid-plane, one of the two only where no hinge is castellated (the two
    passes differ only there)."""
    mid = flexible_mid_plane(design.layup)
    sides = {
        i: "flexible" if lay.role == "flexible" else ("below" if z1 <= mid else "above")
        for i, (lay, (z0, z1)) in enumerate(zip(design.layup.layers, design.layup.z_bounds()))
    }
    same = not any(h.kind == "castellated" for h in design.hinges)
    rigid_sides = sorted({s for s in sides.values() if s != "flexible"})
    if same and len(rigid_sides) > 1:
        sides = {i: (rigid_sides[0] if s != "flexible" else s) for i, s in sides.items()}
        rigid_sides = rigid_sides[:1]
    return sides, rigid_sides


@dataclass(frozen=True, slots=True, eq=False)
class Cutting:
    """What every first pass of one build shares: the design, its noded outlines and
    footprint, the through-cuts, the hinge gaps, and the unions of the holes' groups
    (:func:`laminate.geometry.union`'s memo: the passes share their holes)."""

    design: Design
    outlines: Mapping[str, Polygon]
    footprint: Polygon
    through: Sequence[Feature]
    gaps: GapRegions
    tol: Tolerance
    unions: dict[tuple[int, ...], tuple[list[BaseGeometry], BaseGeometry]] = field(default_factory=dict, repr=False)
    extras: Mapping[str, Sequence[Feature]] = field(default_factory=dict)  # per pass: cuts, absent bodies


class Pass(NamedTuple):
    """One first pass: what it removes, feature by feature and as one geometry, and the
    device material it leaves."""

    features: list[Feature]
    removed: BaseGeometry
    device: BaseGeometry


def first_pass(cutting: Cutting, side: str, cutters: Sequence[Polygon] = ()) -> Pass:
    """The first pass named ``side`` (a side, or ``"<side>/<layer>"``); ``cutters``
    (bridges) are left out of the gaps."""
    design, tol = cutting.design, cutting.tol
    feats = list(cutting.through)
    kind = side_of(side)
    if kind != "flexible":
        gaps = [gap_region(cutting.gaps, i, kind) for i in range(len(design.hinges))]
        feats += [Feature(g, None, f"the gap of hinge {h.name}") for h, g in zip(design.hinges, minus(gaps, cutters))]
    feats += cutting.extras.get(side, ())
    # Every feature lies inside the footprint already (holes and rivets are
    # validated inside their bodies, gaps clipped to theirs).
    removed = drop_slivers(union((f.geometry for f in feats), cutting.unions), tol)
    # (split_needles: a gap's end along a body's side can leave a needle joining two pieces)
    device = drop_slivers(split_needles(cutting.footprint.difference(removed), tol), tol)
    return Pass(feats, removed, device)


def loose(cutting: Cutting, device: BaseGeometry) -> bool:
    """Whether a piece of ``device`` touches nothing of the web (the footprint's outline)."""
    comps = polygons(device)
    return bool(comps) and not held_by(comps, cutting.footprint.exterior, cutting.tol).all()


class Finished(NamedTuple):
    """The layers of one side after their first pass (see :class:`~laminate.manufacture.values.LayerBuild`),
    and the scrap the pass cuts free (:class:`~laminate.manufacture.values.ScrapIsland`)."""

    removed: BaseGeometry
    device: BaseGeometry
    remaining: Polygon
    cuts: tuple[Cut, ...]
    scrap: tuple[Polygon, ...] = ()


def finish_passes(cutting: Cutting, passes: Mapping[str, Pass], sides: Mapping[int, str], sheet: Polygon,
                  align: Sequence[Circle], reliefs: Sequence[Relief], relief_geoms: Sequence[Polygon],
                  kerf: float) -> dict[str, Finished]:
    """Each pass's sheet (one piece, held by its web), cut contours (kerf applied) and
    device less the reliefs, by side.

    Scrap a pass cuts free (material of no body: the disk in a hole at a vertex that the
    hinge gaps ring) drops out with it, as a hole's slug does; it is left out of the sheet
    and listed.

    Raises
    ------
    DesignError
        If a pass cuts device material free of the sheet, the kerf closes or splits a
        cut-out, or the reliefs split the flexible layers.
    """
    design, tol = cutting.design, cutting.tol
    align_geom = union(c.polygon(tol) for c in align)
    out: dict[str, Finished] = {}
    for side, (feats, removed, device) in passes.items():
        # Needles of no area (where cut edges meet at a point) are not pieces.
        remaining = sheet_less(sheet, union([removed, align_geom]), tol)
        scrap: list[Polygon] = []
        if remaining.geom_type != "Polygon":
            i = next(i for i, s in sides.items() if s == side)
            remaining, scrap, loose_device = loose_pieces(remaining, sheet, cutting.outlines, tol)
            if loose_device:
                raise islands_error(i, design.layup.layers[i], loose_device, cutting.outlines, design.sheet.supports,
                                    side in cutting.extras)
        cuts = cut_contours(removed, feats, kerf, tol) if feats else ()
        freed = minus_union(device, relief_geoms)
        if side_of(side) == "flexible" and reliefs and len(polygons(freed)) > len(polygons(device)):
            raise DesignError(
                f"the reliefs ({len(reliefs)}, up to {max(r.diameter for r in reliefs):.3f} mm) cut the flexible "
                f"layers, and with them the released device, into {len(polygons(freed))} pieces; make [sheet] "
                f"bridge_width or relief_margin smaller, or the hinges longer"
            )
        out[side] = Finished(removed, freed, remaining, cuts, tuple(scrap))  # type: ignore[arg-type]
    return out


def layer_builds(cutting: Cutting, sides: Mapping[int, str], finished: Mapping[str, Finished], sheet: Polygon,
                 reports: Sequence[HingeReport], labels: Sequence[tuple[Label, ...]],
                 slits: Mapping[str, Sequence[SlitCut]] | None = None) -> tuple[LayerBuild, ...]:
    """Every layer with its pass, its ``labels`` and its pass's ``slits``, having checked
    that each rigid pass leaves every body on that layer some material."""
    design, tol = cutting.design, cutting.tol
    slits = slits or {}
    layers = []
    checked: set[str] = set()
    for i, lay in enumerate(design.layup.layers):
        removed, device, remaining, cuts, _ = finished[sides[i]]
        if lay.role == "rigid" and sides[i] not in checked:
            checked.add(sides[i])
            present = None  # every body; with per-layer geometry, the bodies on this layer
            if sides[i] in cutting.extras:
                present = [b.name for b in design.bodies if i in body_layers(design.layup, b)]
            check_rigid_left(design, i, lay, device, cutting.outlines, reports, tol, present)
        # (finish_passes has refused a pass that cuts device material free: its sheet is one piece)
        layers.append(LayerBuild(i, lay, device, removed, remaining, cuts, labels[i],
                                 tuple(s.path for s in slits.get(sides[i], ()))))
    return tuple(layers)


def sheet_less(sheet: Polygon, cut: BaseGeometry, tol: Tolerance) -> BaseGeometry:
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


def minus(geoms: Sequence[BaseGeometry], cutters: Sequence[Polygon]) -> list[BaseGeometry]:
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


def minus_union(geom: BaseGeometry, cutters: Sequence[Polygon]) -> BaseGeometry:
    """``geom`` less ``cutters``, touching only the polygons of ``geom`` they reach."""
    if not cutters or geom.is_empty:
        return geom
    parts = polygons(geom)
    cut = [p for p in minus(parts, cutters)]
    out = [q for p in cut for q in polygons(p)]
    return out[0] if len(out) == 1 else shapely.MultiPolygon(out)


__all__ = ["Cutting", "Finished", "Pass", "finish_passes", "first_pass", "layer_builds", "layer_sides", "loose",
           "minus", "minus_union", "scrap_islands", "sheet_less", "through_features"]
