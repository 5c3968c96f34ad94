"""The values a drawing reader makes (:mod:`laminate.io.drawing`) and the design mapping
reads (:mod:`laminate.drawing`): strokes, circles and texts in mm, and what the user says
about a drawing beside what the file says.

>>> Stroke(((0, 0), (1, 0)), "hinge", sense="valley").kind
'hinge'
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from laminate.geometry import Point2

#: What a stroke or a circle is.
KINDS = ("outline", "cut", "hole", "hinge", "rivet")
#: The kinds whose closed strokes are contours of the material.
CONTOURS = ("outline", "cut", "hole")
#: What a ``[drawing_styles]`` entry may map a layer, colour or dash style to.
STYLE_KINDS = ("outline", "cut", "hole", "mountain", "valley", "hinge", "ignore")


@dataclass(frozen=True, slots=True)
class Stroke:
    """A drawn polyline in mm, curves already flattened.

    ``kind`` is ``"outline"`` (outline and hole contours), ``"cut"`` (a cut through
    every layer: closed, a contour like an outline; open, a slit), ``"hole"`` or
    ``"hinge"``; a hinge may carry a fold ``sense`` and a ``range_deg``; ``where``
    describes the entity for messages (e.g. ``"LINE on layer HINGE"``).
    """

    points: tuple[Point2, ...]
    kind: str
    closed: bool = False
    sense: str = ""
    range_deg: float | None = None
    where: str = ""


@dataclass(frozen=True, slots=True)
class Round:
    """A drawn circle: centre and diameter (mm); ``kind`` outline, cut, hole or rivet."""

    center: Point2
    diameter: float
    kind: str
    where: str = ""


@dataclass(frozen=True, slots=True)
class Text:
    """A text entity: its string and insertion point (mm)."""

    text: str
    position: Point2
    where: str = ""


@dataclass(frozen=True, slots=True)
class Drawing:
    """Everything a drawing file holds that makes a design, in mm.

    ``notes`` are the reader's one-line remarks (units assumed, what it ignored);
    ``ignored`` says in a few words what it did not use (``layer 'dims' (14 LINE)``),
    for an error that finds nothing to build; ``hinge_like`` names what it ignored that
    looks like crease lines (a layer called ``creases``), so that a drawing coming out as
    one body without hinges says so.
    """

    strokes: tuple[Stroke, ...]
    circles: tuple[Round, ...]
    texts: tuple[Text, ...]
    source: str = "<drawing>"
    notes: tuple[str, ...] = ()
    hinge_like: tuple[str, ...] = ()
    ignored: str = ""


@dataclass(frozen=True, slots=True)
class DrawingOptions:
    """What the user says about a drawing beside what the file says.

    ``units`` (a key of :data:`laminate.units.DRAWING_UNITS`) is the length of one
    drawing unit, overriding the file's own; ``scale`` multiplies every drawn length
    after it (a unitless FOLD unit is ``scale`` mm); ``styles`` maps layer names,
    stroke colours (``#rrggbb``) and dash styles (``dashed``, ``solid``, a DXF
    linetype name) to one of :data:`STYLE_KINDS`, before the built-in conventions.
    """

    units: str | None = None
    scale: float | None = None
    styles: Mapping[str, str] = field(default_factory=dict)


__all__ = ["CONTOURS", "Drawing", "DrawingOptions", "KINDS", "Round", "STYLE_KINDS", "Stroke", "Text"]
