"""Drawings read into :class:`laminate.drawing.Drawing`: DXF, SVG and FOLD, one module each.

Every reader returns strokes (flattened to within :data:`FLATTEN` mm), circles and
texts in mm, marked outline / hole / hinge / rivet by the format's conventions;
:func:`laminate.drawing.design_mapping` turns any of them into a design with one set
of rules.

>>> sorted(READERS)
['.dxf', '.fold', '.svg']
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from laminate.drawing import Drawing
from laminate.errors import DesignError

#: Largest distance between a drawn curve and the segments that stand for it, mm.
FLATTEN = 0.01

#: Layer names (compared upper-cased) and what they hold: kind and fold sense.
LAYERS: dict[str, tuple[str, str]] = {
    "OUTLINE": ("outline", ""), "0": ("outline", ""), "CUT": ("outline", ""), "BODY": ("outline", ""),
    "HOLE": ("hole", ""), "HOLES": ("hole", ""),
    "HINGE": ("hinge", ""), "HINGES": ("hinge", ""), "FOLD": ("hinge", ""), "JOINT": ("hinge", ""),
    "MOUNTAIN": ("hinge", "mountain"), "VALLEY": ("hinge", "valley"),
    "RIVET": ("rivet", ""), "RIVETS": ("rivet", ""),
}

#: File suffix -> module of this package that reads it.
READERS = {".dxf": "dxf", ".svg": "svg", ".fold": "fold"}


def read(path: str | os.PathLike[str]) -> Drawing:
    """The drawing in ``path`` (by its suffix).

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
    module = importlib.import_module(f"{__name__}.{READERS[suffix]}")
    return module.read(path)


__all__ = ["FLATTEN", "LAYERS", "READERS", "read"]
