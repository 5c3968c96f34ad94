"""Fold states as JSON: every body's matrix and every hinge's angle, for a preview's manifest.

>>> from laminate.design.parse import design_from_mapping
>>> from laminate.manufacture.process import build
>>> from laminate.fold.graph import fold_mechanism
>>> from laminate.fold.solve import solve_fold
>>> d = design_from_mapping({"name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
...                {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> mech = fold_mechanism(build(d))
>>> rec = state_record(mech, solve_fold(mech, {"a-b": math.pi / 2}, model="pin"))
>>> rec["hinges"]["a-b"], rec["bodies"]["a"]["matrix"][0], rec["dof"]
({'angle_deg': 90.0, 'bodies': ['a', 'b']}, [1.0, 0.0, 0.0, 0.0], 1)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from laminate.fold.mechanism import Mechanism
from laminate.fold.solve import FoldState

#: The version of a preview manifest's layout (``format_version``); 2 adds the fold states.
PREVIEW_FORMAT_VERSION = 2


def _r(x: float, digits: int = 9) -> float:
    return round(float(x), digits) + 0.0  # no -0.0 in files


def state_record(mech: Mechanism, state: FoldState | None) -> dict[str, Any]:
    """``bodies`` (4x4 row-major matrices, flat-pattern frame -> world, mm), ``hinges``
    (angle in degrees, sign as ``--fold``, and the two bodies), ``mounts``, the closure
    residual (mm) and the degrees of freedom.  ``state`` None: the flat pattern itself."""
    hinges = [j for j in mech.joints if j.kind == "hinge"]
    mounts = [j for j in mech.joints if j.kind == "mount"]
    eye = np.eye(4)
    poses = state.poses if state is not None else {b: eye for b in mech.bodies}
    angles = state.angles if state is not None else {}
    turns = state.mounts if state is not None else {}
    order = {j.name: (j.axis.parent, j.axis.child) for j in hinges}
    out: dict[str, Any] = {
        "bodies": {b: {"matrix": [[_r(v) for v in row] for row in np.asarray(poses[b])]} for b in mech.bodies},
        "hinges": {j.name: {"angle_deg": _r(math.degrees(angles.get(j.name, 0.0))),
                            "bodies": list(_design_order(mech, j.name, order[j.name]))} for j in hinges},
        "residual_mm": _r(state.residual if state is not None else 0.0, 12),
        "dof": mech.dof,
    }
    if mounts:
        out["mounts"] = {j.name: {"angle_deg": _r(math.degrees(turns.get(j.name, 0.0))), "body": j.child}
                         for j in mounts}
    return out


def _design_order(mech: Mechanism, name: str, pair: tuple[str, str]) -> tuple[str, str]:
    """A hinge's bodies as the design lists them (the solver may have turned it round)."""
    return mech.hinge_bodies.get(name, pair)


__all__ = ["PREVIEW_FORMAT_VERSION", "state_record"]
