"""Every bad drawing: one line naming what and where (mm), exit 2, nothing written."""

from __future__ import annotations

import json
import re

import ezdxf
import pytest
from typer.testing import CliRunner

from laminate.cli import app

runner = CliRunner()


def square(msp, x0, y0, x1, y1, layer="OUTLINE"):
    msp.add_lwpolyline([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], close=True, dxfattribs={"layer": layer})


def dxf_file(path, draw, units=4):
    doc = ezdxf.new("R2010")
    if units is not None:
        doc.header["$INSUNITS"] = units
    draw(doc.modelspace())
    doc.saveas(path)
    return path


def refuse(tmp_path, drawing, *extra, command="build"):
    out = tmp_path / "out"
    args = [command, str(drawing), *extra] + (["--out", str(out)] if command in ("build", "import") else [])
    if command == "import":
        args[-1] = str(tmp_path / "out.toml")
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    lines = [line for line in r.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    assert "Traceback" not in r.output
    assert not out.exists() and not (tmp_path / "out.toml").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    return lines[0]


def test_open_outline_says_where_the_gap_is_and_which_snap_closes_it(tmp_path):
    def draw(msp):
        msp.add_lwpolyline([(0.05, 0), (40, 0), (40, 20), (0, 20), (0, 0)], dxfattribs={"layer": "OUTLINE"})

    f = dxf_file(tmp_path / "open.dxf", draw)
    msg = refuse(tmp_path, f)
    assert "does not close" in msg and "0.05 mm" in msg and "(0.000, 0.000)" in msg and "(0.050, 0.000)" in msg
    hint = re.search(r"--snap ([0-9.]+) would close it", msg).group(1)
    assert float(hint) >= 0.05
    r = runner.invoke(app, ["validate", str(f), "--snap", hint])
    assert r.exit_code == 0, r.output


def test_a_hinge_that_stops_inside_a_face_is_named_by_its_ends(tmp_path):
    def draw(msp):
        square(msp, 0, 0, 40, 20)
        msp.add_line((20, 0), (20, 12), dxfattribs={"layer": "HINGE"})

    msg = refuse(tmp_path, dxf_file(tmp_path / "dangle.dxf", draw))
    assert "hinge line from (20.000, 0.000) to (20.000, 12.000)" in msg and "does not separate two faces" in msg


def test_a_hinge_outside_the_outline_is_refused(tmp_path):
    def draw(msp):
        square(msp, 0, 0, 40, 20)
        msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "HINGE"})
        msp.add_line((50, 0), (50, 20), dxfattribs={"layer": "HINGE"})

    msg = refuse(tmp_path, dxf_file(tmp_path / "outside.dxf", draw))
    assert "(50.000, 0.000) to (50.000, 20.000)" in msg and "outside the outline" in msg


def test_two_names_in_one_face_and_one_name_in_two_faces(tmp_path):
    def two(msp):
        square(msp, 0, 0, 40, 20)
        msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "HINGE"})
        msp.add_text("base", dxfattribs={"insert": (2, 2)})
        msp.add_text("arm", dxfattribs={"insert": (5, 5)})

    msg = refuse(tmp_path, dxf_file(tmp_path / "two.dxf", two))
    assert "two names in one face" in msg and "'base' at (2.000, 2.000)" in msg and "'arm' at (5.000, 5.000)" in msg

    def twice(msp):
        square(msp, 0, 0, 40, 20)
        msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "HINGE"})
        msp.add_text("link", dxfattribs={"insert": (2, 2)})
        msp.add_text("link", dxfattribs={"insert": (25, 5)})

    msg = refuse(tmp_path, dxf_file(tmp_path / "twice.dxf", twice))
    assert "the name 'link' is in two faces" in msg


def test_unsupported_entity_on_a_design_layer(tmp_path):
    def draw(msp):
        square(msp, 0, 0, 40, 20)
        msp.add_point((5, 5), dxfattribs={"layer": "OUTLINE"})
        msp.add_point((500, 5), dxfattribs={"layer": "NOTES"})  # not a design layer: ignored

    msg = refuse(tmp_path, dxf_file(tmp_path / "point.dxf", draw))
    assert "unsupported entity POINT on layer OUTLINE at (5.000, 5.000)" in msg


def test_unknown_dxf_units_and_not_a_dxf(tmp_path):
    msg = refuse(tmp_path, dxf_file(tmp_path / "bad-units.dxf", lambda m: square(m, 0, 0, 1, 1), units=99))
    assert "unknown units" in msg and "$INSUNITS = 99" in msg
    bad = tmp_path / "junk.dxf"
    bad.write_bytes(b"\x00\x01 not a drawing")
    assert "not a readable DXF" in refuse(tmp_path, bad)


def test_rivets_of_two_diameters(tmp_path):
    def draw(msp):
        square(msp, 0, 0, 40, 20)
        msp.add_circle((10, 10), 1.0, dxfattribs={"layer": "RIVET"})
        msp.add_circle((30, 10), 1.5, dxfattribs={"layer": "RIVET"})

    assert "rivets of two diameters, 2 mm and 3 mm" in refuse(tmp_path, dxf_file(tmp_path / "r.dxf", draw))


def test_svg_with_a_viewbox_but_no_size_reads_css_px_with_a_note_and_a_colour_that_means_nothing(tmp_path):
    f = tmp_path / "nosize.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 100"><rect width="50" height="40" '
                 'stroke="#000"/></svg>')
    r = runner.invoke(app, ["import", str(f), "--out", str(tmp_path / "nosize.toml")])
    assert r.exit_code == 0 and "one user unit read as a CSS px" in r.stderr, r.output
    import laminate

    body = laminate.load_design(tmp_path / "nosize.toml").bodies[0]
    assert body.outline.area == pytest.approx(50 * 40 * (25.4 / 96) ** 2)
    f = tmp_path / "grey.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="10mm" height="10mm" viewBox="0 0 10 10">'
                 '<rect id="r1" x="1" y="1" width="5" height="5" stroke="#8040c0" fill="none"/></svg>')
    msg = refuse(tmp_path, f)
    assert "<rect id='r1'>" in msg and "#8040c0" in msg and "[drawing_styles]" in msg
    f = tmp_path / "pct.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="100%" height="10mm"/>')
    assert "unknown units" in refuse(tmp_path, f)


def test_fold_without_vertices_and_with_bad_edges(tmp_path):
    f = tmp_path / "empty.fold"
    f.write_text(json.dumps({"file_spec": 1.1, "edges_vertices": [[0, 1]]}))
    assert "no vertices_coords" in refuse(tmp_path, f)
    f = tmp_path / "bad.fold"
    f.write_text(json.dumps({"vertices_coords": [[0, 0], [1, 0]], "edges_vertices": [[0, 7]],
                             "edges_assignment": ["B"]}))
    assert "edge 0 must be two vertex indices below 2" in refuse(tmp_path, f)
    f = tmp_path / "units.fold"
    f.write_text(json.dumps({"vertices_coords": [[0, 0]], "frame_unit": "furlong"}))
    assert "unknown units" in refuse(tmp_path, f)
    f = tmp_path / "notjson.fold"
    f.write_text("{")
    assert "not a FOLD" in refuse(tmp_path, f)


def test_a_sidecar_override_that_matches_no_hinge(tmp_path):
    def draw(msp):
        square(msp, 0, 0, 40, 20)
        msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "HINGE"})

    dxf_file(tmp_path / "pair.dxf", draw)
    side = tmp_path / "pair.toml"
    side.write_text('name = "pair"\nlayup = "paper"\ndrawing = "pair.dxf"\n'
                    '[[hinges]]\nbodies = ["palm", "finger"]\nrange_deg = 90\n')
    msg = refuse(tmp_path, side)
    assert "(bodies ['palm', 'finger']) matches no hinge of the drawing (hinges: body-1/body-2)" in msg
    side.write_text('name = "pair"\nlayup = "paper"\ndrawing = "missing.dxf"\n')
    assert "drawing 'missing.dxf' not found" in refuse(tmp_path, side)


@pytest.mark.parametrize("command", ["build", "validate", "import"])
def test_every_command_refuses_alike(tmp_path, command):
    def draw(msp):
        msp.add_lwpolyline([(0, 0), (10, 0), (10, 10)], dxfattribs={"layer": "OUTLINE"})

    assert "does not close" in refuse(tmp_path, dxf_file(tmp_path / "o.dxf", draw), command=command)


def test_colour_fallback_when_every_entity_is_on_layer_0(tmp_path):
    """foldable_robotics users draw everything on layer 0: red mountain, blue valley, green hole."""
    def draw(msp):
        square(msp, 0, 0, 40, 20, layer="0")
        msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "0", "color": 1})
        square(msp, 2, 2, 6, 6, layer="0")
        msp.entity_space[-1].dxf.color = 3
        msp.add_circle((30, 10), 1.0, dxfattribs={"layer": "0", "color": 3})

    f = dxf_file(tmp_path / "colours.dxf", draw, units=0)
    r = runner.invoke(app, ["import", str(f), "--out", str(tmp_path / "c.toml")])
    assert r.exit_code == 0, r.output
    assert "no $INSUNITS" in r.output  # the note: read as mm
    import laminate

    d = laminate.load_design(tmp_path / "c.toml")
    assert len(d.bodies) == 2 and d.hinges[0].sense == "mountain"
    assert sum(len(b.holes) for b in d.bodies) == 2
