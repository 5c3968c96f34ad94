"""``laminate section DESIGN --line x0,y0,x1,y1`` (issue 23): the laminate cut along a line."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image
from typer.testing import CliRunner

import laminate
from laminate.io.section import section_of, section_png, section_svg

from .conftest import DESIGNS, chain_mapping

runner = CliRunner()


def covered(spans, a: float, b: float) -> float:
    """How much of ``[a, b]`` the spans cover, mm."""
    return sum(max(0.0, min(b, s1) - max(a, s0)) for s0, s1 in spans)


def test_a_section_of_the_motor_gripper_shows_the_pocket_in_the_top_layers_only():
    b = laminate.build(laminate.load_design(DESIGNS / "motor-gripper.toml"))
    s = section_of(b, ((25.0, -28.0), (25.0, 38.0)))  # up the tail, through the pocket and the shaft window
    by_name = {lay.name: lay for lay in s.layers}
    pocket = (28.0 + 8.0, 28.0 + 28.0)  # the pocket's y range, along the line
    for lay in s.layers:
        want = 0.0 if lay.name in ("rigid-top", "adhesive-top") else 20.0
        assert covered(lay.spans, *pocket) == pytest.approx(want, abs=1e-6), lay.name
        # The tail (y -28..0) is flexible only, the hole in it through all of them.
        tail = covered(lay.spans, 0.0, 28.0)
        assert tail == pytest.approx(25.0 if lay.role == "flexible" else 0.0, abs=1e-2), lay.name
    # The shaft window (y 30.5..35.5) leaves only the flexible layers.
    assert covered(by_name["rigid-bottom"].spans, 28 + 31, 28 + 35) == pytest.approx(0.0, abs=1e-6)
    assert covered(by_name["polyester"].spans, 28 + 31, 28 + 35) == pytest.approx(4.0, abs=1e-6)
    kinds = {(m.kind, m.label) for m in s.marks}
    assert {("body", "tail"), ("body", "palm"), ("cut", "cut palm/0"), ("cut", "cut palm/1"),
            ("hole", "hole tail/0")} <= kinds


@given(st.lists(st.floats(20, 30), min_size=2, max_size=4), st.floats(-3, 3), st.floats(0.2, 0.8))
@settings(max_examples=10, deadline=None)
def test_a_section_across_a_chain_breaks_the_rigid_layers_at_every_hinge_gap(lengths, angle, where):
    """Cut across every hinge of a turned chain: the rigid and adhesive layers are broken
    by each hinge's gap (its width along the line) and the flexible layers are not."""
    import math

    b = laminate.build(laminate.design_from_mapping(chain_mapping(lengths, [20.0] * len(lengths), angle=angle,
                                                                  rivets=False)))
    c, s_ = math.cos(angle), math.sin(angle)
    y = 20.0 * where
    ends = ((-5 * c - y * s_, -5 * s_ + y * c), ((sum(lengths) + 5) * c - y * s_, (sum(lengths) + 5) * s_ + y * c))
    sec = section_of(b, ends)
    gap = b.hinges[0].gap
    for lay in sec.layers:
        total = sum(s1 - s0 for s0, s1 in lay.spans)
        want = sum(lengths) - (len(lengths) - 1) * (gap if lay.role != "flexible" else 0.0)
        assert total == pytest.approx(want, abs=1e-6), lay.name
        assert len(lay.spans) == (len(lengths) if lay.role != "flexible" else 1)
    assert [m.label for m in sec.marks if m.kind == "hinge"] == [h.name for h in b.hinges]


def test_section_command_writes_png_svg_and_manifest_through_the_writer(tmp_path):
    from laminate.cli import app

    out = tmp_path / "sec"
    r = runner.invoke(app, ["section", str(DESIGNS / "kirigami.py"), "--line", "20,0,20,34", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "section.png", "section.svg"]
    m = json.loads((out / "manifest.json").read_text())
    assert m["kind"] == "laminate section" and m["files"] == ["section.png", "section.svg"]
    assert [mk["label"] for mk in m["marks"] if mk["kind"] == "slit"] == ["slit sheet/5", "slit sheet/14",
                                                                         "slit sheet/23"]
    with Image.open(out / "section.png") as img:
        assert img.size[0] == 1400 and img.mode == "RGB"
    svg = ET.parse(out / "section.svg").getroot()
    assert svg.tag.endswith("svg") and len(svg) > 20
    # Run again: the earlier section is replaced; a folder it did not write is refused.
    again = runner.invoke(app, ["section", str(DESIGNS / "kirigami.py"), "--line", "0,10,80,10", "--out", str(out)])
    assert again.exit_code == 0, again.output
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    refused = runner.invoke(app, ["section", str(DESIGNS / "kirigami.py"), "--line", "0,10,80,10",
                                  "--out", str(tmp_path / "mine")])
    assert refused.exit_code == 2 and "is not an earlier section" in refused.output
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


@pytest.mark.parametrize("line, pattern", [
    ("1,2,3", r"--line '1,2,3' must be four numbers x0,y0,x1,y1 \(mm\)"),
    ("a,b,c,d", r"--line 'a,b,c,d' must be four numbers"),
    ("5,5,5,5", r"--line \(5, 5\)-\(5, 5\) has no length"),
    ("200,200,300,200", r"--line \(200, 200\)-\(300, 200\) does not cross the device"),
    ("0,0,1e9,0", r"--line coordinate 1e\+09 mm is beyond"),
])
def test_a_bad_line_is_one_line_and_exit_2(line, pattern, tmp_path):
    from laminate.cli import app

    r = runner.invoke(app, ["section", str(DESIGNS / "three-link.toml"), "--line", line, "--out", str(tmp_path / "s")])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and re.search(pattern, lines[0]), r.output
    assert not (tmp_path / "s").exists()


def test_the_pictures_draw_every_layer_in_its_materials_colour():
    b = laminate.build(laminate.load_design(DESIGNS / "three-link.toml"))
    s = section_of(b, ((-5.0, 15.0), (115.0, 15.0)))
    svg = section_svg(s).decode()
    for lay in b.design.layup.layers:
        assert f'fill="{lay.material.color}"' in svg
    with Image.open(__import__("io").BytesIO(section_png(s))) as img:
        colours = {c for _, c in img.getcolors(1 << 20)}
    for lay in b.design.layup.layers:
        rgb = tuple(int(lay.material.color[k:k + 2], 16) for k in (1, 3, 5))
        assert rgb in colours, lay.name
