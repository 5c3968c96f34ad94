"""Designs: bodies, hinges and rivets on a layup, as validated immutable values.

A design is a flat pattern in the plane (mm).  Bodies are polygons that touch one
another only along hinge lines; a hinge joins two bodies along the straight edge
their outlines share.  :func:`design_from_mapping` reads the TOML-shaped mapping of
a design file; :func:`validate` checks every rule that needs no manufacturing
geometry (:func:`laminate.build` checks the rest).

>>> d = design_from_mapping({
...     "name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
...                {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> hinge_line(d, d.hinges[0]).coords[:]
[(20.0, 0.0), (20.0, 20.0)]
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.strtree import STRtree

from laminate.design.bounds import check_bounds
from laminate.errors import DesignError
from laminate.geometry import (
    Point2, as_ring_polygon, as_ring_polygons, distance_to_line_through, shared_edge, shared_edges,
)
from laminate.layup import Layup, hinge_gap
from laminate.limits import LIMITS, NAME_PATTERN, check_length, check_name
from laminate.materials import layup_of, short
from laminate.tolerance import TOL, Tolerance
from laminate.units import UNITS

#: Design names (and every name that becomes a file name): see :func:`laminate.limits.check_name`.
NAME_RE = re.compile(NAME_PATTERN + r"\Z")
HINGE_KINDS = ("simple", "castellated")
SENSES = ("", "mountain", "valley")
SUPPORTS = ("bridges", "none")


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
        Rivet centres; each gets a hole of the design's rivet diameter through every layer.
    """

    name: str
    outline: Polygon
    holes: tuple[Polygon, ...] = ()
    rivets: tuple[Point2, ...] = ()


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
    ``"none"``: such an island is an error)."""

    margin: float = 10.0
    alignment_hole_diameter: float = 3.175
    supports: str = "bridges"
    bridge_width: float = 0.5
    relief_margin: float = 0.2


@dataclass(frozen=True, slots=True)
class RivetSpec:
    """Sizes for every rivet of a design (mm)."""

    diameter: float = 2.0
    head_diameter: float = 4.0


@dataclass(frozen=True, slots=True)
class Design:
    """A complete flat-pattern design.  Build it with :func:`laminate.build`."""

    name: str
    layup: Layup
    bodies: tuple[Body, ...]
    hinges: tuple[Hinge, ...] = ()
    sheet: Sheet = Sheet()
    rivets: RivetSpec = RivetSpec()
    notes: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}), compare=False)
    mounts: tuple[Mount, ...] = ()
    # Caches of pure functions of this (immutable) value: bodies by name, the
    # tolerance :func:`validate` last passed it with (so a build does not check twice),
    # and (tolerance, hinge lines) from :func:`hinge_lines` (validation and build both need them).
    _by_name: Mapping[str, Body] = field(default_factory=dict, init=False, repr=False, compare=False)
    _valid_for: Any = field(default=None, init=False, repr=False, compare=False)
    _lines_for: Any = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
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


# --------------------------------------------------------------------------- parsing


def _fail(source: str, message: str) -> DesignError:
    return DesignError(f"{source}: {message}")


def _table(source: str, where: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(source, f"{where} must be a table, got {_shown(value)}")
    return value


def _array(source: str, where: str, value: Any, limit: int, limit_name: str) -> list[Any]:
    if not isinstance(value, (list, tuple)):
        raise _fail(source, f"{where} must be an array, got {_shown(value)}")
    if len(value) > limit:
        raise _fail(source, f"{where}: {len(value)} entries, more than the limit of {limit} ({limit_name})")
    return list(value)


def _shown(value: Any) -> str:
    """A short one-line repr of a value from a file."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_keys(source: str, where: str, table: Mapping[str, Any], allowed: Sequence[str]) -> None:
    for key in table:
        if key not in allowed:
            raise _fail(source, f"unknown key '{key}' in {where} (allowed: {', '.join(allowed)})")


def _number(source: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(source, f"{where} must be a number, got {_shown(value)}")
    return float(value)


def _length(source: str, where: str, value: Any, scale: float = 1.0) -> float:
    """A number times ``scale``, bounded to the limit on lengths (mm)."""
    v = _number(source, where, value) * scale
    try:
        return check_length(where, v)
    except DesignError as exc:
        raise _fail(source, str(exc)) from None


def _points(source: str, where: str, value: Any, scale: float, limit: int = LIMITS.vertices,
            limit_name: str = "vertices per outline") -> list[Point2]:
    if not isinstance(value, (list, tuple)):
        raise _fail(source, f"{where} must be a list of [x, y] points, got {_shown(value)}")
    if len(value) > limit:
        raise _fail(source, f"{where}: {len(value)} points, more than the limit of {limit} ({limit_name})")
    out = []
    bound = LIMITS.length_mm
    for i, p in enumerate(value):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise _fail(source, f"{where}: point {i} must be [x, y], got {_shown(p)}")
        x, y = p
        # The common case, two finite numbers within bounds, without the messages the
        # checks would name the point with (what a long chain's parsing spent its time on).
        if (type(x) is float or type(x) is int) and (type(y) is float or type(y) is int):
            fx, fy = float(x) * scale, float(y) * scale
            if abs(fx) <= bound and abs(fy) <= bound:  # (false for inf and nan)
                out.append((fx, fy))
                continue
        out.append((_length(source, f"{where} point {i}", x, scale),
                    _length(source, f"{where} point {i}", y, scale)))
    return out


def _polygon(source: str, where: str, value: Any, scale: float) -> Polygon:
    return as_ring_polygon(_ring(source, where, value, scale))


def _ring(source: str, where: str, value: Any, scale: float) -> list[Point2]:
    """The points of a polygon's outline (at least 3), checked as :func:`_points` checks them."""
    pts = _points(source, where, value, scale)
    if len(pts) < 3:
        raise _fail(source, f"{where} needs at least 3 points, got {len(pts)}")
    return pts


def _hole(source: str, where: str, value: Any, scale: float, tol: Tolerance) -> Polygon:
    """A hole: a list of points, or a round one ``{center = [x, y], diameter = d}``
    (built as the same polygon a rivet hole is, so the cut files keep it a circle)."""
    if not isinstance(value, Mapping):
        return _polygon(source, where, value, scale)
    from laminate.geometry import Circle

    _check_keys(source, where, value, ("center", "diameter"))
    if "center" not in value or "diameter" not in value:
        raise _fail(source, f"{where}: a round hole needs center and diameter")
    (c,) = _points(source, f"{where} center", [value["center"]], scale)
    d = _length(source, f"{where} diameter", value["diameter"], scale)
    if not d > 0:
        raise _fail(source, f"{where}: diameter {d:g} mm must be positive")
    return Circle(c, d).polygon(tol)


def design_from_mapping(data: Mapping[str, Any], source: str = "<design>", tol: Tolerance = TOL) -> Design:
    """A validated :class:`Design` from the mapping a design TOML file holds.

    Lengths are mm unless ``units = "in"``, which scales every length by 25.4;
    keys ending in ``_mm`` and ``_deg`` keep the unit their name says.

    Raises
    ------
    DesignError
        With a one-line message naming ``source`` and the offending entry.
    """
    _check_keys(source, "the design", data,
                ("name", "units", "layup", "layers", "materials", "sheet", "rivets", "bodies", "hinges", "mounts",
                 "notes"))
    name = data.get("name")
    try:
        check_name("design", name)
    except DesignError as exc:
        raise _fail(source, str(exc)) from None
    units = data.get("units", "mm")
    if not isinstance(units, str) or units not in UNITS:
        raise _fail(source, f"units {_shown(units)} unknown (use one of {', '.join(UNITS)})")
    scale = UNITS[units]
    layup = layup_of(source, data, scale)

    sheet_t = _table(source, "[sheet]", data.get("sheet", {}))
    _check_keys(source, "[sheet]", sheet_t,
                ("margin", "alignment_hole_diameter", "supports", "bridge_width", "relief_margin"))
    supports = sheet_t.get("supports", Sheet().supports)
    if not isinstance(supports, str) or supports not in SUPPORTS:
        raise _fail(source, f"sheet supports {_shown(supports)} unknown (use one of {', '.join(SUPPORTS)})")
    sheet = Sheet(
        margin=_length(source, "sheet margin", sheet_t.get("margin", Sheet().margin / scale), scale),
        alignment_hole_diameter=_length(
            source, "sheet alignment_hole_diameter",
            sheet_t.get("alignment_hole_diameter", Sheet().alignment_hole_diameter / scale), scale),
        supports=supports,
        bridge_width=_length(source, "sheet bridge_width", sheet_t.get("bridge_width", Sheet().bridge_width / scale),
                             scale),
        relief_margin=_length(source, "sheet relief_margin",
                              sheet_t.get("relief_margin", Sheet().relief_margin / scale), scale),
    )
    rivet_t = _table(source, "[rivets]", data.get("rivets", {}))
    _check_keys(source, "[rivets]", rivet_t, ("diameter", "head_diameter"))
    rivets = RivetSpec(
        diameter=_length(source, "rivets diameter", rivet_t.get("diameter", RivetSpec().diameter / scale), scale),
        head_diameter=_length(source, "rivets head_diameter",
                              rivet_t.get("head_diameter", RivetSpec().head_diameter / scale), scale),
    )

    parsed: list[tuple[str, list[Point2], tuple[Polygon, ...], tuple[Point2, ...]]] = []
    for i, table in enumerate(_array(source, "bodies", data.get("bodies", []), LIMITS.bodies, "bodies per design")):
        table = _table(source, f"body {i}", table)
        _check_keys(source, f"body {i}", table, ("name", "outline", "holes", "rivets"))
        bname = table.get("name")
        if not isinstance(bname, str) or not bname:
            raise _fail(source, f"body {i} needs a name")
        try:
            check_name(f"body {i}", bname)
        except DesignError as exc:
            raise _fail(source, str(exc)) from None
        if "outline" not in table:
            raise _fail(source, f"body '{bname}' has no outline")
        outline = _ring(source, f"body '{bname}' outline", table["outline"], scale)
        holes = tuple(
            _hole(source, f"body '{bname}' hole {j}", h, scale, tol)
            for j, h in enumerate(_array(source, f"body '{bname}' holes", table.get("holes", []),
                                         LIMITS.holes, "holes per body"))
        )
        rivet_pts = tuple(_points(source, f"body '{bname}' rivets", table.get("rivets", []), scale,
                                  LIMITS.rivets, "rivets per body"))
        parsed.append((bname, outline, holes, rivet_pts))
    # Every outline made in array calls once all are read (making one cannot fail).
    outlines = as_ring_polygons([outline for _, outline, _, _ in parsed])
    bodies = [Body(bname, poly, holes, rivet_pts) for (bname, _, holes, rivet_pts), poly in zip(parsed, outlines)]

    hinges = []
    for i, table in enumerate(_array(source, "hinges", data.get("hinges", []), LIMITS.hinges, "hinges per design")):
        table = _table(source, f"hinge {i}", table)
        _check_keys(source, f"hinge {i}", table,
                    ("name", "bodies", "range_deg", "gap_mm", "type", "flex_length_mm", "pitch_mm", "sense"))
        pair = table.get("bodies")
        if not isinstance(pair, (list, tuple)) or len(pair) != 2 or not all(isinstance(p, str) for p in pair):
            raise _fail(source, f"hinge {i}: bodies must be two body names, got {_shown(pair)}")
        range_deg = _number(source, f"hinge {pair[0]}-{pair[1]} range_deg", table.get("range_deg", 180.0))
        gap = table.get("gap_mm")
        flex = table.get("flex_length_mm")
        kind = table.get("type", "simple")
        if not isinstance(kind, str):
            raise _fail(source, f"hinge {pair[0]}-{pair[1]}: type must be a string, got {_shown(kind)}")
        hinges.append(Hinge(
            (pair[0], pair[1]),
            math.radians(range_deg),
            None if gap is None else _length(source, f"hinge {pair[0]}-{pair[1]} gap_mm", gap),
            kind,
            None if flex is None else _length(source, f"hinge {pair[0]}-{pair[1]} flex_length_mm", flex),
            _length(source, f"hinge {pair[0]}-{pair[1]} pitch_mm", table.get("pitch_mm", Hinge(("", "")).pitch)),
            _hinge_name(source, i, table.get("name")),
            str(table.get("sense", "")),
        ))

    mounts = tuple(_mount(source, i, table, scale)
                   for i, table in enumerate(_array(source, "mounts", data.get("mounts", []), 100, "mounts per design")))
    notes = _table(source, "notes", data.get("notes", {}))
    design = Design(name, layup, tuple(bodies), tuple(hinges), sheet, rivets, MappingProxyType(dict(notes)), mounts)
    try:
        validate(design, tol)
    except DesignError as exc:
        raise _fail(source, str(exc)) from None
    return design


def _vector(source: str, where: str, value: Any, scale: float) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise _fail(source, f"{where} must be [x, y, z], got {value!r}")
    x, y, z = (_length(source, where, v, scale) for v in value)
    return (x, y, z)


def _mount(source: str, i: int, table: Any, scale: float) -> Mount:
    """One ``[[mounts]]`` table: body, line, point, direction, up, driver."""
    if not isinstance(table, Mapping):
        raise _fail(source, f"mount {i} must be a table")
    _check_keys(source, f"mount {i}", table, ("body", "line", "point", "direction", "up", "driver"))
    body = table.get("body")
    if not isinstance(body, str) or not body:
        raise _fail(source, f"mount {i} needs a body")
    line = _points(source, f"mount {i} line", table.get("line"), scale)
    if len(line) != 2:
        raise _fail(source, f"mount {i} line must be two points [[x, y], [x, y]], got {len(line)}")
    driver = table.get("driver", "")
    if not isinstance(driver, str):
        raise _fail(source, f"mount {i}: driver must be a name, got {driver!r}")
    up = table.get("up")
    return Mount(
        body, (line[0], line[1]),
        _vector(source, f"mount {i} point", table.get("point", [0.0, 0.0, 0.0]), scale),
        _vector(source, f"mount {i} direction", table.get("direction"), 1.0),
        None if up is None else _vector(source, f"mount {i} up", up, 1.0),
        driver,
    )


def _hinge_name(source: str, i: int, name: Any) -> str:
    if name is None:
        return ""
    if not isinstance(name, str) or not name:
        raise _fail(source, f"hinge {i}: name must be a non-empty string, got {name!r}")
    return name


# --------------------------------------------------------------------------- validation


def _fmt(p: Point2) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def hinge_lines(design: Design, tol: Tolerance = TOL) -> list[LineString]:
    """:func:`hinge_line` of every hinge of ``design``, in order, the shared edges
    found for all hinges at once (shapely's array functions)."""
    return _hinge_lines(design, tol)


def _hinge_lines(design: Design, tol: Tolerance,
                 known: Mapping[tuple[str, str], BaseGeometry] | None = None) -> list[LineString]:
    """:func:`hinge_lines`, taking the :func:`shared_edge` of a pair ``(first, second)``
    from ``known`` where it was found already (validation finds those of touching bodies)."""
    if not design.hinges:
        return []
    cached = design._lines_for
    if cached is not None and cached[0] == tol:
        return list(cached[1])
    known = known or {}
    edges = np.empty(len(design.hinges), dtype=object)
    todo = []
    for k, h in enumerate(design.hinges):
        found = known.get(tuple(h.bodies))  # (a Python design may give a list)
        if found is None:
            todo.append(k)
        else:
            edges[k] = found
    if todo:
        edges[todo] = shared_edges([design.body(design.hinges[k].bodies[0]).outline for k in todo],
                                   [design.body(design.hinges[k].bodies[1]).outline for k in todo], tol)
    a = [design.body(h.bodies[0]).outline for h in design.hinges]
    b = [design.body(h.bodies[1]).outline for h in design.hinges]
    # Every edge's kind and vertices in array calls; each hinge is then checked in
    # order, as :func:`hinge_line` checks one, and the chords are made together.
    plain = (shapely.get_type_id(edges) == 1) & ~shapely.is_empty(edges)  # one LineString
    coords, owner = shapely.get_coordinates(edges, return_index=True)
    starts = np.searchsorted(owner, np.arange(len(edges) + 1)).tolist()
    pts = coords.tolist()
    ends = []
    for k, (h, ea, eb, edge, ok) in enumerate(zip(design.hinges, a, b, edges, plain.tolist())):
        if not ok:
            _hinge_line(h, ea, eb, edge, tol)  # raises the error that names the hinge
        ends.append(_chord_ends(h, pts[starts[k]:starts[k + 1]], tol))
    lines = shapely.linestrings(np.asarray(ends, dtype=float)).tolist()
    object.__setattr__(design, "_lines_for", (tol, tuple(lines)))
    return lines


def hinge_line(design: Design, hinge: Hinge, tol: Tolerance = TOL) -> LineString:
    """The straight segment two hinged bodies share.

    Raises
    ------
    DesignError
        If the bodies share no edge, or the shared edge is not one straight segment.
    """
    a, b = design.body(hinge.bodies[0]).outline, design.body(hinge.bodies[1]).outline
    return _hinge_line(hinge, a, b, shared_edge(a, b, tol), tol)


def _hinge_line(hinge: Hinge, a: Polygon, b: Polygon, edge: BaseGeometry, tol: Tolerance) -> LineString:
    if edge.is_empty:
        raise DesignError(
            f"hinge {hinge.name}: the bodies share no edge "
            f"(they are {a.distance(b):.3f} mm apart; a hinge line is an edge both outlines contain)"
        )
    if edge.geom_type != "LineString":
        parts = len(edge.geoms)
        raise DesignError(f"hinge {hinge.name}: the shared boundary is {parts} separate pieces, not one edge")
    return LineString(_chord_ends(hinge, list(edge.coords), tol))


def _chord_ends(hinge: Hinge, coords: Sequence[Sequence[float]], tol: Tolerance) -> tuple[Point2, Point2]:
    """The ends of a shared edge (its vertices ``coords``), which must lie on one straight line."""
    p0, p1 = tuple(coords[0]), tuple(coords[-1])
    worst = max(distance_to_line_through(p, p0, p1) for p in coords)
    if worst > 10 * tol.merge:
        raise DesignError(
            f"hinge {hinge.name}: the shared edge bends ({worst:.3f} mm off the straight line "
            f"{_fmt(p0)}-{_fmt(p1)}); a hinge line must be straight"
        )
    return p0, p1


def required_gap(design: Design, hinge: Hinge) -> float:
    """The shortest gap the layup needs for ``hinge.range_rad``, mm (for a castellated
    hinge: the shortest castellation depth)."""
    if hinge.kind == "castellated":
        from laminate.hinges import castellated_gap

        if hinge.flex_length is None:
            raise DesignError(f"hinge {hinge.name}: a castellated hinge needs flex_length_mm")
        try:
            return castellated_gap(design.layup, hinge.range_rad, hinge.flex_length)
        except DesignError as exc:
            raise DesignError(f"hinge {hinge.name}: {exc}") from None
    return _hinge_gap(design.layup, hinge.range_rad)


#: :func:`laminate.layup.hinge_gap`, remembered: a sheet of thousands of hinges asks it
#: for a few (layup, range) pairs, and each answer walks the whole layup.
_hinge_gap = functools.lru_cache(maxsize=256)(hinge_gap)


def hinge_gap_of(design: Design, hinge: Hinge) -> float:
    """The gap the build uses: the explicit one, else the required one."""
    return required_gap(design, hinge) if hinge.gap is None else hinge.gap


def _body_facts(bodies: Sequence[Body]) -> tuple[list[bool], list[float], list[bool], list[float]]:
    """What :func:`_check_body` asks of every body, in array calls: whether each outline
    is valid, its area, and for every rivet (in body order) whether the outline contains
    it and its distance to the outline's edge."""
    outlines = np.asarray([b.outline for b in bodies], dtype=object)
    valid = shapely.is_valid(outlines)
    owner = np.asarray([k for k, b in enumerate(bodies) for _ in b.rivets], dtype=int)
    points = shapely.points(np.asarray([p for b in bodies for p in b.rivets], dtype=float).reshape(-1, 2))
    # Rivets are asked of valid outlines only (an invalid one is reported before its rivets).
    ok = valid[owner]
    inside = np.zeros(len(owner), dtype=bool)
    edge = np.zeros(len(owner))
    inside[ok] = shapely.contains(outlines[owner[ok]], points[ok])
    edge[ok] = shapely.distance(shapely.get_exterior_ring(outlines[owner[ok]]), points[ok])
    return valid.tolist(), shapely.area(outlines).tolist(), inside.tolist(), edge.tolist()


def _check_body(body: Body, spec: RivetSpec, tol: Tolerance,
                facts: tuple[bool, float, Sequence[bool], Sequence[float]]) -> None:
    """The rules of one body; ``facts`` (valid, area, rivets inside, rivets' distances to
    the edge) as :func:`_body_facts` gives them."""
    outline = body.outline
    valid, area, inside, edge = facts
    if not valid:
        reason = shapely.is_valid_reason(outline)
        raise DesignError(f"body '{body.name}': outline is not a simple polygon ({reason})")
    if area <= tol.area:
        raise DesignError(f"body '{body.name}': outline has no area ({area:g} mm^2)")
    for j, hole in enumerate(body.holes):
        if not hole.is_valid:
            raise DesignError(f"body '{body.name}': hole {j} is not a simple polygon ({shapely.is_valid_reason(hole)})")
        outside = hole.difference(outline).area
        if outside > tol.area or hole.exterior.distance(outline.exterior) <= tol.merge:
            raise DesignError(
                f"body '{body.name}': hole {j} is not inside the outline "
                f"({outside:.3f} mm^2 outside, {hole.exterior.distance(outline.exterior):.3f} mm from the edge)"
            )
    r = 0.5 * spec.diameter
    for p, within, dist in zip(body.rivets, inside, edge):
        pt = Point(p)
        if not within or dist < r - tol.merge:
            raise DesignError(
                f"body '{body.name}': rivet at {_fmt(p)} (diameter {spec.diameter:g} mm) is not inside the body "
                f"({dist:.3f} mm from its outline)"
            )
        for j, hole in enumerate(body.holes):
            if hole.distance(pt) < r - tol.merge:
                raise DesignError(f"body '{body.name}': rivet at {_fmt(p)} falls in hole {j}")


def validate(design: Design, tol: Tolerance = TOL) -> None:
    """Check every rule that needs no manufacturing geometry.

    Raises
    ------
    DesignError
        The first rule broken, as one line naming the offending body, hinge or layer.
    """
    if design._valid_for == tol:
        return
    _validate(design, tol)
    object.__setattr__(design, "_valid_for", tol)


def _validate(design: Design, tol: Tolerance) -> None:
    if not design.bodies:
        raise DesignError("the design has no bodies (add at least one [[bodies]] entry)")
    check_name("design", design.name)
    check_bounds(design, LIMITS)
    sheet, spec = design.sheet, design.rivets
    if not sheet.margin > 0:
        raise DesignError(f"sheet: margin {sheet.margin:g} mm must be positive")
    if not sheet.alignment_hole_diameter > 0:
        raise DesignError(f"sheet: alignment_hole_diameter {sheet.alignment_hole_diameter:g} mm must be positive")
    if sheet.alignment_hole_diameter >= sheet.margin:
        raise DesignError(
            f"sheet: alignment holes ({sheet.alignment_hole_diameter:g} mm) do not fit in the "
            f"{sheet.margin:g} mm margin; make the margin wider than the hole"
        )
    if sheet.supports not in SUPPORTS:
        raise DesignError(f"sheet: supports {sheet.supports!r} unknown (use one of {', '.join(SUPPORTS)})")
    if not sheet.bridge_width > 0:
        raise DesignError(f"sheet: bridge_width {sheet.bridge_width:g} mm must be positive")
    if not sheet.relief_margin >= 0:
        raise DesignError(f"sheet: relief_margin {sheet.relief_margin:g} mm must be zero or positive")
    if not spec.diameter > 0:
        raise DesignError(f"rivets: diameter {spec.diameter:g} mm must be positive")
    if spec.head_diameter < spec.diameter:
        raise DesignError(
            f"rivets: head_diameter {spec.head_diameter:g} mm is smaller than the hole ({spec.diameter:g} mm)"
        )

    names: dict[str, Body] = {}
    valid, area, inside, edge = _body_facts(design.bodies)
    at = 0
    for k, body in enumerate(design.bodies):
        if body.name in names:
            raise DesignError(f"body '{body.name}' is defined twice")
        names[body.name] = body
        n = len(body.rivets)
        _check_body(body, spec, tol, (valid[k], area[k], inside[at:at + n], edge[at:at + n]))
        at += n

    # Names key hinges in reports, files and --fold; two hinges may not share one.
    named: dict[str, Hinge] = {}
    for hinge in design.hinges:
        if hinge.name in named:
            other = named[hinge.name]
            raise DesignError(
                f"hinges {other.bodies[0]}/{other.bodies[1]} and {hinge.bodies[0]}/{hinge.bodies[1]} are both "
                f"named '{hinge.name}'; give one of them name = \"...\" in [[hinges]]"
            )
        named[hinge.name] = hinge

    # Which pairs are hinged, and which hinge lines they use.
    hinged: dict[frozenset[str], Hinge] = {}
    needs: list[float] = []
    for hinge in design.hinges:
        a, b = hinge.bodies
        for n in (a, b):
            if n not in names:
                raise DesignError(f"hinge {hinge.name}: no body named '{n}' (bodies: {', '.join(names)})")
        if a == b:
            raise DesignError(f"hinge {hinge.name}: joins body '{a}' to itself")
        key = frozenset((a, b))
        if key in hinged:
            raise DesignError(f"hinge {hinge.name} is defined twice")
        hinged[key] = hinge
        if hinge.kind not in HINGE_KINDS:
            raise DesignError(f"hinge {hinge.name}: unknown type '{hinge.kind}' (types: {', '.join(HINGE_KINDS)})")
        if hinge.sense not in SENSES:
            raise DesignError(f"hinge {hinge.name}: unknown sense {short(hinge.sense)} (use mountain or valley)")
        deg = math.degrees(hinge.range_rad)
        if not 0.0 < hinge.range_rad <= math.pi + tol.angle:
            raise DesignError(f"hinge {hinge.name}: range_deg {deg:g} is outside (0, 180]")
        if hinge.kind == "castellated":
            if hinge.flex_length is not None and not hinge.flex_length > 0:
                raise DesignError(f"hinge {hinge.name}: flex_length_mm {hinge.flex_length:g} must be positive")
            if not hinge.pitch > 0:
                raise DesignError(f"hinge {hinge.name}: pitch_mm {hinge.pitch:g} must be positive")
        need = required_gap(design, hinge)
        needs.append(need)
        if hinge.gap is not None:
            if not hinge.gap > 0:
                raise DesignError(f"hinge {hinge.name}: gap_mm {hinge.gap:g} must be positive")
            if hinge.gap < need - tol.merge:
                raise DesignError(
                    f"hinge {hinge.name}: gap_mm {hinge.gap:.3f} is too short for +-{deg:g} deg "
                    f"in layup '{design.layup.name}' (needs {need:.3f} mm = range x h)"
                )

    # Overlaps and contacts, pairwise through a spatial index.
    outlines = [b.outline for b in design.bodies]
    tree = STRtree(outlines)
    left, right = tree.query(outlines, predicate="intersects")
    pairs = [(i, j) for i, j in zip(left.tolist(), right.tolist()) if i < j]
    # Overlaps and shared edges of all touching pairs in array calls; checked in the
    # order the pairs come, so the first rule broken is the one reported.
    shapes = np.asarray(outlines, dtype=object)
    pi = np.asarray([p[0] for p in pairs], dtype=int)
    pj = np.asarray([p[1] for p in pairs], dtype=int)
    overlaps = shapely.area(shapely.intersection(shapes[pi], shapes[pj])).tolist() if pairs else []
    edges = shared_edges(list(shapes[pi]), list(shapes[pj]), tol)
    for (i, j), overlap, edge in zip(pairs, overlaps, edges):
        a, b = design.bodies[i], design.bodies[j]
        if overlap > tol.area:
            raise DesignError(f"bodies '{a.name}' and '{b.name}' overlap by {overlap:.3f} mm^2")
        if not edge.is_empty and frozenset((a.name, b.name)) not in hinged:
            raise DesignError(
                f"bodies '{a.name}' and '{b.name}' touch along {edge.length:.3f} mm but have no hinge; "
                f"add a [[hinges]] entry for them or move them apart"
            )

    # The hinges' shared edges were just found for the touching pairs (same order of the two bodies).
    known = {(design.bodies[i].name, design.bodies[j].name): e for (i, j), e in zip(pairs, edges)}
    lines = _hinge_lines(design, tol, known)
    # Each rivet's distance to every hinge line of its body, in one call; checked in order below.
    line_of: list[int] = []
    rivet_xy: list[Point2] = []
    for k, hinge in enumerate(design.hinges):
        for n in hinge.bodies:
            line_of.extend([k] * len(names[n].rivets))
            rivet_xy.extend(names[n].rivets)
    near = (shapely.distance(np.asarray(lines, dtype=object)[line_of],
                             shapely.points(np.asarray(rivet_xy, dtype=float))).tolist() if rivet_xy else [])
    at = 0
    for hinge, line, need in zip(design.hinges, lines, needs):
        if hinge.kind == "castellated":
            segments = max(1, round(line.length / hinge.pitch))
            if segments > LIMITS.hinge_segments:
                raise DesignError(
                    f"hinge {hinge.name}: pitch_mm {hinge.pitch:g} makes {segments} castellations along its "
                    f"{line.length:.3f} mm line, more than the limit of {LIMITS.hinge_segments} (segments per "
                    f"hinge); use a pitch of at least {line.length / LIMITS.hinge_segments:.4g} mm")
        gap = need if hinge.gap is None else hinge.gap  # hinge_gap_of
        keep = 0.5 * gap + 0.5 * spec.head_diameter
        for n in hinge.bodies:
            rivets = names[n].rivets
            for p, d in zip(rivets, near[at:at + len(rivets)]):
                if d < keep - tol.merge:
                    raise DesignError(
                        f"body '{n}': rivet at {_fmt(p)} is {d:.3f} mm from hinge {hinge.name}; its head "
                        f"({spec.head_diameter:g} mm) would reach into the {gap:.3f} mm gap "
                        f"(keep it at least {keep:.3f} mm away)"
                    )
            at += len(rivets)

    _check_mounts(design, named, tol)
    _check_connected(design)


def _check_mounts(design: Design, hinges: Mapping[str, Hinge], tol: Tolerance) -> None:
    """Mounts name a body, a line of length, an axis direction, and a driver no hinge uses."""
    drivers: dict[str, Mount] = {}
    bodies = {b.name for b in design.bodies}
    for m in design.mounts:
        where = f"mount {m.driver}"
        if m.body not in bodies:
            raise DesignError(f"{where}: no body named '{m.body}' (bodies: {', '.join(bodies)})")
        (x0, y0), (x1, y1) = m.line
        if math.hypot(x1 - x0, y1 - y0) <= tol.merge:
            raise DesignError(f"{where}: its line {_fmt(m.line[0])}-{_fmt(m.line[1])} has no length")
        norm = math.sqrt(sum(c * c for c in m.direction))
        if norm <= tol.merge:
            raise DesignError(f"{where}: direction {list(m.direction)} has no length")
        if m.up is not None:
            u = m.up
            cross = (u[1] * m.direction[2] - u[2] * m.direction[1], u[2] * m.direction[0] - u[0] * m.direction[2],
                     u[0] * m.direction[1] - u[1] * m.direction[0])
            if math.sqrt(sum(c * c for c in cross)) <= 1e-6 * norm * max(math.sqrt(sum(c * c for c in u)), tol.merge):
                raise DesignError(f"{where}: up {list(u)} is parallel to the axis direction {list(m.direction)}")
        if m.driver in drivers:
            raise DesignError(f"mounts on '{drivers[m.driver].body}' and '{m.body}' are both named '{m.driver}'")
        if m.driver in hinges:
            raise DesignError(f"{where}: a hinge has that name too; name the mount driver = \"...\"")
        drivers[m.driver] = m


def _check_connected(design: Design) -> None:
    """The released device must be one piece: every body reachable through hinges."""
    adjacency: dict[str, set[str]] = {b.name: set() for b in design.bodies}
    for hinge in design.hinges:
        a, b = hinge.bodies
        adjacency[a].add(b)
        adjacency[b].add(a)
    start = design.bodies[0].name
    seen, todo = {start}, [start]
    while todo:
        for nxt in adjacency[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    if len(seen) != len(adjacency):
        rest = [n for n in adjacency if n not in seen]
        raise DesignError(
            f"the released device would fall apart: bodies {', '.join(repr(n) for n in rest)} "
            f"are not joined by hinges to '{start}'"
        )
