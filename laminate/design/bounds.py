"""The bounds of a design: what it may ask for, and the rules on its values, before any geometry.

The first stage of :func:`laminate.design.validation.validate`: types, names, counts
and magnitudes against :data:`laminate.limits.LIMITS` (:func:`check_bounds`; the file
parser, :func:`laminate.design.parse.design_from_mapping`, checks what it reads as it
reads it, but Python designs build :class:`~laminate.design.values.Design` values
directly, so every design is checked here, whatever made it), then the rules on those
values that need no geometry: the sheet's and the rivets' sizes, unique names, and what
each hinge joins and how wide its gap must be.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from laminate.design.gaps import required_gap
from laminate.design.values import HINGE_KINDS, SENSES, SUPPORTS, Design, Hinge, RivetSpec, Sheet
from laminate.errors import DesignError
from laminate.layup import Layup
from laminate.limits import LIMITS, Limits, check_count, check_length, check_name
from laminate.materials import short
from laminate.tolerance import Tolerance


def _check_notes(value: Any, where: str, depth: int, limits: Limits) -> None:
    """``notes`` go into manifest.json as they are: JSON values only, bounded depth."""
    if depth > limits.notes_depth:
        raise DesignError(f"{where}: nested more than {limits.notes_depth} deep (the limit on notes)")
    if isinstance(value, Mapping):
        for k, v in value.items():
            if not isinstance(k, str):
                raise DesignError(f"{where}: key {k!r} must be a string")
            _check_notes(v, f"{where}.{k}", depth + 1, limits)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_notes(v, f"{where}[{i}]", depth + 1, limits)
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise DesignError(f"{where}: {value!r} is not a finite number")
    elif not (value is None or isinstance(value, (str, bool, int))):
        raise DesignError(f"{where}: a {type(value).__name__} cannot go into manifest.json "
                          f"(use a string, number, boolean, array or table)")


def label_char_problem(text: str) -> str | None:
    """Why ``text`` cannot be a label's (a control or a non-character, which XML 1.0
    cannot hold and no laser engraves; a trailing caret, which DXF text cannot hold: a
    caret there starts an escape, and ezdxf drops it), or ``None``.

    >>> label_char_problem("ok 1"), label_char_problem("a\x07b")
    (None, 'holds the control character U+0007 at 1')
    >>> label_char_problem("x^")
    "ends with a caret '^', which DXF text cannot hold (add a space or drop it)"
    """
    for i, c in enumerate(text):
        o = ord(c)
        if o < 0x20 or 0x7F <= o < 0xA0:
            return f"holds the control character U+{o:04X} at {i}"
        if 0xD800 <= o <= 0xDFFF or o in (0xFFFE, 0xFFFF):
            return f"holds U+{o:04X} at {i}, which is no character"
    if text.endswith("^"):
        return "ends with a caret '^', which DXF text cannot hold (add a space or drop it)"
    return None


def _check_labels(labels: Any, limits: Limits) -> None:
    """``notes.labels``: tables of text, x, y (mm) and an optional positive height."""
    if not isinstance(labels, (list, tuple)):
        raise DesignError(f"notes.labels must be an array of tables, got {type(labels).__name__}")
    check_count("notes.labels", len(labels), limits.labels, "labels per design")
    for i, lab in enumerate(labels):
        where = f"notes.labels[{i}]"
        if not isinstance(lab, Mapping):
            raise DesignError(f"{where} must be a table with text, x, y, got {type(lab).__name__}")
        for key in lab:
            if key not in ("text", "x", "y", "height"):
                raise DesignError(f"{where}: unknown key '{key}' (allowed: text, x, y, height)")
        text = lab.get("text")
        if not isinstance(text, str):
            raise DesignError(f"{where}: text must be a string, got {type(text).__name__}")
        if len(text) > limits.label_chars or any(c in text for c in "\r\n\x00"):
            raise DesignError(f"{where}: text must be one line of at most {limits.label_chars} characters")
        bad = label_char_problem(text)
        if bad is not None:
            raise DesignError(f"{where}: text {bad}; a label is engraved text (cut files are XML)")
        for key in ("x", "y", "height"):
            if key not in lab:
                if key == "height":
                    continue
                raise DesignError(f"{where} has no '{key}'")
            v = lab[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DesignError(f"{where}: {key} must be a finite number, got {v!r}")
            check_length(f"{where} {key}", float(v), limits)
        if "height" in lab and not lab["height"] > 0:
            raise DesignError(f"{where}: height {lab['height']:g} mm must be positive")


def _shape_facts(design: Any) -> tuple[list[int], list[bool], list[list[float]]] | None:
    """Vertex counts, emptiness and bounds of every outline and hole, in body order, read
    in array calls; ``None`` when a body's shapes are not all polygons (the checks then
    read them one by one and name the first wrong one)."""
    try:
        polys = [p for body in design.bodies for p in (body.outline, *body.holes)]
    except (AttributeError, TypeError):
        return None
    if not all(isinstance(p, Polygon) for p in polys):
        return None
    arr = np.asarray(polys, dtype=object)
    return ((shapely.get_num_coordinates(shapely.get_exterior_ring(arr)) - 1).tolist(),
            shapely.is_empty(arr).tolist(), shapely.bounds(arr).tolist())


def check_bounds(design: Any, limits: Limits = LIMITS) -> None:
    """Types, names, counts and magnitudes, before any geometry work (Python designs
    build :class:`Design` values directly, so the file parser's checks are repeated)."""
    if not design.bodies:
        raise DesignError("the design has no bodies (add at least one [[bodies]] entry)")
    check_name("design", design.name, limits)
    check_count("bodies", len(design.bodies), limits.bodies, "bodies per design")
    check_count("hinges", len(design.hinges), limits.hinges, "hinges per design")
    if not isinstance(design.layup, Layup):
        raise DesignError(f"layup must be a laminate.Layup, got {type(design.layup).__name__}")
    for layer in design.layup.layers:
        check_name("layer", layer.name, limits)
        check_length(f"layer '{layer.name}' thickness", layer.thickness, limits)
    sheet, spec = design.sheet, design.rivets
    for what, v in (("sheet margin", sheet.margin), ("sheet alignment_hole_diameter", sheet.alignment_hole_diameter),
                    ("rivets diameter", spec.diameter), ("rivets head_diameter", spec.head_diameter)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise DesignError(f"{what} must be a finite number, got {v!r}")
        check_length(what, v, limits)
    shapes = _shape_facts(design)
    m = 0
    for body in design.bodies:
        check_name("body", body.name, limits)
        where = f"body '{body.name}'"
        if not isinstance(body.outline, Polygon):
            raise DesignError(f"{where}: outline must be a shapely Polygon, got {type(body.outline).__name__}")
        check_count(f"{where} holes", len(body.holes), limits.holes, "holes per body")
        check_count(f"{where} rivets", len(body.rivets), limits.rivets, "rivets per body")
        for j, poly in enumerate((body.outline, *body.holes)):
            part = "outline" if j == 0 else f"hole {j - 1}"
            if not isinstance(poly, Polygon):
                raise DesignError(f"{where}: {part} must be a shapely Polygon, got {type(poly).__name__}")
            if shapes is None:
                vertices, empty, box = len(poly.exterior.coords) - 1, poly.is_empty, None
            else:
                vertices, empty, box = shapes[0][m], shapes[1][m], shapes[2][m]
                m += 1
            check_count(f"{where} {part} vertices", vertices, limits.vertices, "vertices per outline")
            if empty:
                continue
            x0, y0, x1, y1 = poly.bounds if box is None else box
            if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
                raise DesignError(f"{where}: {part} has a coordinate that is not a finite number")
            check_length(f"{where} {part} coordinate", max(abs(x0), abs(y0), abs(x1), abs(y1)), limits)
        for p in body.rivets:
            if len(p) != 2 or not all(isinstance(c, (int, float)) and math.isfinite(c) for c in p):
                raise DesignError(f"{where}: rivet {p!r} must be a finite (x, y) point")
            check_length(f"{where} rivet coordinate", max(abs(p[0]), abs(p[1])), limits)
        if body.cuts or body.slits or body.rivet_spec is not None:
            _check_body_extras(body, where, limits)
    for hinge in design.hinges:
        try:
            check_name("hinge", hinge.name, limits)
        except DesignError as exc:
            raise DesignError(f"{exc}; give hinge {hinge.bodies[0]}/{hinge.bodies[1]} name = \"...\" "
                              f"in [[hinges]]") from None
        for what, v in (("gap_mm", hinge.gap), ("flex_length_mm", hinge.flex_length), ("pitch_mm", hinge.pitch)):
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DesignError(f"hinge {hinge.name}: {what} must be a finite number, got {v!r}")
            check_length(f"hinge {hinge.name} {what}", v, limits)
        if not isinstance(hinge.range_rad, (int, float)) or not math.isfinite(hinge.range_rad):
            raise DesignError(f"hinge {hinge.name}: range {hinge.range_rad!r} must be a finite number")
    if not isinstance(design.notes, Mapping):
        raise DesignError(f"notes must be a table, got {type(design.notes).__name__}")
    if "labels" in design.notes:
        _check_labels(design.notes["labels"], limits)
    _check_notes(design.notes, "notes", 0, limits)


def _check_body_extras(body: Any, where: str, limits: Limits) -> None:
    """A body's cuts are polygons and its slits point lists, within the limits; its own
    rivet sizes (a placed part's) are finite lengths."""
    from laminate.design.values import LayerCut, Slit

    check_count(f"{where} cuts", len(body.cuts), limits.cuts, "cuts per body")
    check_count(f"{where} slits", len(body.slits), limits.slits, "slits per body")
    for j, cut in enumerate(body.cuts):
        if not isinstance(cut, LayerCut) or not isinstance(cut.outline, Polygon):
            raise DesignError(f"{where}: cut {j} must be a laminate.LayerCut with a shapely Polygon outline")
        check_count(f"{where} cut {j} vertices", len(cut.outline.exterior.coords) - 1, limits.vertices,
                    "vertices per outline")
        if not cut.outline.is_empty:
            box = cut.outline.bounds
            if not all(math.isfinite(v) for v in box):
                raise DesignError(f"{where}: cut {j} has a coordinate that is not a finite number")
            check_length(f"{where} cut {j} coordinate", max(abs(v) for v in box), limits)
    for j, slit in enumerate(body.slits):
        if not isinstance(slit, Slit):
            raise DesignError(f"{where}: slit {j} must be a laminate.Slit, got {type(slit).__name__}")
        check_count(f"{where} slit {j} points", len(slit.points), limits.vertices, "vertices per outline")
        if len(slit.points) < 2:
            raise DesignError(f"{where}: slit {j} needs at least 2 points, got {len(slit.points)}")
        for p in slit.points:
            if len(p) != 2 or not all(isinstance(c, (int, float)) and math.isfinite(c) for c in p):
                raise DesignError(f"{where}: slit {j} point {p!r} must be a finite (x, y) point")
            check_length(f"{where} slit {j} coordinate", max(abs(p[0]), abs(p[1])), limits)
    spec = body.rivet_spec
    if spec is not None:
        if not isinstance(spec, RivetSpec):
            raise DesignError(f"{where}: rivet_spec must be a laminate.RivetSpec, got {type(spec).__name__}")
        for what, v in (("rivets diameter", spec.diameter), ("rivets head_diameter", spec.head_diameter)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DesignError(f"{where}: {what} must be a finite number, got {v!r}")
            check_length(f"{where} {what}", v, limits)


def check_sheet(sheet: Sheet) -> None:
    """The sheet's margin holds the alignment holes, its supports are known and its
    bridges and reliefs have sizes."""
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


def check_rivet_sizes(spec: RivetSpec, where: str = "rivets") -> None:
    """Rivet holes have a size and the heads cover them (``where`` names whose rivets)."""
    if not spec.diameter > 0:
        raise DesignError(f"{where}: diameter {spec.diameter:g} mm must be positive")
    if spec.head_diameter < spec.diameter:
        raise DesignError(
            f"{where}: head_diameter {spec.head_diameter:g} mm is smaller than the hole ({spec.diameter:g} mm)"
        )


def check_hinge_layers(design: Design) -> None:
    """Both bodies of a hinge hold every flexible layer: a hinge bends them."""
    from laminate.design.layers import body_layers

    flexible = [i for i, lay in enumerate(design.layup.layers) if lay.role == "flexible"]
    partial = {b.name: b for b in design.bodies if b.partial}
    for hinge in design.hinges:
        for n in hinge.bodies:
            if n not in partial:
                continue
            have = set(body_layers(design.layup, partial[n]))
            missing = [design.layup.layers[i].name for i in flexible if i not in have]
            if missing:
                raise DesignError(
                    f"hinge {hinge.name}: body '{n}' has no layer '{missing[0]}'; a hinge bends the flexible "
                    f"layers, so both its bodies need every one of them")


def check_unique_names(design: Design) -> None:
    """No two bodies share a name, nor two hinges (names key hinges in reports, files and --fold)."""
    seen: set[str] = set()
    for body in design.bodies:
        if body.name in seen:
            raise DesignError(f"body '{body.name}' is defined twice")
        seen.add(body.name)
    named: dict[str, Hinge] = {}
    for hinge in design.hinges:
        if hinge.name in named:
            other = named[hinge.name]
            raise DesignError(
                f"hinges {other.bodies[0]}/{other.bodies[1]} and {hinge.bodies[0]}/{hinge.bodies[1]} are both "
                f"named '{hinge.name}'; give one of them name = \"...\" in [[hinges]]"
            )
        named[hinge.name] = hinge


def check_hinges(design: Design, tol: Tolerance) -> list[float]:
    """Each hinge joins two bodies of the design, once; its type, sense and range are known;
    its gap, if given, is long enough for its range.

    Returns every hinge's required gap (:func:`~laminate.design.gaps.required_gap`), in order.
    """
    names = [b.name for b in design.bodies]
    bodies = set(names)
    hinged: set[frozenset[str]] = set()
    needs: list[float] = []
    for hinge in design.hinges:
        a, b = hinge.bodies
        for n in (a, b):
            if n not in bodies:
                raise DesignError(f"hinge {hinge.name}: no body named '{n}' (bodies: {', '.join(names)})")
        if a == b:
            raise DesignError(f"hinge {hinge.name}: joins body '{a}' to itself")
        key = frozenset((a, b))
        if key in hinged:
            raise DesignError(f"hinge {hinge.name} is defined twice")
        hinged.add(key)
        _check_hinge_settings(hinge, tol)
        needs.append(_check_hinge_gap(design, hinge, tol))
    return needs


def _check_hinge_settings(hinge: Hinge, tol: Tolerance) -> None:
    """A known type and sense, a range in (0, 180] deg, and a castellated hinge's sizes positive."""
    if hinge.kind not in HINGE_KINDS:
        raise DesignError(f"hinge {hinge.name}: unknown type '{hinge.kind}' (types: {', '.join(HINGE_KINDS)})")
    if hinge.sense not in SENSES:
        raise DesignError(f"hinge {hinge.name}: unknown sense {short(hinge.sense)} (use mountain or valley)")
    if not 0.0 < hinge.range_rad <= math.pi + tol.angle:
        raise DesignError(f"hinge {hinge.name}: range_deg {math.degrees(hinge.range_rad):g} is outside (0, 180]")
    if hinge.kind == "castellated":
        if hinge.flex_length is not None and not hinge.flex_length > 0:
            raise DesignError(f"hinge {hinge.name}: flex_length_mm {hinge.flex_length:g} must be positive")
        if not hinge.pitch > 0:
            raise DesignError(f"hinge {hinge.name}: pitch_mm {hinge.pitch:g} must be positive")


def _check_hinge_gap(design: Design, hinge: Hinge, tol: Tolerance) -> float:
    """The gap the hinge's range needs, having checked that a given gap is positive and no shorter."""
    need = required_gap(design, hinge)
    if hinge.gap is not None:
        if not hinge.gap > 0:
            raise DesignError(f"hinge {hinge.name}: gap_mm {hinge.gap:g} must be positive")
        if hinge.gap < need - tol.merge:
            raise DesignError(
                f"hinge {hinge.name}: gap_mm {hinge.gap:.3f} is too short for +-{math.degrees(hinge.range_rad):g} "
                f"deg in layup '{design.layup.name}' (needs {need:.3f} mm = range x h)"
            )
    return need


__all__ = ["check_bounds", "check_hinges", "check_rivet_sizes", "check_sheet", "check_unique_names"]
