"""From a design to what the laser cuts: first-pass layers, alignment holes, release.

The process is the paper's: every layer is cut on its own (the *first pass*), the
layers are stacked on alignment pins and bonded, and one *release* cut through the
laminate frees the device.

- A first pass removes, inside the device footprint, what that layer does not
  keep: hinge gaps (rigid and adhesive layers only; the flexible layers stay
  continuous across hinges), body holes, rivet holes and clearance holes (every
  layer).  Nothing else is cut, so every island of device material stays held by
  the web around the device and each layer is one piece.
- A design's per-layer geometry (cuts, bodies on some layers only, first-pass slits)
  joins the first pass of the layers it names (:mod:`laminate.manufacture.layered`);
  a body is removed from the layers it is not on.
- The release cut follows the footprint's outline, so it never crosses device
  material and the freed device carries no support material; it cuts the slits too.
- With a kerf, every contour moves half a kerf towards the scrap side, so parts
  come out at their drawn size.

:func:`build` runs the steps in order, each its own function: the kerf and the design
checked, the footprint and the sheet around it, the hinges and holes, the first passes
(:mod:`laminate.manufacture.first_pass`), islands held by bridges
(:mod:`laminate.manufacture.islands`), the layers, the release.

>>> from laminate.design.parse import design_from_mapping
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
from collections.abc import Sequence
from types import MappingProxyType
from typing import TYPE_CHECKING

from shapely.geometry import LineString, Polygon

from laminate.design.features import welds_of
from laminate.design.gaps import required_gap
from laminate.design.layers import uses_layers
from laminate.design.lines import hinge_lines
from laminate.design.validation import validate
from laminate.design.values import Design, Sheet
from laminate.errors import DesignError
from laminate.geometry import Circle
from laminate.manufacture.clearance import clearance_holes
from laminate.manufacture.first_pass import (
    Cutting, Pass, finish_passes, first_pass, layer_builds, layer_sides, loose, through_features,
)
from laminate.manufacture.footprint import device_footprint
from laminate.manufacture.layered import check_pass_slits, check_release_slits, layered_passes, side_of
from laminate.manufacture.release import release_cuts, sheet_cut
from laminate.manufacture.sheet import alignment_holes, label_place, layer_labels, sheet_around
from laminate.manufacture.strips import GapRegions
from laminate.manufacture.values import Build, HingeReport, Label, RivetHole
from laminate.tolerance import TOL, Tolerance

if TYPE_CHECKING:
    from laminate.manufacture.supports import Bridge, Relief

# Bridges with their reliefs (laminate.manufacture.islands, .supports) and castellated
# hinges (laminate.hinges) are imported where a design has them: most builds need
# neither, and making their dataclasses costs every start a few milliseconds.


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
    check_kerf(kerf)
    validate(design, tol)
    check_kerf_fits_alignment_holes(design.sheet, kerf, tol)
    # Noded outlines share their hinge edges vertex for vertex.
    outlines, footprint = device_footprint(design, tol)
    sheet = sheet_around(footprint, design.sheet.margin)
    align = alignment_holes(sheet, design.sheet.margin, design.sheet.alignment_hole_diameter)
    lines = hinge_lines(design, tol)
    reports = hinge_reports(design, lines)
    rivets = rivet_holes(design)
    clearance = clearance_holes(design, lines, tol)

    sides, rigid_sides = layer_sides(design)
    layered = layered_passes(design, sides, outlines, tol) if uses_layers(design) else None
    if layered is not None:  # per-layer geometry: passes by side and what else each layer loses
        sides = layered.keys
        rigid_sides = sorted({k for k in sides.values() if side_of(k) != "flexible"})
    cutting = Cutting(design, outlines, footprint, through_features(design, rivets, clearance, tol),
                      GapRegions(design, outlines, reports, tol), tol,
                      extras=layered.extras if layered is not None else {})
    passes = {side: first_pass(cutting, side) for side in sorted(set(sides.values()))}
    bridges, reliefs, relief_geoms = bridges_and_reliefs(cutting, reports, rigid_sides, passes, rivets)
    finished = finish_passes(cutting, passes, sides, sheet, align, reliefs, relief_geoms, kerf)
    if layered is not None:
        check_pass_slits(design, sides, {k: f.remaining for k, f in finished.items()}, layered.pass_slits, tol)
        check_release_slits(design, layered.slits, relief_geoms, tol)
    place, label_h = label_place(design, sheet)
    layers = layer_builds(cutting, sides, finished, sheet, reports, layer_labels(design, place, label_h),
                          layered.pass_slits if layered is not None else None)

    return Build(
        design=design,
        kerf=kerf,
        sheet=sheet,
        footprint=footprint,
        sheet_cut=sheet_cut(sheet, kerf, tol),
        alignment_holes=align,
        alignment_cuts=tuple(c.offset(-0.5 * kerf) for c in align),
        layers=layers,
        release_cuts=release_cuts(footprint, reliefs, relief_geoms, kerf, tol),
        release_labels=(Label(f"release - {design.name}", place, label_h),),
        hinges=reports,
        rivets=rivets,
        clearance_holes=tuple(clearance),
        outlines=MappingProxyType(outlines),
        tol=tol,
        bridges=tuple(bridges),
        reliefs=reliefs,
        release_slits=layered.release_slits if layered is not None else (),
        slits=layered.slits if layered is not None else (),
        welds=welds_of(design, tol),
    )


def check_kerf(kerf: float) -> None:
    """A kerf is a length, zero or more."""
    if not (kerf >= 0.0 and math.isfinite(kerf)):
        raise DesignError(f"kerf {kerf:g} mm must be zero or positive")


def check_kerf_fits_alignment_holes(sheet: Sheet, kerf: float, tol: Tolerance) -> None:
    """The kerf leaves the alignment holes open (every other hole :func:`build` checks as it cuts)."""
    if kerf >= sheet.alignment_hole_diameter - tol.merge:
        raise DesignError(
            f"kerf {kerf:g} mm closes the alignment holes (diameter {sheet.alignment_hole_diameter:g} mm); "
            f"the kerf must be smaller than the smallest hole: use a smaller --kerf")


def hinge_reports(design: Design, lines: Sequence[LineString]) -> tuple[HingeReport, ...]:
    """Every hinge as built: its line, the gap cut and the gap its range needs, in design order.

    Hinges are keyed by position, never by name, so no hinge can shadow another.
    """
    needs = [required_gap(design, h) for h in design.hinges]  # (a layup walk behind a cache keyed by the layup)
    return tuple(
        HingeReport(h.bodies, line, need if h.gap is None else h.gap, h.range_rad, need, h.kind, h.name)  # hinge_gap_of
        for h, line, need in zip(design.hinges, lines, needs)
    )


def rivet_holes(design: Design) -> tuple[RivetHole, ...]:
    """A hole of the design's rivet diameter at every rivet, body by body."""
    return tuple(RivetHole(b.name, p, design.rivets_of(b).diameter) for b in design.bodies for p in b.rivets)


def bridges_and_reliefs(cutting: Cutting, reports: Sequence[HingeReport], rigid_sides: Sequence[str],
                        passes: dict[str, Pass], rivets: Sequence[RivetHole],
                        ) -> tuple[list[Bridge], tuple[Relief, ...], list[Polygon]]:
    """Bridges where a rigid or adhesive pass leaves an island (``passes`` of those sides
    made again with them), and their reliefs, checked, with the reliefs' polygons."""
    design, tol = cutting.design, cutting.tol
    unbridged = {s: passes[s] for s in rigid_sides}
    if design.sheet.supports != "bridges" or not any(loose(cutting, passes[s].device) for s in rigid_sides):
        return [], (), []
    from laminate.manufacture.islands import check_reliefs, hold_islands
    from laminate.manufacture.supports import reliefs_for

    bridges = hold_islands(cutting, reports, rigid_sides, passes)
    if not bridges:
        return [], (), []
    reliefs = tuple(reliefs_for(bridges, design.sheet.relief_margin, tol))
    relief_geoms = [Circle(r.center, r.diameter).polygon(tol) for r in reliefs]
    if reliefs:
        check_reliefs(design, reliefs, relief_geoms, rivets, cutting.outlines, unbridged, tol)
    return bridges, reliefs, relief_geoms


__all__ = ["bridges_and_reliefs", "build", "check_kerf", "check_kerf_fits_alignment_holes", "hinge_reports",
           "rivet_holes"]
