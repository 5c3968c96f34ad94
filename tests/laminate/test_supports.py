"""Bridges and vertex reliefs (issue 12), as properties of generated tessellations.

The reference for "nothing else changes" is computed here from the design alone
(hinge strips clipped to their bodies, minus nothing), not by the build.
"""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
from pathlib import Path

import ezdxf
import pytest
import shapely
import shapely.errors
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

import laminate
from laminate.geometry import Circle, drop_slivers, union
from laminate.manufacture.strips import strip_with_ends

from .conftest import DESIGNS, chain_mapping, cut_polygon, turned
from .test_build import check_build_rules

EPS = 1e-4  # mm^2
LAMINATE = str(Path(sys.executable).parent / "laminate")


def grid_mapping(rows: int, cols: int, size: float, jitter: float, seed: int, range_deg: float = 180.0,
                 diagonals: bool = False, rivet: bool = False, **sheet) -> dict:
    """A jittered quad grid (or, with ``diagonals``, every quad split in two
    triangles), every panel hinged to each neighbour."""
    rnd = random.Random(seed)
    pts = {}
    for j in range(rows + 1):
        for i in range(cols + 1):
            inner = 0 < i < cols and 0 < j < rows
            dx = rnd.uniform(-jitter, jitter) * size if inner else 0.0
            dy = rnd.uniform(-jitter, jitter) * size if inner else 0.0
            pts[i, j] = [i * size + dx, j * size + dy]
    bodies, edges = [], {}
    for j in range(rows):
        for i in range(cols):
            q = [pts[i, j], pts[i + 1, j], pts[i + 1, j + 1], pts[i, j + 1]]
            shapes = [q] if not diagonals else [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
            for k, shape in enumerate(shapes):
                name = f"p{j}-{i}-{k}"
                body = {"name": name, "outline": shape}
                if rivet and k == 0:
                    cx = sum(p[0] for p in shape) / len(shape)
                    cy = sum(p[1] for p in shape) / len(shape)
                    body["rivets"] = [[cx, cy]]
                bodies.append(body)
                for a, b in zip(shape, shape[1:] + shape[:1]):
                    key = frozenset((tuple(a), tuple(b)))
                    edges.setdefault(key, []).append(name)
    hinges = [{"bodies": names, "range_deg": range_deg} for names in edges.values() if len(names) == 2]
    return {"name": "grid", "layup": "paper", "sheet": dict(sheet), "bodies": bodies, "hinges": hinges}


@st.composite
def tessellations(draw):
    rows, cols = draw(st.integers(3, 4)), draw(st.integers(3, 4))
    diagonals = draw(st.booleans())
    size = draw(st.floats(24.0, 32.0)) if diagonals else draw(st.floats(16.0, 28.0))
    return grid_mapping(rows, cols, size, draw(st.floats(0.0, 0.08)), draw(st.integers(0, 10**6)),
                        range_deg=draw(st.sampled_from([180.0, 120.0, 90.0])), diagonals=diagonals,
                        bridge_width=draw(st.sampled_from([0.5, 0.5, 1.0])),
                        relief_margin=draw(st.sampled_from([0.2, 0.0, 0.5])))


def reference(b: laminate.Build) -> tuple:
    """What the first pass of a rigid layer would remove without supports, and the
    rigid and flexible device, from the design and the gap rule alone (no holes in
    these designs)."""
    # The gap of each hinge as the build defines it without supports (the strip
    # clipped to its bodies, continued past an end where both bodies go on).
    strips = [strip_with_ends(h.line, h.gap, b.outlines[h.bodies[0]], b.outlines[h.bodies[1]], b.tol)
              for h in b.hinges]
    removed = union(strips).intersection(b.footprint)
    return removed, b.footprint.difference(removed), b.footprint


def outside(a, *others) -> float:
    """Area of ``a`` outside every one of ``others``, on a 1e-7 mm grid: GEOS can
    lose a whole face when two edges differ by an ulp, and the grid removes that."""
    for o in others:
        try:
            a = shapely.difference(a, o, grid_size=1e-7)
        except shapely.errors.GEOSException:  # the grid itself can fail to node; then plain
            a = shapely.difference(a, o)
    return a.area


def check_supports(b: laminate.Build) -> None:
    relief_disks = [Circle(r.center, r.diameter).polygon() for r in b.reliefs]
    reliefs = union(relief_disks)
    bridges = union(br.geometry for br in b.bridges)
    # Every layer one piece after its first pass, seen from the cut contours themselves.
    align = union(c.polygon() for c in b.alignment_holes)
    for lb in b.layers:
        # (needles of no area where cut contours meet at a point are not pieces)
        left = drop_slivers(b.sheet.difference(union([cut_polygon(c) for c in lb.cuts] + [align])))
        assert left.geom_type == "Polygon", f"layer {lb.layer.name} falls apart"
    # Every bridge lies inside a relief, so the release severs it.
    for br in b.bridges:
        assert any(br.geometry.difference(d).area < 1e-9 for d in relief_disks), br
        assert br.width == b.design.sheet.bridge_width
    # The released device is one piece and carries no bridge material.
    assert b.device.geom_type == "Polygon"
    for lb in b.layers:
        assert lb.device.intersection(bridges).area < EPS
    # Flexible layers are continuous across every hinge except inside the reliefs.
    flex = [lb for lb in b.layers if lb.layer.role == "flexible"]
    for h in b.hinges:
        rest = h.line.difference(reliefs)
        for lb in flex:
            assert rest.difference(lb.device.buffer(1e-6)).length < 1e-6, h.name
    # Nothing outside bridges and reliefs changes.
    removed_ref, rigid_ref, flex_ref = reference(b)
    for lb in b.layers:
        if lb.layer.role == "flexible":
            assert outside(lb.device, flex_ref) < EPS
            assert outside(flex_ref, lb.device, reliefs) < EPS
            continue
        assert outside(lb.removed, removed_ref) < EPS
        assert outside(removed_ref, lb.removed, bridges) < EPS
        assert outside(lb.device, rigid_ref) < EPS
        assert outside(rigid_ref, lb.device, reliefs) < EPS
    # One relief per vertex that carries bridges, no relief without one.
    assert {r.center for r in b.reliefs} == {br.vertex for br in b.bridges}


@given(tessellations())
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_generated_tessellations_are_held_by_bridges_and_freed_by_reliefs(mapping):
    b = laminate.build(laminate.design_from_mapping(mapping))
    check_supports(b)
    rows = 1 + max(int(body["name"].split("-")[0][1:]) for body in mapping["bodies"])
    cols = 1 + max(int(body["name"].split("-")[1]) for body in mapping["bodies"])
    inner = [body for body in mapping["bodies"] if 0 < int(body["name"].split("-")[0][1:]) < rows - 1
             and 0 < int(body["name"].split("-")[1]) < cols - 1]
    # The fewest bridges: one per island (each interior panel is one).
    assert len(b.bridges) >= len(inner) > 0


@given(st.integers(3, 5), st.integers(3, 5), st.floats(45.0, 75.0))
@settings(max_examples=5, deadline=None)
def test_miura_sheets_are_held_by_bridges_and_freed_by_reliefs(rows, cols, angle):
    d = laminate.load_design(DESIGNS / "miura.py", rows=rows, cols=cols, angle_deg=angle)
    b = laminate.build(d)
    check_supports(b)
    # Interior panels are the islands; a spanning forest has one bridge for each.
    assert len(b.bridges) == (rows - 2) * (cols - 2)


def _bridges_in_place(b: laminate.Build, angle: float = 0.0, shift: tuple[float, float] = (0.0, 0.0)) -> set:
    """Each bridge as (hinge, bodies, vertex), the vertex turned back by ``angle``
    about the origin after taking ``shift`` away, rounded to 1e-6 mm."""
    c, s = math.cos(-angle), math.sin(-angle)
    out = set()
    for br in b.bridges:
        x, y = br.vertex[0] - shift[0], br.vertex[1] - shift[1]
        out.add((br.hinge, br.bodies, round(c * x - s * y, 6) + 0.0, round(s * x + c * y, 6) + 0.0))
    return out


@given(tessellations(), st.floats(-math.pi, math.pi), st.sampled_from([0.0, 37.5, 1e3]))
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_a_tessellation_turned_or_moved_gets_the_same_bridges(mapping, angle, far):
    """The bridges are chosen by bodies and hinges, not by the order GEOS returns a
    layer's pieces in (which changes as the sheet turns): the same design anywhere
    gets the same bridges and as many reliefs."""
    d = laminate.design_from_mapping(mapping)
    b0 = laminate.build(d)
    b1 = laminate.build(turned(d, angle, (far, -far)))
    check_supports(b1)
    assert _bridges_in_place(b1, angle, (far, -far)) == _bridges_in_place(b0)
    assert len(b1.reliefs) == len(b0.reliefs)


@pytest.mark.parametrize("rows, cols", [(4, 4), (6, 6), (7, 5), (12, 12)])
def test_miura_bridges_share_reliefs(rows, cols):
    """Each relief weakens the sheet at its vertex, so one ring of the search puts its
    bridges on as few vertices as it can: on a Miura sheet every relief but at most
    one carries two bridges (the old visit order, by GEOS's pieces, left 190 reliefs
    for the 324 bridges of a 20x20 sheet where 162 do)."""
    b = laminate.build(laminate.load_design(DESIGNS / "miura.py", rows=rows, cols=cols))
    check_supports(b)
    assert len(b.bridges) == (rows - 2) * (cols - 2)
    assert len(b.reliefs) == math.ceil(len(b.bridges) / 2)


@given(st.lists(st.floats(20, 30), min_size=1, max_size=5), st.floats(-3, 3))
@settings(max_examples=10, deadline=None)
def test_designs_that_build_without_supports_build_unchanged(lengths, angle):
    m = chain_mapping(lengths, [20.0] * len(lengths), angle=angle)
    plain = laminate.build(laminate.design_from_mapping({**m, "sheet": {"supports": "none"}}))
    held = laminate.build(laminate.design_from_mapping(m))
    assert held.bridges == () and held.reliefs == ()
    for a, c in zip(plain.layers, held.layers):
        assert a.device.symmetric_difference(c.device).area < 1e-9
        assert a.cuts == c.cuts
    assert plain.release_cuts == held.release_cuts


def test_enclosed_panel_gets_one_bridge_and_one_relief():
    m = grid_mapping(3, 3, 20.0, 0.0, 0)
    b = laminate.build(laminate.design_from_mapping(m))
    assert len(b.bridges) == 1 and len(b.reliefs) == 1
    br, r = b.bridges[0], b.reliefs[0]
    assert "p1-1-0" in br.bodies
    # Square panels, gap g: the bridge starts where both islands' material does
    # (g / 2 from the vertex), and the relief reaches its far corner plus the margin.
    g = b.hinges[0].gap
    assert br.start == pytest.approx(0.5 * g + 0.05, abs=1e-6)
    assert r.diameter == pytest.approx(2 * (math.hypot(br.start + 0.5, 0.5 * g) + 0.2 + b.tol.chord), abs=1e-6)
    # The release cuts the relief as a circle through the laminate.
    assert any(isinstance(c, Circle) and c.center == r.center for c in b.release_cuts)


def test_supports_none_still_refuses_an_enclosed_panel():
    m = grid_mapping(3, 3, 20.0, 0.0, 0, supports="none")
    with pytest.raises(laminate.DesignError, match=r"layer 'rigid-bottom' \(00\).*'p1-1-0'.*supports"):
        laminate.build(laminate.design_from_mapping(m))


def test_relief_that_cuts_a_rivet_head_is_an_error_naming_both():
    m = grid_mapping(3, 3, 20.0, 0.0, 0, bridge_width=2.0)
    for body in m["bodies"]:
        if body["name"] == "p1-1-0":
            # 3.8 mm from both hinge lines at each corner: clear of the gaps, not of a relief.
            body["rivets"] = [[20 + a, 20 + c] for a in (3.8, 16.2) for c in (3.8, 16.2)]
    with pytest.raises(laminate.DesignError, match=r"relief at \(\d+\.000, \d+\.000\).*rivet of body 'p1-1-0'"):
        laminate.build(laminate.design_from_mapping(m))


def test_relief_that_splits_a_body_is_an_error_naming_it():
    # A centre panel framed by four 4 mm strips: a relief at a centre corner wider
    # than a strip cuts that strip in two.
    strips = {"south": [[0, 0], [28, 0], [28, 4], [24, 4], [4, 4], [0, 4]],
              "north": [[0, 24], [4, 24], [24, 24], [28, 24], [28, 28], [0, 28]],
              "west": [[0, 4], [4, 4], [4, 24], [0, 24]], "east": [[24, 4], [28, 4], [28, 24], [24, 24]]}
    bodies = [{"name": "centre", "outline": [[4, 4], [24, 4], [24, 24], [4, 24]]}]
    bodies += [{"name": n, "outline": o} for n, o in strips.items()]
    hinges = [{"bodies": ["centre", n]} for n in strips] + [
        {"bodies": [a, b]} for a, b in (("west", "south"), ("west", "north"), ("east", "south"), ("east", "north"))]
    m = {"name": "cross", "layup": "paper", "sheet": {"relief_margin": 2.0}, "bodies": bodies, "hinges": hinges}
    with pytest.raises(laminate.DesignError, match=r"relief at .* leaves body '(south|north|west|east)' in 2 pieces"):
        laminate.build(laminate.design_from_mapping(m))
    # With the default margin the relief fits inside the strips and the frame builds.
    m["sheet"] = {}
    check_supports(laminate.build(laminate.design_from_mapping(m)))


def test_island_without_room_for_a_bridge_is_an_error_naming_it():
    m = grid_mapping(3, 3, 20.0, 0.0, 0, bridge_width=9.0)
    with pytest.raises(laminate.DesignError, match=r"body 'p1-1-0'.*no hinge end .* 9 mm bridge"):
        laminate.build(laminate.design_from_mapping(m))


@pytest.mark.parametrize("sheet, message", [
    ({"supports": "tabs"}, r"sheet supports 'tabs' unknown \(use one of bridges, none\)"),
    ({"bridge_width": 0}, r"bridge_width 0 mm must be positive"),
    ({"relief_margin": -1}, r"relief_margin -1 mm must be zero or positive"),
])
def test_bad_support_keys_are_one_line_errors(sheet, message):
    with pytest.raises(laminate.DesignError, match=message):
        laminate.design_from_mapping(grid_mapping(3, 3, 20.0, 0.0, 0, **sheet))


def _toml(m: dict) -> str:
    out = [f'name = "{m["name"]}"', f'layup = "{m["layup"]}"', "[sheet]"]
    out += [f"{k} = {json.dumps(v)}" for k, v in m["sheet"].items()]
    for body in m["bodies"]:
        out += ["[[bodies]]", f'name = "{body["name"]}"', f"outline = {json.dumps(body['outline'])}"]
    for h in m["hinges"]:
        out += ["[[hinges]]", f"bodies = {json.dumps(h['bodies'])}"]
    return "\n".join(out) + "\n"


def test_cli_build_of_an_enclosed_panel_lists_bridges_and_cuts_reliefs(tmp_path):
    (tmp_path / "grid.toml").write_text(_toml(grid_mapping(3, 3, 20.0, 0.0, 0)))
    r = subprocess.run([LAMINATE, "build", "grid.toml", "--out", "out"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "1 bridge of" in r.stdout and "1 vertex relief in" in r.stdout
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert len(man["bridges"]) == 1 and man["bridges"][0]["width"] == 0.5
    assert sorted(man["bridges"][0]["bodies"])[0].startswith("p")
    (relief,) = man["reliefs"]
    assert relief["center"] == man["bridges"][0]["vertex"]
    # The release file, read back with ezdxf, holds the relief as a CIRCLE.
    doc = ezdxf.readfile(tmp_path / "out" / "release.dxf")
    auditor = doc.audit()
    assert not auditor.has_errors
    circles = [e for e in doc.modelspace().query("CIRCLE[layer=='CUT']")]
    assert any(math.dist((e.dxf.center.x, e.dxf.center.y), relief["center"]) < 1e-6
               and 2 * e.dxf.radius == pytest.approx(relief["diameter"]) for e in circles)
    # The rigid layer's cut file leaves the sheet one piece: the bridge holds the panel.
    doc0 = ezdxf.readfile(tmp_path / "out" / "layers" / "00-rigid-bottom.dxf")
    rings = [Polygon([(p[0], p[1]) for p in e.get_points("xy")]) for e in doc0.modelspace().query("LWPOLYLINE")]
    sheet = max(rings, key=lambda p: p.area)
    cut = union([p for p in rings if p is not sheet] + [
        Point(e.dxf.center.x, e.dxf.center.y).buffer(e.dxf.radius) for e in doc0.modelspace().query("CIRCLE")])
    assert sheet.difference(cut).geom_type == "Polygon"
