"""The conventions of the field (issue 22): units you can state, the layer names and colours
other tools use, nothing skipped silently, geometry as CAD programs round it, slits.

Each drawing here is generated small; ``test_foreign.py`` holds the real files."""

from __future__ import annotations

import json
import math
import random
import re
from pathlib import Path

import ezdxf
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon
from typer.testing import CliRunner

import laminate
from laminate.cli import app
from laminate.drawing import Drawing, DrawingOptions, Stroke, design_mapping
from laminate.io.drawing import layer_key, read
from laminate.loading import design_mapping_of

runner = CliRunner()


def dxf(path: Path, draw, units: int | None = 4) -> Path:
    doc = ezdxf.new("R2010")
    if units is not None:
        doc.header["$INSUNITS"] = units
    draw(doc.modelspace(), doc)
    doc.saveas(path)
    return path


def strip(msp, layers=("OUTLINE", "HINGE"), n=3, w=20.0, h=20.0):
    """``n`` squares in a row: one outline, the lines between them hinges."""
    msp.add_lwpolyline([(0, 0), (n * w, 0), (n * w, h), (0, h)], close=True, dxfattribs={"layer": layers[0]})
    for k in range(1, n):
        msp.add_line((k * w, 0), (k * w, h), dxfattribs={"layer": layers[1]})


def counts(path: Path, *args: str) -> tuple[int, int, str]:
    r = runner.invoke(app, ["validate", str(path), *args])
    assert r.exit_code == 0, r.output
    m = re.match(r"ok: \S+: (\d+) bod(?:y|ies), (\d+) hinges?", r.stdout)
    return int(m.group(1)), int(m.group(2)), r.stderr


def refused(path: Path, *args: str, command: str = "validate") -> str:
    r = runner.invoke(app, [command, str(path), *args])
    lines = r.stderr.strip().splitlines()
    assert r.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error: "), r.output
    return lines[0]


# ------------------------------------------------------------------------------------- units


def test_ezdxf_new_writes_metres_and_the_error_names_insunits_and_the_option(tmp_path):
    """``ezdxf.new()`` writes $INSUNITS = 6: a 60 mm strip drawn as numbers says 60 m."""
    doc = ezdxf.new()  # as foldable_robotics and scripts make their files
    assert doc.header["$INSUNITS"] == 6
    strip(doc.modelspace())
    doc.saveas(tmp_path / "metres.dxf")
    msg = refused(tmp_path / "metres.dxf")
    assert "$INSUNITS = 6 (m)" in msg and "(0, 0) to (60, 20) in its own numbers" in msg
    assert msg.endswith("give --drawing-units mm")
    bodies, hinges, notes = counts(tmp_path / "metres.dxf", "--drawing-units", "mm")
    assert (bodies, hinges) == (3, 2) and "$INSUNITS" not in notes


@pytest.mark.parametrize("units, scale, mm", [("mm", None, 1.0), ("in", None, 25.4), ("cm", 2.0, 20.0),
                                              (None, 0.5, 0.5), ("pt", None, 25.4 / 72), ("px", 3.0, 3 * 25.4 / 96)])
def test_drawing_units_override_the_file_and_the_scale_multiplies_after(tmp_path, units, scale, mm):
    f = dxf(tmp_path / "s.dxf", lambda msp, doc: strip(msp), units=5)  # the file says cm
    opts = DrawingOptions(units, scale)
    m = design_mapping(read(f, opts))
    got = Polygon(m["bodies"][0]["outline"]).area
    k = (mm if units else 10.0 * scale)
    assert got == pytest.approx(400.0 * k * k)


def test_sidecar_drawing_units_and_scale_and_the_command_line_wins(tmp_path):
    dxf(tmp_path / "s.dxf", lambda msp, doc: strip(msp), units=6)
    side = tmp_path / "s.toml"
    side.write_text('name = "s"\nlayup = "paper"\ndrawing = "s.dxf"\ndrawing_units = "mm"\ndrawing_scale = 2.0\n')
    d = laminate.load_design(side)
    assert sum(b.outline.area for b in d.bodies) == pytest.approx(60 * 20 * 4)
    r = runner.invoke(app, ["validate", str(side), "--drawing-scale", "1"])
    assert r.exit_code == 0, r.output
    mapping = design_mapping_of(side, drawing=DrawingOptions(None, 1.0))
    assert sum(Polygon(b["outline"]).area for b in mapping["bodies"]) == pytest.approx(60 * 20)


def test_unitless_fold_asks_for_a_scale_and_a_scale_alone_makes_one_unit_k_mm(tmp_path):
    f = tmp_path / "unit.fold"
    f.write_text(json.dumps({"vertices_coords": [[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0], [0.5, 1]],
                             "edges_vertices": [[0, 4], [4, 1], [1, 2], [2, 5], [5, 3], [3, 0], [4, 5]],
                             "edges_assignment": ["B", "B", "B", "B", "B", "B", "V"]}))
    msg = refused(f)
    assert "no frame_unit" in msg and "(0, 0) to (1, 1)" in msg and "--drawing-scale K" in msg
    m = design_mapping(read(f, DrawingOptions(scale=200.0)))
    assert sum(Polygon(b["outline"]).area for b in m["bodies"]) == pytest.approx(200.0 ** 2)
    m = design_mapping(read(f, DrawingOptions(units="mm")))
    assert sum(Polygon(b["outline"]).area for b in m["bodies"]) == pytest.approx(1.0)


def test_svg_viewbox_without_size_is_css_px_with_a_note(tmp_path):
    f = tmp_path / "vb.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 96 96"><rect x="0" y="0" width="96" '
                 'height="48" stroke="#000" fill="none"/><line x1="48" y1="0" x2="48" y2="48" stroke="#f00"/></svg>')
    d = read(f)
    assert any("one user unit read as a CSS px (1/96 in" in n for n in d.notes)
    m = design_mapping(d)
    assert sum(Polygon(b["outline"]).area for b in m["bodies"]) == pytest.approx(25.4 * 12.7)
    m = design_mapping(read(f, DrawingOptions(units="mm")))
    assert sum(Polygon(b["outline"]).area for b in m["bodies"]) == pytest.approx(96 * 48)


@pytest.mark.parametrize("command", ["build", "validate", "import", "preview", "view", "export"])
def test_every_command_that_reads_a_drawing_takes_the_drawing_options_and_snap(command):
    r = runner.invoke(app, [command, "--help"])
    for flag in ("--drawing-units", "--drawing-scale", "--snap"):
        assert flag in r.output, (command, flag)


def test_drawing_options_on_a_design_without_a_drawing_warn_and_change_nothing(tmp_path):
    r = runner.invoke(app, ["validate", "designs/three-link.toml", "--drawing-units", "in", "--drawing-scale", "2"])
    assert r.exit_code == 0, r.output
    assert r.stderr.splitlines() == ["warning: --drawing-units in ignored: designs/three-link.toml reads no drawing",
                                     "warning: --drawing-scale 2 ignored: designs/three-link.toml reads no drawing"]


# ----------------------------------------------------------------------- layers and styles


@pytest.mark.parametrize("name, key", [("body", "BODY"), ("Bodies", "BODY"), ("joints", "JOINT"), ("CUTS", "CUT"),
                                       ("holes", "HOLE"), ("hinge_mountain", "HINGE_MOUNTAIN"),
                                       ("Hinges-Valley", "HINGE_VALLEY"), ("0", "0")])
def test_layer_names_compare_in_any_case_singular_or_plural(name, key):
    assert layer_key(name) == key


def test_foldable_robotics_layers_build_the_device(tmp_path):
    """body, joints, holes, hinge_mountain and hinge_valley, as foldable_robotics names them."""

    def draw(msp, doc):
        msp.add_lwpolyline([(0, 0), (80, 0), (80, 20), (0, 20)], close=True, dxfattribs={"layer": "body"})
        msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "joints"})
        msp.add_line((40, 0), (40, 20), dxfattribs={"layer": "hinge_mountain"})
        msp.add_line((60, 0), (60, 20), dxfattribs={"layer": "Hinges_Valley"})
        msp.add_circle((10, 10), 2, dxfattribs={"layer": "holes"})
        msp.add_line((0, -10), (80, -10), dxfattribs={"layer": "dims"})

    f = dxf(tmp_path / "fr.dxf", draw)
    bodies, hinges, notes = counts(f)
    assert (bodies, hinges) == (4, 3)
    assert "note: " in notes and "ignored: layer 'dims' (1 LINE)" in notes
    senses = sorted(h.get("sense", "") for h in design_mapping(read(f))["hinges"])
    assert senses == ["", "mountain", "valley"]


def test_a_drawing_whose_crease_layers_are_all_ignored_says_so(tmp_path):
    """A LibreCAD leg: the joint lines on a layer called 'creases' would make one body, no hinges."""
    f = dxf(tmp_path / "leg.dxf", lambda msp, doc: strip(msp, ("body", "creases"), n=10))
    r = runner.invoke(app, ["validate", str(f)])
    assert r.exit_code == 0 and r.stdout.startswith("ok: leg: 1 body, 0 hinges")
    assert "ignored: layer 'creases' (9 LINE)" in r.stderr
    warning = [ln for ln in r.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(warning) == 1 and "came out as one body without hinges, but layer 'creases'" in warning[0]
    assert "[drawing_styles] (e.g. \"creases\" = \"hinge\")" in warning[0]
    side = tmp_path / "leg.toml"
    side.write_text('name = "leg"\nlayup = "paper"\ndrawing = "leg.dxf"\n[drawing_styles]\ncreases = "hinge"\n')
    assert counts(side)[:2] == (10, 9)


def test_drawing_styles_map_layers_colours_and_dashes(tmp_path):
    """SVGs in the wild: blue mountains and red valleys, dashed valleys, grey flat creases."""
    f = tmp_path / "wild.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="80mm" height="20mm" viewBox="0 0 80 20">'
                 '<rect x="0" y="0" width="80" height="20" stroke="#000" fill="none"/>'
                 '<line x1="20" y1="0" x2="20" y2="20" stroke="#00f"/>'
                 '<line x1="40" y1="0" x2="40" y2="20" stroke="#f00"/>'
                 '<line x1="60" y1="0" x2="60" y2="20" stroke="#080808" stroke-dasharray="2 1"/>'
                 '<line x1="0" y1="25" x2="80" y2="25" stroke="#123456"/></svg>')
    assert "#123456" in refused(f)
    side = tmp_path / "wild.toml"
    side.write_text('name = "wild"\nlayup = "paper"\ndrawing = "wild.svg"\n[drawing_styles]\n'
                    '"#0000ff" = "mountain"\n"#f00" = "valley"\ndashed = "valley"\n"#123456" = "ignore"\n')
    d = laminate.load_design(side)
    by_x = {round(laminate.hinge_lines(d)[h.name].coords[0][0]): h.sense for h in d.hinges} \
        if hasattr(laminate, "hinge_lines") else None
    senses = sorted(h.sense for h in d.hinges)
    assert senses == ["mountain", "valley", "valley"]
    assert by_x is None or by_x == {20: "mountain", 40: "valley", 60: "valley"}


def test_grey_and_magenta_creases_are_hinges_without_a_sense_and_yellow_facets_are_noted(tmp_path):
    f = tmp_path / "flat.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="60mm" height="20mm" viewBox="0 0 60 20">'
                 '<rect x="0" y="0" width="60" height="20" stroke="#000" fill="none"/>'
                 '<line x1="20" y1="0" x2="20" y2="20" stroke="#808080"/>'
                 '<line x1="40" y1="0" x2="40" y2="20" stroke="magenta"/>'
                 '<line x1="0" y1="0" x2="20" y2="20" stroke="#ff0"/></svg>')
    d = read(f)
    m = design_mapping(d)
    assert len(m["bodies"]) == 3 and [h.get("sense") for h in m["hinges"]] == [None, None]
    assert any("ignored: stroke #ffff00 (1 line)" in n for n in d.notes)


def test_svg_styles_read_as_browsers_read_them(tmp_path):
    """rgb(), rgba(), #rrggbbaa, hsl(), named colours, currentColor, style="" and classes,
    stroke-opacity in percent; display:none, visibility:hidden and hidden layers ignored with a note."""
    f = tmp_path / "css.svg"
    f.write_text(
        '<svg xmlns="http://www.w3.org/2000/svg" xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" '
        'width="80mm" height="40mm" viewBox="0 0 80 40"><style>.m { stroke: red } .v { stroke: hsl(240, 100%, 50%);'
        ' stroke-opacity: 50% }</style>'
        '<rect x="0" y="0" width="80" height="40" style="stroke: rgb(0, 0, 0); fill: none"/>'
        '<line class="m" x1="10" y1="0" x2="10" y2="40"/>'
        '<line class="v" x1="20" y1="0" x2="20" y2="40"/>'
        '<line x1="30" y1="0" x2="30" y2="40" stroke="rgba(255,0,0,0.25)"/>'
        '<g color="#0000ff"><line x1="40" y1="0" x2="40" y2="40" stroke="currentColor"/></g>'
        '<line x1="50" y1="0" x2="50" y2="40" stroke="#ff000080"/>'
        '<line x1="60" y1="0" x2="60" y2="40" stroke="red" display="none"/>'
        '<line x1="65" y1="0" x2="65" y2="40" stroke="red" style="visibility:hidden"/>'
        '<g inkscape:groupmode="layer" inkscape:label="old" style="display:none">'
        '<line x1="70" y1="0" x2="70" y2="40" stroke="blue"/></g></svg>')
    d = read(f)
    m = design_mapping(d)
    got = [(h.get("sense"), round(h["range_deg"], 3)) for h in m["hinges"]]
    assert got == [("mountain", 180.0), ("valley", 90.0), ("mountain", 45.0), ("valley", 180.0),
                   ("mountain", round(180 * 128 / 255, 3))]
    assert any("hidden (display:none) (2 line), hidden (visibility:hidden) (1 line)" in n for n in d.notes)


# ------------------------------------------------------------------------------------ FOLD


def _fold(tmp_path: Path, name: str, doc: dict) -> Path:
    f = tmp_path / name
    f.write_text(json.dumps({"frame_unit": "mm", **doc}))
    return f


def test_fold_join_edges_merge_faces_and_cut_edges_are_slits(tmp_path):
    """Three squares; J joins the first two; a C edge cuts into the third from its middle."""
    v = [[0, 0], [20, 0], [40, 0], [60, 0], [60, 20], [40, 20], [20, 20], [0, 20], [50, 5], [50, 15]]
    e = [[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 6], [6, 7], [7, 0], [1, 6], [2, 5], [8, 9]]
    a = ["B"] * 8 + ["J", "V", "C"]
    m = design_mapping(read(_fold(tmp_path, "jc.fold", {"vertices_coords": v, "edges_vertices": e,
                                                        "edges_assignment": a})))
    assert len(m["bodies"]) == 2 and len(m["hinges"]) == 1
    slits = [s for b in m["bodies"] for s in b.get("slits", [])]
    assert slits == [{"points": [[50.0, 5.0], [50.0, 15.0]]}]


def test_fold_coplanar_3d_frame_is_projected_and_a_folded_one_refused(tmp_path):
    """Origami Simulator writes flat patterns in the x-z plane."""
    v = [[0, 0, 0], [40, 0, 0], [40, 0, 20], [0, 0, 20], [20, 0, 0], [20, 0, 20]]
    e = [[0, 4], [4, 1], [1, 2], [2, 5], [5, 3], [3, 0], [4, 5]]
    faces = [[0, 4, 5, 3], [4, 1, 2, 5]]
    doc = {"vertices_coords": v, "edges_vertices": e, "edges_assignment": ["B"] * 6 + ["M"], "faces_vertices": faces}
    m = design_mapping(read(_fold(tmp_path, "xz.fold", doc)))
    assert len(m["bodies"]) == 2 and m["hinges"][0]["sense"] == "mountain"
    assert sum(Polygon(b["outline"]).area for b in m["bodies"]) == pytest.approx(800)
    # Faces listed clockwise in the projection: seen from behind, mirrored (the crease's sense kept).
    doc["faces_vertices"] = [f[::-1] for f in faces]
    m2 = design_mapping(read(_fold(tmp_path, "back.fold", doc)))
    assert sorted(Polygon(b["outline"]).area for b in m2["bodies"]) == [400, 400]
    v[2] = [40, 5, 20]
    msg = refused(_fold(tmp_path, "folded.fold", {**doc, "vertices_coords": v}))
    assert "the frame is folded (vertex" in msg and "export the flat crease pattern" in msg


def test_fold_without_assignments_reads_the_border_and_the_fold_angles(tmp_path):
    v = [[0, 0], [20, 0], [40, 0], [40, 20], [20, 20], [0, 20]]
    e = [[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 0], [1, 4]]
    m = design_mapping(read(_fold(tmp_path, "angles.fold", {"vertices_coords": v, "edges_vertices": e,
                                                            "edges_foldAngle": [0] * 6 + [-90]})))
    assert len(m["bodies"]) == 2 and m["hinges"][0]["sense"] == "mountain" and m["hinges"][0]["range_deg"] == 90


# ------------------------------------------------------------------------ rounding and noding


def crease_grid(n: int, size: float = 60.0) -> list[Stroke]:
    """A square with ``n`` vertical and ``n`` horizontal creases and both diagonals: every
    kind of meeting (T-junctions, crossings of two and of four)."""
    out = [Stroke(((0, 0), (size, 0), (size, size), (0, size)), "outline", closed=True)]
    for k in range(1, n + 1):
        t = size * k / (n + 1)
        out.append(Stroke(((t, 0), (t, size)), "hinge", sense="mountain"))
        out.append(Stroke(((0, t), (size, t)), "hinge", sense="mountain"))
    out.append(Stroke(((0, 0), (size, size)), "hinge", sense="valley"))
    out.append(Stroke(((0, size), (size, 0)), "hinge", sense="valley"))
    return out


def summary(m: dict) -> tuple:
    return (len(m["bodies"]), len(m["hinges"]), round(sum(Polygon(b["outline"]).area for b in m["bodies"]), 3),
            sorted(h.get("sense", "") for h in m["hinges"]))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.sampled_from([1, 3]), digits=st.sampled_from([3, 4]))
def test_rounded_coordinates_in_any_order_make_the_same_device(seed, n, digits):
    """Coordinates rounded as Illustrator rounds them (three decimals), strokes in any
    order and either direction, split anywhere: the same faces and creases every time."""
    rng = random.Random(seed)
    exact = design_mapping(Drawing(tuple(crease_grid(n)), (), (), "<exact>"))
    parts = []
    for s in crease_grid(n):
        pts = list(s.points) + ([s.points[0]] if s.closed else [])
        if s.kind == "hinge" and rng.random() < 0.5:  # drawn in two pieces
            (ax, ay), (bx, by) = pts
            t = rng.uniform(0.2, 0.8)
            pts = [pts[0], (ax + t * (bx - ax), ay + t * (by - ay)), pts[1]]
        pts = [(round(x, digits), round(y, digits)) for x, y in pts]
        for a, b in zip(pts, pts[1:]):
            parts.append(Stroke((a, b) if rng.random() < 0.5 else (b, a), s.kind, False, s.sense))
    rng.shuffle(parts)
    rounded = design_mapping(Drawing(tuple(parts), (), (), "<rounded>"))
    e, r = summary(exact), summary(rounded)
    assert e[:2] == r[:2] and e[3] == r[3]
    assert r[2] == pytest.approx(e[2], abs=1e-2)


def test_a_crease_past_the_outline_by_less_than_the_snap_is_clipped_with_a_note():
    out = Stroke(((0, 0), (40, 0), (40, 20), (0, 20)), "outline", closed=True)
    d = Drawing((out, Stroke(((20, -0.0006), (20, 20.0004)), "hinge")), (), (), "<d>")
    notes: list[str] = []
    m = design_mapping(d, 0.001, notes=notes)
    assert len(m["bodies"]) == 2 and len(m["hinges"]) == 1
    assert notes == ["<d>: 2 crease end(s) past the outline by at most 0.0006 mm clipped to it (--snap 0.001)"]
    assert all(Polygon(b["outline"]).bounds[1] == 0 for b in m["bodies"])  # the outline stays straight


def test_a_crease_past_the_outline_by_more_than_the_snap_names_the_snap_that_clips_it():
    out = Stroke(((0, 0), (40, 0), (40, 20), (0, 20)), "outline", closed=True)
    d = Drawing((out, Stroke(((20, -0.03), (20, 20)), "hinge")), (), (), "<d>")
    with pytest.raises(laminate.DesignError, match=r"lies outside the outline .* by up to 0\.03 mm: --snap 0\.032 "
                                                   r"joins them\)$"):
        design_mapping(d)
    assert len(design_mapping(d, 0.032)["bodies"]) == 2


def test_the_open_outline_hint_closes_every_gap_not_only_the_nearest(tmp_path):
    def draw(msp, doc):
        msp.add_line((0, 0), (39.99, 0), dxfattribs={"layer": "OUTLINE"})       # gap 0.01
        msp.add_line((40, 0), (40, 19.95), dxfattribs={"layer": "OUTLINE"})     # gap 0.05
        msp.add_line((40, 20), (0.02, 20), dxfattribs={"layer": "OUTLINE"})     # gap 0.02
        msp.add_line((0, 20), (0, 0), dxfattribs={"layer": "OUTLINE"})

    f = dxf(tmp_path / "gaps.dxf", draw)
    msg = refused(f)
    assert "6 open ends, the widest gap 0.05 mm between (40.000, 19.950) and (40.000, 20.000)" in msg
    hint = re.search(r"--snap ([0-9.]+) would close every gap", msg).group(1)
    assert counts(f, "--snap", hint)[:2] == (1, 0)


def test_preview_and_view_take_snap(tmp_path):
    f = dxf(tmp_path / "near.dxf", lambda msp, doc: (
        msp.add_lwpolyline([(0, 0), (40, 0), (40, 20), (0, 20), (0.02, 0)], dxfattribs={"layer": "OUTLINE"}),
        msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "HINGE"})))
    for command in ("preview", "view"):
        assert "an open end at (0.000, 0.000) (LWPOLYLINE on layer OUTLINE; --snap 0.021 would join it)" in refused(
            f, "--out", str(tmp_path / command), command=command)
        r = runner.invoke(app, [command, str(f), "--snap", "0.03", "--out", str(tmp_path / command)])
        assert r.exit_code == 0, r.output


# ----------------------------------------------------------------------------------- slits


def slit_svg(tmp_path: Path) -> Path:
    """Origami Simulator's convention: a green line that does not close, inside the material."""
    f = tmp_path / "slit.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="80mm" height="20mm" viewBox="0 0 80 20">'
                 '<rect x="0" y="0" width="80" height="20" stroke="#000" fill="none"/>'
                 '<line x1="40" y1="0" x2="40" y2="20" stroke="#f00"/>'
                 '<polyline points="10,5 20,5 20,15" stroke="#0f0" fill="none"/>'
                 '<line x1="30" y1="10" x2="50" y2="10" stroke="#0f0"/></svg>')
    return f


def test_open_cut_strokes_are_slits_of_the_bodies_that_hold_them(tmp_path):
    m = design_mapping(read(slit_svg(tmp_path)))  # one user unit is 1 mm (80mm over a viewBox 80 wide)
    slits = {b["name"]: [[c for p in s["points"] for c in p] for s in b.get("slits", [])] for b in m["bodies"]}
    assert sorted(slits) == ["body-1", "body-2"] and set(m["bodies"][0]["slits"][0]) == {"points"}
    # The polyline is one slit of the left body; the line crosses the hinge: a slit on each side.
    assert slits["body-1"] == [pytest.approx([10, -5, 20, -5, 20, -15]), pytest.approx([30, -10, 40, -10])]
    assert slits["body-2"] == [pytest.approx([40, -10, 50, -10])]
    assert all("holes" not in b for b in m["bodies"])  # not read as hole contours


def test_a_drawings_slits_are_cut_by_the_build(tmp_path):
    """Open cut strokes go to the design as slits (issue 23's ``[[bodies.slits]]``) and the
    build cuts them: never again the old "--snap 27 would close it"."""
    f = tmp_path / "kiri.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="80mm" height="20mm" viewBox="0 0 80 20">'
                 '<rect x="0" y="0" width="80" height="20" stroke="#000" fill="none"/>'
                 '<line x1="40" y1="0" x2="40" y2="20" stroke="#f00"/>'
                 '<polyline points="10,5 20,5 20,15" stroke="#0f0" fill="none"/>'
                 '<line x1="55" y1="10" x2="70" y2="10" stroke="#0f0"/></svg>')
    r = runner.invoke(app, ["build", str(f), "--json", "--out", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["bodies"] == 2
    d = laminate.load_design(f)
    assert sorted(len(s.line.coords) for b in d.bodies for s in b.slits) == [2, 3]
    assert len(laminate.build(d).slits) == 2
    out = tmp_path / "kiri.toml"
    assert runner.invoke(app, ["import", str(f), "--out", str(out)]).exit_code == 0
    assert "[[bodies.slits]]" in out.read_text()


def test_a_slit_drawn_across_a_crease_is_refused_by_the_design_in_one_line(tmp_path):
    """A cut line across a hinge is two slits, one each side, both in the hinge's gap."""
    msg = refused(slit_svg(tmp_path), command="build")
    assert "meets the gap of hinge" in msg and "--snap" not in msg


def test_a_fold_cut_edge_that_does_not_close_is_a_slit(tmp_path):
    v = [[0, 0], [40, 0], [40, 20], [0, 20], [10, 10], [30, 10]]
    f = _fold(tmp_path, "c.fold", {"vertices_coords": v, "edges_vertices": [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5]],
                                   "edges_assignment": ["B", "B", "B", "B", "C"]})
    m = design_mapping(read(f))
    assert m["bodies"][0]["slits"] == [{"points": [[10.0, 10.0], [30.0, 10.0]]}]


def test_a_closed_cut_is_a_hole_and_a_cut_that_parts_two_faces_says_so(tmp_path):
    v = [[0, 0], [40, 0], [40, 20], [0, 20], [10, 5], [20, 5], [20, 15], [10, 15]]
    e = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]]
    m = design_mapping(read(_fold(tmp_path, "hole.fold", {"vertices_coords": v, "edges_vertices": e,
                                                          "edges_assignment": ["B"] * 4 + ["C"] * 4})))
    assert len(m["bodies"][0]["holes"]) == 1 and "slits" not in m["bodies"][0]
    v = [[0, 0], [40, 0], [40, 20], [0, 20], [20, 0], [20, 20]]
    e = [[0, 4], [4, 1], [1, 2], [2, 5], [5, 3], [3, 0], [4, 5]]
    msg = refused(_fold(tmp_path, "parted.fold", {"vertices_coords": v, "edges_vertices": e,
                                                  "edges_assignment": ["B"] * 6 + ["C"]}))
    assert "the cut line from (20.000, 0.000) to (20.000, 20.000) (edge 6 (C)) parts two faces that no crease joins " \
           "there" in msg


# ------------------------------------------------------------------------ bounded expansion


def test_minsert_arrays_expand_a_3x3_array_of_holes_imports_as_9(tmp_path):
    def draw(msp, doc):
        block = doc.blocks.new("HOLE3")
        block.add_circle((0, 0), 1.5)  # on layer 0: takes the layer of the reference
        msp.add_lwpolyline([(0, 0), (40, 0), (40, 40), (0, 40)], close=True, dxfattribs={"layer": "OUTLINE"})
        ref = msp.add_blockref("HOLE3", (10, 10), dxfattribs={"layer": "HOLE"})
        ref.grid(size=(3, 3), spacing=(10, 10))

    m = design_mapping(read(dxf(tmp_path / "grid.dxf", draw)))
    holes = m["bodies"][0]["holes"]
    assert len(holes) == 9
    assert sorted(tuple(h["center"]) for h in holes) == [(x, y) for x in (10.0, 20.0, 30.0) for y in (10.0, 20.0, 30.0)]


def test_minsert_of_zero_spacing_and_a_huge_count_expands_once_at_once(tmp_path):
    def draw(msp, doc):
        block = doc.blocks.new("DOT")
        block.add_circle((0, 0), 1.5, dxfattribs={"layer": "HOLE"})
        msp.add_lwpolyline([(0, 0), (40, 0), (40, 40), (0, 40)], close=True, dxfattribs={"layer": "OUTLINE"})
        ref = msp.add_blockref("DOT", (20, 20))
        ref.grid(size=(30_000, 30_000), spacing=(0, 0))

    assert len(design_mapping(read(dxf(tmp_path / "dots.dxf", draw)))["bodies"][0]["holes"]) == 1


def test_many_open_segments_are_one_line_naming_the_widest_gap(tmp_path):
    """The open-end pairing goes through a spatial index (bench/bench_hostile_import.py
    measures 20 000 of them; 2000 here)."""
    body = "".join(f'<line x1="{i / 10}" y1="0" x2="{i / 10}" y2="0.5" stroke="#000"/>' for i in range(2000))
    f = tmp_path / "many.svg"
    f.write_text(f'<svg xmlns="http://www.w3.org/2000/svg" width="200mm" height="1mm" viewBox="0 0 200 1">'
                 f'{body}</svg>')
    assert re.search(r"4000 open ends, the widest gap 0\.1 mm between", refused(f))


def test_round_holes_paired_through_the_index_many_circles_in_circles(tmp_path):
    """Circles inside circles count towards the depth; 2000 nested pairs, each a ring."""
    from laminate.drawing import Round

    circles = tuple(c for i in range(2000) for c in (Round((i * 10.0, 0.0), 8.0, "outline"),
                                                      Round((i * 10.0, 0.0), 4.0, "outline")))
    m = design_mapping(Drawing((), circles, (), "<rings>"))
    assert len(m["bodies"]) == 2000 and all(len(b["holes"]) == 1 for b in m["bodies"])
    assert all(math.isclose(b["holes"][0]["diameter"], 4.0) for b in m["bodies"])
