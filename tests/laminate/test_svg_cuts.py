"""SVG cut files (``laminate build --format svg``) and the FOLD export, read back with
their own parsers and compared with the DXF files and the design as geometry."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from xml.etree import ElementTree

import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from ezdxf import recover
from shapely.geometry import Polygon
from svgelements import SVG, Circle, Close, Line, Move, Path as SvgPath
from typer.testing import CliRunner

import laminate
from laminate.cli import app
from laminate.io import write_build

from .conftest import DESIGNS

NS = "{http://www.w3.org/2000/svg}"
runner = CliRunner()


def dxf_regions(path: Path) -> tuple[list[Polygon], list[tuple[float, float, float]]]:
    doc, auditor = recover.readfile(path)
    assert not auditor.has_errors
    polys, circles = [], []
    for e in doc.modelspace():
        if e.dxftype() == "LWPOLYLINE":
            polys.append(Polygon([p[:2] for p in e.get_points("xy")]))
        elif e.dxftype() == "CIRCLE":
            circles.append((round(e.dxf.center.x, 5), round(e.dxf.center.y, 5), round(e.dxf.radius, 5)))
    return polys, circles


def svg_regions(path: Path) -> tuple[list[Polygon], list[tuple[float, float, float]]]:
    """Contours from svgelements: with width/height in mm and the viewBox in mm, one
    user unit is 1 mm; y is flipped back."""
    svg = SVG.parse(str(path), ppi=96.0)
    k = 25.4 / 96.0 * (float(svg.viewbox.width) / (float(svg.width) * 25.4 / 96.0))
    x0, y0 = float(svg.viewbox.x), float(svg.viewbox.y)
    polys, circles = [], []
    for e in svg.elements():
        if isinstance(e, Circle):
            circles.append((round(e.cx * k + x0, 5), round(-(e.cy * k + y0), 5), round(e.rx * k, 5)))
        elif isinstance(e, SvgPath):
            pts = [(s.end.x * k + x0, -(s.end.y * k + y0)) for s in e if isinstance(s, (Move, Line))]
            assert isinstance(list(e)[-1], Close), "open cut path"
            polys.append(Polygon(pts))
    return polys, circles


def parity(polys: list[Polygon]):
    out = Polygon()
    for p in polys:
        out = out.symmetric_difference(p)
    return out


@pytest.fixture(scope="module", params=["three-link", "gripper"])
def both(request, tmp_path_factory):
    d = laminate.load_design(DESIGNS / f"{request.param}.toml")
    b = laminate.build(d, kerf=0.1)
    out = write_build(b, tmp_path_factory.mktemp("svg") / d.name, formats=("dxf", "svg"))
    return b, out


def test_svg_and_dxf_cut_files_hold_the_same_contours(both):
    b, out = both
    manifest = json.loads((out / "manifest.json").read_text())
    for layer in manifest["layers"]:
        dxf_file, svg_file = (out / f for f in layer["cut_files"])
        assert dxf_file.suffix == ".dxf" and svg_file.suffix == ".svg"
        p0, c0 = dxf_regions(dxf_file)
        p1, c1 = svg_regions(svg_file)
        assert sorted(c0) == sorted(c1)  # circles stay <circle>, same centres and radii
        assert len(p0) == len(p1)
        a, z = parity(p0), parity(p1)
        assert a.symmetric_difference(z).area < 1e-4 * max(a.area, 1.0)
    p0, _ = dxf_regions(out / "release.dxf")
    p1, _ = svg_regions(out / "release.svg")
    assert parity(p0).symmetric_difference(parity(p1)).area < 1e-3


def test_svg_cut_files_are_true_size_hairline_unfilled(both):
    b, out = both
    x0, y0, x1, y1 = shapely.geometry.Polygon(b.sheet_cut.points).bounds
    for f in [*sorted((out / "layers").glob("*.svg")), out / "release.svg"]:
        root = ElementTree.parse(f).getroot()
        assert root.get("width") == f"{round(x1 - x0, 6)!r}mm" and root.get("height") == f"{round(y1 - y0, 6)!r}mm"
        vb = [float(v) for v in root.get("viewBox").split()]
        assert vb == pytest.approx([x0, -y1, x1 - x0, y1 - y0])
        groups = {g.get("{http://www.inkscape.org/namespaces/inkscape}label"): g for g in root.iter(f"{NS}g")}
        for name, colour in (("CUT", "#ff0000"), ("ALIGN", "#0000ff")):
            items = list(groups[name])
            assert items
            for e in items:
                assert e.get("fill") == "none" and e.get("stroke") == colour and float(e.get("stroke-width")) <= 0.01
        assert len([e for e in groups["ALIGN"] if e.tag == f"{NS}circle"]) == 3
        texts = list(groups["ENGRAVE"])
        assert texts and all(t.tag == f"{NS}text" and t.get("fill") == "#000000" for t in texts)


def test_manifest_lists_every_file_of_the_folder(both):
    _, out = both
    manifest = json.loads((out / "manifest.json").read_text())
    on_disk = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and p.name != "manifest.json")
    assert manifest["files"] == on_disk
    assert manifest["release_files"] == ["release.dxf", "release.svg"]


def test_build_format_svg_only_and_bad_format(tmp_path):
    r = runner.invoke(app, ["build", str(DESIGNS / "three-link.toml"), "--format", "svg", "--out", str(tmp_path / "s")])
    assert r.exit_code == 0, r.output
    assert not list((tmp_path / "s").rglob("*.dxf")) and (tmp_path / "s" / "release.svg").is_file()
    m = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert m["layers"][0]["cut_file"].endswith(".svg") and m["release_file"] == "release.svg"
    r = runner.invoke(app, ["build", str(DESIGNS / "three-link.toml"), "--format", "pdf", "--out", str(tmp_path / "p")])
    assert r.exit_code == 2 and "--format 'pdf' unknown" in r.output and not (tmp_path / "p").exists()


def test_fold_export_has_named_faces_and_signed_fold_angles(tmp_path):
    out = tmp_path / "g.fold"
    r = runner.invoke(app, ["export", str(DESIGNS / "gripper.toml"), "--format", "fold", "--out", str(out)])
    assert r.exit_code == 0, r.output
    f = json.loads(out.read_text())
    d = laminate.load_design(DESIGNS / "gripper.toml")
    assert f["frame_unit"] == "mm" and f["file_spec"] == 1.2
    assert sorted(f["faces_laminate:name"]) == sorted(b.name for b in d.bodies)
    v = f["vertices_coords"]
    for fv, name in zip(f["faces_vertices"], f["faces_laminate:name"]):
        face = Polygon([v[k] for k in fv])
        assert face.exterior.is_ccw
        assert face.symmetric_difference(Polygon(d.body(name).outline.exterior)).area < 1e-6
    creases = [(a, ang) for a, ang in zip(f["edges_assignment"], f["edges_foldAngle"]) if a in "MV"]
    length = {h.name: math.degrees(h.range_rad) for h in d.hinges}
    assert len(creases) == len(d.hinges)
    for a, ang in creases:
        assert (a == "M") == (ang < 0)
        assert any(abs(abs(ang) - r) < 1e-9 for r in length.values())
    assert len(f["laminate:rivets"]) == sum(len(b.rivets) for b in d.bodies)
    r = runner.invoke(app, ["export", str(DESIGNS / "gripper.toml"), "--format", "stl", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--format 'stl' is unknown (formats: fold" in r.output


def test_fold_export_replaces_its_own_file_but_never_the_users(tmp_path):
    out = tmp_path / "g.fold"
    args = ["export", str(DESIGNS / "three-link.toml"), "--format", "fold", "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    assert runner.invoke(app, args).exit_code == 0  # our own: replaced
    out.write_text('{"file_creator": "Rabbit Ear"}')
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "was not written by laminate export" in r.output
    assert out.read_text() == '{"file_creator": "Rabbit Ear"}'


@pytest.fixture(scope="module")
def three_link_build() -> laminate.Build:
    return laminate.build(laminate.load_design(DESIGNS / "three-link.toml"))


@settings(max_examples=120, deadline=None)
@given(text=st.text(alphabet=st.characters(), max_size=30)
       | st.sampled_from(["<!--", "]]>", "&amp;", "</text><script>", "\x07", "a\x1bb", "\x7f", "\x85", "\ufffe"]))
def test_svg_cut_files_are_well_formed_xml_whatever_a_label_holds(three_link_build, text):
    """Issue 20: a label holding a control character made an SVG cut file no XML reader opens.
    Whatever the text, the file parses and gives the label back exactly, or the writer refuses
    it in one DesignError naming the character (nothing half-made)."""
    import dataclasses

    from laminate.design.bounds import label_char_problem
    from laminate.io import svg as svg_io
    from laminate.manufacture.values import Label

    b = dataclasses.replace(three_link_build, release_labels=(Label(text, (5.0, 5.0), 2.0),))
    bad = label_char_problem(text)
    if bad is not None:
        with pytest.raises(laminate.DesignError, match=re.escape(bad)):
            svg_io.render(b)
        return
    root = ElementTree.fromstring(svg_io.render(b)["release.svg"])
    assert [t.text or "" for t in root.iter(f"{NS}text")] == [text]
