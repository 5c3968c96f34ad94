"""From a drawing (strokes, circles and texts, any format) to a design mapping.

The formats in :mod:`laminate.io.drawing` (DXF, SVG, FOLD) read a file into a
:class:`Drawing`: polylines already flattened to mm, each marked as outline, cut,
hole or hinge, circles, and texts.  :func:`design_mapping` applies the one set of rules:

- the strokes become one planar graph (:mod:`laminate.noding`): ends, crossings and
  overlaps within ``snap`` are one point, whatever order the file lists them in;
- closed contours (outline, cut and hole strokes) bound the material: a point is
  material when an odd number of contours enclose it, so contours inside the outline
  are holes.  An open outline or hole is an error saying where the gaps are and what
  ``snap`` would close every one; an open *cut* stroke inside the material is a slit
  (a zero-width cut), given to the body it lies in as ``slits``;
- hinge lines split the material into faces (shapely's polygonize), each face is
  a body, and each hinge line between two faces is a hinge of those bodies; a crease
  end past the outline by less than ``snap`` is clipped to it, with a note;
- a text inside a face names it; otherwise ``body-1``, ``body-2``, ... by centroid
  (lowest y, then lowest x);
- outline and hole circles inside the material are round holes, rivet circles are
  rivets (their diameter is the design's rivet diameter).

The result is the TOML-shaped mapping :func:`laminate.design_from_mapping` reads.

>>> sq = lambda x0, x1: Stroke(((x0, 0), (x1, 0), (x1, 10), (x0, 10)), "outline", closed=True)
>>> d = Drawing((sq(0, 20), Stroke(((10, 0), (10, 10)), "hinge")), (), (Text("palm", (2, 2)),), "<d>")
>>> m = design_mapping(d)
>>> [b["name"] for b in m["bodies"]], m["hinges"][0]["bodies"]
(['palm', 'body-1'], ['body-1', 'palm'])
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.strtree import STRtree

from laminate.contours import _p, _snap_hint, circle_depths, contours, faces_of, material_test, slits_of
from laminate.drawn import CONTOURS, KINDS, STYLE_KINDS, Drawing, DrawingOptions, Round, Stroke, Text
from laminate.errors import DesignError
from laminate.geometry import Point2
from laminate.limits import check_snap
from laminate.noding import snapped_segments
from laminate.tolerance import DEFAULT_SNAP, TOL, Tolerance

def _check_parted(src: str, closed: list, strokes, body_tree: STRtree, eps: float = 1e-7) -> None:
    """A contour line with material on both sides parts two bodies that touch without a
    hinge: said here in the drawing's words (a crease there, or a gap)."""
    if not closed:
        return
    mids = shapely.points(np.asarray([[(p[0] + q[0]) / 2, (p[1] + q[1]) / 2] for p, q, _ in closed], dtype=float))
    mi, _ = body_tree.query(mids, predicate="dwithin", distance=eps)
    both = np.flatnonzero(np.bincount(mi, minlength=len(closed)) >= 2)
    if len(both):
        p, q, s = closed[int(both[0])]
        what = strokes[s].kind
        fix = "draw it as a thin closed hole, or a crease" if what == "cut" else \
            "draw a crease there, or leave a gap, or (two contours that overlap) one outline around both"
        raise DesignError(f"{src}: the {what} line from {_p(p)} to {_p(q)} ({strokes[s].where or what}) parts two faces "
                          f"that no crease joins there; bodies parted by a cut need a gap: {fix}")


def _overshoots(drawing: Drawing, material: Any, snap: float) -> tuple[int, float]:
    """Crease ends the snap clipped: hinge stroke ends outside the material by more
    than nothing and at most ``snap`` (their count and the largest overshoot)."""
    ends = [p for s in drawing.strokes if s.kind == "hinge" and not s.closed for p in (s.points[0], s.points[-1])]
    if not ends or material is None:
        return 0, 0.0
    d = shapely.distance(material, shapely.points(np.asarray(ends, dtype=float)))
    clipped = d[(d > 1e-9) & (d <= snap)]
    return len(clipped), float(clipped.max()) if len(clipped) else 0.0


def _two_creases(strokes: Sequence[Stroke], members: list[tuple[int, int]]) -> str:
    """A mountain and a valley stroke among ``members`` (piece, stroke), by their ends."""
    first = {}
    for _, k in members:
        first.setdefault(strokes[k].sense, strokes[k])
    m, v = first.get("mountain"), first.get("valley")
    return (f"the mountain from {_p(m.points[0])} to {_p(m.points[-1])}, the valley from {_p(v.points[0])} to "
            f"{_p(v.points[-1])}") if m and v else "creases of both senses"


def _misses(drawing: Drawing, reach: float) -> list[float]:
    """How far each crease end lies from the line it meets (those within ``reach``):
    the nearest other stroke, or its nearest vertex when that is about as near (ends
    that meet are joined point to point)."""
    lines = [LineString(s.points) for s in drawing.strokes if len(s.points) >= 2]
    strokes = [s for s in drawing.strokes if len(s.points) >= 2]
    tree = STRtree(lines)
    out: list[float] = []
    for k, s in enumerate(strokes):
        if s.kind != "hinge":
            continue
        for end in (Point(s.points[0]), Point(s.points[-1])):
            best = math.inf
            for j in tree.query(end, predicate="dwithin", distance=reach).tolist():
                if j == k:
                    continue
                d_line = lines[j].distance(end)
                d_vertex = float(shapely.distance(end, shapely.points(np.asarray(strokes[j].points))).min())
                best = min(best, d_vertex if d_vertex <= 4 * d_line else d_line)
            if math.isfinite(best) and best > 0:
                out.append(best)
    return out


def _crease_hint(drawing: Drawing, bodies: list[Polygon], snap: float, tol: Tolerance) -> str:
    """For creases that miss the lines they meet by a rounding (short of another line,
    or past the outline): a snap, tried, that joins every one of them, if one under 1%
    of the drawing's size does."""
    x0, y0, x1, y1 = shapely.union_all(bodies).bounds
    reach = 0.01 * math.hypot(x1 - x0, y1 - y0)
    misses = [d for d in _misses(drawing, reach) if d > snap]
    if not misses:
        return ""
    # The smallest snap that works changes the drawing least: try them from the smallest
    # miss up (at most sixteen, spread over the misses).
    trials = sorted({float(_snap_hint(d * k)) for d in misses for k in (1.0, 1.4)})
    if len(trials) > 16:
        trials = [trials[round(i * (len(trials) - 1) / 15)] for i in range(16)]
    for trial in trials:
        try:
            _mapping(drawing, trial, tol, None)
        except DesignError:
            continue
        return f"; crease ends miss the lines they meet by up to {max(misses):.3g} mm: --snap {trial:g} joins them"
    return f"; crease ends miss the lines they meet by up to {max(misses):.3g} mm"


def design_mapping(drawing: Drawing, snap: float = DEFAULT_SNAP, tol: Tolerance = TOL,
                   notes: list[str] | None = None) -> dict[str, Any]:
    """The ``bodies``, ``hinges`` and ``rivets`` of a design mapping from ``drawing``.

    ``notes``, when given, receives one-line remarks (crease ends clipped, a drawing
    that came out as one body while crease-like layers were ignored).

    Raises
    ------
    DesignError
        One line naming the file and where (mm): an open outline, a hinge line that
        does not separate two faces, two names in a face or one name in two faces,
        rivets of different diameters, no outline at all.  Where creases miss the
        lines they should meet by a rounding, the message names a ``--snap`` that was
        tried and joins them all.
    """
    check_snap(snap, drawing.source)
    try:
        return _mapping(drawing, snap, tol, notes)
    except _CreaseMiss as exc:
        raise DesignError(f"{exc.args[0][:-1]}{_crease_hint(drawing, exc.bodies, snap, tol)})") from None


class _CreaseMiss(DesignError):
    """A crease that does not part two faces: the message ends in ``)``, for a hint to go before it."""

    def __init__(self, message: str, bodies: list[Polygon]) -> None:
        super().__init__(message)
        self.bodies = bodies


def _mapping(drawing: Drawing, snap: float, tol: Tolerance, notes: list[str] | None) -> dict[str, Any]:
    """:func:`design_mapping` (the snap checked), in named steps."""
    src = drawing.source
    segs = snapped_segments(drawing, snap)
    strokes = drawing.strokes
    boundary = [s for s in segs if strokes[s[2]].kind in CONTOURS]
    hinge_segs = [s for s in segs if strokes[s[2]].kind == "hinge"]
    circles = [c for c in drawing.circles if c.kind in CONTOURS]
    if not boundary and not circles:
        unused = f" (ignored: {drawing.ignored}; say what they are in the sidecar's [drawing_styles])" \
            if drawing.ignored else ""
        raise DesignError(f"{src}: no outline: draw the outline as closed contours on layer OUTLINE (or CUT, BODY, "
                          f"0){unused}")
    closed, chains = contours(src, boundary, strokes, snap) if boundary else ([], [])
    b_lines, inside, round_holes = _material(closed, circles, tol)
    h_lines = [LineString([p, q]) for p, q, _ in hinge_segs]
    # A cut that closes a face with creases (a pop-up's, a kirigami's) bounds that face.
    s_lines = [LineString([p, q]) for chain in chains for p, q, _ in chain]
    bodies, noded = _bodies(src, b_lines + h_lines + s_lines, inside)
    body_tree = STRtree(bodies)
    _check_parted(src, closed, strokes, body_tree)
    names = _names(drawing, bodies, lambda p: _faces_of_points(body_tree, [p])[0])
    hinges, moves = _hinges(drawing, hinge_segs, noded, bodies, body_tree, names, src, snap)
    body_slits = slits_of(src, chains, bodies, body_tree)
    rivets = [c for c in drawing.circles if c.kind == "rivet"]
    body_rivets, rivet_d = _rivets(src, rivets, _faces_of_points(body_tree, [c.center for c in rivets]), len(bodies))

    def ring(coords) -> list[list[float]]:
        return [list(moves.get((x, y), (x, y))) for x, y in coords[:-1]]

    body_holes: list[list[Any]] = [[ring(hole.coords) for hole in f.interiors] for f in bodies]
    for c, k in zip(round_holes, _faces_of_points(body_tree, [c.center for c in round_holes])):
        if k is None:
            raise DesignError(f"{src}: the circle at {_p(c.center)} (diameter {c.diameter:g} mm) is in no body")
        body_holes[k].append({"center": [c.center[0], c.center[1]], "diameter": c.diameter})
    out_bodies = []
    for k, f in enumerate(bodies):
        entry: dict[str, Any] = {"name": names[k], "outline": ring(f.exterior.coords)}
        for key, values in (("holes", body_holes[k]), ("rivets", body_rivets[k]),
                            ("slits", [{"points": pts} for pts in body_slits[k]])):
            if values:
                entry[key] = values
        out_bodies.append(entry)
    mapping: dict[str, Any] = {"bodies": out_bodies, "hinges": hinges}
    if rivet_d is not None:
        mapping["rivets"] = {"diameter": rivet_d, "head_diameter": 2.0 * rivet_d}
    if notes is not None:
        _remarks(drawing, notes, shapely.union_all(bodies), snap, len(bodies), len(hinges))
    return mapping


def _material(closed: list, circles: list[Round], tol: Tolerance) -> tuple[list[Any], Any, list[Round]]:
    """The contour lines, the test of what is material (inside an odd number of drawn
    contours) and the round holes: circles inside the material; any other circle is a
    contour of its own (a round body)."""
    from laminate.geometry import Circle

    b_lines: list[Any] = [LineString([p, q]) for p, q, _ in closed]
    rings = [Polygon(f.exterior) for f in faces_of(b_lines)[0]] if b_lines else []
    inside = material_test(rings)
    holes_mask = circle_depths(circles, inside) % 2 == 1
    holes_mask |= np.array([c.kind == "hole" for c in circles], dtype=bool)
    round_holes = [c for c, h in zip(circles, holes_mask) if h]
    contour_circles = [Circle(c.center, c.diameter).polygon(tol) for c, h in zip(circles, holes_mask) if not h]
    if contour_circles:
        rings += contour_circles
        b_lines += [c.exterior for c in contour_circles]
        inside = material_test(rings)
    return b_lines, inside, round_holes


def _bodies(src: str, lines: list[Any], inside) -> tuple[list[Polygon], Any]:
    """The faces the lines bound that are material, by centroid (lowest y, then x), and the noded lines."""
    faces, noded = faces_of(lines)
    reps = np.asarray([f.representative_point().coords[0] for f in faces], dtype=float).reshape(-1, 2)
    bodies = [f for f, m in zip(faces, inside(reps)) if m]
    if not bodies:
        raise DesignError(f"{src}: the outline encloses no material")
    cent = [b.centroid for b in bodies]
    order = sorted(range(len(bodies)), key=lambda i: (round(cent[i].y, 6), round(cent[i].x, 6)))
    return [bodies[i] for i in order], noded


def _faces_of_points(body_tree: STRtree, points: list[Point2]) -> list[int | None]:
    """The body each point lies in (``None``: in none), in one query of the index."""
    out: list[int | None] = [None] * len(points)
    if points:
        pi, bi = body_tree.query(shapely.points(np.asarray(points, dtype=float)), predicate="within")
        for i, b in zip(pi.tolist()[::-1], bi.tolist()[::-1]):
            out[i] = b
    return out


def _rivets(src: str, rivets: list[Round], owners: list[int | None],
            n_bodies: int) -> tuple[list[list[list[float]]], float | None]:
    """Each body's rivets and the one rivet diameter the drawing gives."""
    rivet_d = None
    body_rivets: list[list[list[float]]] = [[] for _ in range(n_bodies)]
    for c, k in zip(rivets, owners):
        if rivet_d is not None and abs(c.diameter - rivet_d) > 1e-6:
            raise DesignError(f"{src}: rivets of two diameters, {rivet_d:g} mm and {c.diameter:g} mm (at "
                              f"{_p(c.center)}); a design has one rivet diameter")
        rivet_d = c.diameter if rivet_d is None else rivet_d
        if k is None:
            raise DesignError(f"{src}: the rivet at {_p(c.center)} is not inside any body")
        body_rivets[k].append([c.center[0], c.center[1]])
    return body_rivets, rivet_d


def _remarks(drawing: Drawing, notes: list[str], material: Any, snap: float, n_bodies: int, n_hinges: int) -> None:
    """The notes a drawing's mapping earns: crease ends clipped to the outline, and a
    drawing that came out as one body without hinges while crease-like things were ignored."""
    n, worst = _overshoots(drawing, material, snap)
    if n:
        notes.append(f"{drawing.source}: {n} crease end(s) past the outline by at most {worst:.2g} mm clipped to it "
                     f"(--snap {snap:g})")
    if n_bodies == 1 and not n_hinges and drawing.hinge_like:
        first = drawing.hinge_like[0].split("'")
        key = first[1] if len(first) > 2 else "NAME"
        notes.append(f"warning: {drawing.source}: came out as one body without hinges, but {', '.join(drawing.hinge_like)} "
                     f"look like crease lines and were ignored; say what they are in the sidecar's [drawing_styles] "
                     f"(e.g. \"{key}\" = \"hinge\")")


def _names(drawing: Drawing, bodies: list[Polygon], face_of) -> list[str]:
    src = drawing.source
    given: dict[int, Text] = {}
    where_of: dict[str, int] = {}
    for t in drawing.texts:
        name = t.text.strip()
        if not name:
            continue
        k = face_of(t.position)
        if k is None:
            continue  # titles and notes outside the device name nothing
        face = _p(bodies[k].representative_point().coords[0])
        if k in given and given[k].text.strip() != name:
            raise DesignError(f"{src}: two names in one face: '{given[k].text.strip()}' at {_p(given[k].position)} and "
                              f"'{name}' at {_p(t.position)}, in the face around {face}")
        if name in where_of and where_of[name] != k:
            other = _p(bodies[where_of[name]].representative_point().coords[0])
            raise DesignError(f"{src}: the name '{name}' is in two faces, around {other} and around {face}")
        given[k] = t
        where_of[name] = k
    names, taken, n = [], set(where_of), 0
    for k in range(len(bodies)):
        if k in given:
            names.append(given[k].text.strip())
            continue
        n += 1
        while f"body-{n}" in taken:
            n += 1
        names.append(f"body-{n}")
    return names


def _straightened(pairs: dict[tuple[int, int], list[tuple[int, int]]], pieces: list[LineString],
                  snap: float) -> dict[Point2, Point2]:
    """Vertices to move onto the straight line of the hinge they lie inside: snapping
    lets a crease bend by up to ``snap`` where another line's end landed on it, and a
    hinge line is straight (each vertex moves once, in every body that has it)."""
    moves: dict[Point2, Point2] = {}
    for members in pairs.values():
        if len(members) < 2 and len(pieces[members[0][0]].coords) < 3:
            continue
        count: dict[Point2, int] = {}
        inner: list[Point2] = []
        for i, _ in members:
            c = [(float(x), float(y)) for x, y in pieces[i].coords]
            for v in (c[0], c[-1]):
                count[v] = count.get(v, 0) + 1
            inner += c[1:-1]
        tips = [v for v, n in count.items() if n == 1]
        if len(tips) != 2:
            continue
        inner += [v for v, n in count.items() if n == 2]
        (x0, y0), (x1, y1) = tips
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy
        for v in inner:
            t = ((v[0] - x0) * dx + (v[1] - y0) * dy) / length2
            q = (x0 + t * dx, y0 + t * dy)
            if 0 < math.dist(v, q) <= snap:
                moves.setdefault(v, q)
    return moves


def _hinges(drawing: Drawing, hinge_segs, noded, bodies, body_tree, names, src,
            snap: float) -> tuple[list[dict[str, Any]], dict[Point2, Point2]]:
    """The hinges (one per pair of faces a crease parts) and the vertex moves that
    make each hinge line straight."""
    if not hinge_segs:
        return [], {}
    strokes = drawing.strokes
    h_lines = [LineString([p, q]) for p, q, _ in hinge_segs]
    h_tree = STRtree(h_lines)
    chains = list(shapely.get_parts(shapely.line_merge(shapely.union_all(h_lines))))
    c_tree = STRtree(chains)
    pieces = [g for g in shapely.get_parts(noded) if g.length > 0]
    mids = shapely.line_interpolate_point(np.asarray(pieces, dtype=object), 0.5, normalized=True)
    eps = 1e-7
    pi, hi = h_tree.query(mids, predicate="dwithin", distance=eps)
    hinge_of: dict[int, int] = {}
    for i, j in zip(pi.tolist(), hi.tolist()):
        hinge_of.setdefault(i, j)
    fi, fj = body_tree.query(mids, predicate="dwithin", distance=eps)
    adjacent: dict[int, set[int]] = {}
    for i, j in zip(fi.tolist(), fj.tolist()):
        adjacent.setdefault(i, set()).add(j)
    pairs: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for i in sorted(hinge_of):
        faces = adjacent.get(i, set())
        if len(faces) != 2:
            hits = c_tree.query(mids[i], predicate="dwithin", distance=eps)
            chain = chains[int(hits[0])] if len(hits) else h_lines[hinge_of[i]]
            c = chain.coords
            what = "stops inside a face" if len(faces) == 1 and bodies[next(iter(faces))].contains(mids[i]) else (
                "runs along the outline" if len(faces) == 1 else "lies outside the outline")
            message = (f"{src}: the hinge line from {_p(c[0])} to {_p(c[-1])} does not separate two faces "
                       f"(it {what} near {_p(mids[i].coords[0])})")
            raise (DesignError(message) if what == "runs along the outline" else _CreaseMiss(message, bodies))
        a, b = sorted(faces)
        pairs.setdefault((a, b), []).append((i, hinge_segs[hinge_of[i]][2]))
    out = []
    for (a, b), members in sorted(pairs.items()):
        senses = {strokes[s].sense for _, s in members} - {""}
        ranges = {strokes[s].range_deg for _, s in members} - {None}
        pair = f"'{names[a]}' and '{names[b]}'"
        if len(senses) > 1:
            raise DesignError(f"{src}: the hinge between {pair} is drawn both mountain and valley ("
                              f"{_two_creases(strokes, members)}); two creases of opposite sense that part the same "
                              f"two faces cannot both fold: part the faces between them with more creases or cuts, "
                              f"or give them one sense")
        if len(ranges) > 1:
            raise DesignError(f"{src}: the hinge between {pair} is drawn with ranges "
                              f"{', '.join(f'{r:g}' for r in sorted(ranges))} deg; draw it with one")
        # The pair in alphabetical order, so the default name (first-second) reads the same way for
        # every hinge: floor-wall-e beside floor-wall-s, not wall-s-floor (a fold's sign does not
        # depend on the order: positive closes the top faces either way).
        entry: dict[str, Any] = {"bodies": sorted([names[a], names[b]]),
                                 "range_deg": next(iter(ranges)) if ranges else 180.0}
        if senses:
            entry["sense"] = next(iter(senses))
        out.append(entry)
    return sorted(out, key=lambda h: h["bodies"]), _straightened(pairs, pieces, snap)


#: The keys a sidecar adds to those of a design file: what it says about its drawing.
DRAWING_KEYS = ("drawing", "drawing_units", "drawing_scale", "drawing_styles")


def check_sidecar_keys(sidecar: Mapping[str, Any], source: str) -> None:
    """A :class:`DesignError` for a key neither a design file nor a sidecar knows,
    naming every key either may hold."""
    from laminate.design.parse import DESIGN_KEYS

    allowed = (*DESIGN_KEYS, *DRAWING_KEYS)
    for key in sidecar:
        if key not in allowed:
            raise DesignError(f"{source}: unknown key '{key}' in the design (allowed: {', '.join(allowed)})")


def merge_sidecar(sidecar: dict[str, Any], drawn: dict[str, Any], source: str, scale: float = 1.0) -> dict[str, Any]:
    """A design mapping: the sidecar's process parameters, the drawing's geometry.

    ``[[hinges]]`` of the sidecar override drawn hinges matched by body pair (either
    order) or by ``name``; ``[rivets]`` fills in what the drawing does not fix (the
    hole diameter comes from the drawn rivet circles).  ``scale`` is the sidecar's
    ``units``: drawn geometry (mm) is given in them so the mapping reads as one unit.
    """
    check_sidecar_keys(sidecar, source)
    if "bodies" in sidecar:
        raise DesignError(f"{source}: give the bodies in the drawing or in [[bodies]], not both")
    out = {k: v for k, v in sidecar.items() if k not in (*DRAWING_KEYS, "hinges", "rivets")}

    def sc(v: float) -> float:
        return v if scale == 1.0 else v / scale

    def pts(seq):
        return [[sc(x), sc(y)] for x, y in seq]

    bodies = []
    for b in drawn["bodies"]:
        e = {"name": b["name"], "outline": pts(b["outline"])}
        if "holes" in b:
            e["holes"] = [{"center": pts([h["center"]])[0], "diameter": sc(h["diameter"])} if isinstance(h, dict)
                          else pts(h) for h in b["holes"]]
        if "rivets" in b:
            e["rivets"] = pts(b["rivets"])
        if "slits" in b:
            e["slits"] = [{"points": pts(s["points"])} for s in b["slits"]]
        bodies.append(e)
    out["bodies"] = bodies

    given = sidecar.get("rivets", {})
    if not isinstance(given, Mapping):
        raise DesignError(f"{source}: [rivets] must be a table, got {str(given)[:40]}")
    rivets = dict(given)
    if "rivets" in drawn:
        d = sc(drawn["rivets"]["diameter"])
        if "diameter" in rivets and abs(float(rivets["diameter"]) - d) > 1e-9:
            raise DesignError(f"{source}: [rivets] diameter {rivets['diameter']:g} differs from the drawn rivet "
                              f"circles ({d:g}); leave it out, the drawing sets it")
        rivets["diameter"] = d
        rivets.setdefault("head_diameter", 2.0 * d)
    if rivets:
        out["rivets"] = rivets

    hinges = [dict(h) for h in drawn["hinges"]]
    overrides = sidecar.get("hinges", [])
    if not isinstance(overrides, list):
        raise DesignError(f"{source}: [[hinges]] must be a list of tables")
    for i, o in enumerate(overrides):
        if not isinstance(o, dict):
            raise DesignError(f"{source}: hinge {i} must be a table")
        match = _match(hinges, o)
        if match is None:
            known = ", ".join(f"{h['bodies'][0]}/{h['bodies'][1]}" for h in hinges) or "none"
            what = f"bodies {o['bodies']}" if "bodies" in o else f"name {o.get('name')!r}"
            raise DesignError(f"{source}: hinge {i} ({what}) matches no hinge of the drawing (hinges: {known})")
        # The override's body order wins: it sets the default name (first-second) and the
        # direction of the hinge line.
        match.update(o)
    out["hinges"] = hinges
    return out


def _match(hinges: list[dict[str, Any]], override: dict[str, Any]) -> dict[str, Any] | None:
    pair = override.get("bodies")
    for h in hinges:
        if pair is not None and isinstance(pair, list) and sorted(pair) == sorted(h["bodies"]):
            return h
        if pair is None and "name" in override:
            default = f"{h['bodies'][0]}-{h['bodies'][1]}"
            if override["name"] in (h.get("name"), default):
                return h
    return None


def drawing_of(design, tol: Tolerance = TOL) -> Drawing:
    """The drawing of ``design`` (a :class:`laminate.Design`): the inverse of
    :func:`design_mapping`, what the FOLD export and the round-trip tests draw.

    The outline is the footprint's contours, body holes are contours inside it (round
    ones circles), every hinge line a hinge stroke with its sense and range, every
    body's name a text inside it, every rivet a rivet circle.
    """
    from laminate.design.lines import hinge_line
    from laminate.geometry import polygons, round_hole
    from laminate.manufacture.footprint import footprint_of

    outlines, footprint = footprint_of(design, tol)
    strokes: list[Stroke] = []
    for poly in polygons(footprint):
        for ring in (poly.exterior, *poly.interiors):
            strokes.append(Stroke(tuple(ring.coords[:-1]), "outline", True, where="outline"))
    circles: list[Round] = []
    texts: list[Text] = []
    for body in design.bodies:
        for hole in body.holes:
            c = round_hole(hole, tol)
            if c is not None:
                circles.append(Round(c.center, c.diameter, "outline", f"hole of {body.name}"))
            else:
                strokes.append(Stroke(tuple(hole.exterior.coords[:-1]), "outline", True, where=f"hole of {body.name}"))
        solid = Polygon(body.outline.exterior, [h.exterior for h in body.holes])
        p = solid.representative_point() if solid.is_valid else body.outline.representative_point()
        texts.append(Text(body.name, (p.x, p.y), f"name of {body.name}"))
        circles.extend(Round(r, design.rivets.diameter, "rivet", f"rivet of {body.name}") for r in body.rivets)
    for h in design.hinges:
        line = hinge_line(design, h, tol)
        strokes.append(Stroke(tuple(line.coords), "hinge", False, h.sense, round(math.degrees(h.range_rad), 9), h.name))
    return Drawing(tuple(strokes), tuple(circles), tuple(texts), design.name)


__all__ = [
    "CONTOURS", "DEFAULT_SNAP", "DRAWING_KEYS", "Drawing", "DrawingOptions", "KINDS", "Round", "STYLE_KINDS", "Stroke",
    "Text", "check_sidecar_keys", "design_mapping", "drawing_of", "merge_sidecar", "snapped_segments",
]
