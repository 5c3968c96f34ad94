"""The geometric rules of per-layer features: cuts inside their bodies, slits clear of
hinges and of one another, and the bodies that meet without a hinge (welds).

Part of the geometry stage of :func:`laminate.design.validation.validate`: the
layers every feature names are known already (:mod:`laminate.design.layers`), and
so are the hinge lines.

- A cut (:class:`~laminate.design.values.LayerCut`) is a simple polygon with area
  inside its body (it may reach the body's edge).
- A slit (:class:`~laminate.design.values.Slit`) is a simple polyline with length
  inside its body (an end may lie on the body's edge); it keeps more than half its
  hinges' gaps from their lines (a slit into a flexure tears it), touches no other
  slit, and the release's slits leave the body one piece (a slit from edge to edge
  would cut a link in two).
- Two bodies that share an edge without a hinge, one of them on some layers only,
  are *welded*: the layers they share continue across the edge and they move as one
  (:func:`welds_of`).

>>> from shapely.geometry import box
>>> from laminate.design.values import Body, Design, Slit
>>> from laminate.design.validation import validate
>>> from laminate.layup import preset
>>> validate(Design("s", preset("paper"), (Body("a", box(0, 0, 20, 10), slits=(Slit(((0, 5), (20, 5))),)),)))
Traceback (most recent call last):
...
laminate.errors.DesignError: body 'a': slit 0 cuts the body in 2 pieces (a slit may reach the body's edge at one end, not at both); end it inside the body
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points
from shapely.strtree import STRtree

from laminate.design.layers import body_layers, cut_layers
from laminate.design.values import Design
from laminate.errors import DesignError
from laminate.geometry import Point2, polygons
from laminate.tolerance import Tolerance

#: Half the width a slit is given where its topology is checked (mm): far below any
#: kerf, far above the rounding of the overlays that check it.
SLIT_HALF_WIDTH = 1e-4


def _fmt(p: Point2) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def check_cuts(design: Design, tol: Tolerance) -> None:
    """Every cut is a simple polygon with area, inside its body."""
    for body in design.bodies:
        for j, cut in enumerate(body.cuts):
            where = f"body '{body.name}': cut {j}"
            shape = cut.outline
            if not shape.is_valid:
                raise DesignError(f"{where} is not a simple polygon ({shapely.is_valid_reason(shape)})")
            if shape.area <= tol.area:
                raise DesignError(f"{where} has no area ({shape.area:g} mm^2)")
            outside = shape.difference(body.outline).area
            if outside > tol.area:
                x, y = shape.difference(body.outline).representative_point().coords[0]
                raise DesignError(f"{where} is not inside the body ({outside:.3f} mm^2 outside it, "
                                  f"near ({x:.3f}, {y:.3f}))")


def release_slits(design: Design) -> list[tuple[str, int, LineString]]:
    """``(body, index, line)`` of every slit the release cuts (one with no layers)."""
    return [(b.name, j, s.line) for b in design.bodies for j, s in enumerate(b.slits) if not s.layers]


def solid_of(design: Design, name: str) -> Polygon:
    """A body's outline less its holes and the cuts through every layer it has."""
    body = design.body(name)
    mine = set(body_layers(design.layup, body))
    through = [c.outline for c in body.cuts if set(cut_layers(design.layup, body, c)) >= mine]
    solid = body.outline
    for h in (*body.holes, *through):
        solid = solid.difference(h)
    return solid


def check_slits(design: Design, lines: Sequence[LineString], needs: Sequence[float], tol: Tolerance) -> None:
    """Slits lie inside their bodies, clear of their hinges' gaps and of each other, and
    the release's slits leave every body one piece (``lines`` and ``needs``: the hinges'
    lines and required gaps, in design order)."""
    slits = [(b, j, s.line) for b in design.bodies for j, s in enumerate(b.slits)]
    if not slits:
        return
    by_body: dict[str, list[int]] = {}
    for k, h in enumerate(design.hinges):
        for n in h.bodies:
            by_body.setdefault(n, []).append(k)
    for body, j, line in slits:
        where = f"body '{body.name}': slit {j}"
        if line.length <= tol.merge:
            raise DesignError(f"{where} has no length")
        if not line.is_simple:
            raise DesignError(f"{where} crosses itself")
        out = line.difference(body.outline.buffer(tol.merge))
        if out.length > tol.merge:
            x, y = out.representative_point().coords[0]
            raise DesignError(f"{where} leaves the body ({out.length:.3f} mm of it outside, near ({x:.3f}, {y:.3f}))")
        for k in by_body.get(body.name, ()):
            hinge = design.hinges[k]
            gap = needs[k] if hinge.gap is None else hinge.gap
            d = line.distance(lines[k])
            if d < 0.5 * gap + tol.merge:
                p, _ = nearest_points(line, lines[k])
                raise DesignError(f"{where} meets the gap of hinge {hinge.name} at {_fmt(p.coords[0])} "
                                  f"({d:.3f} mm from its line, inside the {gap:.3f} mm gap); keep slits at least "
                                  f"{0.5 * gap:.3f} mm from it")
    _check_slits_apart(slits, tol)
    _check_release_slits_hold(design, tol)


def _check_slits_apart(slits: Sequence[tuple[object, int, LineString]], tol: Tolerance) -> None:
    """No slit touches another (the first pair in design order is reported)."""
    geoms = np.asarray([line for _, _, line in slits], dtype=object)
    left, right = STRtree(geoms).query(geoms, predicate="dwithin", distance=tol.merge)
    pairs = sorted((int(i), int(k)) for i, k in zip(left.tolist(), right.tolist()) if i < k)
    if pairs:
        i, k = pairs[0]
        (bi, ji, li), (bk, jk, lk) = slits[i], slits[k]
        meet = li.intersection(lk)
        p = meet.representative_point().coords[0] if not meet.is_empty else nearest_points(li, lk)[0].coords[0]
        first = f"slit {ji} of body '{bi.name}'"  # type: ignore[attr-defined]
        second = f"slit {jk} of body '{bk.name}'"  # type: ignore[attr-defined]
        raise DesignError(f"{first} and {second} meet at {_fmt(p)}; slits may not touch (together they would "
                          f"cut a piece free)")


def _check_release_slits_hold(design: Design, tol: Tolerance) -> None:
    """Every body less its holes and release slits is one piece."""
    groups: dict[str, list[tuple[int, LineString]]] = {}
    for name, j, line in release_slits(design):
        groups.setdefault(name, []).append((j, line))
    for name, group in groups.items():
        solid = solid_of(design, name)
        before = len([p for p in polygons(solid) if p.area > tol.area])
        cut = shapely.union_all([line.buffer(SLIT_HALF_WIDTH, cap_style="flat") for _, line in group])
        after = len([p for p in polygons(solid.difference(cut)) if p.area > tol.area])
        if after > before:
            # The first slit that splits it on its own, else all together.
            alone = next((j for j, line in group
                          if len([p for p in polygons(solid.difference(line.buffer(SLIT_HALF_WIDTH, cap_style="flat")))
                                  if p.area > tol.area]) > before), None)
            what = f"slit {alone}" if alone is not None else f"slits {', '.join(str(j) for j, _ in group)}"
            raise DesignError(f"body '{name}': {what} cuts the body in {after} pieces (a slit may reach the body's "
                              f"edge at one end, not at both); end it inside the body")


def welds_of(design: Design, tol: Tolerance,
             edges: Mapping[tuple[str, str], BaseGeometry] | None = None) -> tuple[tuple[str, str], ...]:
    """The pairs of bodies that share an edge without a hinge (one of them on some
    layers only: :func:`laminate.design.geometry.check_contacts` refuses any other), in
    design order.  ``edges``: the shared edges of touching pairs, as that check finds
    them; the answer is remembered on the design per tolerance."""
    cached = design._welds_for
    if cached is not None and cached[0] == tol:
        return cached[1]
    if not any(b.partial for b in design.bodies):
        out: tuple[tuple[str, str], ...] = ()
    else:
        if edges is None:
            from laminate.design.geometry import check_contacts

            edges = check_contacts(design, tol)
        hinged = {frozenset(h.bodies) for h in design.hinges}
        out = tuple(pair for pair, e in edges.items() if not e.is_empty and frozenset(pair) not in hinged)
    object.__setattr__(design, "_welds_for", (tol, out))
    return out


__all__ = ["SLIT_HALF_WIDTH", "check_cuts", "check_slits", "release_slits", "solid_of", "welds_of"]
