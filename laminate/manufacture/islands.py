"""Islands held: bridges for the material a build's first passes cut free, and their reliefs checked.

Imported by :func:`laminate.manufacture.process.build` only for a design whose rigid or
adhesive first pass leaves an island (:mod:`laminate.manufacture.supports` chooses the
bridges and sizes the reliefs).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.strtree import STRtree

from laminate.design.values import Design
from laminate.errors import DesignError
from laminate.geometry import polygons, union_rows
from laminate.manufacture.first_pass import Cutting, Pass, first_pass, loose
from laminate.manufacture.layered import side_of
from laminate.manufacture.supports import Bridge, HingeSite, Relief, bridge_cutters, choose_bridges
from laminate.manufacture.values import HingeReport, RivetHole
from laminate.tolerance import Tolerance


def hold_islands(cutting: Cutting, reports: Sequence[HingeReport], rigid_sides: Sequence[str],
                 passes: dict[str, Pass]) -> list[Bridge]:
    """Bridges for every island the rigid and adhesive first passes cut free; the
    same bridges go into every rigid and adhesive layer (``passes`` of those sides are
    made again with them)."""
    design, outlines, footprint, tol = cutting.design, cutting.outlines, cutting.footprint, cutting.tol
    names = [b.name for b in design.bodies]
    index = {n: k for k, n in enumerate(names)}
    sites = [
        HingeSite(r.name, (index[r.bodies[0]], index[r.bodies[1]]), r.line.coords[0], r.line.coords[-1], r.gap,
                  r.kind == "simple")
        for r in reports
    ]
    width = design.sheet.bridge_width
    bridges: list[Bridge] = []
    used: set[tuple[int, int]] = set()
    for side in rigid_sides:
        _, _, device = passes[side]
        if not loose(cutting, device):
            continue
        bridges += choose_bridges(sites, names, device, footprint.exterior, width, used, tol,
                                  [outlines[n] for n in names])
        cutters = bridge_cutters(bridges)
        for s in rigid_sides:
            passes[s] = first_pass(cutting, s, cutters)
    return bridges


def check_reliefs(design: Design, reliefs: Sequence[Relief], geoms: Sequence[Polygon],
                  rivets: Sequence[RivetHole], outlines: Mapping[str, Polygon], passes: Mapping[str, Pass],
                  tol: Tolerance) -> None:
    """A relief may not cut into a rivet head, or split a body in any layer
    (``passes``: the rigid and adhesive first passes without bridges)."""
    heads = [design.rivets_of(design.body(rv.body)).head_diameter for rv in rivets]
    if rivets:
        c = np.asarray([r.center for r in reliefs])
        p = np.asarray([rv.center for rv in rivets])
        reach = 0.5 * (np.asarray([r.diameter for r in reliefs])[:, None] + np.asarray(heads)[None, :])
        dist = np.hypot(c[:, None, 0] - p[None, :, 0], c[:, None, 1] - p[None, :, 1])
        hit = np.argwhere(dist < reach - tol.merge)
        if len(hit):
            k, j = hit[0]
            r, rv = reliefs[k], rivets[j]
            raise DesignError(
                f"relief at ({r.center[0]:.3f}, {r.center[1]:.3f}) (diameter {r.diameter:.3f} mm) cuts into the "
                f"head ({heads[j]:g} mm) of the rivet of body '{rv.body}' at ({rv.center[0]:.3f}, "
                f"{rv.center[1]:.3f}), {dist[k, j]:.3f} mm away; move the rivet at least {reach[k, j]:.3f} mm from "
                f"the vertex"
            )
    names = list(outlines)
    shapes = np.asarray([outlines[n] for n in names], dtype=object)
    disks = np.asarray(list(geoms), dtype=object)
    disk_tree = STRtree(disks)
    body_tree = STRtree(shapes)

    def split(pieces: np.ndarray) -> tuple[int, int, int] | None:
        """The first piece the reliefs cut in two or more: (piece, disk, parts)."""
        pi, di = disk_tree.query(pieces, predicate="intersects")
        if len(pi) == 0:
            return None
        order = np.argsort(pi, kind="stable")
        pi, di = pi[order], di[order]
        first = np.r_[0, np.flatnonzero(np.diff(pi)) + 1]
        cutters = union_rows([disks[di[a:b]] for a, b in zip(first, np.r_[first[1:], len(pi)])])
        left = shapely.difference(pieces[pi[first]], np.asarray(cutters, dtype=object))
        parts = [sum(1 for q in polygons(g) if q.area > tol.area) for g in left]
        for k, n in enumerate(parts):
            if n > 1:
                return int(pi[first[k]]), int(di[first[k]]), n
        return None

    checks = [np.asarray(polygons(device), dtype=object) for side, (_, _, device) in passes.items()
              if side_of(side) != "flexible"]
    checks.append(shapes)  # the flexible layers: each body's whole outline
    for pieces in checks:
        found = split(pieces)
        if found is None:
            continue
        k, d, n = found
        rep = shapely.point_on_surface(pieces[k])
        owner = next((names[b] for b in body_tree.query(rep, predicate="within")), "?")
        r = reliefs[d]
        raise DesignError(
            f"relief at ({r.center[0]:.3f}, {r.center[1]:.3f}) (diameter {r.diameter:.3f} mm) leaves body "
            f"'{owner}' in {n} pieces; make [sheet] bridge_width or relief_margin smaller, or "
            f"the body wider at that vertex"
        )


__all__ = ["check_reliefs", "hold_islands"]
