"""The sheet around the device: its outline, the alignment pin holes in its web, the labels.

>>> from shapely.geometry import box
>>> s = sheet_around(box(0, 0, 40, 20), 10.0)
>>> s.bounds, [c.center for c in alignment_holes(s, 10.0, 3.175)]
((-10.0, -10.0, 50.0, 30.0), [(-5.0, -5.0), (45.0, -5.0), (10.0, 25.0)])
"""

from __future__ import annotations

from shapely.geometry import Polygon, box

from laminate.design.values import Design
from laminate.geometry import Circle, Point2
from laminate.manufacture.values import Label


def sheet_around(footprint: Polygon, margin: float) -> Polygon:
    """The sheet: the footprint's bounding box with ``margin`` of web all round."""
    x0, y0, x1, y1 = footprint.bounds
    return box(x0 - margin, y0 - margin, x1 + margin, y1 + margin)


def alignment_holes(sheet: Polygon, margin: float, diameter: float) -> tuple[Circle, ...]:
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


def label_place(design: Design, sheet: Polygon) -> tuple[Point2, float]:
    """Where every layer's name is engraved, in the web beside the first alignment hole,
    and its cap height (mm)."""
    m = design.sheet.margin
    label_h = min(0.35 * m, 3.0)
    label_x = sheet.bounds[0] + 0.5 * m + design.sheet.alignment_hole_diameter + label_h
    label_y = sheet.bounds[1] + 0.5 * (m - label_h)
    return (label_x, label_y), label_h


def layer_labels(design: Design, place: Point2, height: float) -> list[tuple[Label, ...]]:
    """Each layer's labels: its index, name and the design's at ``place``, and on the top
    rigid layer the design's ``notes.labels`` too."""
    top_rigid = max(i for i, lay in enumerate(design.layup.layers) if lay.role == "rigid")
    note_labels = tuple(
        Label(str(n["text"]), (float(n["x"]), float(n["y"])), float(n.get("height", height)))
        for n in design.notes.get("labels", ())
    )
    out = []
    for i, lay in enumerate(design.layup.layers):
        labels = (Label(f"{i:02d} {lay.name} - {design.name}", place, height),)
        if i == top_rigid:
            labels += note_labels
        out.append(labels)
    return out


__all__ = ["alignment_holes", "label_place", "layer_labels", "sheet_around"]
