"""The values of a design: bodies, hinges and mounts on a layup, with its sheet and rivets.

A design is a flat pattern in the plane (mm).  Bodies are polygons that touch one
another only along hinge lines; a hinge joins two bodies along the straight edge
their outlines share.  A body may hold material in some layers only (``layers`` or
``roles``: a flexible tail, which may then meet a neighbour without a hinge), lose
material in some layers only (:class:`LayerCut`: a pocket, a window) and carry open
cuts (:class:`Slit`); a :class:`Part` is another design placed into this one.  These
are plain immutable values: :mod:`laminate.design.parse` makes them from a design
file's mapping, a Python design makes them directly, and
:func:`laminate.design.validation.validate` checks them.

>>> from laminate.layup import preset
>>> d = Design("one", preset("paper"), (Body("a", Polygon([(0, 0), (10, 0), (10, 10)])),))
>>> d.body("a").outline.area, d.hinges
(50.0, ())
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from shapely.geometry import LineString, Polygon

from laminate.errors import DesignError
from laminate.geometry import Point2
from laminate.layup import Layup
from laminate.limits import NAME_PATTERN

#: Design names (and every name that becomes a file name): see :func:`laminate.limits.check_name`.
NAME_RE = re.compile(NAME_PATTERN + r"\Z")
HINGE_KINDS = ("simple", "castellated")
SENSES = ("", "mountain", "valley")
SUPPORTS = ("bridges", "none")
#: The laser bed a sheet is held to when its design names none (mm): 32 x 20 in, the bed of common
#: mid-size CO2 cutters (an Epilog Fusion Pro 32, say); ``[sheet] bed = [W, H]`` names another.
LASER_BED_MM = (812.8, 508.0)


@dataclass(frozen=True, slots=True)
class RivetSpec:
    """Sizes for every rivet of a design (mm)."""

    diameter: float = 2.0
    head_diameter: float = 4.0


@dataclass(frozen=True, slots=True)
class LayerCut:
    """Material removed from some layers only, in their first pass: a pocket in the top
    rigid layer, a window through the rigid layers that shows the flexure, a keep-out.

    ``outline`` lies inside its body (it may reach the body's edge); the layers are
    named (``layers``) or given by role (``roles``: every layer of the body with one of
    them), one of the two.
    """

    outline: Polygon
    layers: tuple[str, ...] = ()
    roles: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Slit:
    """An open cut along a polyline inside a body (an end may lie on the body's edge).

    With no ``layers`` the release cuts it through the bonded laminate; with ``layers``
    it is cut in those layers' first pass only.
    """

    points: tuple[Point2, ...]
    layers: tuple[str, ...] = ()

    @property
    def line(self) -> LineString:
        """The slit as a shapely line, mm."""
        return LineString(self.points)


@dataclass(frozen=True, slots=True)
class Body:
    """A rigid link of the flat pattern.

    Parameters
    ----------
    name:
        Unique name.
    outline:
        Its outer contour (a polygon without holes), mm.
    holes:
        Cut-outs through every layer.
    rivets:
        Rivet centres; each gets a hole of the rivet diameter through every layer.
    cuts:
        Material removed from some layers only (:class:`LayerCut`).
    slits:
        Open cuts (:class:`Slit`).
    layers, roles:
        The layers the body has material in, by name or by role (at most one of the
        two; neither: every layer).  A body on some layers only may meet another body
        along an edge without a hinge: the layers they share continue across it.
    rivet_spec:
        Its rivets' sizes; ``None``: the design's (a placed part's bodies keep the part's).
    """

    name: str
    outline: Polygon
    holes: tuple[Polygon, ...] = ()
    rivets: tuple[Point2, ...] = ()
    cuts: tuple[LayerCut, ...] = ()
    slits: tuple[Slit, ...] = ()
    layers: tuple[str, ...] = ()
    roles: tuple[str, ...] = ()
    rivet_spec: RivetSpec | None = None

    @property
    def partial(self) -> bool:
        """Whether the body names the layers it is on (it may still name them all)."""
        return bool(self.layers or self.roles)


@dataclass(frozen=True, slots=True)
class Hinge:
    """A flexure hinge between two bodies along their shared edge.

    ``range_rad`` is the fold it must allow each way; ``gap`` an explicit gap (mm) or
    ``None`` for the shortest gap the layup needs for that range.  ``kind`` is
    ``"simple"`` (a straight strip) or ``"castellated"`` (Doshi et al.: rigid tabs
    interleave across a short flexure of ``flex_length``, cut back by ``gap / 2`` in
    alternating ``pitch``-long segments on opposite sides; stiffer in twist, less range).
    """

    bodies: tuple[str, str]
    range_rad: float = math.pi
    gap: float | None = None
    kind: str = "simple"
    flex_length: float | None = None  # castellated: free flexure length across the line, mm
    pitch: float = 4.0  # castellated: length of one castellation along the line, mm
    name: str = ""  # empty: the default name ``first-second``
    sense: str = ""  # "mountain", "valley" or "" (either): the fold a drawing gave it

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, "name", f"{self.bodies[0]}-{self.bodies[1]}")


@dataclass(frozen=True, slots=True)
class Mount:
    """A bearing that holds a body on a fixed world axis (a servo shaft, a pivot pin).

    The body's line ``line`` (two points of its flat pattern, at the flexible layers'
    mid-plane) lies on the world axis through ``point`` along ``direction`` (mm), ``line[0]``
    at ``point``, ``line[0] -> line[1]`` along ``direction``.  At mount angle 0 the body's
    top face (+z of its flat pattern) faces ``up`` (made perpendicular to the axis); the
    angle turns the body about ``direction`` (right hand, radians).  ``driver`` names the
    angle for ``--fold`` (default ``<body>-mount``).
    """

    body: str
    line: tuple[Point2, Point2]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    up: tuple[float, float, float] | None = None  # None: as close to world +z as the axis allows
    driver: str = ""

    def __post_init__(self) -> None:
        if not self.driver:
            object.__setattr__(self, "driver", f"{self.body}-mount")


@dataclass(frozen=True, slots=True)
class Sheet:
    """The sheet around the device: ``margin`` of web (mm), alignment pin holes, and how
    islands that hinge gaps cut free are held (``supports``: ``"bridges"`` of
    ``bridge_width`` mm, freed by vertex reliefs ``relief_margin`` mm beyond them, or
    ``"none"``: such an island is an error).  ``bed`` is the laser's bed (mm, either way
    round): a larger sheet builds, with a warning."""

    margin: float = 10.0
    alignment_hole_diameter: float = 3.175
    supports: str = "bridges"
    bridge_width: float = 0.5
    relief_margin: float = 0.2
    bed: tuple[float, float] = LASER_BED_MM

    def fits(self, width: float, height: float) -> bool:
        """Whether a ``width`` x ``height`` mm sheet lies on the bed, turned or not.

        >>> Sheet().fits(800, 500), Sheet().fits(500, 800), Sheet().fits(2020, 40)
        (True, True, False)
        """
        (a, b), (w, h) = sorted(self.bed), sorted((width, height))
        return w <= a and h <= b


@dataclass(frozen=True, slots=True)
class Design:
    """A complete flat-pattern design.  Build it with :func:`laminate.build`.

    ``parts`` (:func:`laminate.design.parts.place`) are other designs placed into this
    one: their bodies, hinges and mounts follow this design's own in ``bodies``,
    ``hinges`` and ``mounts`` (a body already there, the same object, is not added
    again, so ``dataclasses.replace`` of a design with parts keeps one copy of each).
    """

    name: str
    layup: Layup
    bodies: tuple[Body, ...]
    hinges: tuple[Hinge, ...] = ()
    sheet: Sheet = Sheet()
    rivets: RivetSpec = RivetSpec()
    notes: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}), compare=False)
    mounts: tuple[Mount, ...] = ()
    parts: tuple[Part, ...] = ()
    # Caches of pure functions of this (immutable) value: bodies by name, the
    # tolerance :func:`laminate.design.validation.validate` last passed it with (so a build
    # does not check twice), and (tolerance, hinge lines) from
    # :func:`laminate.design.lines.hinge_lines` (validation and build both need them).
    _by_name: Mapping[str, Body] = field(default_factory=dict, init=False, repr=False, compare=False)
    _valid_for: Any = field(default=None, init=False, repr=False, compare=False)
    _lines_for: Any = field(default=None, init=False, repr=False, compare=False)
    _welds_for: Any = field(default=None, init=False, repr=False, compare=False)  # (tolerance, welded pairs)

    def __post_init__(self) -> None:
        if self.parts:
            _merge_parts(self)
        index: dict[str, Body] = {}
        for b in self.bodies:
            index.setdefault(b.name, b)
        object.__setattr__(self, "_by_name", MappingProxyType(index))

    def body(self, name: str) -> Body:
        """The body called ``name``."""
        found = self._by_name.get(name)
        if found is None:
            raise DesignError(f"design '{self.name}': no body named '{name}'")
        return found

    def rivets_of(self, body: Body) -> RivetSpec:
        """The rivet sizes of ``body``: its own (a placed part's), else the design's."""
        return self.rivets if body.rivet_spec is None else body.rivet_spec


@dataclass(frozen=True, slots=True)
class Part:
    """A design placed into another (see :func:`laminate.design.parts.place`).

    ``design`` is the placed copy: its bodies, hinges and mounts named with ``prefix``
    and moved (reflected across the part's x axis first when ``mirror``, then turned
    by ``rotate_rad`` counter-clockwise about its origin, then moved by ``at``, mm);
    ``source`` names the design it was placed from.
    """

    design: Design
    prefix: str
    source: str = ""
    mirror: bool = False
    rotate_rad: float = 0.0
    at: Point2 = (0.0, 0.0)


def _merge_parts(design: Design) -> None:
    """Append each part's bodies, hinges and mounts not already in ``design`` (by identity)."""
    merged = []
    for name in ("bodies", "hinges", "mounts"):
        own = list(getattr(design, name))
        have = {id(x) for x in own}
        for part in design.parts:
            placed = getattr(part, "design", None)
            if not isinstance(placed, Design):
                continue  # (the bounds check names it)
            own.extend(x for x in getattr(placed, name) if id(x) not in have)
        merged.append(tuple(own))
    for name, value in zip(("bodies", "hinges", "mounts"), merged):
        object.__setattr__(design, name, value)


__all__ = ["Body", "Design", "HINGE_KINDS", "Hinge", "LayerCut", "Mount", "NAME_RE", "Part", "RivetSpec", "SENSES",
           "SUPPORTS", "Sheet", "Slit"]
