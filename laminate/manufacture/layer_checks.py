"""What a first pass may not do: cut a layer's material free, or leave a body no rigid material.

>>> from shapely.geometry import box
>>> float(areas_within(box(0, 0, 10, 1), [box(0, 0, 5, 5), box(20, 0, 30, 5)])[0])
5.0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.strtree import STRtree

from laminate.design.values import Design
from laminate.errors import DesignError
from laminate.geometry import polygons
from laminate.layup import Layer
from laminate.manufacture.values import HingeReport
from laminate.tolerance import Tolerance


def islands_error(index: int, lay: Layer, remaining: BaseGeometry, sheet: Polygon,
                  outlines: Mapping[str, Polygon], cuts: bool = False) -> DesignError:
    """The error for layer ``index``, whose sheet after the first pass (``remaining``) is
    not one piece, naming the bodies whose material fell loose (``cuts``: the layer
    has per-layer cuts or bodies not on it, which are named among the causes)."""
    boundary = sheet.exterior
    loose = [p for p in polygons(remaining) if not p.intersects(boundary)]
    names = bodies_in(outlines, loose)
    what = ", ".join(f"'{n}'" for n in names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
    return DesignError(
        f"layer '{lay.name}' ({index:02d}): the {lay.role} material of body {what or 'an island'} is cut free by "
        f"hinge gaps{', holes and per-layer cuts' if cuts else ' and holes'} and would fall out before lamination ({len(loose)} loose piece(s)); leave part of "
        f"its outline free of hinges so it stays joined to the web, drop a hinge, or set [sheet] supports = "
        f"\"bridges\""
    )


def areas_within(geom: BaseGeometry, shapes: Sequence[Polygon]) -> np.ndarray:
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


def check_rigid_left(design: Design, index: int, lay: Layer, device: BaseGeometry,
                     outlines: Mapping[str, Polygon], reports: Sequence[HingeReport], tol: Tolerance,
                     present: Sequence[str] | None = None) -> None:
    """Every body keeps some rigid material: a gap wider than the body makes it an empty
    link (``present``: the bodies on this layer, when not all are; their cuts count too)."""
    names = [b.name for b in design.bodies] if present is None else list(present)
    shapes = np.asarray([outlines[n] for n in names], dtype=object)
    # A body that holds a whole piece of the material (more than ``tol.area``) keeps
    # some: a predicate says so, and only the other bodies need their overlay.
    comps = np.asarray(polygons(device), dtype=object)
    held = np.zeros(len(names), dtype=bool)
    if len(comps) and len(shapes):
        si, ci = STRtree(comps).query(shapes, predicate="contains")
        held[si[shapely.area(comps)[ci] > tol.area]] = True
    rest = np.flatnonzero(~held).tolist()
    areas = areas_within(device, [shapes[k] for k in rest])
    for name, area in zip([names[k] for k in rest], areas):
        if area <= tol.area:
            gaps = [f"{r.name} {r.gap:.3f} mm" for r in reports if name in r.bodies]
            raise DesignError(
                f"body '{name}': the hinge gaps ({', '.join(gaps) or 'none'}) and holes"
                f"{' and cuts' if present is not None else ''} leave it no rigid material "
                f"in layer '{lay.name}' ({index:02d}; {outlines[name].area:.3f} mm^2 outline); make the body "
                f"larger or the gaps narrower")


def bodies_in(outlines: Mapping[str, Polygon], pieces: Sequence[BaseGeometry]) -> list[str]:
    """Names of the bodies that hold material of ``pieces``, in the order met."""
    names = list(outlines)
    tree = STRtree([outlines[n] for n in names])
    out: list[str] = []
    for piece in pieces:
        for k in tree.query(piece, predicate="intersects"):
            if names[k] not in out and piece.intersection(outlines[names[k]]).area > 1e-3:
                out.append(names[k])
    return out


__all__ = ["areas_within", "bodies_in", "check_rigid_left", "islands_error"]
