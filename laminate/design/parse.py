"""Reading a design file's mapping: parse and types, then :func:`validate`.

:func:`design_from_mapping` reads the TOML-shaped mapping of a design file (or of a
drawing, see :mod:`laminate.drawing`) into :mod:`laminate.design.values`, checking each
entry's keys, types and magnitudes as it reads it, so an error names the entry as the
file spells it; the design it makes then goes through the one validation pipeline
(:func:`laminate.design.validation.validate`) every design goes through.

>>> d = design_from_mapping({"name": "one", "layup": "paper", "units": "in",
...     "bodies": [{"name": "a", "outline": [[0, 0], [1, 0], [1, 1], [0, 1]]}]})
>>> d.body("a").outline.bounds
(0.0, 0.0, 25.4, 25.4)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any

from shapely.geometry import Polygon

from laminate.design.validation import validate
from laminate.design.values import (
    LASER_BED_MM, SUPPORTS, Body, Design, Hinge, LayerCut, Mount, Part, RivetSpec, Sheet, Slit,
)
from laminate.errors import DesignError
from laminate.geometry import Point2, as_ring_polygon, as_ring_polygons
from laminate.limits import LIMITS, check_length, check_name
from laminate.materials import layup_of
from laminate.tolerance import TOL, Tolerance
from laminate.units import UNITS


#: The keys of a design mapping (a design file's top level).
DESIGN_KEYS = ("name", "units", "layup", "layers", "materials", "sheet", "rivets", "bodies", "parts", "hinges", "mounts",
               "notes")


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


#: Loads the design a ``[[parts]]`` entry names: ``(file as written, params) -> Design``
#: (:func:`laminate.loading.load` gives one that reads it relative to the design file).
PartLoader = Callable[[str, Mapping[str, Any]], Design]


def design_from_mapping(data: Mapping[str, Any], source: str = "<design>", tol: Tolerance = TOL,
                        load_part: PartLoader | None = None) -> Design:
    """A validated :class:`Design` from the mapping a design TOML file holds.

    Lengths are mm unless ``units = "in"``, which scales every length by 25.4;
    keys ending in ``_mm`` and ``_deg`` keep the unit their name says.  The entries
    are read in the order of the file's sections (name, units, layup, sheet, rivets,
    bodies, parts, hinges, mounts, notes), then the design is validated.  ``[[parts]]``
    need ``load_part`` to read the designs they name.

    Raises
    ------
    DesignError
        With a one-line message naming ``source`` and the offending entry.
    """
    _check_keys(source, "the design", data, DESIGN_KEYS)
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
    sheet = _sheet(source, _table(source, "[sheet]", data.get("sheet", {})), scale)
    rivets = _rivet_spec(source, _table(source, "[rivets]", data.get("rivets", {})), scale)
    bodies = _bodies(source, _array(source, "bodies", data.get("bodies", []), LIMITS.bodies, "bodies per design"),
                     scale, tol)
    parts = _parts(source, _array(source, "parts", data.get("parts", []), LIMITS.parts, "parts per design"),
                   scale, load_part)
    hinges = tuple(_hinge(source, i, table)
                   for i, table in enumerate(_array(source, "hinges", data.get("hinges", []), LIMITS.hinges,
                                                    "hinges per design")))
    mounts = tuple(_mount(source, i, table, scale)
                   for i, table in enumerate(_array(source, "mounts", data.get("mounts", []), 100, "mounts per design")))
    notes = _table(source, "notes", data.get("notes", {}))
    design = Design(name, layup, bodies, hinges, sheet, rivets, MappingProxyType(dict(notes)), mounts, parts)
    try:
        validate(design, tol)
    except DesignError as exc:
        raise _fail(source, str(exc)) from None
    return design


def _sheet(source: str, sheet_t: Mapping[str, Any], scale: float) -> Sheet:
    """The ``[sheet]`` table; what it leaves out keeps :class:`Sheet`'s defaults (mm)."""
    _check_keys(source, "[sheet]", sheet_t,
                ("margin", "alignment_hole_diameter", "supports", "bridge_width", "relief_margin", "bed"))
    supports = sheet_t.get("supports", Sheet().supports)
    if not isinstance(supports, str) or supports not in SUPPORTS:
        raise _fail(source, f"sheet supports {_shown(supports)} unknown (use one of {', '.join(SUPPORTS)})")
    return Sheet(
        margin=_length(source, "sheet margin", sheet_t.get("margin", Sheet().margin / scale), scale),
        alignment_hole_diameter=_length(
            source, "sheet alignment_hole_diameter",
            sheet_t.get("alignment_hole_diameter", Sheet().alignment_hole_diameter / scale), scale),
        supports=supports,
        bridge_width=_length(source, "sheet bridge_width", sheet_t.get("bridge_width", Sheet().bridge_width / scale),
                             scale),
        relief_margin=_length(source, "sheet relief_margin",
                              sheet_t.get("relief_margin", Sheet().relief_margin / scale), scale),
        bed=_bed(source, sheet_t.get("bed"), scale),
    )


def _bed(source: str, value: Any, scale: float) -> tuple[float, float]:
    """``[sheet] bed = [W, H]``: the laser's bed, two positive lengths (default :data:`LASER_BED_MM`)."""
    if value is None:
        return LASER_BED_MM
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise _fail(source, f"sheet bed must be [width, height] of the laser's bed, got {_shown(value)}")
    w, h = (_length(source, "sheet bed", v, scale) for v in value)
    if not (w > 0 and h > 0):
        raise _fail(source, f"sheet bed [{w:g}, {h:g}] mm must be two positive lengths")
    return (w, h)


def _rivet_spec(source: str, rivet_t: Mapping[str, Any], scale: float) -> RivetSpec:
    """The ``[rivets]`` table; what it leaves out keeps :class:`RivetSpec`'s defaults (mm)."""
    _check_keys(source, "[rivets]", rivet_t, ("diameter", "head_diameter"))
    return RivetSpec(
        diameter=_length(source, "rivets diameter", rivet_t.get("diameter", RivetSpec().diameter / scale), scale),
        head_diameter=_length(source, "rivets head_diameter",
                              rivet_t.get("head_diameter", RivetSpec().head_diameter / scale), scale),
    )


def _names(source: str, where: str, value: Any) -> tuple[str, ...]:
    """A list of layer or role names."""
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise _fail(source, f"{where} must be a list of names, got {_shown(value)}")
    return tuple(value)


def _layer_keys(source: str, where: str, table: Mapping[str, Any]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The ``layers`` and ``roles`` of a body or a cut (as given; :mod:`laminate.design.layers` checks them)."""
    if "layers" in table and "roles" in table:
        raise _fail(source, f"{where}: give layers or roles, not both")
    return (_names(source, f"{where} layers", table.get("layers", [])),
            _names(source, f"{where} roles", table.get("roles", [])))


def _cut(source: str, where: str, value: Any, scale: float, tol: Tolerance) -> LayerCut:
    """One ``[[bodies.cuts]]`` table: layers or roles, and an outline or a circle."""
    table = _table(source, where, value)
    _check_keys(source, where, table, ("layers", "roles", "outline", "center", "diameter"))
    layers, roles = _layer_keys(source, where, table)
    if not layers and not roles:
        raise _fail(source, f"{where}: give the layers it cuts (layers = [...]) or their roles (roles = [...])")
    if "outline" in table:
        if "center" in table or "diameter" in table:
            raise _fail(source, f"{where}: give an outline or a center and diameter, not both")
        shape = _polygon(source, f"{where} outline", table["outline"], scale)
    elif "center" in table or "diameter" in table:
        shape = _hole(source, where, {k: table[k] for k in ("center", "diameter") if k in table}, scale, tol)
    else:
        raise _fail(source, f"{where} needs an outline, or a center and diameter")
    return LayerCut(shape, layers, roles)


def _slit(source: str, where: str, value: Any, scale: float) -> Slit:
    """One ``[[bodies.slits]]`` table: points and, for a first-pass slit, layers."""
    table = _table(source, where, value)
    _check_keys(source, where, table, ("points", "layers"))
    if "points" not in table:
        raise _fail(source, f"{where} needs points")
    pts = _points(source, f"{where} points", table["points"], scale)
    if len(pts) < 2:
        raise _fail(source, f"{where} needs at least 2 points, got {len(pts)}")
    return Slit(tuple(pts), _names(source, f"{where} layers", table.get("layers", [])))


def _bodies(source: str, tables: list[Any], scale: float, tol: Tolerance) -> tuple[Body, ...]:
    """The ``[[bodies]]`` tables: a name, an outline, holes, rivets, cuts, slits and layers each."""
    parsed: list[tuple[str, list[Point2], tuple[Polygon, ...], tuple[Point2, ...], dict[str, Any]]] = []
    for i, table in enumerate(tables):
        table = _table(source, f"body {i}", table)
        _check_keys(source, f"body {i}", table, ("name", "outline", "holes", "rivets", "cuts", "slits", "layers",
                                                 "roles"))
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
        extra: dict[str, Any] = {}
        if "cuts" in table:
            extra["cuts"] = tuple(
                _cut(source, f"body '{bname}' cut {j}", c, scale, tol)
                for j, c in enumerate(_array(source, f"body '{bname}' cuts", table["cuts"], LIMITS.cuts,
                                             "cuts per body")))
        if "slits" in table:
            extra["slits"] = tuple(
                _slit(source, f"body '{bname}' slit {j}", c, scale)
                for j, c in enumerate(_array(source, f"body '{bname}' slits", table["slits"], LIMITS.slits,
                                             "slits per body")))
        if "layers" in table or "roles" in table:
            extra["layers"], extra["roles"] = _layer_keys(source, f"body '{bname}'", table)
        parsed.append((bname, outline, holes, rivet_pts, extra))
    # Every outline made in array calls once all are read (making one cannot fail).
    outlines = as_ring_polygons([outline for _, outline, _, _, _ in parsed])
    return tuple(Body(bname, poly, holes, rivet_pts, **extra)
                 for (bname, _, holes, rivet_pts, extra), poly in zip(parsed, outlines))


def _pair(source: str, where: str, value: Any, kind: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise _fail(source, f"{where} must be [{kind}, {kind}], got {_shown(value)}")
    return _number(source, where, value[0]), _number(source, where, value[1])


def _parts(source: str, tables: list[Any], scale: float, load_part: PartLoader | None) -> tuple[Part, ...]:
    """The ``[[parts]]`` tables, each placed (an array of ``count`` copies ``pitch`` apart)."""
    from laminate.design.parts import array_prefixes, place

    out: list[Part] = []
    for i, table in enumerate(tables):
        where = f"part {i}"
        table = _table(source, where, table)
        _check_keys(source, where, table, ("design", "prefix", "mirror", "rotate", "at", "count", "pitch", "params"))
        rel = table.get("design")
        if not isinstance(rel, str) or not rel:
            raise _fail(source, f"{where} needs design = \"FILE\" (a design file, relative to this one)")
        prefix = table.get("prefix")
        if not isinstance(prefix, str) or not prefix:
            raise _fail(source, f"{where} ({rel}) needs a prefix for its bodies' and hinges' names, e.g. prefix = \"l-\"")
        try:
            check_name(f"{where} prefix", prefix)
        except DesignError as exc:
            raise _fail(source, str(exc)) from None
        where = f"part '{prefix}' ({rel})"
        mirror = table.get("mirror", False)
        if not isinstance(mirror, bool):
            raise _fail(source, f"{where}: mirror must be true or false, got {_shown(mirror)}")
        rotate = math.radians(_number(source, f"{where} rotate", table.get("rotate", 0.0)))
        at = _pair(source, f"{where} at", table.get("at", [0.0, 0.0]), "x")
        at = (_length(source, f"{where} at", at[0], scale), _length(source, f"{where} at", at[1], scale))
        count = table.get("count", [1, 1])
        if (not isinstance(count, (list, tuple)) or len(count) != 2
                or not all(isinstance(c, int) and not isinstance(c, bool) and c >= 1 for c in count)):
            raise _fail(source, f"{where}: count must be [nx, ny], two whole numbers of at least 1, got "
                                f"{_shown(count)}")
        if count[0] * count[1] + len(out) > LIMITS.parts:
            raise _fail(source, f"{where}: {count[0] * count[1]} copies, more than the limit of {LIMITS.parts} "
                                f"(parts per design)")
        pitch = _pair(source, f"{where} pitch", table.get("pitch", [0.0, 0.0]), "dx")
        pitch = (_length(source, f"{where} pitch", pitch[0], scale), _length(source, f"{where} pitch", pitch[1], scale))
        if count[0] * count[1] > 1 and "pitch" not in table:
            raise _fail(source, f"{where}: an array of {count[0]} x {count[1]} copies needs pitch = [dx, dy]")
        params = _table(source, f"{where} params", table.get("params", {}))
        if load_part is None:
            raise _fail(source, f"{where}: parts are read relative to their design's file: load the design "
                                f"from it (laminate.load_design, or `laminate build FILE`)")
        try:
            design = load_part(rel, dict(params))
        except DesignError as exc:
            raise _fail(source, f"{where}: {exc}") from None
        placed = sum(len(p.design.bodies) for p in out) + count[0] * count[1] * len(design.bodies)
        if placed > LIMITS.bodies:  # before the copies are made, not after
            raise _fail(source, f"{where}: {count[0] * count[1]} copies of its {len(design.bodies)} bodies make "
                                f"{placed} bodies of parts, more than the limit of {LIMITS.bodies} (bodies per design)")
        for name, ix, iy in array_prefixes(prefix, (count[0], count[1])):
            spot = (at[0] + ix * pitch[0], at[1] + iy * pitch[1])
            out.append(dataclasses.replace(place(design, name, mirror, rotate, spot), source=rel))
    return tuple(out)


def _hinge(source: str, i: int, table: Any) -> Hinge:
    """One ``[[hinges]]`` table: bodies, range, gap, type, castellation sizes, name, sense."""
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
    return Hinge(
        (pair[0], pair[1]),
        math.radians(range_deg),
        None if gap is None else _length(source, f"hinge {pair[0]}-{pair[1]} gap_mm", gap),
        kind,
        None if flex is None else _length(source, f"hinge {pair[0]}-{pair[1]} flex_length_mm", flex),
        _length(source, f"hinge {pair[0]}-{pair[1]} pitch_mm", table.get("pitch_mm", Hinge(("", "")).pitch)),
        _hinge_name(source, i, table.get("name")),
        str(table.get("sense", "")),
    )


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


__all__ = ["DESIGN_KEYS", "design_from_mapping"]
