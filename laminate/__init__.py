"""Laminate: flat-pattern designs to laser-ready cut files.

The core (this package, less ``laminate.io`` and ``laminate.cli``) imports only
shapely and numpy; ``laminate.io`` turns results into DXF, JSON, meshes and pictures.

>>> import laminate
>>> d = laminate.design_from_mapping({"name": "one", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [10, 0], [10, 10], [0, 10]]}]})
>>> len(laminate.build(d).layers)
7
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from laminate.design.lines import hinge_line
    from laminate.design.parse import design_from_mapping
    from laminate.design.parts import place
    from laminate.design.validation import validate
    from laminate.design.values import Body, Design, Hinge, LayerCut, Mount, Part, RivetSpec, Sheet, Slit
    from laminate.errors import DesignError
    from laminate.layup import MATERIALS, PRESETS, Layer, Layup, Material, preset
    from laminate.loading import load_design
    from laminate.manufacture.process import build
    from laminate.manufacture.values import Build, HingeReport, LayerBuild
    from laminate.tolerance import TOL, Tolerance

# The public names, imported on first use: ``laminate --help`` and ``--version`` (which
# import ``laminate.cli``, hence this package) need neither numpy nor shapely.
_EXPORTS = {
    **dict.fromkeys(("Body", "Design", "Hinge", "LayerCut", "Mount", "Part", "RivetSpec", "Sheet", "Slit"),
                    "laminate.design.values"),
    "design_from_mapping": "laminate.design.parse",
    "place": "laminate.design.parts",
    "hinge_line": "laminate.design.lines",
    "validate": "laminate.design.validation",
    "DesignError": "laminate.errors",
    **dict.fromkeys(("MATERIALS", "PRESETS", "Layer", "Layup", "Material", "preset"), "laminate.layup"),
    "load_design": "laminate.loading",
    **dict.fromkeys(("Build", "HingeReport", "LayerBuild"), "laminate.manufacture.values"),
    "build": "laminate.manufacture.process",
    **dict.fromkeys(("TOL", "Tolerance"), "laminate.tolerance"),
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'laminate' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once: later lookups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})


__all__ = [
    "Body",
    "Build",
    "Design",
    "DesignError",
    "Hinge",
    "HingeReport",
    "Layer",
    "LayerBuild",
    "LayerCut",
    "Layup",
    "MATERIALS",
    "Mount",
    "Material",
    "PRESETS",
    "Part",
    "RivetSpec",
    "Sheet",
    "Slit",
    "TOL",
    "Tolerance",
    "build",
    "design_from_mapping",
    "hinge_line",
    "load_design",
    "place",
    "preset",
    "validate",
]

__version__ = "0.1.0"
