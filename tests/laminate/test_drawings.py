"""Designs from drawings: every shipped design drawn as DXF (a LINE soup with jitter,
LWPOLYLINEs in inches), SVG (Origami Simulator colours, Inkscape layers) and FOLD, read
back, and built into the same cut files as the original (compared as geometry)."""

from __future__ import annotations

import math
import random
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import laminate
from laminate.cli import app
from laminate.drawing import Drawing, Stroke, Text, design_mapping, drawing_of
from laminate.geometry import Circle
from shapely.geometry import Polygon
from laminate.io import dxf
from laminate.io.drawing import read as read_drawing
from laminate.io.toml import dumps
from laminate.design.layers import uses_layers
from laminate.loading import load

from .conftest import DESIGNS, chain_mapping
from .drawings import write_all

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
JITTER = 2e-4


def drawable(design: laminate.Design) -> bool:
    """Whether a drawing can carry ``design``: not yet its per-layer cuts, slits, bodies on
    some layers only or parts (issue 23; the drawings carry bodies, holes, hinges, rivets)."""
    return not (uses_layers(design) or design.parts
                or any(b.rivet_spec is not None for b in design.bodies))


def shipped() -> dict[str, laminate.Design]:
    out = {p.stem: laminate.load_design(p) for p in sorted(DESIGNS.glob("*.toml"))}
    out = {name: d for name, d in out.items() if drawable(d)}
    out["chain"] = laminate.load_design(DESIGNS / "chain.py", n=5)
    out["spm"] = laminate.load_design(DESIGNS / "spm.py")
    return out


SHIPPED = shipped()
FORMATS = ("dxf-soup", "dxf-inches", "svg", "svg-layers", "fold")


RAW = {p.stem: tomllib.loads(p.read_text()) for p in sorted(DESIGNS.glob("*.toml")) if p.stem in SHIPPED}


def sidecar(design: laminate.Design, drawing: str, ranges: bool) -> dict:
    """The process parameters of ``design`` as a sidecar pointing at ``drawing``; hinge
    ranges only where the format cannot carry them (``ranges``).  A TOML design's own
    tables are kept as written (every key a design file may hold, but the geometry)."""
    raw = RAW.get(design.name)
    if raw is not None:
        side = {k: v for k, v in raw.items() if k not in ("bodies", "drawing")}
        side["drawing"] = drawing
        hinges = []
        for h in raw.get("hinges", []):
            o = {k: v for k, v in h.items() if ranges or k != "range_deg"}
            hinges.append(o)
        side["hinges"] = hinges
        return side
    hinges = []
    for h in design.hinges:
        o: dict = {"bodies": list(h.bodies), "name": h.name}
        if ranges:
            o["range_deg"] = math.degrees(h.range_rad)
        if h.gap is not None:
            o["gap_mm"] = h.gap
        if h.kind != "simple":
            o.update(type=h.kind, flex_length_mm=h.flex_length, pitch_mm=h.pitch)
        hinges.append(o)
    return {"name": design.name, "layup": design.layup.name, "drawing": drawing,
            "sheet": {"margin": design.sheet.margin, "alignment_hole_diameter": design.sheet.alignment_hole_diameter},
            "rivets": {"head_diameter": design.rivets.head_diameter}, "hinges": hinges,
            "notes": dict(design.notes)}


def assert_same_build(b0: laminate.Build, b1: laminate.Build, area_tol: float, pos_tol: float,
                      exact: bool = True) -> None:
    assert len(b0.layers) == len(b1.layers)
    for l0, l1 in zip(b0.layers, b1.layers):
        assert l0.device.symmetric_difference(l1.device).area <= area_tol, l0.layer.name
        assert abs(l0.device.area - l1.device.area) <= area_tol
        # Round holes stay circles in the cut files (with jitter, two rivet heads that
        # landed on one spot land a hair apart and cut as one contour: rivet holes only).
        keep = (lambda c: True) if exact else (lambda c: abs(c.diameter - b0.design.rivets.diameter) < 1e-9)
        c0 = sorted(round(c.diameter, 6) for c in l0.cuts if isinstance(c, Circle) and keep(c))
        c1 = sorted(round(c.diameter, 6) for c in l1.cuts if isinstance(c, Circle) and keep(c))
        assert c0 == c1, l0.layer.name
    assert b0.footprint.symmetric_difference(b1.footprint).area <= area_tol

    def hinge_key(r):
        m = r.line.interpolate(0.5, normalized=True)
        return (round(m.x, 2), round(m.y, 2))

    h0, h1 = sorted(b0.hinges, key=hinge_key), sorted(b1.hinges, key=hinge_key)
    assert [frozenset(h.bodies) for h in h0] == [frozenset(h.bodies) for h in h1]
    for a, b in zip(h0, h1):
        assert a.gap == pytest.approx(b.gap, abs=1e-9)
        assert a.range_rad == pytest.approx(b.range_rad, abs=1e-9)
        assert a.kind == b.kind and a.name == b.name
        assert a.line.hausdorff_distance(b.line) <= pos_tol
    r0 = sorted((r.body, r.center) for r in b0.rivets)
    r1 = sorted((r.body, r.center) for r in b1.rivets)
    assert [r[0] for r in r0] == [r[0] for r in r1]
    assert all(math.dist(p[1], q[1]) <= pos_tol for p, q in zip(r0, r1))
    assert sorted(r.diameter for r in b0.rivets) == pytest.approx(sorted(r.diameter for r in b1.rivets))
    assert len(b0.clearance_holes) == len(b1.clearance_holes)


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    folder = tmp_path_factory.mktemp("drawn")
    return {name: write_all(d, folder / name) for name, d in SHIPPED.items()}


@pytest.mark.parametrize("name", sorted(SHIPPED))
@pytest.mark.parametrize("fmt", FORMATS)
def test_every_shipped_design_survives_every_drawing_format(name, fmt, drawn, tmp_path):
    design = SHIPPED[name]
    path = drawn[name][fmt]
    side = path.with_name(f"{path.stem}-{fmt}.toml")
    side.write_text(dumps(sidecar(design, path.name, ranges=fmt.startswith("dxf") or fmt == "svg-layers")), encoding="utf-8")
    imported = load(side)
    assert sorted(b.name for b in imported.bodies) == sorted(b.name for b in design.bodies)
    b0, b1 = laminate.build(design), laminate.build(imported)
    jittered = fmt == "dxf-soup"
    length = sum(lb.device.length for lb in b0.layers)
    assert_same_build(b0, b1, area_tol=(2 * JITTER * length if jittered else 1e-6 * b0.footprint.area),
                      pos_tol=4 * JITTER if jittered else 1e-6, exact=not jittered)


def test_import_writes_toml_that_builds_the_same_cut_files_byte_for_byte(tmp_path):
    runner = CliRunner()
    out = tmp_path / "gripper-imported.toml"
    r = runner.invoke(app, ["import", str(DESIGNS / "gripper.toml"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    text = out.read_text()
    assert "drawing" not in tomllib.loads(text)  # plain TOML: the drawing is left behind
    direct = laminate.build(laminate.load_design(DESIGNS / "gripper.toml"))
    again = laminate.build(laminate.load_design(out))
    def entities(files):  # the drawing itself, without ezdxf's time stamps
        return {k: v.split(b"ENTITIES", 1)[1].split(b"ENDSEC", 1)[0] for k, v in files.items()}

    assert entities(dxf.render(direct)) == entities(dxf.render(again))
    assert laminate.build(laminate.load_design(out)).layers[0].device.equals_exact(direct.layers[0].device, 0)
    # Writing again replaces our own file; a file of the user's is never overwritten.
    assert runner.invoke(app, ["import", str(DESIGNS / "gripper.dxf"), "--out", str(out)]).exit_code == 0
    mine = tmp_path / "mine.toml"
    mine.write_text("# my notes\n")
    r = runner.invoke(app, ["import", str(DESIGNS / "gripper.dxf"), "--out", str(mine)])
    assert r.exit_code == 2 and "not written by this command" in r.output
    assert mine.read_text() == "# my notes\n"


def test_gripper_drawing_names_bodies_and_takes_its_sidecar():
    d = laminate.load_design(DESIGNS / "gripper.toml")
    assert sorted(b.name for b in d.bodies) == ["finger-l", "finger-r", "palm", "tip-l", "tip-r"]
    by_pair = {frozenset(h.bodies): h for h in d.hinges}
    assert math.degrees(by_pair[frozenset(("palm", "finger-l"))].range_rad) == pytest.approx(90)
    assert math.degrees(by_pair[frozenset(("finger-l", "tip-l"))].range_rad) == pytest.approx(180)
    assert by_pair[frozenset(("finger-l", "tip-l"))].sense == "mountain"
    assert by_pair[frozenset(("palm", "finger-r"))].sense == "valley"
    assert d.rivets.diameter == pytest.approx(1.5) and d.rivets.head_diameter == 3.0
    palm = d.body("palm")
    # The round tips are ARC bulges flattened within 0.01 mm: the finger area is close to exact.
    tip = d.body("tip-l").outline
    assert tip.area == pytest.approx(8 * 20 + math.pi * 16 / 2, abs=0.05)
    b = laminate.build(d)
    assert [c for c in b.layers[0].cuts if isinstance(c, Circle) and c.diameter == pytest.approx(3.2)]
    assert len(palm.holes) == 2


def test_a_real_inkscape_file_reads_as_the_gripper():
    """tests/data/gripper-inkscape.svg was saved by Inkscape 1.2.2 (object to path on
    the rect, lines and polylines; its own path syntax and style attributes)."""
    side = DATA / "gripper-inkscape.toml"
    d = load(side)
    ref = laminate.load_design(DESIGNS / "gripper.toml")
    assert sorted(b.name for b in d.bodies) == sorted(b.name for b in ref.bodies)
    for b in ref.bodies:
        assert d.body(b.name).outline.symmetric_difference(b.outline).area < 0.05
    assert_same_build(laminate.build(ref), laminate.build(d), area_tol=0.5, pos_tol=1e-6)


# ----------------------------------------------------------------------------- properties


def soup(drawing: Drawing, jitter: float, seed: int) -> Drawing:
    """Every stroke split into two-point strokes, shuffled, ends jittered."""
    rng = random.Random(seed)
    parts = []
    for s in drawing.strokes:
        pts = list(s.points) + ([s.points[0]] if s.closed else [])
        for a, b in zip(pts, pts[1:]):
            j = [(p[0] + rng.uniform(-jitter, jitter), p[1] + rng.uniform(-jitter, jitter)) for p in (a, b)]
            parts.append(Stroke(tuple(j if rng.random() < 0.5 else j[::-1]), s.kind, False, s.sense, s.range_deg))
    rng.shuffle(parts)
    return Drawing(tuple(parts), drawing.circles, drawing.texts, "<soup>")


@settings(max_examples=12, deadline=None)
@given(
    n=st.integers(2, 5),
    link=st.floats(16, 40),
    width=st.floats(10, 30),
    angle=st.floats(-math.pi, math.pi),
    seed=st.integers(0, 1000),
    named=st.booleans(),
)
def test_generated_chains_survive_a_jittered_line_soup(n, link, width, angle, seed, named):
    m = chain_mapping([link] * n, [width] * n, angle=angle, origin=(5.0, -3.0))
    d0 = laminate.design_from_mapping(m)
    drawing = drawing_of(d0)
    if not named:
        drawing = Drawing(drawing.strokes, drawing.circles, (), "<d>")
    back = design_mapping(soup(drawing, JITTER, seed))
    m1 = {**m, **back, "rivets": {"diameter": 2.0, "head_diameter": 4.0}}
    d1 = laminate.design_from_mapping(m1)
    assert len(d1.bodies) == len(d0.bodies) and len(d1.hinges) == len(d0.hinges)
    if named:
        assert [b.name for b in sorted(d1.bodies, key=lambda b: b.name)] == sorted(b.name for b in d0.bodies)
    else:
        # body-1, body-2, ... by centroid: lowest y, then lowest x.
        cy = [(round(b.outline.centroid.y, 6), round(b.outline.centroid.x, 6)) for b in d1.bodies]
        assert cy == sorted(cy) and [b.name for b in d1.bodies] == [f"body-{i + 1}" for i in range(len(d1.bodies))]
    b0, b1 = laminate.build(d0), laminate.build(d1)
    length = sum(lb.device.length for lb in b0.layers)
    for l0, l1 in zip(b0.layers, b1.layers):
        assert l0.device.symmetric_difference(l1.device).area <= 2 * JITTER * length
    assert sorted(round(h.gap, 9) for h in b0.hinges) == sorted(round(h.gap, 9) for h in b1.hinges)


def test_r12_polylines_splines_and_ellipses_read_within_the_flattening_tolerance(tmp_path):
    """An R12 file (POLYLINE, no $INSUNITS: mm with a note), and in R2018 a SPLINE edge
    and an ELLIPSE hole, flattened to within 0.01 mm."""
    import ezdxf

    doc = ezdxf.new("R12")
    msp = doc.modelspace()
    msp.add_polyline2d([(0, 0), (40, 0), (40, 20), (0, 20)], close=True, dxfattribs={"layer": "outline"})
    msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "Fold"})
    msp.add_arc((10, 10), 3, 0, 360, dxfattribs={"layer": "hole"})
    doc.saveas(tmp_path / "r12.dxf")
    r = CliRunner().invoke(app, ["import", str(tmp_path / "r12.dxf"), "--out", str(tmp_path / "r12.toml")])
    assert r.exit_code == 0 and "no $INSUNITS" in r.output, r.output
    d = laminate.load_design(tmp_path / "r12.toml")
    assert len(d.bodies) == 2 and len(d.hinges) == 1
    hole = next(h for b in d.bodies for h in b.holes)
    assert hole.area == pytest.approx(math.pi * 9, rel=2 * 0.01 / 3)
    assert hole.area <= math.pi * 9  # chords lie inside the arc

    doc = ezdxf.new("R2018")
    doc.header["$INSUNITS"] = 5  # cm
    msp = doc.modelspace()
    msp.add_line((0, 2), (0, 0), dxfattribs={"layer": "OUTLINE"})
    msp.add_line((0, 0), (4, 0), dxfattribs={"layer": "OUTLINE"})
    msp.add_line((4, 0), (4, 2), dxfattribs={"layer": "OUTLINE"})
    msp.add_spline([(4, 2), (3, 2.5), (1, 2.5), (0, 2)], dxfattribs={"layer": "OUTLINE"})  # fit points
    msp.add_ellipse((1, 1), major_axis=(0.5, 0), ratio=0.5, dxfattribs={"layer": "HOLE"})
    doc.saveas(tmp_path / "curves.dxf")
    m = design_mapping(read_drawing(tmp_path / "curves.dxf"))
    body = m["bodies"][0]
    outline = Polygon(body["outline"])
    spline = doc.modelspace().query("SPLINE")[0]
    exact = Polygon([(0, 0), (40, 0)] + [(10 * v.x, 10 * v.y) for v in spline.construction_tool().approximate(2000)])
    assert outline.symmetric_difference(exact).area < 0.01 * exact.length
    ellipse = Polygon(body["holes"][0])
    exact_area = math.pi * 5 * 2.5
    assert 0 <= exact_area - ellipse.area <= 0.01 * ellipse.length  # chords within 0.01 mm, inside


def test_sidecar_units_scale_its_own_lengths_not_the_drawings(tmp_path):
    (tmp_path / "g.dxf").write_bytes((DESIGNS / "gripper.dxf").read_bytes())
    (tmp_path / "g.toml").write_text('name = "g"\nlayup = "paper"\ndrawing = "g.dxf"\nunits = "in"\n'
                                     '[sheet]\nmargin = 0.5\n[rivets]\nhead_diameter = 0.125\n')
    d = laminate.load_design(tmp_path / "g.toml")
    ref = laminate.load_design(DESIGNS / "gripper.toml")
    assert d.sheet.margin == pytest.approx(12.7) and d.rivets.head_diameter == pytest.approx(3.175)
    assert d.rivets.diameter == pytest.approx(1.5)
    for b in ref.bodies:
        assert d.body(b.name).outline.symmetric_difference(b.outline).area < 1e-9


@pytest.mark.parametrize("size, box, mm_per_unit", [
    ('width="192" height="96"', "", 25.4 / 96),                       # px, no viewBox: user units are px
    ('width="2in" height="1in"', 'viewBox="0 0 192 96"', 25.4 / 96),  # inches against the viewBox
    ('width="80mm" height="40mm"', 'viewBox="-10 -5 8 4"', 10.0),     # 1 user unit = 10 mm, origin kept
])
def test_svg_units_map_user_units_to_mm_with_y_up(tmp_path, size, box, mm_per_unit):
    f = tmp_path / "u.svg"
    f.write_text(f'<svg xmlns="http://www.w3.org/2000/svg" {size} {box}>'
                 '<rect x="2" y="1" width="4" height="2" stroke="#000" fill="none"/>'
                 '<line x1="4" y1="1" x2="4" y2="3" stroke="#f00" stroke-opacity="0.25"/></svg>')
    d = laminate.load_design(f)
    s = mm_per_unit
    assert d.body("body-1").outline.bounds == pytest.approx((2 * s, -3 * s, 4 * s, -1 * s))
    assert d.hinges[0].sense == "mountain" and math.degrees(d.hinges[0].range_rad) == pytest.approx(45)


def test_a_round_body_is_a_flattened_circle_and_a_circle_inside_it_a_round_hole():
    from laminate.drawing import Round

    d = Drawing((Stroke(((-20, 0), (20, 0)), "hinge"),),
                (Round((0, 0), 40, "outline"), Round((0, 8), 4, "outline")), (Text("top", (0, 15)),), "<d>")
    m = design_mapping(d)
    design = laminate.design_from_mapping({"name": "disc", "layup": "paper", **m})
    assert sum(b.outline.area for b in design.bodies) == pytest.approx(math.pi * 400, rel=1e-3)
    b = laminate.build(design)
    assert [c.diameter for c in b.layers[0].cuts if isinstance(c, Circle)] == [4.0]
    assert design.body("top").holes and not design.body("body-1").holes


@settings(max_examples=15, deadline=None)
@given(
    cuts=st.lists(st.floats(0.1, 0.9), min_size=1, max_size=4, unique=True),
    width=st.floats(30, 120),
    height=st.floats(10, 40),
    off=st.floats(-5e-4, 5e-4),
)
def test_hinge_lines_ending_on_an_edge_split_one_contour_into_faces(cuts, width, height, off):
    """One rectangle contour, hinge lines whose ends land on its edges (not its vertices),
    a hair short or long: every strip between two lines is a body, every line a hinge."""
    xs = sorted(c * width for c in cuts)
    if min(b - a for a, b in zip([0.0, *xs], [*xs, width])) < 5.0:
        return
    rect = Stroke(((0, 0), (width, 0), (width, height), (0, height)), "outline", closed=True)
    lines = tuple(Stroke(((x, -off), (x, height + off)), "hinge") for x in xs)
    m = design_mapping(Drawing((rect, *lines), (), (), "<d>"))
    assert len(m["bodies"]) == len(xs) + 1 and len(m["hinges"]) == len(xs)
    d = laminate.design_from_mapping({"name": "strips", "layup": "paper", **m})
    assert sum(b.outline.area for b in d.bodies) == pytest.approx(width * height, rel=1e-6)
    assert [round(b.outline.centroid.x, 6) for b in d.bodies] == sorted(round(b.outline.centroid.x, 6) for b in d.bodies)
    b = laminate.build(d)
    assert sorted(round(h.line.length, 3) for h in b.hinges) == pytest.approx([round(height, 3)] * len(xs), abs=2e-3)


def test_shipped_gripper_dxf_is_clean_and_is_what_its_generator_draws(tmp_path):
    import importlib.util

    from ezdxf import recover

    doc, auditor = recover.readfile(DESIGNS / "gripper.dxf")
    assert not auditor.has_errors and doc.header["$INSUNITS"] == 4
    spec = importlib.util.spec_from_file_location("gripper_dxf", ROOT / "tools" / "gripper_dxf.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    fresh = module.draw(tmp_path / "gripper.dxf")
    a = design_mapping(read_drawing(DESIGNS / "gripper.dxf"))
    b = design_mapping(read_drawing(fresh))
    assert a == b
