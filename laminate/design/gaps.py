"""Hinge gaps: how wide a hinge's gap must be for its range, and the gap the build cuts.

>>> import math
>>> from laminate.design.values import Body, Design, Hinge
>>> from laminate.layup import hinge_gap, preset
>>> d = Design("d", preset("paper"), (), (Hinge(("a", "b"), math.pi / 2),))
>>> required_gap(d, d.hinges[0]) == hinge_gap(d.layup, math.pi / 2) == hinge_gap_of(d, d.hinges[0])
True
"""

from __future__ import annotations

import functools

from laminate.design.values import Design, Hinge
from laminate.errors import DesignError
from laminate.layup import hinge_gap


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


__all__ = ["hinge_gap_of", "required_gap"]
