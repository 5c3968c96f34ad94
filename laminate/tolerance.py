"""The one place where geometric tolerances live.

Every function that compares lengths, areas or angles, or turns arcs into
segments, takes a :class:`Tolerance` (default :data:`TOL`) instead of a literal.

>>> TOL.segments(2.0) >= 16
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Tolerance:
    """Tolerances in millimetres and radians.

    Parameters
    ----------
    merge:
        Two points closer than this are the same point (mm).
    area:
        Regions smaller than this are empty (mm^2).
    chord:
        Largest distance between an arc and the segments that stand for it (mm).
    angle:
        Two directions closer than this are parallel (rad).
    """

    merge: float = 1e-6
    area: float = 1e-6
    chord: float = 0.005
    angle: float = 1e-9

    def segments(self, radius: float) -> int:
        """Segments per full circle of ``radius`` keeping the chord error under ``chord``."""
        if radius <= self.chord:
            return 8
        half = math.acos(1.0 - self.chord / radius)
        n = math.ceil(math.pi / half)
        return max(16, 4 * math.ceil(n / 4))

    def quad_segs(self, radius: float) -> int:
        """Shapely's ``quad_segs`` (segments per quarter circle) for ``radius``."""
        return self.segments(radius) // 4


#: The default tolerance.
TOL = Tolerance()

#: Default ``--snap`` of a drawing (:mod:`laminate.drawing`): segment ends closer than this are one point (mm).
DEFAULT_SNAP = 0.001
