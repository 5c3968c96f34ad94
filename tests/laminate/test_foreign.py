"""Drawings as other tools write them: every file of ``tests/data/foreign/`` through the CLI.

The folder holds real drawings from public projects, kept verbatim (their provenance and
licences in ``SOURCES.toml``): Origami Simulator's crease patterns (Illustrator SVG), the
FOLD specification's examples, Rabbit Ear's test files, foldable_robotics' DXF tests and
ezdxf's own sample files.  Each one either builds the device the drawing shows (bodies and
hinges equal to the faces and creases in the file), as it is or with the one option the
tool's message names, or stops with one ``error:`` line saying what to change; never a
traceback, and never a different device in silence.

The counts of the faces and creases: for a FOLD file, worked out here from its own
``faces_vertices`` and ``edges_assignment`` (an independent count); for the SVG and DXF
files, counted by looking at each drawing (its overview), and for the crease patterns
cross-checked with shapely's snap rounding (``set_precision`` at 0.05 px, slivers
dropped), which agrees with every one of them but the two drawn too loosely for it (the
airplane's creases miss the outline by 0.16 mm, the Randlett bird's vertices by 0.08 mm).
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from laminate.cli import app

FOREIGN = Path(__file__).resolve().parents[1] / "data" / "foreign"
SOURCES = {entry["name"]: entry for entry in tomllib.loads((FOREIGN / "SOURCES.toml").read_text())["file"]}
UNITLESS = r"no frame_unit: the coordinates have no units .* give --drawing-scale K \(one unit is K mm\) or --drawing-units"
FOLDED = r"the frame is (a folded form \(frame_classes foldedForm\)|folded \(vertex \d+ lies [0-9.]+ off the plane of the " \
         r"others\)); export the (flat )?crease pattern"
SLITS_PART = r"the cut line from .* parts two faces that no crease joins there .*draw the cut as a thin closed hole, or a crease"

#: name -> (the options, what the tool must do: (bodies, hinges), or the one error line it says, as a pattern).
#: Where the file does not build as it is, a case without options shows the message that names the option.
CORPUS: dict[str, tuple[list[str], tuple[int, int] | str]] = {
    # Origami Simulator (Illustrator): black outline, red mountain, blue valley, green cut, yellow facets.
    "os-squareBase.svg": ([], (6, 6)),
    "os-birdBase.svg": ([], (16, 20)),
    "os-boatBase.svg": ([], (12, 15)),
    "os-openSinkBase.svg": ([], (12, 18)),
    "os-pinwheelBase.svg": ([], (9, 12)),
    "os-waterbombBase.svg": ([], (8, 8)),
    "os-brochurefold.svg": ([], (8, 10)),
    "os-mapfold.svg": ([], (8, 10)),
    "os-russianTriangle.svg": ([], (7, 7)),
    "os-simpleVertex.svg": ([], (4, 4)),
    "os-singlesquaretwist.svg": ([], (9, 12)),
    "os-flappingBird.svg": ([], (24, 37)),
    "os-cubeunwrapping.svg": ([], (6, 5)),
    "os-miura-ori.svg": ([], (156, 287)),  # 12 columns x 13 rows: 12 x 12 + 11 x 13 creases
    "os-test.svg": ([], (30, 36)),
    "os-waterbomb.svg": ([], (330, 466)),
    # Drawn loosely: creases end a hair off the lines they meet; the message names the snap that joins them.
    "os-frogBase.svg": ([], r"stops inside a face .* crease ends miss the lines they meet by up to 0\.0015 mm: --snap 0\.0016 joins them\)$"),
    "os-frogBase.svg --snap 0.0016": (["--snap", "0.0016"], (32, 40)),
    "os-airplane.svg": ([], r"lies outside the outline .* by up to 0\.16 mm: --snap 0\.17 joins them\)$"),
    "os-airplane.svg --snap 0.17": (["--snap", "0.17"], (16, 15)),  # 15 creases fanning from one point
    "os-randlettflappingbird.svg": ([], r"lies outside the outline .* --snap 0\.056 joins them\)$"),
    "os-randlettflappingbird.svg --snap 0.056": (["--snap", "0.056"], (20, 31)),
    # What a laminate cannot be: a curved crease, a pleat that stops inside the sheet, faces parted by cuts.
    "os-wavy_pleats.svg": ([], r"the shared edge bends \(12\.321 mm off the straight line .*a hinge line must be straight"),
    "os-curvedPleatSimple.svg": ([], r"is drawn both mountain and valley \(the mountain from .* the valley from .*\); "
                                     r"two creases of opposite sense"),
    "os-honeycombKiri.svg": ([], SLITS_PART),
    "os-popupSimple.svg": ([], SLITS_PART),
    # The FOLD specification's examples: one crease pattern without units, four folded forms.
    "fold-spec-diagonal-cp.fold": ([], UNITLESS),
    "fold-spec-diagonal-cp.fold --drawing-scale 200": (["--drawing-scale", "200"], "fold"),
    "fold-spec-box.fold": ([], FOLDED),
    "fold-spec-diagonal-folded.fold": ([], FOLDED),
    "fold-spec-simple.fold": ([], FOLDED),
    "fold-spec-squaretwist.fold": ([], FOLDED),
    # Rabbit Ear's test files: unit-square patterns without frame_unit.
    "rabbit-ear-kite.fold": ([], UNITLESS),
    "rabbit-ear-kite.fold --drawing-scale 200": (["--drawing-scale", "200"], "fold"),
    "rabbit-ear-crane.fold --drawing-scale 200": (["--drawing-scale", "200"], "fold"),
    "rabbit-ear-bird-base-3d.fold --drawing-scale 200": (["--drawing-scale", "200"], "fold"),
    "rabbit-ear-resch-tess.fold --drawing-scale 200": (["--drawing-scale", "200"], "fold"),
    "rabbit-ear-panels.fold --drawing-scale 40": (["--drawing-scale", "40"], "fold"),  # no edges_assignment
    "rabbit-ear-hex-box.fold --drawing-units mm": (["--drawing-units", "mm"], "fold"),
    "rabbit-ear-folded-panels.fold": ([], FOLDED),
    "rabbit-ear-folded-bird-base-3d.fold": ([], FOLDED),
    "rabbit-ear-two-line.fold --drawing-scale 200": (["--drawing-scale", "200"],
                                                     r"the crease pattern has no boundary: no edge is assigned B"),
    # foldable_robotics' tests: layers body / hinge_mountain / hinge_valley / holes, or everything on layer 0.
    "foldable-robotics-test.dxf": ([], (4, 4)),
    # (its outlines overlap: foldable_robotics joins them by XOR, a laser cuts every line)
    "foldable-robotics-flipper.dxf": ([], r"the outline line from \(111\.510, 173\.225\) to \(186\.449, 173\.225\) "
                                          r"\(LWPOLYLINE on layer body\) parts two faces that no crease joins there; .*"
                                          r"one outline around both$"),
    "foldable-robotics-test2.dxf": ([], r"the outline does not close: 5 open ends, .* a gap that wide is no rounding "
                                        r"error: close the outline there, or say what those strokes are"),
    # ezdxf's sample files: drawings, not devices.
    "ezdxf-1_polylines.dxf": ([], r"in its own numbers, read with \$INSUNITS = 6 \(m\): 343478 mm from the origin, "
                                  r"beyond the 10000 mm a laser bed holds; if it is drawn in mm, give --drawing-units mm$"),
    "ezdxf-1_polylines.dxf --drawing-units mm": (["--drawing-units", "mm"], r"the outline does not close: 4 open ends"),
    "ezdxf-AC1003_LINE_Example.dxf": ([], r"no outline: .* \(ignored: layer '1' \(9 ARC, 13 LINE\); say what they are"),
    "ezdxf-ASCII_R12.dxf": ([], r"no outline: .* \(ignored: layer .* \(2 LINE\)"),
    "ezdxf-Leica_Disto_S910.dxf": ([], r"ignored: layer 'LEICA_DISTO_POINT_ENTITY' \(11 POINT\), layer 'LEICA_DISTO_3D' "
                                       r"\(10 LINE\)"),
    "ezdxf-bin_dxf_r12.dxf": ([], r"the outline does not close: a gap of 53\.08 mm .* a gap that wide is no rounding"),
    "ezdxf-circle_radius_le_0.dxf": ([], r"CIRCLE on layer 0 at \(0\.000, 0\.000\) has radius 0: a circle needs a "
                                         r"positive one"),
}


def _file(case: str) -> Path:
    return FOREIGN / case.split(" ")[0]


def fold_counts(path: Path) -> tuple[int, int]:
    """Bodies and hinges of a FOLD crease pattern from its own fields: one body per face
    (faces a ``J`` edge joins are one), one hinge per pair of faces a crease parts."""
    data = json.loads(path.read_text())
    faces = data["faces_vertices"]
    assign = data.get("edges_assignment")
    if assign is None:  # then a crease is an edge two faces share (FOLD's foldAngle signs it)
        assign = ["?"] * len(data["edges_vertices"])
    edge_of = {frozenset(e): a for e, a in zip(data["edges_vertices"], assign)}
    parent = list(range(len(faces)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    sides: dict[frozenset, list[int]] = {}
    for f, fv in enumerate(faces):
        for a, b in zip(fv, fv[1:] + fv[:1]):
            sides.setdefault(frozenset((a, b)), []).append(f)
    for edge, fs in sides.items():
        if len(fs) == 2 and edge_of.get(edge) == "J":
            parent[root(fs[0])] = root(fs[1])
    bodies = len({root(f) for f in range(len(faces))})
    pairs = {frozenset(root(f) for f in fs) for edge, fs in sides.items()
             if len(fs) == 2 and edge_of.get(edge, "?") in ("M", "V", "F", "U", "?")}
    return bodies, len(pairs)


def test_the_corpus_is_thirty_real_files_or_more_every_one_with_its_source_and_licence():
    files = sorted(p.name for p in FOREIGN.iterdir() if p.suffix in (".svg", ".fold", ".dxf"))
    assert len(files) >= 30
    assert sorted(SOURCES) == files
    for entry in SOURCES.values():
        assert re.fullmatch(r"[0-9a-f]{40}", entry["commit"]) and "/" in entry["repo"] and entry["path"]
        assert entry["licence"].startswith("MIT"), entry  # redistributable; no copyleft file in the corpus
    assert sorted({_file(c).name for c in CORPUS}) == files  # every file has its expectation


@pytest.mark.parametrize("case", sorted(CORPUS))
def test_every_foreign_drawing_builds_what_it_shows_or_says_in_one_line_what_to_change(case, tmp_path):
    options, expect = CORPUS[case]
    path = _file(case)
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["build", str(path), "--json", "--out", str(out), *options])
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in r.output
    if isinstance(expect, str) and expect != "fold":
        lines = r.stderr.strip().splitlines()
        assert r.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error: "), r.output
        assert re.search(expect, lines[0]), lines[0]
        assert not out.exists()
        return
    assert r.exit_code == 0, r.output
    bodies, hinges = fold_counts(path) if expect == "fold" else expect
    summary = json.loads(r.stdout)
    assert (summary["bodies"], len(summary["hinges"])) == (bodies, hinges)
    assert all(line.startswith(("note: ", "warning: ")) for line in r.stderr.splitlines()), r.stderr


def test_a_foreign_crease_pattern_validates_as_a_mechanism():
    """``laminate validate`` on Origami Simulator's square base: its six creases meet in
    one vertex, one closed loop of hinges."""
    r = CliRunner().invoke(app, ["validate", str(FOREIGN / "os-squareBase.svg")])
    assert r.exit_code == 0, r.output
    assert r.stdout.startswith("ok: os-squarebase: 6 bodies, 6 hinges, 7 layers")
    assert "(6 hinges, 1 closed loop)" in r.stdout
