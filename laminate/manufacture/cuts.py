"""Cut contours: what a first pass removes, as rings and circles moved half a kerf inwards.

Each cut-out's features (:class:`Feature`: a hole, a rivet or clearance hole, a hinge
gap) name it in an error, and a cut-out that is one round hole is cut as a CIRCLE.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.strtree import STRtree

from laminate.errors import DesignError
from laminate.geometry import Circle, polygons, rings_of
from laminate.manufacture.values import Cut
from laminate.tolerance import Tolerance


@dataclass(frozen=True, slots=True)
class Feature:
    """One thing a first pass removes: a hole, a rivet or clearance hole, a hinge gap."""

    geometry: Polygon
    circle: Circle | None  # set when the feature is a full round hole
    what: str = "a cut-out"  # how an error names it


def _named_features(features: Sequence[Feature], hits: Sequence[int]) -> str:
    """How an error names the features ``hits`` of one cut-out."""
    return " and ".join(dict.fromkeys(features[h].what for h in hits)) or "a cut-out"


def inset(comp: Polygon, distance: float, tol: Tolerance) -> BaseGeometry:
    """``comp`` moved ``distance`` inwards, as the beam's centre must run: mitred, so its
    corners stay sharp, unless a mitre's spike would close or split it where the exact
    inset (round joins) keeps it one piece.

    Where two crossing circles meet (two clearance holes) the cut-out has a cusp at each
    end of their common chord; the mitre at a cusp reaches up to five times ``distance``
    across the waist, so a 0.18 mm waist split under a 0.1 mm kerf that fits through it.
    """
    shrunk = comp.buffer(-distance, join_style="mitre")
    if shrunk.is_empty or len(polygons(shrunk)) != 1:
        exact = comp.buffer(-distance, quad_segs=tol.quad_segs(distance))
        if not exact.is_empty and len(polygons(exact)) == 1:
            return exact
    return shrunk


def cut_contours(removed: BaseGeometry, features: list[Feature], kerf: float, tol: Tolerance) -> tuple[Cut, ...]:
    """Cut contours of ``removed`` (the union of ``features``), half a kerf inside each
    cut-out: a CIRCLE where a component is one round hole.

    Raises
    ------
    DesignError
        Where the kerf closes or splits a cut-out, naming its features.
    """
    geoms = [f.geometry for f in features]
    tree = STRtree(geoms)
    out: list[Cut] = []
    comps = polygons(removed)
    # One bulk query: the hits of component k are found[1][starts[k]:starts[k + 1]], in
    # the order a query of that component alone gives.
    found = tree.query(np.asarray(comps, dtype=object), predicate="intersects")
    starts = np.searchsorted(found[0], np.arange(len(comps) + 1)).tolist()
    hit_lists = found[1].tolist()
    for k, comp in enumerate(comps):
        hits = hit_lists[starts[k]:starts[k + 1]]
        circles = [features[h].circle for h in hits]
        # One round hole, or the same hole twice (two rivet heads landing on one spot).
        if circles and all(c is not None for c in circles) and all(
            math.dist(c.center, circles[0].center) <= tol.merge and abs(c.diameter - circles[0].diameter) <= tol.merge
            for c in circles
        ):
            if circles[0].diameter - kerf <= tol.merge:
                what = _named_features(features, hits)
                raise DesignError(
                    f"kerf {kerf:g} mm closes {what} (diameter {circles[0].diameter:g} mm); the kerf must be "
                    f"smaller than the smallest hole: use a smaller --kerf")
            out.append(circles[0].offset(-0.5 * kerf))
            continue
        shrunk = inset(comp, 0.5 * kerf, tol) if kerf > 0 else comp
        if shrunk.is_empty or len(polygons(shrunk)) != 1:
            x, y = comp.representative_point().coords[0]
            how = "closes" if shrunk.is_empty else "splits"
            what = _named_features(features, hits)
            raise DesignError(
                f"kerf {kerf:g} mm {how} {what} (the cut-out at ({x:.3f}, {y:.3f}) is narrower than the kerf "
                f"somewhere); the kerf must be smaller than the smallest feature: use a smaller --kerf"
            )
        out.extend(rings_of(shrunk, tol))
    return tuple(out)


__all__ = ["Feature", "cut_contours", "inset"]
