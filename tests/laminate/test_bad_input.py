"""Every bad input of issue 2: one line naming the offender and its numbers, exit
status 2, no traceback, and no output folder left behind."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import laminate

LAMINATE = str(Path(sys.executable).parent / "laminate")

PAIR = """
[[bodies]]
name = "a"
outline = [[0, 0], [20, 0], [20, 20], [0, 20]]
[[bodies]]
name = "b"
outline = [[20, 0], [40, 0], [40, 20], [20, 20]]
"""
HINGE = '\n[[hinges]]\nbodies = ["a", "b"]\n'
HEAD = 'name = "bad"\nlayup = "paper"\n'


def layers(*rows: tuple[str, str, str, float]) -> str:
    return "".join(
        f'[[layers]]\nname = "{n}"\nmaterial = "{m}"\nrole = "{r}"\nthickness = {t}\n' for n, m, r, t in rows
    )


CASES = {
    "overlap": (HEAD + PAIR.replace("[[20, 0], [40, 0], [40, 20], [20, 20]]", "[[15, 0], [40, 0], [40, 20], [15, 20]]"),
                r"bodies 'a' and 'b' overlap by 100\.000 mm\^2"),
    "touch-without-hinge": (HEAD + PAIR, r"bodies 'a' and 'b' touch along 20\.000 mm but have no hinge"),
    "hinge-without-shared-edge": (
        HEAD + PAIR.replace("[[20, 0], [40, 0], [40, 20], [20, 20]]", "[[25, 0], [40, 0], [40, 20], [25, 20]]") + HINGE,
        r"hinge a-b: the bodies share no edge \(they are 5\.000 mm apart"),
    "self-intersecting-outline": (
        HEAD + '[[bodies]]\nname = "bow"\noutline = [[0, 0], [10, 10], [10, 0], [0, 10]]\n',
        r"body 'bow': outline is not a simple polygon \(Self-intersection\[5 5\]\)"),
    "hole-outside-body": (
        HEAD + '[[bodies]]\nname = "a"\noutline = [[0, 0], [20, 0], [20, 20], [0, 20]]\n'
        'holes = [[[18, 5], [25, 5], [25, 10], [18, 10]]]\n',
        r"body 'a': hole 0 is not inside the outline \(25\.000 mm\^2 outside"),
    "rivet-outside-body": (
        HEAD + '[[bodies]]\nname = "a"\noutline = [[0, 0], [20, 0], [20, 20], [0, 20]]\nrivets = [[25, 5]]\n',
        r"body 'a': rivet at \(25\.000, 5\.000\) \(diameter 2 mm\) is not inside the body"),
    "non-positive-thickness": (
        'name = "bad"\n' + layers(("r", "fiberglass", "rigid", 0.762), ("f", "polyester", "flexible", -0.1)) + PAIR + HINGE,
        r"layer 'f': thickness -0\.1 mm must be positive"),
    "no-flexible-layer": (
        'name = "bad"\n' + layers(("r", "fiberglass", "rigid", 0.762), ("a", "acrylic-adhesive", "adhesive", 0.05)) + PAIR,
        r"layup 'custom': has no flexible layer \(layers: r, a\)"),
    "no-rigid-layer": (
        'name = "bad"\n' + layers(("f", "polyester", "flexible", 0.127)) + PAIR,
        r"layup 'custom': has no rigid layer \(layers: f\)"),
    "unknown-preset": ('name = "bad"\nlayup = "papyrus"\n' + PAIR, r"unknown layup preset 'papyrus' \(presets: .*paper"),
    "gap-too-short": (HEAD + PAIR + HINGE + "gap_mm = 1.0\n",
                      r"hinge a-b: gap_mm 1\.000 is too short for \+-180 deg in layup 'paper' \(needs 3\.065 mm"),
    "invalid-toml": (HEAD + "[[bodies]\nname = 'a'\n", r"not valid TOML: .*line 3"),
    "no-bodies": (HEAD, r"the design has no bodies"),
    "unknown-key": (HEAD + PAIR.replace('name = "b"', 'name = "b"\noutlines = 3', 1) + HINGE, r"unknown key 'outlines' in body 1"),
    "bad-name": ('name = "Bad Name"\nlayup = "paper"\n' + PAIR + HINGE, r"design name 'Bad Name' must match \[a-z0-9\]\[a-z0-9_\.-\]\*"),
    "rivet-in-gap": (HEAD + PAIR.replace('name = "b"', 'name = "b"\nrivets = [[21, 10]]', 1) + HINGE,
                     r"body 'b': rivet at \(21\.000, 10\.000\) is 1\.000 mm from hinge a-b"),
    "range-out-of-bounds": (HEAD + PAIR + HINGE + "range_deg = 270\n", r"hinge a-b: range_deg 270 is outside \(0, 180\]"),
}


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([LAMINATE, *args], cwd=cwd, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_design_gets_one_line_and_exit_2(case, tmp_path):
    text, pattern = CASES[case]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    r = run("build", "bad.toml", cwd=tmp_path)
    assert r.returncode == 2, (case, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    assert re.search(pattern, lines[0]), lines[0]
    assert "bad.toml" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]
    # `validate` runs the same checks in process: the same message.
    with pytest.raises(laminate.DesignError) as err:
        laminate.build(laminate.load_design(f))
    assert str(err.value).replace(str(tmp_path) + "/", "") in lines[0]


def test_enclosed_body_via_cli_names_body_and_layer(tmp_path):
    frame = textwrap.dedent("""
    name = "enclosed"
    layup = "paper"
    [sheet]
    supports = "none"
    [[bodies]]
    name = "centre"
    outline = [[20, 20], [40, 20], [40, 40], [20, 40]]
    [[bodies]]
    name = "south"
    outline = [[0, 0], [60, 0], [60, 20], [40, 20], [20, 20], [0, 20]]
    [[bodies]]
    name = "north"
    outline = [[0, 40], [20, 40], [40, 40], [60, 40], [60, 60], [0, 60]]
    [[bodies]]
    name = "west"
    outline = [[0, 20], [20, 20], [20, 40], [0, 40]]
    [[bodies]]
    name = "east"
    outline = [[40, 20], [60, 20], [60, 40], [40, 40]]
    """) + "".join(f'[[hinges]]\nbodies = ["{a}", "{b}"]\n' for a, b in [
        ("centre", "south"), ("centre", "north"), ("centre", "west"), ("centre", "east"),
        ("west", "south"), ("west", "north"), ("east", "south"), ("east", "north")])
    (tmp_path / "enclosed.toml").write_text(frame)
    r = run("build", "enclosed.toml", "--out", "out", cwd=tmp_path)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert "layer 'rigid-bottom' (00)" in r.stderr and "'centre'" in r.stderr and "leave part of" in r.stderr
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["enclosed.toml"]


def test_missing_file_and_unknown_param(tmp_path):
    r = run("build", "nope.toml", cwd=tmp_path)
    assert r.returncode == 2 and "nope.toml: no such design file" in r.stderr
    root = Path(__file__).resolve().parents[2]
    r = run("validate", str(root / "designs/chain.py"), "--param", "links=3", cwd=tmp_path)
    assert r.returncode == 2 and "unknown parameter 'links'" in r.stderr and "Traceback" not in r.stderr


def test_out_refuses_to_replace_a_foreign_folder(tmp_path):
    root = Path(__file__).resolve().parents[2]
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.txt").write_text("precious")
    r = run("build", str(root / "designs/three-link.toml"), "--out", str(foreign), cwd=tmp_path)
    assert r.returncode == 2 and "not an earlier build" in r.stderr
    assert (foreign / "thesis.txt").read_text() == "precious"


def test_build_twice_replaces_the_earlier_output(tmp_path):
    root = Path(__file__).resolve().parents[2]
    for _ in range(2):
        r = run("build", str(root / "designs/three-link.toml"), "--out", "out", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert (tmp_path / "out/manifest.json").is_file()


def test_hinges_sharing_a_default_name_are_refused_not_left_uncut():
    """Bodies a, b-c, a-b, c in a row: hinges a|b-c and a-b|c both default to 'a-b-c'."""
    from laminate.design.parse import design_from_mapping
    from laminate.errors import DesignError

    sq = lambda x: [[x, 0], [x + 20, 0], [x + 20, 20], [x, 20]]  # noqa: E731
    data = {
        "name": "clash", "layup": "paper",
        "bodies": [{"name": n, "outline": sq(20 * i)} for i, n in enumerate(["a", "b-c", "a-b", "c"])],
        "hinges": [{"bodies": ["a", "b-c"]}, {"bodies": ["b-c", "a-b"]}, {"bodies": ["a-b", "c"]}],
    }
    with pytest.raises(DesignError, match=r"a/b-c and a-b/c are both named 'a-b-c'.*name ="):
        design_from_mapping(data)
    # Named apart, every hinge gets its gap in the rigid layers.
    data["hinges"][2]["name"] = "ab-c"
    b = laminate.build(design_from_mapping(data))
    rigid = next(lb for lb in b.layers if lb.layer.role == "rigid")
    assert [h.name for h in b.hinges] == ["a-b-c", "b-c-a-b", "ab-c"]
    for h in b.hinges:
        mid = h.line.interpolate(0.5, normalized=True)
        assert not rigid.device.contains(mid), f"hinge {h.name} has no gap in the rigid layer"
