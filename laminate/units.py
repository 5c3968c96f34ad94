"""Length units.  Lengths are plain floats in millimetres everywhere inside.

>>> 2 * IN
50.8
"""

from __future__ import annotations

MM: float = 1.0
IN: float = 25.4 * MM

#: Unit names accepted by ``units = "..."`` in design files, with their size in mm.
UNITS: dict[str, float] = {"mm": MM, "in": IN}

#: Units a drawing may be said to be in (``--drawing-units``, ``drawing_units``), with their size in mm.
DRAWING_UNITS: dict[str, float] = {"mm": MM, "cm": 10 * MM, "m": 1000 * MM, "in": IN, "pt": IN / 72, "px": IN / 96}
