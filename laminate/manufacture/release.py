"""The release: the one cut through the bonded laminate that frees the device.

It follows the footprint's outline, so it never crosses device material, less the
vertex reliefs that reach that outline; reliefs inside the footprint are round holes of
their own.  With a kerf it moves half a kerf outwards, as the sheet's edge does.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from shapely.geometry import Polygon

from laminate.geometry import Circle, Ring, rings_of, union
from laminate.manufacture.values import Cut
from laminate.tolerance import Tolerance

if TYPE_CHECKING:
    from laminate.manufacture.supports import Relief


def release_cuts(footprint: Polygon, reliefs: Sequence[Relief], relief_geoms: Sequence[Polygon], kerf: float,
                 tol: Tolerance) -> tuple[Cut, ...]:
    """The release's contours: the footprint less the reliefs at its edge, and the reliefs
    inside it (``reliefs`` and their polygons ``relief_geoms``)."""
    inner = [k for k, g in enumerate(relief_geoms) if footprint.contains(g)]
    edge = [g for k, g in enumerate(relief_geoms) if k not in set(inner)]
    freed = footprint.difference(union(edge)) if edge else footprint
    grown = freed.buffer(0.5 * kerf, join_style="mitre") if kerf > 0 else freed
    return tuple(rings_of(grown, tol)) + tuple(
        Circle(reliefs[k].center, reliefs[k].diameter).offset(-0.5 * kerf) for k in inner)


def sheet_cut(sheet: Polygon, kerf: float, tol: Tolerance) -> Ring:
    """The sheet's edge, half a kerf outside it."""
    return rings_of(sheet.buffer(0.5 * kerf, join_style="mitre") if kerf > 0 else sheet, tol)[0]


__all__ = ["release_cuts", "sheet_cut"]
