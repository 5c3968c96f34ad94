"""Drawings read into :class:`laminate.drawing.Drawing`: DXF, SVG and FOLD, one module each.

Every reader returns strokes (flattened to within :data:`FLATTEN` mm), circles and
texts in mm, marked outline / cut / hole / hinge / rivet by the format's conventions
(or the user's ``[drawing_styles]``); :func:`laminate.drawing.design_mapping` turns any
of them into a design with one set of rules.  What the readers share lives here: the
layer names of the field (ours, foldable_robotics' ``body``, ``joints``, ``cuts``,
``holes``, ``hinge_mountain``, ``hinge_valley``; any case, singular or plural), the
style table, the note naming everything a reader did not use, and the checks that keep
a small file from asking for unbounded work (:data:`laminate.limits.LIMITS`).

>>> sorted(READERS)
['.dxf', '.fold', '.svg']
>>> layer_kind("Hinges_Mountain"), layer_kind("Bodies"), layer_kind("dims")
(('hinge', 'mountain'), ('outline', ''), None)
"""

from __future__ import annotations

import importlib
import math
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from laminate.drawing import STYLE_KINDS, Drawing, DrawingOptions
from laminate.errors import DesignError
from laminate.limits import LIMITS, Limits
from laminate.units import DRAWING_UNITS

#: Largest distance between a drawn curve and the segments that stand for it, mm.
FLATTEN = 0.01

#: Layer names (as :func:`layer_key` spells them: upper case, singular) and what they hold.
LAYERS: dict[str, tuple[str, str]] = {
    "OUTLINE": ("outline", ""), "0": ("outline", ""), "BODY": ("outline", ""), "BOUNDARY": ("outline", ""),
    "CUT": ("cut", ""),
    "HOLE": ("hole", ""),
    "HINGE": ("hinge", ""), "FOLD": ("hinge", ""), "JOINT": ("hinge", ""),
    "MOUNTAIN": ("hinge", "mountain"), "VALLEY": ("hinge", "valley"),
    "HINGE_MOUNTAIN": ("hinge", "mountain"), "HINGE_VALLEY": ("hinge", "valley"),
    "RIVET": ("rivet", ""),
}

#: Words in an ignored layer's name that make it look like crease lines.
HINGE_WORDS = ("HINGE", "JOINT", "FOLD", "CREASE", "BEND", "SCORE", "MOUNTAIN", "VALLEY", "PERF", "FLEX")

#: ``[drawing_styles]`` kinds as (stroke kind, fold sense); ``None`` ignores.
STYLE_MEANING: dict[str, tuple[str, str] | None] = {
    "outline": ("outline", ""), "cut": ("cut", ""), "hole": ("hole", ""), "mountain": ("hinge", "mountain"),
    "valley": ("hinge", "valley"), "hinge": ("hinge", ""), "ignore": None,
}

#: File suffix -> module of this package that reads it.
READERS = {".dxf": "dxf", ".svg": "svg", ".fold": "fold"}

#: Dash styles a ``[drawing_styles]`` key may name without the ``dash:`` prefix.
DASHES = ("dashed", "dotted", "solid")


def layer_key(name: str) -> str:
    """A layer name as the conventions compare it: upper case, ``-`` and spaces as
    ``_``, every word singular (``Hinges-Mountain`` -> ``HINGE_MOUNTAIN``)."""
    words = re.split(r"[\s_\-]+", name.strip().upper())
    out = []
    for w in words:
        if len(w) > 3 and w.endswith("IES"):
            w = w[:-3] + "Y"
        elif len(w) > 1 and w.endswith("S") and not w.endswith("SS"):
            w = w[:-1]
        out.append(w)
    return "_".join(w for w in out if w) or name.strip()


def layer_kind(name: str) -> tuple[str, str] | None:
    """What the conventions make of a layer name: ``(kind, sense)``, or ``None``."""
    return LAYERS.get(layer_key(name))


def hinge_like(name: str) -> bool:
    """Whether a layer's name says crease lines (``creases``, ``Fold lines``, ...)."""
    key = layer_key(name)
    return any(w in key for w in HINGE_WORDS)


@dataclass(frozen=True, slots=True)
class Styles:
    """A ``[drawing_styles]`` table, split by what its keys name.

    Keys: ``#rrggbb`` a stroke colour; ``aci:N`` a DXF colour number; ``dash:NAME``
    (or bare ``dashed``, ``dotted``, ``solid``) a dash style or DXF linetype;
    ``layer:NAME`` or any other name a layer (compared as :func:`layer_key` does).
    """

    layers: Mapping[str, tuple[str, str] | None]
    colours: Mapping[str, tuple[str, str] | None]
    dashes: Mapping[str, tuple[str, str] | None]

    def lookup(self, layer: str | None = None, colour: str | None = None,
               dash: str | None = None) -> tuple[bool, tuple[str, str] | None]:
        """``(found, meaning)``: the table's word on an element, by layer, then colour, then dash."""
        if layer is not None and layer_key(layer) in self.layers:
            return True, self.layers[layer_key(layer)]
        if colour is not None and colour.lower() in self.colours:
            return True, self.colours[colour.lower()]
        if dash is not None and dash.lower() in self.dashes:
            return True, self.dashes[dash.lower()]
        return False, None

    def __bool__(self) -> bool:
        return bool(self.layers or self.colours or self.dashes)


def styles_of(table: Mapping[str, str]) -> Styles:
    """The :class:`Styles` of a ``[drawing_styles]`` mapping (its values already checked)."""
    layers: dict[str, tuple[str, str] | None] = {}
    colours: dict[str, tuple[str, str] | None] = {}
    dashes: dict[str, tuple[str, str] | None] = {}
    for key, kind in table.items():
        meaning = STYLE_MEANING[kind]
        k = key.strip()
        low = k.lower()
        if low.startswith("#"):
            colours[_hex(low)] = meaning
        elif low.startswith("aci:"):
            colours[low] = meaning
        elif low.startswith("dash:"):
            dashes[low[5:].strip()] = meaning
        elif low in DASHES:
            dashes[low] = meaning
        else:
            layers[layer_key(k[6:] if low.startswith("layer:") else k)] = meaning
    return Styles(layers, colours, dashes)


def _hex(text: str) -> str:
    """``#rgb`` or ``#rrggbb`` as ``#rrggbb`` (lower case)."""
    h = text.strip().lower()
    if re.fullmatch(r"#[0-9a-f]{3}", h):
        return "#" + "".join(c * 2 for c in h[1:])
    return h


def check_styles(table: object, source: str) -> dict[str, str]:
    """A sidecar's ``[drawing_styles]`` if it is a table of names to :data:`STYLE_KINDS`."""
    if not isinstance(table, Mapping):
        raise DesignError(f"{source}: [drawing_styles] must be a table (e.g. dims = \"ignore\"), got "
                          f"{str(table)[:40]}")
    for key, value in table.items():
        if not isinstance(value, str) or value not in STYLE_KINDS:
            raise DesignError(f"{source}: [drawing_styles] {key!r} = {str(value)[:40]!r}: use one of "
                              f"{', '.join(STYLE_KINDS)}")
        low = key.strip().lower()
        if low.startswith("#") and not re.fullmatch(r"#[0-9a-f]{3}|#[0-9a-f]{6}", low):
            raise DesignError(f"{source}: [drawing_styles] {key!r}: a colour is #rgb or #rrggbb")
    return dict(table)


def check_options(options: DrawingOptions, source: str = "",
                  names: tuple[str, str] = ("--drawing-units", "--drawing-scale")) -> DrawingOptions:
    """``options`` if its units are known and its scale a positive finite number; the
    messages call them ``names`` (the options, or a sidecar's keys)."""
    lead = f"{source}: " if source else ""
    if options.units is not None and (not isinstance(options.units, str) or options.units not in DRAWING_UNITS):
        raise DesignError(f"{lead}{names[0]} {str(options.units)[:40]!r} unknown (use one of "
                          f"{', '.join(DRAWING_UNITS)})")
    s = options.scale
    if s is not None and (isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or s <= 0
                          or s > LIMITS.length_mm):
        shown = f"{s:g}" if isinstance(s, (int, float)) and not isinstance(s, bool) else str(s)[:40]
        raise DesignError(f"{lead}{names[1]} {shown} must be a positive number (at most {LIMITS.length_mm:g})")
    return options


def factor(stated: float | None, options: DrawingOptions) -> float:
    """mm per drawing unit: the user's units, else the file's (``stated``; 1 when it
    states none), times the user's scale."""
    base = DRAWING_UNITS[options.units] if options.units is not None else (stated if stated is not None else 1.0)
    return base * (options.scale if options.scale is not None else 1.0)


def check_extents(source: str, lo: tuple[float, float], hi: tuple[float, float], mm: float, said: str,
                  limits: Limits = LIMITS) -> None:
    """Refuse, before any flattening, a drawing that reaches beyond the laser bed.

    ``lo`` and ``hi`` are the drawing's extents in its own numbers, ``mm`` the mm per
    unit it will be read with, ``said`` what fixed that (``$INSUNITS = 6 (m)``); the
    message names both and the option that reads the numbers as mm.
    """
    reach = max(abs(lo[0]), abs(lo[1]), abs(hi[0]), abs(hi[1])) * mm
    if reach <= limits.length_mm:
        return
    fits = [u for u, f in DRAWING_UNITS.items() if reach / mm * f <= limits.length_mm]
    fix = f"; if it is drawn in {fits[0]}, give --drawing-units {fits[0]}" if fits and fits[0] != said else ""
    raise DesignError(f"{source}: the drawing spans ({lo[0]:.6g}, {lo[1]:.6g}) to ({hi[0]:.6g}, {hi[1]:.6g}) in its "
                      f"own numbers, read with {said}: {reach:.6g} mm from the origin, beyond the "
                      f"{limits.length_mm:g} mm a laser bed holds{fix}")


def finite(source: str, where: str, values: Iterable[float]) -> None:
    """A :class:`DesignError` naming ``where`` when a value is NaN or infinite."""
    for v in values:
        if not math.isfinite(v):
            raise DesignError(f"{source}: {where} has a coordinate {v}, which is not a finite number")


class Ignored:
    """A tally of what a reader did not use, for the one ``note:`` line that names it."""

    def __init__(self) -> None:
        self.counts: dict[str, dict[str, int]] = {}
        self.hinge_like: list[str] = []

    def add(self, what: str, entity: str, looks_like_hinge: bool = False) -> None:
        by_type = self.counts.setdefault(what, {})
        by_type[entity] = by_type.get(entity, 0) + 1
        if looks_like_hinge and what not in self.hinge_like:
            self.hinge_like.append(what)

    def summary(self) -> str:
        """``layer 'dims' (14 LINE), stroke #ffff00 (3 line)``; empty when nothing was ignored."""
        return ", ".join(f"{what} ({', '.join(f'{n} {t}' for t, n in sorted(types.items()))})"
                         for what, types in self.counts.items())

    def note(self, source: str) -> tuple[str, ...]:
        return (f"{source}: ignored: {self.summary()}",) if self.counts else ()


def count_limit(source: str, n: int, what: str, limit: int, name: str) -> None:
    """A :class:`DesignError` when ``n`` exceeds ``limit`` (checked before the work)."""
    if n > limit:
        raise DesignError(f"{source}: {what}: {n} is more than the limit of {limit} ({name})")


def read(path: str | os.PathLike[str], options: DrawingOptions | None = None) -> Drawing:
    """The drawing in ``path`` (by its suffix), read with ``options``.

    Raises
    ------
    DesignError
        For an unknown suffix, a file that is not what its suffix says, or any
        content the format's rules refuse (one line, naming what and where).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in READERS:
        raise DesignError(f"{path}: unknown drawing type '{path.suffix}' (use {', '.join(sorted(READERS))})")
    if not path.exists():
        raise DesignError(f"{path}: no such drawing file")
    from laminate.io.reader import check_input  # the one reader's bounds before a parser opens the file

    try:
        check_input(path)
    except OSError as exc:
        raise DesignError(f"{path}: cannot read the drawing ({exc.strerror})") from None
    options = check_options(options or DrawingOptions(), str(path))
    module = importlib.import_module(f"{__name__}.{READERS[suffix]}")
    return module.read(path, options)


__all__ = ["FLATTEN", "HINGE_WORDS", "Ignored", "LAYERS", "READERS", "STYLE_MEANING", "Styles", "check_extents",
           "check_options", "check_styles", "count_limit", "factor", "finite", "hinge_like", "layer_key",
           "layer_kind", "read", "styles_of"]
