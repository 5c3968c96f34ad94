"""Parts (issue 23): designs placed into designs, TOML ``[[parts]]`` and Python ``place``,
as properties of parts placed with random transforms, and every bad use as one line."""

from __future__ import annotations

import math
import re
import textwrap

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import box
from typer.testing import CliRunner

import laminate
from laminate.design.parts import motion

from .conftest import DESIGNS
from .test_build import check_build_rules
from .test_layers import check_layered, toml_text

runner = CliRunner()


def finger_mapping(links: list[float], width: float, rivet: float, pocket: bool, slit: bool) -> dict:
    """A finger of ``links`` (lengths along y) with its own rivets, maybe a pocket in its
    last link's top layers and a release slit in its first."""
    bodies, y = [], 0.0
    for i, L in enumerate(links):
        body = {"name": f"k{i}", "outline": [[0, y], [width, y], [width, y + L], [0, y + L]],
                "rivets": [[0.5 * width, y + 0.5 * L]]}
        if pocket and i == len(links) - 1:
            body["cuts"] = [{"layers": ["rigid-top", "adhesive-top"],
                             "outline": [[2, y + 3], [5, y + 3], [5, y + L - 3], [2, y + L - 3]]}]
        if slit and i == 0:
            body["slits"] = [{"points": [[width - 2.5, y + 3], [width - 2.5, y + L - 3]]}]
        bodies.append(body)
        y += L
    hinges = [{"bodies": [f"k{i}", f"k{i + 1}"], "range_deg": 90} for i in range(len(links) - 1)]
    return {"name": "finger", "layup": "paper", "rivets": {"diameter": rivet, "head_diameter": 2 * rivet},
            "bodies": bodies, "hinges": hinges}


@st.composite
def placements(draw):
    links = [draw(st.floats(16.0, 26.0)) for _ in range(draw(st.integers(1, 3)))]
    finger = finger_mapping(links, draw(st.floats(12.0, 18.0)), draw(st.sampled_from([1.0, 1.5])),
                            draw(st.booleans()), draw(st.booleans()))
    return (finger, draw(st.booleans()), draw(st.floats(-180.0, 180.0)),
            [draw(st.floats(-80.0, 80.0)), draw(st.floats(-80.0, 80.0))], draw(st.integers(1, 3)))


def parent_with(finger: dict, mirror: bool, rotate: float, at: list[float], count: int, tmp_path) -> dict:
    """A palm under an array of ``count`` fingers placed with the transform, the palm
    drawn in the part's frame and moved the same way (so the fingers stand on it)."""
    (tmp_path / "finger.toml").write_text(toml_text(finger))
    width = finger["bodies"][0]["outline"][1][0]
    pitch = width + 6.0
    move = motion(mirror, math.radians(rotate), (0.0, 0.0))
    span = (count - 1) * pitch + width
    local = np.array([[0.0, -20.0], [span, -20.0], [span, 0.0], [0.0, 0.0]])
    palm = (move(local) + np.asarray(at)).tolist()
    # The array steps along the part's own x axis, turned with it.
    step = move(np.array([[pitch, 0.0]]))[0].tolist()
    part = {"design": "finger.toml", "prefix": "f-", "mirror": mirror, "rotate": rotate, "at": at}
    if count > 1:
        part.update(count=[count, 1], pitch=[0.0, 0.0])
    hinges = []
    parts = []
    for k in range(count):
        prefix = f"f{k}-"
        parts.append({**part, "prefix": prefix, "at": [at[0] + k * step[0], at[1] + k * step[1]]})
        parts[-1].pop("count", None)
        parts[-1].pop("pitch", None)
        hinges.append({"bodies": ["palm", f"{prefix}k0"], "range_deg": 90})
    return {"name": "hand", "layup": "paper", "bodies": [{"name": "palm", "outline": palm}], "parts": parts,
            "hinges": hinges}


@given(placements())
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
def test_parts_placed_with_random_transforms_are_the_part_moved(tmp_path, placement):
    finger, mirror, rotate, at, count = placement
    (tmp_path / "hand.toml").write_text(toml_text(parent_with(finger, mirror, rotate, at, count, tmp_path)))
    hand = laminate.build(laminate.load_design(tmp_path / "hand.toml"))
    alone = laminate.build(laminate.load_design(tmp_path / "finger.toml"))
    check_layered(hand)
    check_build_rules(hand)
    move = motion(mirror, math.radians(rotate), (at[0], at[1]))
    d = hand.design
    assert len(d.parts) == count and len(d.bodies) == 1 + count * len(alone.design.bodies)
    part = d.parts[0]
    for body in alone.design.bodies:
        placed = d.body(part.prefix + body.name)
        # The outline is the part's moved, vertex by vertex; its rivets keep the part's size.
        assert np.allclose(shapely.get_coordinates(placed.outline), move(shapely.get_coordinates(body.outline)))
        assert d.rivets_of(placed) == alone.design.rivets
        for lb, fl in zip(hand.layers, alone.layers):
            mine = hand.body_device(placed.name, lb.index)
            theirs = shapely.transform(alone.body_device(body.name, fl.index), move)
            # Round holes are made again where they land (a circle's polygon is not turned
            # with it): within the chord tolerance along their rims.
            rims = sum(2 * hand.tol.chord * math.pi * r.diameter for r in hand.rivets if r.body == placed.name)
            if body.name != "k0":  # (the first link also loses its half of the palm's hinge gap)
                assert mine.symmetric_difference(theirs).area < 1e-4 + rims, (placed.name, lb.layer.name)
            else:
                assert theirs.difference(mine).area <= 0.5 * hand.hinges[0].gap * 20.0 + 1e-4
    assert {r.diameter for r in hand.rivets} == {finger["rivets"]["diameter"]}
    assert [p.prefix for p in d.parts] == [f"f{k}-" for k in range(count)]


def test_an_array_of_parts_is_named_and_spaced_by_its_count_and_pitch(tmp_path):
    finger = finger_mapping([20.0, 18.0], 14.0, 1.5, False, False)
    (tmp_path / "finger.toml").write_text(toml_text(finger))
    hand = {"name": "hand", "layup": "paper",
            "bodies": [{"name": "palm", "outline": [[0, -20], [62, -20], [62, 0], [0, 0]]}],
            "parts": [{"design": "finger.toml", "prefix": "f-", "count": [3, 1], "pitch": [24, 0]}],
            "hinges": [{"bodies": ["palm", f"f-{k}-k0"]} for k in range(3)]}
    (tmp_path / "hand.toml").write_text(toml_text(hand))
    d = laminate.load_design(tmp_path / "hand.toml")
    assert [p.prefix for p in d.parts] == ["f-0-", "f-1-", "f-2-"]
    assert [d.body(f"f-{k}-k1").outline.bounds[0] for k in range(3)] == [0.0, 24.0, 48.0]
    assert {h.name for h in d.hinges} >= {"f-0-k0-k1", "f-2-k0-k1", "palm-f-1-k0"}
    check_build_rules(laminate.build(d))


def test_mirror_comes_before_rotate_before_the_move():
    d = laminate.design_from_mapping(finger_mapping([20.0], 10.0, 1.5, False, False))
    p = laminate.place(d, "m-", mirror=True, rotate=math.pi / 2, at=(100.0, 0.0))
    # (10, 20): mirrored (10, -20), turned a quarter (20, 10), moved (120, 10).
    pts = {tuple(round(c, 9) + 0.0 for c in xy) for xy in p.design.body("m-k0").outline.exterior.coords}
    assert (120.0, 10.0) in pts and (100.0, 0.0) in pts
    assert p.mirror and p.rotate_rad == pytest.approx(math.pi / 2) and p.source == "finger"


def test_a_python_design_places_parts_with_place(tmp_path):
    (tmp_path / "hand.py").write_text(textwrap.dedent(f'''
        import math
        from pathlib import Path
        from shapely.geometry import box
        import laminate

        def design():
            finger = laminate.load_design({str(DESIGNS / "finger.toml")!r})
            fingers = [laminate.place(finger, prefix=f"f-{{k}}-", at=(6 + 18 * k, 40)) for k in range(2)]
            thumb = laminate.place(finger, prefix="t-", rotate=math.pi / 2, at=(0, 8))
            palm = laminate.Body("palm", box(0, 0, 44, 40), rivets=((22.0, 14.0),))
            hinges = tuple(laminate.Hinge(("palm", n), math.pi / 2) for n in ("f-0-proximal", "f-1-proximal",
                                                                              "t-proximal"))
            return laminate.Design("hand", laminate.preset("paper"), (palm,), hinges, parts=(*fingers, thumb))
    '''))
    py = laminate.build(laminate.load_design(tmp_path / "hand.py"))
    toml = laminate.build(laminate.load_design(DESIGNS / "hand.toml"))
    assert sorted(b.name for b in py.design.bodies) == sorted(b.name for b in toml.design.bodies)
    for a, c in zip(py.layers, toml.layers):
        assert a.device.symmetric_difference(c.device).area < 1e-6
    assert sorted(r.diameter for r in py.rivets) == sorted(r.diameter for r in toml.rivets)


def test_replacing_a_field_of_a_design_with_parts_keeps_one_copy_of_each_body():
    import dataclasses

    d = laminate.load_design(DESIGNS / "hand.toml")
    again = dataclasses.replace(d, name="hand-2")
    assert [b.name for b in again.bodies] == [b.name for b in d.bodies]
    laminate.validate(again)


def test_a_part_keeps_its_mounts_renamed_and_moved(tmp_path):
    finger = finger_mapping([20.0], 10.0, 1.5, False, False)
    finger["mounts"] = [{"body": "k0", "line": [[0, 10], [10, 10]], "direction": [1, 0, 0]}]
    (tmp_path / "finger.toml").write_text(toml_text(finger))
    (tmp_path / "hand.toml").write_text(toml_text({
        "name": "hand", "layup": "paper", "bodies": [{"name": "palm", "outline": [[0, -20], [10, -20], [10, 0],
                                                                                   [0, 0]]}],
        "parts": [{"design": "finger.toml", "prefix": "l-", "at": [0, 0]}], "hinges": [{"bodies": ["palm", "l-k0"]}]}))
    d = laminate.load_design(tmp_path / "hand.toml")
    assert [(m.body, m.driver, m.line) for m in d.mounts] == [("l-k0", "l-k0-mount", ((0.0, 10.0), (10.0, 10.0)))]


# ------------------------------------------------------------------ bad uses: one line, exit 2

FINGER = finger_mapping([20.0, 18.0], 14.0, 1.5, False, False)
PALM = {"name": "palm", "outline": [[0, -20], [14, -20], [14, 0], [0, 0]]}


def hand(*parts, bodies=(PALM,), hinges=({"bodies": ["palm", "f-k0"]},)) -> dict:
    return {"name": "hand", "layup": "paper", "bodies": list(bodies), "parts": list(parts), "hinges": list(hinges)}


PART = {"design": "finger.toml", "prefix": "f-"}
BAD = {
    "part-with-another-layup": ({**FINGER, "layup": "five-layer"}, hand(PART),
                                r"part 'f-' \(finger\.toml\): its layup 'five-layer' has 5 layers, the design's "
                                r"'paper' 7; a part must have its parent's layup"),
    "part-with-another-thickness": (
        {**{k: v for k, v in FINGER.items() if k != "layup"}, "layers": [
            {"name": n, "material": m, "role": r, "thickness": t} for n, m, r, t in (
                ("rigid-bottom", "fiberglass", "rigid", 0.762), ("adhesive-bottom", "acrylic-adhesive", "adhesive", 0.05),
                ("fabric-bottom", "fabric", "flexible", 0.1), ("polyester", "polyester", "flexible", 0.25),
                ("fabric-top", "fabric", "flexible", 0.1), ("adhesive-top", "acrylic-adhesive", "adhesive", 0.05),
                ("rigid-top", "fiberglass", "rigid", 0.762))]},
        hand(PART), r"part 'f-' \(finger\.toml\): its layer 'polyester' is 0\.25 mm thick, the design's 0\.127 mm"),
    "prefix-clash-between-parts": (FINGER, hand(PART, {**PART, "at": [30, 0]}),
                                   r"parts 0 and 1 both have the prefix 'f-'; give each its own"),
    "prefix-clash-with-a-body": (FINGER, hand(PART, bodies=(PALM, {"name": "f-k1", "outline": [[40, 0], [50, 0],
                                                                                              [50, 10], [40, 10]]})),
                                 r"part 'f-' \(finger\.toml\): body 'f-k1' clashes with a body of the design; "
                                 r"choose another prefix"),
    "part-file-missing": (FINGER, hand({**PART, "design": "nope.toml"}),
                          r"part 'f-' \(nope\.toml\): .*nope\.toml: no such design file"),
    "part-without-prefix": (FINGER, hand({"design": "finger.toml"}),
                            r"part 0 \(finger\.toml\) needs a prefix"),
    "part-bad-count": (FINGER, hand({**PART, "count": [0, 1]}), r"part 'f-' \(finger\.toml\): count must be \[nx, ny\]"),
    "part-array-without-pitch": (FINGER, hand({**PART, "count": [2, 1]}),
                                 r"part 'f-' \(finger\.toml\): an array of 2 x 1 copies needs pitch"),
    "part-unknown-key": (FINGER, hand({**PART, "scale": 2}), r"unknown key 'scale' in part 0"),
    "hinge-to-a-part-body-that-is-not-there": (FINGER, hand(PART, hinges=({"bodies": ["palm", "f-k9"]},)),
                                               r"hinge palm-f-k9: no body named 'f-k9'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_every_bad_part_is_one_line_naming_it_and_exit_2(case, tmp_path):
    finger, parent, pattern = BAD[case]
    (tmp_path / "finger.toml").write_text(toml_text(finger))
    (tmp_path / "hand.toml").write_text(toml_text(parent))
    from laminate.cli import app

    r = runner.invoke(app, ["build", str(tmp_path / "hand.toml"), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2, (case, r.output)
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    assert re.search(pattern, lines[0]), lines[0]
    assert not (tmp_path / "out").exists()


def test_a_design_placed_inside_itself_is_refused(tmp_path):
    (tmp_path / "loop.toml").write_text(toml_text({
        "name": "loop", "layup": "paper", "bodies": [{"name": "a", "outline": [[0, 0], [10, 0], [10, 10], [0, 10]]}],
        "parts": [{"design": "loop.toml", "prefix": "x-", "at": [20, 0]}]}))
    with pytest.raises(laminate.DesignError, match=r"loop\.toml: is placed inside itself \(parts: loop\.toml -> "
                                                   r"loop\.toml\)"):
        laminate.load_design(tmp_path / "loop.toml")


def test_place_refuses_what_is_not_a_design_or_not_a_number():
    with pytest.raises(laminate.DesignError, match=r"place: a laminate.Design to place, got dict"):
        laminate.place({}, "x-")
    d = laminate.Design("one", laminate.preset("paper"), (laminate.Body("a", box(0, 0, 5, 5)),))
    with pytest.raises(laminate.DesignError, match=r"place 'x-': rotate must be a finite number, got nan"):
        laminate.place(d, "x-", rotate=float("nan"))
