"""Laminate: flat-pattern designs to laser-ready cut files.

The core (this package, less ``laminate.io`` and ``laminate.cli``) imports only
shapely and numpy; ``laminate.io`` turns results into DXF, JSON, meshes and pictures.

>>> import laminate
>>> d = laminate.design_from_mapping({"name": "one", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [10, 0], [10, 10], [0, 10]]}]})
>>> len(laminate.build(d).layers)
7
"""

from laminate.design import Body, Design, Hinge, Mount, RivetSpec, Sheet, design_from_mapping, hinge_line, validate
from laminate.errors import DesignError
from laminate.layup import MATERIALS, PRESETS, Layer, Layup, Material, preset
from laminate.loading import load_design
from laminate.manufacture import Build, HingeReport, LayerBuild, build
from laminate.tolerance import TOL, Tolerance

__all__ = [
    "Body",
    "Build",
    "Design",
    "DesignError",
    "Hinge",
    "HingeReport",
    "Layer",
    "LayerBuild",
    "Layup",
    "MATERIALS",
    "Mount",
    "Material",
    "PRESETS",
    "RivetSpec",
    "Sheet",
    "TOL",
    "Tolerance",
    "build",
    "design_from_mapping",
    "hinge_line",
    "load_design",
    "preset",
    "validate",
]

__version__ = "0.1.0"
