"""Parts: another design placed into this one, renamed and moved (popupCAD's sub-designs).

:func:`place` makes a :class:`~laminate.design.values.Part`: a copy of a design with
every body, hinge and mount named with a prefix and every point moved, reflected
across the part's own x axis first (``mirror``: y -> -y), then turned counter-clockwise
about its origin (``rotate``, radians), then moved (``at``, mm).  Every point goes
through the same arithmetic, so vertices two bodies share stay shared.  A
:class:`~laminate.design.values.Design` given ``parts`` holds their bodies after its
own; hinges between its bodies and a part's name the part's bodies with the prefix.

:func:`check_parts` (the bounds stage of :func:`laminate.design.validation.validate`)
holds a part's layup equal to its parent's and its names clear of every other name.

>>> import math
>>> from shapely.geometry import box
>>> from laminate.design.values import Body, Design
>>> from laminate.layup import preset
>>> finger = Design("finger", preset("paper"), (Body("tip", box(0, 0, 10, 5)),))
>>> p = place(finger, prefix="l-", rotate=math.pi / 2, at=(20, 0))
>>> p.design.bodies[0].name, [round(c, 9) + 0.0 for c in p.design.bodies[0].outline.bounds]
('l-tip', [15.0, 0.0, 20.0, 10.0])
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from laminate.design.values import Body, Design, Hinge, LayerCut, Mount, Part, Slit
from laminate.errors import DesignError
from laminate.geometry import Point2
from laminate.limits import LIMITS, check_count

Move = Callable[[np.ndarray], np.ndarray]


def motion(mirror: bool = False, rotate: float = 0.0, at: Point2 = (0.0, 0.0)) -> Move:
    """The map of (n, 2) point arrays a placement applies: mirror, then rotate, then move."""
    c, s = math.cos(rotate), math.sin(rotate)
    ax, ay = float(at[0]), float(at[1])
    flip = -1.0 if mirror else 1.0

    def move(xy: np.ndarray) -> np.ndarray:
        x, y = xy[:, 0], flip * xy[:, 1]
        return np.column_stack([c * x - s * y + ax, s * x + c * y + ay])

    return move


def _points(move: Move, pts: Sequence[Point2]) -> tuple[Point2, ...]:
    if not pts:
        return ()
    out = move(np.asarray(pts, dtype=float).reshape(-1, 2)).tolist()
    return tuple((float(x), float(y)) for x, y in out)


def _polygon(move: Move, poly: Polygon) -> Polygon:
    return shapely.transform(poly, move)


def _body(move: Move, body: Body, prefix: str, design: Design) -> Body:
    return dataclasses.replace(
        body,
        name=prefix + body.name,
        outline=_polygon(move, body.outline),
        holes=tuple(_polygon(move, h) for h in body.holes),
        rivets=_points(move, body.rivets),
        cuts=tuple(LayerCut(_polygon(move, c.outline), c.layers, c.roles) for c in body.cuts),
        slits=tuple(Slit(_points(move, s.points), s.layers) for s in body.slits),
        rivet_spec=design.rivets_of(body),  # a part's rivet sizes are its own
    )


def _hinge(hinge: Hinge, prefix: str) -> Hinge:
    a, b = hinge.bodies
    return dataclasses.replace(hinge, bodies=(prefix + a, prefix + b), name=prefix + hinge.name)


def _mount(move: Move, mount: Mount, prefix: str) -> Mount:
    # The line is the body's (flat pattern, moved with it); the axis it lies on is the world's.
    line = _points(move, mount.line)
    return dataclasses.replace(mount, body=prefix + mount.body, line=(line[0], line[1]), driver=prefix + mount.driver)


def place(design: Design, prefix: str, mirror: bool = False, rotate: float = 0.0,
          at: Point2 = (0.0, 0.0)) -> Part:
    """``design`` placed into another: names prefixed, mirrored, turned by ``rotate``
    (radians, counter-clockwise about the part's origin), then moved by ``at`` (mm).

    The part's own parts come along (they are among its bodies already); its sheet and
    notes stay behind, its rivet sizes go with its bodies.
    """
    if not isinstance(design, Design):
        raise DesignError(f"place: a laminate.Design to place, got {type(design).__name__}")
    if not isinstance(prefix, str):
        raise DesignError(f"place: prefix must be a string, got {prefix!r}")
    for what, v in (("rotate", rotate), ("at x", at[0]), ("at y", at[1])):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise DesignError(f"place {prefix!r}: {what} must be a finite number, got {v!r}")
    move = motion(bool(mirror), float(rotate), (float(at[0]), float(at[1])))
    placed = Design(
        design.name, design.layup,
        tuple(_body(move, b, prefix, design) for b in design.bodies),
        tuple(_hinge(h, prefix) for h in design.hinges),
        design.sheet, design.rivets, design.notes,
        tuple(_mount(move, m, prefix) for m in design.mounts),
    )
    return Part(placed, prefix, design.name, bool(mirror), float(rotate), (float(at[0]), float(at[1])))


def array_prefixes(prefix: str, count: tuple[int, int]) -> list[tuple[str, int, int]]:
    """``(prefix, i, j)`` of every copy of an array of ``count`` (x fastest): ``l-0-``,
    ``l-1-``, ...; one copy keeps ``prefix`` itself."""
    nx, ny = count
    if nx * ny == 1:
        return [(prefix, 0, 0)]
    return [(f"{prefix}{j * nx + i}-", i, j) for j in range(ny) for i in range(nx)]


def layup_difference(parent: Design, part: Design) -> str | None:
    """The first way ``part``'s layup differs from ``parent``'s (names, roles, thicknesses), or ``None``."""
    mine, theirs = parent.layup.layers, part.layup.layers
    if len(mine) != len(theirs):
        return (f"its layup '{part.layup.name}' has {len(theirs)} layers, the design's '{parent.layup.name}' "
                f"{len(mine)}")
    for i, (a, b) in enumerate(zip(mine, theirs)):
        if a.name != b.name:
            return f"its layer {i:02d} is '{b.name}', the design's is '{a.name}'"
        if a.role != b.role:
            return f"its layer '{b.name}' is {b.role}, the design's is {a.role}"
        if abs(a.thickness - b.thickness) > 1e-9:
            return f"its layer '{b.name}' is {b.thickness:g} mm thick, the design's {a.thickness:g} mm"
    return None


def check_parts(design: Design) -> None:
    """Each part is a placed design with the parent's layup, and no name of it clashes
    with another body, hinge or mount driver (a prefix clash)."""
    parts = design.parts
    check_count("parts", len(parts), LIMITS.parts, "parts per design")
    if not parts:
        return
    placed_ids: set[int] = set()
    for k, part in enumerate(parts):
        if not isinstance(part, Part) or not isinstance(part.design, Design):
            raise DesignError(f"parts[{k}] must be a laminate.Part (made by laminate.place), got "
                              f"{type(part).__name__}")
        placed_ids.update(id(b) for b in part.design.bodies)
    owner: dict[str, str] = {b.name: "the design" for b in design.bodies if id(b) not in placed_ids}
    hinge_owner: dict[str, str] = {h.name: "the design" for h in design.hinges
                                   if not any(h is g for p in parts for g in p.design.hinges)}
    prefixes: dict[str, int] = {}
    for k, part in enumerate(parts):
        where = f"part '{part.prefix}' ({part.source or part.design.name})"
        if part.prefix in prefixes:
            raise DesignError(f"parts {prefixes[part.prefix]} and {k} both have the prefix '{part.prefix}'; "
                              f"give each its own")
        prefixes[part.prefix] = k
        diff = layup_difference(design, part.design)
        if diff is not None:
            raise DesignError(f"{where}: {diff}; a part must have its parent's layup")
        for b in part.design.bodies:
            if b.name in owner:
                raise DesignError(f"{where}: body '{b.name}' clashes with a body of {owner[b.name]}; "
                                  f"choose another prefix")
            owner[b.name] = where
        for h in part.design.hinges:
            if h.name in hinge_owner:
                raise DesignError(f"{where}: hinge '{h.name}' clashes with a hinge of {hinge_owner[h.name]}; "
                                  f"choose another prefix")
            hinge_owner[h.name] = where


__all__ = ["array_prefixes", "check_parts", "layup_difference", "motion", "place"]
