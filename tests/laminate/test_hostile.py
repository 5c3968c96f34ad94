"""The hostile-input campaign of issue 9, held as one table run through the real CLI.

Every case: exit status 2, one line on stderr starting ``error:`` that matches
the case's pattern, no traceback, and nothing written (the folder the command
runs in, which holds the default ``output/`` and every ``--out``, is unchanged).
Most cases run in process through typer's CliRunner; the ones where the process
boundary matters (sys.exit, a file-size limit) run the installed ``laminate``.
"""

from __future__ import annotations

import errno
import math
import os
import re
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from laminate.cli import app

ROOT = Path(__file__).resolve().parents[2]
LAMINATE = str(Path(sys.executable).parent / "laminate")
THREE = str(ROOT / "designs/three-link.toml")
CHAIN = str(ROOT / "designs/chain.py")
GRIPPER = str(ROOT / "designs/gripper.dxf")

HEAD = 'name = "bad"\nlayup = "paper"\n'
A = '[[bodies]]\nname = "a"\noutline = [[0, 0], [20, 0], [20, 20], [0, 20]]\n'
B = '[[bodies]]\nname = "b"\noutline = [[20, 0], [40, 0], [40, 20], [20, 20]]\n'
HINGE = '[[hinges]]\nbodies = ["a", "b"]\n'
PAIR = A + B + HINGE


def layers(first_name: str = '"rigid-bottom"', thickness: str = "0.762") -> str:
    rows = [(first_name, "fiberglass", "rigid", thickness), ('"flex"', "polyester", "flexible", "0.127"),
            ('"rigid-top"', "fiberglass", "rigid", "0.762")]
    return "".join(f'[[layers]]\nname = {n}\nmaterial = "{m}"\nrole = "{r}"\nthickness = {t}\n'
                   for n, m, r, t in rows)


def toml(*parts: str) -> dict[str, str]:
    return {"bad.toml": "".join(parts)}


def py(body: str) -> dict[str, str]:
    return {"bad.py": "import sys\nimport laminate\nfrom laminate.design.values import Body, Design\n"
                      "from laminate.layup import preset\n" + body}


DEEP = "x = " + "[" * 3000 + "1" + "]" * 3000 + "\n"

#: id -> (files to create, laminate arguments, pattern the one stderr line matches)
CASES: dict[str, tuple[dict[str, str], list[str], str]] = {
    # 2.1 names that become file names
    "layer-name-path-escape": ({"bad.toml": 'name = "bad"\n' + layers('"x/../../../../pwned"') + PAIR},
                               ["build", "bad.toml"], r"layer 0 name 'x/\.\./\.\./\.\./\.\./pwned' must match"),
    "layer-name-nul": ({"bad.toml": 'name = "bad"\n' + layers('"a\\u0000b"') + PAIR},
                       ["build", "bad.toml"], r"layer 0 name 'a\\x00b' must match"),
    "design-name-newline": (toml('name = "evil\\n"\nlayup = "paper"\n', PAIR), ["build", "bad.toml"],
                            r"design name 'evil\\n' must match"),
    "design-name-upper": (toml('name = "Bad"\nlayup = "paper"\n', PAIR), ["build", "bad.toml"],
                          r"design name 'Bad' must match \[a-z0-9\]\[a-z0-9_\.-\]\*"),
    "body-name-slash": (toml(HEAD, A.replace('"a"', '"a/b"'), B), ["build", "bad.toml"],
                        r"body 0 name 'a/b' must match"),
    "body-name-dotdot": (toml(HEAD, A.replace('"a"', '"a..b"'), B), ["build", "bad.toml"],
                         r"body 0 name 'a\.\.b' must not contain '\.\.'"),
    "body-name-101-chars": (toml(HEAD, A.replace('"a"', '"' + "a" * 101 + '"'), B), ["build", "bad.toml"],
                            r"is 101 characters, more than the limit of 100"),
    "hinge-name-slash": (toml(HEAD, PAIR, 'name = "../x"\n'), ["build", "bad.toml"], r"hinge name '\.\./x' must match"),
    "hinge-default-name-too-long": (toml(HEAD, A.replace('"a"', '"' + "a" * 60 + '"'), B.replace('"b"', '"' + "b" * 60 + '"'),
                                         '[[hinges]]\nbodies = ["' + "a" * 60 + '", "' + "b" * 60 + '"]\n'),
                                    ["build", "bad.toml"], r"is 121 characters, more than the limit of 100; .* name = \"\.\.\.\""),
    # 3. wrong TOML types
    "layup-datetime": (toml('name = "bad"\nlayup = 1979-05-27\n', PAIR), ["build", "bad.toml"],
                       r"'layup' must be a preset name, a layup file or a Layup, got datetime\.date\(1979, 5, 27\)"),
    "sheet-5": (toml(HEAD, "sheet = 5\n", PAIR), ["build", "bad.toml"], r"\[sheet\] must be a table, got 5"),
    "rivets-5": (toml(HEAD, "rivets = 5\n", PAIR), ["build", "bad.toml"], r"\[rivets\] must be a table, got 5"),
    "holes-5": (toml(HEAD, A, "holes = 5\n", B, HINGE), ["build", "bad.toml"], r"body 'a' holes must be an array, got 5"),
    "body-rivets-5": (toml(HEAD, A, "rivets = 5\n", B, HINGE), ["build", "bad.toml"],
                      r"body 'a' rivets must be a list of \[x, y\] points, got 5"),
    "layers-5": (toml('name = "bad"\nlayers = 5\n', PAIR), ["build", "bad.toml"], r"\[\[layers\]\] must be a list of layer tables, got 5"),
    "layers-entry-5": (toml('name = "bad"\nlayers = [5]\n', PAIR), ["build", "bad.toml"], r"layer 0 must be a table, got 5"),
    "layer-material-5": ({"bad.toml": 'name = "bad"\n' + layers().replace('"fiberglass"', "5", 1) + PAIR},
                         ["build", "bad.toml"], r"material must be a name or a Material, got 5"),
    "bodies-5": (toml(HEAD, "bodies = 5\n"), ["build", "bad.toml"], r"bodies must be an array, got 5"),
    "bodies-entry-5": (toml(HEAD, "bodies = [5]\n"), ["build", "bad.toml"], r"body 0 must be a table, got 5"),
    "hinges-5": (toml(HEAD, "hinges = 5\n", A), ["build", "bad.toml"], r"hinges must be an array, got 5"),
    "hinge-type-5": (toml(HEAD, PAIR, "type = 5\n"), ["build", "bad.toml"], r"hinge a-b: type must be a string, got 5"),
    "range-string": (toml(HEAD, PAIR, 'range_deg = "x"\n'), ["build", "bad.toml"], r"range_deg must be a number, got 'x'"),
    "rivet-three-coordinates": (toml(HEAD, A, "rivets = [[1, 2, 3]]\n", B, HINGE), ["build", "bad.toml"],
                                r"point 0 must be \[x, y\], got \[1, 2, 3\]"),
    "units-list": (toml(HEAD, 'units = ["mm"]\n', PAIR), ["build", "bad.toml"], r"units \['mm'\] unknown"),
    "notes-5": (toml(HEAD, "notes = 5\n", PAIR), ["build", "bad.toml"], r"notes must be a table, got 5"),
    "notes-labels-5": (toml(HEAD, PAIR, "[notes]\nlabels = 5\n"), ["build", "bad.toml"],
                       r"notes\.labels must be an array of tables, got int"),
    "notes-labels-strings": (toml(HEAD, PAIR, '[notes]\nlabels = ["a"]\n'), ["build", "bad.toml"],
                             r"notes\.labels\[0\] must be a table with text, x, y, got str"),
    "notes-label-no-x": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "a"\ny = 1\n'), ["build", "bad.toml"],
                         r"notes\.labels\[0\] has no 'x'"),
    "notes-label-text-5": (toml(HEAD, PAIR, "[[notes.labels]]\ntext = 5\nx = 1\ny = 1\n"), ["build", "bad.toml"],
                           r"notes\.labels\[0\]: text must be a string"),
    "notes-label-nan": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "a"\nx = nan\ny = 1\n'), ["build", "bad.toml"],
                        r"notes\.labels\[0\]: x must be a finite number, got nan"),
    "notes-label-zero-height": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "a"\nx = 1\ny = 1\nheight = 0\n'),
                                ["build", "bad.toml"], r"notes\.labels\[0\]: height 0 mm must be positive"),
    "notes-label-negative-height": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "a"\nx = 1\ny = 1\nheight = -2\n'),
                                    ["build", "bad.toml"], r"height -2 mm must be positive"),
    "notes-label-two-lines": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "a\\nb"\nx = 1\ny = 1\n'),
                              ["build", "bad.toml"], r"text must be one line"),
    "notes-datetime": (toml(HEAD, PAIR, "[notes]\nwhen = 1979-05-27T07:32:00Z\n"), ["build", "bad.toml"],
                       r"notes\.when: a datetime cannot go into manifest\.json"),
    "notes-time": (toml(HEAD, PAIR, "[notes]\nat = 07:32:00\n"), ["build", "bad.toml"], r"notes\.at: a time cannot go"),
    "margin-date": (toml(HEAD, "[sheet]\nmargin = 1979-05-27\n", PAIR), ["build", "bad.toml"],
                    r"sheet margin must be a number, got datetime\.date\(1979, 5, 27\)"),
    "nesting-3000": (toml(HEAD, PAIR, "[notes]\n", DEEP), ["build", "bad.toml"], r"nested too deep to read"),
    "notes-nesting-40": (toml(HEAD, PAIR, "[notes]\nx = " + "[" * 40 + "]" * 40 + "\n"), ["build", "bad.toml"],
                         r"nested more than 32 deep"),
    "invalid-utf8": ({"bad.toml": "name = \"\xff\"\n"}, ["build", "bad.toml"], r"not a text file|not valid TOML"),
    # 3. extreme numbers: bounded to 10 m
    "coordinate-1e308": (toml(HEAD, A.replace("[20, 20]", "[1e308, 20]"), B), ["build", "bad.toml"],
                         r"body 'a' outline point 2 1e\+308 mm is beyond the 10000 mm a laser bed holds"),
    "coordinate-inf": (toml(HEAD, A.replace("[20, 20]", "[inf, 20]"), B), ["build", "bad.toml"],
                       r"point 2 must be a number, got inf"),
    "coordinates-gap-rounds-away": (
        toml(HEAD, A.replace("[0, 0], [20, 0]", "[1e17, 0], [1.00000000000000002e17, 0]"), B),
        ["build", "bad.toml"], r"1e\+17 mm is beyond the 10000 mm a laser bed holds \(lengths are bounded to \+-10 m\)"),
    "gap-1e308": (toml(HEAD, PAIR, "gap_mm = 1e308\n"), ["build", "bad.toml"], r"gap_mm 1e\+308 mm is beyond"),
    "thickness-1e308": ({"bad.toml": 'name = "bad"\n' + layers(thickness="1e308") + PAIR}, ["build", "bad.toml"],
                        r"layer 'rigid-bottom' thickness 1e\+308 mm is beyond"),
    "margin-1e308": (toml(HEAD, "[sheet]\nmargin = 1e308\n", PAIR), ["build", "bad.toml"], r"sheet margin 1e\+308 mm is beyond"),
    "margin-1e16": (toml(HEAD, "[sheet]\nmargin = 1e16\n", PAIR), ["build", "bad.toml"], r"sheet margin 1e\+16 mm is beyond"),
    "margin-1e16-inches": (toml(HEAD, 'units = "in"\n[sheet]\nmargin = 1e16\n', PAIR), ["build", "bad.toml"],
                           r"sheet margin 2\.54e\+17 mm is beyond"),
    "rivet-diameter-1e308": (toml(HEAD, "[rivets]\ndiameter = 1e308\n", PAIR), ["build", "bad.toml"],
                             r"rivets diameter 1e\+308 mm is beyond"),
    "label-x-1e308": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "a"\nx = 1e308\ny = 1\n'), ["build", "bad.toml"],
                      r"notes\.labels\[0\] x 1e\+308 mm is beyond"),
    "gap-wider-than-bodies": (toml(HEAD, PAIR, "gap_mm = 50\n"), ["build", "bad.toml"],
                              r"body 'a': the hinge gaps \(a-b 50\.000 mm\) and holes leave it no rigid material"),
    # 2.5 hangs: bounded work
    "castellated-pitch-1e-6": (toml(HEAD, PAIR, 'type = "castellated"\nflex_length_mm = 1.0\nrange_deg = 45\npitch_mm = 1e-6\n'),
                               ["build", "bad.toml"], r"pitch_mm 1e-06 makes 20000000 castellations .* more than the "
                                                      r"limit of 10000 \(segments per hinge\)"),
    "chain-n-1e23-float": ({}, ["build", CHAIN, "--param", "n=1e23"], r"chain: n = 1e\+23 must be a whole number"),
    "chain-n-1e23-int": ({}, ["build", CHAIN, "--param", "n=100000000000000000000000"],
                         r"chain: n = 100000000000000000000000 links is more than the limit of 10000 \(bodies per design\)"),
    "chain-link-string": ({}, ["build", CHAIN, "--param", "link=abc"], r"chain: link = 'abc' must be a number"),
    "param-no-equals": ({}, ["build", CHAIN, "--param", "n"], r"--param 'n' must look like key=value"),
    "py-too-many-vertices": (py("from shapely.geometry import Polygon\nimport math\n"
                                "def design():\n    n = 100_001\n"
                                "    ring = [(10 * math.cos(6.283 * i / n), 10 * math.sin(6.283 * i / n)) for i in range(n)]\n"
                                "    return Design('big', preset('paper'), (Body('a', Polygon(ring)),))\n"),
                             ["build", "bad.py"], r"body 'a' outline vertices: 100001 is more than the limit of 100000"),
    # 3. Python designs
    "py-raises": (py("def design():\n    return 1 / 0\n"), ["build", "bad.py"],
                  r"bad\.py: design\(\) raised ZeroDivisionError: division by zero"),
    "py-raises-with-param": (py("def design(n=1):\n    return n + 1\n"), ["build", "bad.py", "-p", "n=\"x\""],
                             r"bad\.py: design\(n='x'\) raised TypeError"),
    "py-import-fails": (py("import no_such_module_here\n"), ["build", "bad.py"],
                        r"bad\.py: importing it raised ModuleNotFoundError: No module named 'no_such_module_here'"),
    "py-raises-at-import": (py("raise RuntimeError('no\\nway')\n"), ["validate", "bad.py"],
                            r"bad\.py: importing it raised RuntimeError: no way"),
    "py-syntax-error": ({"bad.py": "def design(:\n"}, ["build", "bad.py"], r"bad\.py: line 1"),
    "py-returns-junk-outline": (py("def design():\n    return Design('x', preset('paper'), (Body('a', 'square'),))\n"),
                                ["build", "bad.py"], r"body 'a': outline must be a shapely Polygon, got str"),
    "py-returns-none": (py("def design():\n    return None\n"), ["build", "bad.py"], r"design\(\) returned NoneType"),
    "py-bad-layer-name": (py("import dataclasses\ndef design():\n    d = laminate.load_design(%r)\n"
                             "    lay = d.layup\n    layers = list(lay.layers)\n"
                             "    layers[0] = dataclasses.replace(layers[0], name='x/../../pwned')\n"
                             "    return dataclasses.replace(d, layup=dataclasses.replace(lay, layers=tuple(layers)))\n"
                             % THREE), ["build", "bad.py"], r"layer name 'x/\.\./\.\./pwned' must match"),
    # 2.4 kerf
    "kerf-closes-rivet-hole": ({}, ["build", THREE, "--kerf", "2.5"],
                               r"kerf 2\.5 mm closes the rivet hole of body 'base' at \(33\.000, 8\.000\) \(diameter 2 mm\)"),
    "validate-kerf-closes-rivet-hole": ({}, ["validate", THREE, "--kerf", "2.5"], r"kerf 2\.5 mm closes the rivet hole"),
    "kerf-closes-alignment-holes": (toml(HEAD, PAIR), ["build", "bad.toml", "--kerf", "3.2"],
                                    r"kerf 3\.2 mm closes the alignment holes \(diameter 3\.175 mm\)"),
    "kerf-closes-body-hole": (toml(HEAD, A, "holes = [[[5, 5], [6, 5], [6, 15], [5, 15]]]\n", B, HINGE),
                              ["build", "bad.toml", "--kerf", "1.5"], r"kerf 1\.5 mm closes hole 0 of body 'a'"),
    "kerf-nan": ({}, ["build", THREE, "--kerf", "nan"], r"kerf nan mm must be zero or positive"),
    "kerf-negative": ({}, ["validate", THREE, "--kerf", "-1"], r"kerf -1 mm must be zero or positive"),
    # validate meeting an OSError
    "validate-oserror": ({"@mem.toml": "/proc/self/mem"}, ["validate", "mem.toml"],
                         r"mem\.toml: cannot read the design file \(Input/output error\)"),
    "build-oserror": ({"@mem.toml": "/proc/self/mem"}, ["build", "mem.toml"], r"mem\.toml: cannot read the design"),
    # output folders
    "out-is-a-file": ({"out": "a file"}, ["build", THREE, "--out", "out"], r"out: exists and is not a folder"),
    # preview errors are one line
    "preview-unknown-fold": ({}, ["preview", THREE, "--fold", "nope=90", "--out", "p"], r"no hinge named 'nope'"),
    "preview-bad-fold": ({}, ["preview", THREE, "--fold", "base-arm=abc", "--out", "p"],
                         r"--fold base-arm: angle 'abc' is not a number of degrees"),
    "preview-hinge-model": ({}, ["preview", THREE, "--hinge-model", "spring", "--out", "p"],
                            r"--hinge-model 'spring' is unknown"),
    "preview-bad-design": (toml(HEAD, "sheet = 5\n", PAIR), ["preview", "bad.toml"], r"\[sheet\] must be a table"),
    "study-gap-1e308": ({}, ["hinge-study", "--gap", "1e308", "--json"], r"--gap: 1e\+308 mm is outside \[1e-06, 10000\] mm"),
    "study-width-1e308": ({}, ["hinge-study", "--width", "1e308"], r"--width: 1e\+308 mm is outside"),
    "study-flex-thickness-1e-300": ({}, ["hinge-study", "--flex-thickness", "1e-300"], r"1e-300 mm is outside"),
    "study-max-strain-denormal": ({}, ["hinge-study", "--max-strain", "1e-320"], r"a strain between 1e-9 and 1"),
    "study-bad-layup-design": (toml(HEAD, "sheet = 5\n", PAIR), ["hinge-study", "--layup", "bad.toml"],
                               r"\[sheet\] must be a table"),
    "study-out-unwritable": ({}, ["hinge-study", "--gap", "1", "--out", "/proc/x"], r"^error: /proc/x: No such file"),
    "build-out-unwritable": ({}, ["build", THREE, "--out", "/proc/x"], r"^error: /proc/x: No such file"),
    "build-out-under-a-file": ({"f": "x"}, ["build", THREE, "--out", "f/out"], r"^error: f: (Not a directory|File exists)"),
    "study-foreign-out": ({"mine/thesis.txt": "precious"}, ["hinge-study", "--gap", "1,2", "--out", "mine"],
                          r"mine: exists and is not an earlier hinge study"),
    # usage errors click and typer raise themselves: one line too, naming the option and the text given
    "usage-kerf-not-a-number": ({}, ["build", THREE, "--kerf", "abc"],
                                r"^error: Invalid value for '--kerf': .* \(got 'abc'\) \(see 'laminate build -h'\)$"),
    "usage-frames-not-a-whole-number": ({}, ["preview", THREE, "--frames", "2.5"],
                                        r"Invalid value for '--frames': .* \(got '2\.5'\)"),
    "usage-snap-not-a-number": ({}, ["validate", CHAIN, "--snap", "1mm"], r"Invalid value for '--snap': .* \(got '1mm'\)"),
    "usage-unknown-option": ({}, ["build", THREE, "--kerff", "0.1"], r"No such option: --kerff"),
    "usage-unknown-group-option": ({}, ["--verbose", "build", THREE], r"No such option: --verbose .*\(see 'laminate -h'\)$"),
    "usage-missing-argument": ({}, ["build", "--kerf", "0.1"], r"Missing argument 'DESIGN'"),
    "usage-option-without-value": ({}, ["build", THREE, "--param"], r"Option '--param' requires an argument"),
    "usage-extra-argument": ({}, ["validate", THREE, THREE], r"Got unexpected extra argument\(s\) \(.*three-link\.toml\)"),
    "usage-unknown-command": ({}, ["biuld", THREE], r"No such command 'biuld'"),
    "param-empty-key": ({}, ["build", CHAIN, "--param", "=3"], r"--param '=3' must look like key=value"),
    # --snap is checked whatever the design's kind (it only acts on drawings)
    "snap-nan-toml": ({}, ["build", THREE, "--snap", "nan"], r"^error: --snap nan mm must be zero or positive$"),
    "snap-nan-python": ({}, ["build", CHAIN, "-p", "n=3", "--snap", "nan"], r"--snap nan mm must be zero or positive"),
    "snap-inf-validate": ({}, ["validate", THREE, "--snap", "inf"], r"--snap inf mm must be zero or positive"),
    "snap-negative-python": ({}, ["validate", CHAIN, "--snap", "-0.5"], r"--snap -0\.5 mm must be zero or positive"),
    "snap-negative-drawing": ({}, ["build", GRIPPER, "--snap", "-1"], r"--snap -1 mm must be zero or positive"),
    "snap-nan-drawing": ({}, ["validate", GRIPPER, "--snap", "nan"], r"--snap nan mm must be zero or positive"),
    "snap-1e308": ({}, ["build", THREE, "--snap", "1e308"], r"--snap 1e\+308 mm is beyond the 10000 mm a laser bed holds"),
    "snap-1e308-drawing": ({}, ["build", GRIPPER, "--snap", "1e308"], r"--snap 1e\+308 mm is beyond"),
    "import-snap-nan": ({}, ["import", THREE, "--out", "x.toml", "--snap", "nan"], r"--snap nan mm must be zero or positive"),
    "import-snap-negative-drawing": ({}, ["import", GRIPPER, "--out", "x.toml", "--snap", "-inf"],
                                     r"--snap -inf mm must be zero or positive"),
}

MIURA = str(ROOT / "designs/miura.py")
#: A three-layer layup whose flexible layer is a material of the design's own (``{}``: its table).
OWN = ('name = "bad"\n[materials.unobtainium]\n{}\n' + layers().replace('"polyester"', '"unobtainium"') + PAIR)
MJCF_MARK = "<?xml version='1.0'?>\n<!-- Design 'three-link' exported by `laminate export` (format mjcf). -->\n<mujoco/>\n"

#: Issue 20: one writer, one reader, bounded work, no silently wrong output.  File names
#: starting ``|`` are named pipes, ``%`` sparse files of the size given (see :func:`make`).
CASES_ISSUE_20: dict[str, tuple[dict[str, str], list[str], str]] = {
    # the one writer: never a user's file, a link, a pipe
    "study-out-with-only-users-hinge-study-csv": ({"lab/hinge-study.csv": "my,own\n1,2\n"},
                                                  ["hinge-study", "--gap", "1,2", "--out", "lab"],
                                                  r"lab: exists and is not an earlier hinge study .*hinge-study\.csv is not"),
    "study-out-with-a-study-table-but-no-plots": ({"lab/hinge-study.csv": "layup,kind,type\n"},
                                                  ["hinge-study", "--gap", "1,2", "--out", "lab"],
                                                  r"'range\.png' of a hinge study's plots is missing"),
    "export-mjcf-over-a-users-file-named-like-a-mesh": ({"robot.xml": MJCF_MARK, "robot.base.stl": "my own mesh"},
                                                        ["export", THREE, "-f", "mjcf", "--out", "robot.xml"],
                                                        r"robot\.base\.stl: exists and was not written by laminate export"),
    "export-mjcf-over-a-users-robot-xml": ({"robot.xml": "<mujoco/>"}, ["export", THREE, "-f", "mjcf", "--out", "robot.xml"],
                                           r"robot\.xml: exists and was not written by laminate export"),
    "export-fold-over-a-users-file": ({"mine.fold": "{}"}, ["export", THREE, "-f", "fold", "--out", "mine.fold"],
                                      r"mine\.fold: exists and was not written by laminate export"),
    "export-fold-out-is-a-symlink": ({"@x.fold": "target.txt", "target.txt": "precious"},
                                     ["export", THREE, "-f", "fold", "--out", "x.fold", "--force"],
                                     r"x\.fold: is a symbolic link, not a regular file"),
    "export-urdf-out-is-a-pipe": ({"|r.urdf": ""}, ["export", THREE, "-f", "urdf", "--out", "r.urdf", "--force"],
                                  r"r\.urdf: is a named pipe, not a regular file"),
    "export-mjcf-out-links-to-dev-null": ({"@r.xml": "/dev/null"}, ["export", THREE, "-f", "mjcf", "--out", "r.xml"],
                                          r"r\.xml: is a symbolic link"),
    "import-out-is-a-pipe": ({"|x.toml": ""}, ["import", GRIPPER, "--out", "x.toml", "--force"], r"x\.toml: is a named pipe"),
    "build-out-is-a-symlink-to-a-folder": ({"@out": "real", "real/keep.txt": "x"}, ["build", THREE, "--out", "out"],
                                           r"out: is a symbolic link; choose another --out"),
    "preview-out-foreign-folder": ({"mine/thesis.tex": "x"}, ["preview", THREE, "--out", "mine"],
                                   r"mine: exists and is not an earlier preview"),
    "build-out-holds-a-link-out": ({"out/manifest.json": '{"kind": "laminate build", "format_version": 2, "files": '
                                                         '["a"]}', "@out/a": "/etc/passwd"},
                                   ["build", THREE, "--out", "out"], r"'a' is a symbolic link"),
    # the one reader: regular files only, of a bounded size
    "design-is-a-pipe": ({"|f.toml": ""}, ["validate", "f.toml"],
                         r"f\.toml: cannot read the design file \(is a named pipe, not a regular file\)"),
    "design-is-dev-zero": ({"@z.toml": "/dev/zero"}, ["build", "z.toml"], r"z\.toml: .*is a device, not a regular file"),
    "python-design-is-a-pipe": ({"|d.py": ""}, ["validate", "d.py"], r"d\.py: cannot read the design: is a named pipe"),
    "dxf-is-a-pipe": ({"|d.dxf": ""}, ["validate", "d.dxf"], r"d\.dxf: cannot read the drawing \(is a named pipe"),
    "svg-is-dev-zero": ({"@z.svg": "/dev/zero"}, ["build", "z.svg"], r"z\.svg: cannot read the drawing \(is a device"),
    "fold-drawing-is-a-pipe": ({"|d.fold": ""}, ["import", "d.fold", "--out", "x.toml"], r"d\.fold: .*is a named pipe"),
    "layup-file-is-a-pipe": (toml('name = "bad"\nlayup = "l.toml"\n', PAIR) | {"|l.toml": ""}, ["build", "bad.toml"],
                             r"l\.toml: cannot read the layup file \(is a named pipe"),
    "sidecar-drawing-is-dev-zero": (toml('name = "bad"\nlayup = "paper"\ndrawing = "z.dxf"\n') | {"@z.dxf": "/dev/zero"},
                                    ["build", "bad.toml"], r"z\.dxf: cannot read the drawing \(is a device"),
    "study-layup-is-a-pipe": ({"|f.toml": ""}, ["hinge-study", "--layup", "f.toml"], r"f\.toml: .*is a named pipe"),
    "design-over-the-size-limit": ({"%big.toml": str(64 * 2**20 + 1)}, ["validate", "big.toml"],
                                   r"big\.toml: .*67108865 bytes is more than the limit of 64 MiB \(input_bytes\)"),
    "drawing-over-the-size-limit": ({"%big.dxf": str(65 * 2**20)}, ["validate", "big.dxf"],
                                    r"big\.dxf: .*more than the limit of 64 MiB \(input_bytes\)"),
    # work bounded before it starts
    "study-gap-19-million-variants": ({}, ["hinge-study", "--gap", "1:20:1e-6"],
                                      r"--gap '1:20:1e-6': 19000001 values, more than the limit of 2000000 "
                                      r"\(variants per study\)"),
    "study-grid-3-million-variants": ({}, ["hinge-study", "--gap", "0.5:4:0.001", "--width", "1:100:0.1"],
                                      r"the sweep has 3469491 variants, more than the limit of 2000000"),
    "validate-miura-60x60": ({}, ["validate", MIURA, "-p", "rows=60", "-p", "cols=60"],
                             r"design 'miura-60x60' closed loops of hinges: 3481 is more than the limit of 300 "
                             r"\(closed loops a fold is solved for\)"),
    "preview-miura-30x30": ({}, ["preview", MIURA, "-p", "rows=30", "-p", "cols=30", "--fold", "h-0-0-1=10"],
                            r"841 is more than the limit of 300"),
    "preview-unknown-fold-before-the-build": ({}, ["preview", MIURA, "-p", "rows=17", "-p", "cols=17", "--fold", "nope=10"],
                                              r"--fold: no hinge named 'nope' \(hinges: .*\(544 hinges\)\)"),
    "export-unknown-fold-before-the-build": ({}, ["export", THREE, "-f", "mjcf", "--fold", "nope=10", "--out", "r.xml"],
                                             r"--fold: no hinge named 'nope' \(hinges: base-arm, arm-tip\)"),
    "view-unknown-fold-before-the-build": ({}, ["view", THREE, "--fold", "nope=10", "--out", "v"], r"no hinge named 'nope'"),
    "param-5000-digits": ({}, ["build", CHAIN, "-p", "n=" + "9" * 5000],
                          r"--param n: a whole number of 5000 digits is more than the limit of 4300 digits"),
    "param-5000-brackets": ({}, ["build", CHAIN, "-p", "n=" + "[" * 5000 + "]" * 5000],
                            r"--param n: the value is nested too deep to read"),
    "param-array-of-a-5000-digit-number": ({}, ["validate", CHAIN, "-p", "n=[" + "9" * 5000 + "]"],
                                           r"--param n: Exceeds the limit \(4300 digits\)"),
    "toml-5000-digit-integer": (toml(HEAD, PAIR, "gap_mm = " + "9" * 5000 + "\n"), ["build", "bad.toml"],
                                r"bad\.toml: not valid TOML: Exceeds the limit \(4300 digits\)"),
    # no silently wrong output
    "mjcf-material-without-density": ({"bad.toml": OWN.format("modulus = 3.0")},
                                      ["export", "bad.toml", "-f", "mjcf", "--out", "r.xml"],
                                      r"material 'unobtainium' \(layer 'flex'\) has no density, which laminate export "
                                      r"-f mjcf needs; add density = \.\.\. to \[materials\.unobtainium\]"),
    "urdf-material-without-density": ({"bad.toml": OWN.format("modulus = 3.0")},
                                      ["export", "bad.toml", "-f", "urdf", "--out", "r.urdf"],
                                      r"'unobtainium' \(layer 'flex'\) has no density, which laminate export -f urdf"),
    "modulus-1e308": ({"bad.toml": OWN.format("modulus = 1e308")}, ["hinge-study", "--layup", "bad.toml", "--json"],
                      r"\[materials\.unobtainium\] modulus 1e\+308 GPa is more than the limit of 10000 GPa"),
    "density-1e308": ({"bad.toml": OWN.format("density = 1e308")}, ["build", "bad.toml"],
                      r"density 1e\+308 kg/m\^3 is more than the limit of 100000 kg/m\^3"),
    "colour-with-a-newline": ({"bad.toml": OWN.format('color = "#ffffff\\n"')}, ["build", "bad.toml"],
                              r"color must be '#rrggbb', got '#ffffff\\n'"),
    "label-control-character": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "a\\u0007b"\nx = 1\ny = 1\n'),
                                ["build", "bad.toml", "--format", "svg"],
                                r"notes\.labels\[0\]: text holds the control character U\+0007 at 1"),
    "label-noncharacter": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "\\uFFFE"\nx = 1\ny = 1\n'),
                           ["build", "bad.toml", "--format", "svg"], r"holds U\+FFFE at 0, which is no character"),
    "label-trailing-caret": (toml(HEAD, PAIR, '[[notes.labels]]\ntext = "a^"\nx = 1\ny = 1\n'), ["build", "bad.toml"],
                             r"notes\.labels\[0\]: text ends with a caret '\^', which DXF text cannot hold"),
    "python-material-colour-with-a-newline": (
        py("from laminate.layup import Material\nMaterial('m', color='#ffffff\\n')\n"), ["build", "bad.py"],
        r"bad\.py: material 'm': color must be '#rrggbb', got '#ffffff\\n'"),
    "python-material-modulus-inf": (py("from laminate.layup import Material\nMaterial('m', youngs_modulus=1e309)\n"),
                                    ["build", "bad.py"], r"material 'm': modulus must be a positive number, got inf"),
}
CASES.update(CASES_ISSUE_20)

#: Cases run as their own process: sys.exit in a design must not end the tool silently.
SUBPROCESS: dict[str, tuple[dict[str, str], list[str], str]] = {
    "py-sys-exit-at-import": (py("sys.exit(3)\n"), ["build", "bad.py"], r"bad\.py: importing it called sys\.exit\(3\)"),
    "py-sys-exit-in-design": (py("def design():\n    sys.exit('bye')\n"), ["validate", "bad.py"],
                              r"bad\.py: design\(\) called sys\.exit\('bye'\)"),
    "py-os-exit-free-keyboard": (py("def design():\n    raise KeyError('k')\n"), ["build", "bad.py"],
                                 r"design\(\) raised KeyError: 'k'"),
    # the console script registers only the command's area: its usage errors are one line all the same
    "usage-process-bad-float": ({}, ["build", THREE, "--kerf", "abc"], r"Invalid value for '--kerf': .* \(got 'abc'\)"),
    "usage-process-unknown-command": ({}, ["frobnicate"], r"^error: No such command 'frobnicate'\. \(see 'laminate -h'\)$"),
    "usage-process-unknown-option": ({}, ["hinge-study", "--gapp", "1"], r"No such option: --gapp"),
    "snap-process-nan": ({}, ["build", CHAIN, "--snap", "nan"], r"--snap nan mm must be zero or positive"),
}


def make(tmp: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        if name.startswith("@"):  # a symlink
            (tmp / name[1:]).parent.mkdir(parents=True, exist_ok=True)
            os.symlink(text, tmp / name[1:])
            continue
        if name.startswith("|"):  # a named pipe
            os.mkfifo(tmp / name[1:])
            continue
        if name.startswith("%"):  # a sparse file of the size given: large, yet nothing to write
            with open(tmp / name[1:], "wb") as fh:
                fh.truncate(int(text))
            continue
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if "\xff" in text:
            path.write_bytes(text.encode("latin-1"))
        else:
            path.write_text(text)


def tree(folder: Path) -> dict[str, bytes | None]:
    """Every entry under ``folder`` and its content (None for folders; a link's target, a pipe's
    kind, a regular file's sha256), links not followed."""
    import hashlib
    import stat

    out: dict[str, bytes | None] = {}
    for root, dirs, files in os.walk(folder):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder)] = None
        for f in files:
            p = os.path.join(root, f)
            if os.path.islink(p):
                out[os.path.relpath(p, folder)] = b"link " + os.readlink(p).encode()
            elif stat.S_ISFIFO(os.lstat(p).st_mode):
                out[os.path.relpath(p, folder)] = b"fifo"
            else:
                out[os.path.relpath(p, folder)] = hashlib.sha256(Path(p).read_bytes()).digest()
    return out


def check(code: int, stderr: str, stdout: str, pattern: str, before: dict, after: dict) -> None:
    assert code == 2, (code, stdout, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr + stdout
    assert lines[0].startswith("error: "), lines[0]
    assert re.search(pattern, lines[0]), lines[0]
    assert after == before, sorted(set(after) ^ set(before))


@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_input_is_one_line_exit_2_nothing_written(case, tmp_path, monkeypatch):
    files, args, pattern = CASES[case]
    make(tmp_path, files)
    monkeypatch.chdir(tmp_path)
    before = tree(tmp_path)
    r = CliRunner().invoke(app, args)
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    check(r.exit_code, r.stderr, r.stdout, pattern, before, tree(tmp_path))


@pytest.mark.parametrize("case", sorted(SUBPROCESS))
def test_hostile_python_design_in_its_own_process(case, tmp_path):
    files, args, pattern = SUBPROCESS[case]
    make(tmp_path, files)
    before = tree(tmp_path)
    r = subprocess.run([LAMINATE, *args], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    check(r.returncode, r.stderr, r.stdout, pattern, before, tree(tmp_path))


def test_campaign_size():
    """The campaign holds every case the issue lists (and stays held)."""
    assert len(CASES) + len(SUBPROCESS) >= 70


@pytest.mark.parametrize("design, reads_drawing", [(CHAIN, False), (THREE, False), (GRIPPER, True),
                                                    (str(ROOT / "designs/gripper.toml"), True)],
                         ids=["python", "toml", "drawing", "toml-naming-a-drawing"])
def test_valid_snap_on_a_design_without_a_drawing_warns_and_builds_the_same(design, reads_drawing, tmp_path,
                                                                            monkeypatch):
    """``--snap`` only joins a drawing's segment ends: for a design that reads no drawing
    a valid value is a one-line warning (the build goes on, unchanged), for a drawing none."""
    import json

    monkeypatch.chdir(tmp_path)
    given = CliRunner().invoke(app, ["build", design, "--snap", "0.01", "--out", "a"])
    default = CliRunner().invoke(app, ["build", design, "--out", "b"])
    assert given.exit_code == default.exit_code == 0, (given.output, default.output)
    extra = [ln for ln in given.stderr.splitlines() if ln not in default.stderr.splitlines()]
    assert "warning" not in default.stderr
    if reads_drawing:
        assert extra == [], extra
        return
    assert len(extra) == 1 and re.fullmatch(r"warning: --snap 0\.01 mm ignored: .* reads no drawing "
                                            r"\(--snap joins segment ends in \.dxf, \.svg and \.fold drawings\)",
                                            extra[0]), extra
    a, b = (json.loads((tmp_path / d / "manifest.json").read_text()) for d in "ab")
    assert a == b


# ------------------------------------------------------------------ numbers, under hypothesis

SLOTS = {
    "coordinate": lambda v: toml(HEAD, A.replace("[20, 20]", f"[{v}, 20]"), B),
    "gap": lambda v: toml(HEAD, PAIR, f"gap_mm = {v}\n"),
    "margin": lambda v: toml(HEAD, f"[sheet]\nmargin = {v}\n", PAIR),
    "alignment": lambda v: toml(HEAD, f"[sheet]\nalignment_hole_diameter = {v}\n", PAIR),
    "rivet": lambda v: toml(HEAD, f"[rivets]\nhead_diameter = {v}\n", PAIR),
    "thickness": lambda v: {"bad.toml": 'name = "bad"\n' + layers(thickness=str(v)) + PAIR},
    "label-y": lambda v: toml(HEAD, PAIR, f'[[notes.labels]]\ntext = "a"\nx = 1\ny = {v}\n'),
    "label-height": lambda v: toml(HEAD, PAIR, f'[[notes.labels]]\ntext = "a"\nx = 1\ny = 1\nheight = {v}\n'),
}


def _toml_float(v: float) -> str:
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(slot=st.sampled_from(sorted(SLOTS)),
       value=st.one_of(st.floats(min_value=1.0001e4, max_value=1.7e308), st.floats(max_value=-1.0001e4, min_value=-1.7e308),
                       st.sampled_from([math.nan, math.inf, -math.inf])))
def test_extreme_number_anywhere_is_one_line(tmp_path_factory, slot, value):
    tmp = tmp_path_factory.mktemp("n")
    make(tmp, SLOTS[slot](_toml_float(value)))
    before = tree(tmp)
    cwd = os.getcwd()
    os.chdir(tmp)
    try:
        r = CliRunner().invoke(app, ["build", "bad.toml"])
    finally:
        os.chdir(cwd)
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    check(r.exit_code, r.stderr, r.stdout, r"bad\.toml: ", before, tree(tmp))


@settings(max_examples=15, deadline=None)
@given(kerf=st.floats(min_value=2.0, max_value=1e300))
def test_kerf_at_least_the_smallest_hole_is_an_error_naming_it(kerf):
    import laminate

    with pytest.raises(laminate.DesignError, match=r"kerf .* closes (the rivet hole|the alignment holes)"):
        laminate.build(laminate.load_design(THREE), kerf=kerf)


# ------------------------------------------------------------------ full disk, path named


def test_full_disk_error_names_the_file(tmp_path, monkeypatch):
    """ENOSPC on write comes without a file name; the error still names the file."""
    import builtins

    import laminate.io.folder as folder

    real_open = builtins.open

    class Full:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    def full_open(path, mode="r", *a, **k):
        # The writer opens a descriptor it made with O_EXCL: its name is in /proc.
        name = os.readlink(f"/proc/self/fd/{path}") if isinstance(path, int) else str(path)
        fh = real_open(path, mode, *a, **k)
        return Full(fh) if "w" in mode and name.endswith(".dxf") else fh

    monkeypatch.setattr(folder, "open", full_open, raising=False)
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(app, ["build", THREE, "--out", "out"])
    assert r.exit_code == 2
    line = r.stderr.strip()
    assert re.fullmatch(r"error: \S*/layers/00-rigid-bottom\.dxf: No space left on device", line), line
    assert list(tmp_path.iterdir()) == []


def test_file_size_limit_error_names_the_file(tmp_path):
    """A real write failure in a real process (RLIMIT_FSIZE stands for a full disk)."""

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    r = subprocess.run([LAMINATE, "build", THREE, "--out", "out"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=60, preexec_fn=limit)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert re.fullmatch(r"error: \S+\.(dxf|png|json): File too large", line), line
    assert list(tmp_path.iterdir()) == []
