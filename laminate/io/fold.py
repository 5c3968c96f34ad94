"""A design as a FOLD 1.2 crease pattern, for Origami Simulator and Rabbit Ear.

Bodies are faces (``faces_laminate:name`` holds their names), hinges are ``M`` /
``V`` edges (a hinge without a sense is written ``V``) whose ``edges_foldAngle`` is
their range in degrees (negative for mountain, as FOLD signs it), every other edge
is boundary ``B`` (holes included).  Rivets go in ``laminate:rivets`` with
``laminate:rivet_diameter``; :mod:`laminate.io.drawing.fold` reads all of it back.
"""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import LineString
from shapely.geometry.polygon import orient
from shapely.strtree import STRtree

from laminate.design.values import Design
from laminate.drawing import Stroke, drawing_of, snapped_segments
from laminate.geometry import Circle
from laminate.tolerance import TOL, Tolerance


def fold_document(design: Design, tol: Tolerance = TOL) -> dict[str, Any]:
    """The FOLD object of ``design`` (JSON-able)."""
    drawing = drawing_of(design, tol)
    # Round holes become polygons (FOLD has no circles); ends that land on another
    # line (hinge ends on an arc) are snapped onto it, as a drawing would be read.
    rings = tuple(Stroke(tuple(Circle(c.center, c.diameter).polygon(tol).exterior.coords[:-1]), "outline", True)
                  for c in drawing.circles if c.kind != "rivet")
    drawing = replace(drawing, strokes=drawing.strokes + rings)
    segments = snapped_segments(drawing, 10 * tol.merge)
    lines = [LineString([p, q]) for p, q, _ in segments]
    hinge_lines = [LineString([p, q]) for p, q, i in segments if drawing.strokes[i].kind == "hinge"]
    hinge_of = [drawing.strokes[i] for _, _, i in segments if drawing.strokes[i].kind == "hinge"]
    noded = shapely.union_all(lines)
    segs: list[tuple[tuple[float, float], tuple[float, float]]] = []
    for part in shapely.get_parts(noded):
        coords = [tuple(map(float, p)) for p in part.coords]
        segs.extend((a, b) for a, b in zip(coords, coords[1:]) if a != b)
    index: dict[tuple[float, float], int] = {}

    def vid(p: tuple[float, float]) -> int:
        if p not in index:
            index[p] = len(index)
        return index[p]

    edges = [[vid(a), vid(b)] for a, b in segs]
    mids = shapely.points([((a[0] + b[0]) / 2, (a[1] + b[1]) / 2) for a, b in segs])
    assign = ["B"] * len(segs)
    angle = [0.0] * len(segs)
    if hinge_lines:
        hi, hj = STRtree(hinge_lines).query(mids, predicate="dwithin", distance=1e-7)
        for i, j in zip(hi.tolist(), hj.tolist()):
            s = hinge_of[j]
            deg = s.range_deg if s.range_deg is not None else 180.0
            assign[i] = "M" if s.sense == "mountain" else "V"
            angle[i] = -deg if s.sense == "mountain" else deg

    faces, names = [], []
    polys = list(shapely.get_parts(shapely.polygonize([noded])))
    bodies = [b.outline for b in design.bodies]
    tree = STRtree(bodies)
    for poly in polys:
        hits = tree.query(poly.representative_point(), predicate="within")
        if not len(hits):
            continue  # a hole
        body = design.bodies[int(hits[0])]
        if any(poly.representative_point().within(h) for h in body.holes):
            continue
        ring = orient(poly, 1.0).exterior.coords[:-1]
        faces.append([index[(float(x), float(y))] for x, y in ring])
        names.append(body.name)
    verts = [[x, y] for (x, y) in sorted(index, key=index.get)]
    doc: dict[str, Any] = {
        "file_spec": 1.2,
        "file_creator": CREATOR,
        "file_title": design.name,
        "file_classes": ["singleModel"],
        "frame_classes": ["creasePattern"],
        "frame_attributes": ["2D"],
        "frame_unit": "mm",
        "vertices_coords": verts,
        "edges_vertices": edges,
        "edges_assignment": assign,
        "edges_foldAngle": angle,
        "faces_vertices": faces,
        "faces_laminate:name": names,
    }
    rivets = [list(r) for b in design.bodies for r in b.rivets]
    if rivets:
        doc["laminate:rivets"] = rivets
        doc["laminate:rivet_diameter"] = design.rivets.diameter
    return doc


#: ``file_creator`` of every FOLD file ``laminate export`` writes: its mark.
CREATOR = "laminate export"


def is_fold_export(path: Path) -> bool:
    """Whether ``path`` is a FOLD file ``laminate export`` wrote (its ``file_creator``, near the top)."""
    from laminate.io.reader import read_head

    try:
        head = read_head(path, 4096).decode("utf-8", "replace")
    except OSError:
        return False
    return f'"file_creator": "{CREATOR}"' in head


def write(design: Design, out: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write ``design`` as FOLD JSON to ``out``, whole or not at all, through the one writer
    (:mod:`laminate.io.folder`): an existing ``out`` is replaced only when it is an earlier
    FOLD export of ours (:func:`is_fold_export`), or ``force``."""
    from laminate.io.folder import write_files

    out = Path(out)
    text = json.dumps(fold_document(design), indent=1) + "\n"
    write_files({out: text.encode("utf-8")}, is_fold_export, force=force, by="laminate export")
    return out


__all__ = ["CREATOR", "fold_document", "is_fold_export", "write"]
