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


def loose_pieces(remaining: BaseGeometry, sheet: Polygon, outlines: Mapping[str, Polygon], tol: Tolerance
                 ) -> tuple[Polygon, list[Polygon], list[Polygon]]:
    """A layer's sheet after its first pass, in parts: the piece the web holds, the loose
    pieces of no body's material (scrap, which drops out like a hole's slug), and the
    loose pieces that hold some body's material (which would fall out of the device)."""
    parts = polygons(remaining)
    if len(parts) <= 1:
        return (parts[0] if parts else Polygon()), [], []
    boundary = sheet.exterior
    held = [p for p in parts if p.distance(boundary) <= tol.merge]
    web = max(held, key=lambda p: p.area) if held else max(parts, key=lambda p: p.area)
    loose = [p for p in parts if p is not web]
    inside = areas_within_each(loose, outlines)
    scrap = [p for p, a in zip(loose, inside) if a <= tol.area]
    device = [p for p, a in zip(loose, inside) if a > tol.area]
    return web, scrap, device


def areas_within_each(pieces: Sequence[Polygon], outlines: Mapping[str, Polygon]) -> np.ndarray:
    """The area of each of ``pieces`` inside any body's outline."""
    out = np.zeros(len(pieces))
    if not pieces:
        return out
    shapes = np.asarray(list(outlines.values()), dtype=object)
    arr = np.asarray(pieces, dtype=object)
    pi, si = STRtree(shapes).query(arr, predicate="intersects")
    np.add.at(out, pi, shapely.area(shapely.intersection(arr[pi], shapes[si])))
    return out


def islands_error(index: int, lay: Layer, pieces: Sequence[Polygon], outlines: Mapping[str, Polygon],
                  supports: str = "none", cuts: bool = False) -> DesignError:
    """The error for layer ``index`` whose first pass cuts ``pieces`` of device material
    free of the web, naming the first piece's body, layer, size and place, and what to change
    (``cuts``: the layer has per-layer cuts or bodies not on it, named among the causes)."""
    first = pieces[0]
    names = bodies_in(outlines, [first])
    what = ", ".join(f"'{n}'" for n in names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
    at = first.representative_point()
    more = f" (and {len(pieces) - 1} more piece(s))" if len(pieces) > 1 else ""
    if supports == "none":
        fix = ("set [sheet] supports = \"bridges\" to hold it with a bridge until the release, or leave part of "
               "its outline free of hinges so the web holds it")
    else:
        fix = ("no bridge reaches it: make the hinge gaps around it narrower (a smaller range_deg or gap), a hole "
               "at the vertex larger, or [sheet] bridge_width smaller")
    return DesignError(
        f"layer '{lay.name}' ({index:02d}): the {lay.role} material of body {what or '(none)'} is cut free by "
        f"hinge gaps{', holes and per-layer cuts' if cuts else ' and holes'} ({first.area:.3f} mm^2 at "
        f"({at.x:.3f}, {at.y:.3f})) and would fall out before lamination{more}; {fix}"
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


__all__ = ["areas_within", "areas_within_each", "bodies_in", "check_rigid_left", "islands_error", "loose_pieces"]
