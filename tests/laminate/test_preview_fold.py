"""What ``laminate preview`` writes for a fold (issue 11 section 2): manifest states, animation,
collisions in red, --strict, the hinge models, the cropped flat PNG."""

from __future__ import annotations

import io
import json
import math
import struct

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import laminate
from laminate.cli import app
from laminate.fold.tree import axis_height
from laminate.layup import flexible_mid_plane

from .conftest import DESIGNS
from .test_preview import _validate

runner = CliRunner()
THREE = str(DESIGNS / "three-link.toml")
SPM = str(DESIGNS / "spm.py")


def _preview(tmp_path, design, *args, name="pv"):
    out = tmp_path / name
    r = runner.invoke(app, ["preview", design, "--out", str(out), *args])
    return r, out


def _manifest(out) -> dict:
    return json.loads((out / "manifest.json").read_text())


def _matrix(state: dict, body: str) -> np.ndarray:
    return np.asarray(state["bodies"][body]["matrix"], dtype=float)


def _moved(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ t[:3, :3].T + t[:3, 3]


def _red_fraction(png: bytes) -> float:
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    red = (img[:, :, 0] > 100) & (img[:, :, 1] < 40) & (img[:, :, 2] < 40)
    return float(red.mean())


def _hinge_line_gap(b: laminate.Build, state: dict) -> float:
    mid = flexible_mid_plane(b.design.layup)
    worst = 0.0
    for h in b.hinges:
        pts = np.array([[x, y, mid] for x, y in h.line.coords])
        a, c = (_moved(_matrix(state, n), pts) for n in h.bodies)
        worst = max(worst, float(np.max(np.linalg.norm(a - c, axis=1))))
    return worst


def test_manifest_states_carry_every_body_matrix_and_hinge_angle(tmp_path):
    r, out = _preview(tmp_path, THREE, "--fold", "base-arm=90", "--fold", "arm-tip=-45", "--hinge-model", "pin")
    assert r.exit_code == 0, r.output
    m = _manifest(out)
    assert m["format_version"] >= 2 and m["dof"] == 2
    flat, folded = m["flat"], m["folded"]
    for body in ("base", "arm", "tip"):
        assert _matrix(flat, body) == pytest.approx(np.eye(4))
        t = _matrix(folded, body)
        assert t[:3, :3].T @ t[:3, :3] == pytest.approx(np.eye(3), abs=1e-8)
        assert np.linalg.det(t[:3, :3]) == pytest.approx(1.0)
        assert t[3] == pytest.approx([0, 0, 0, 1])
    assert folded["hinges"]["base-arm"] == {"angle_deg": pytest.approx(90.0), "bodies": ["base", "arm"]}
    assert folded["hinges"]["arm-tip"]["angle_deg"] == pytest.approx(-45.0)
    assert flat["hinges"]["arm-tip"]["angle_deg"] == 0.0
    assert folded["residual_mm"] == 0.0 and folded["dof"] == 2
    # The pin model keeps each hinge line where both of its bodies put it.
    b = laminate.build(laminate.load_design(THREE))
    assert _hinge_line_gap(b, folded) < 1e-6
    # A point of the arm 20 mm past the hinge goes up (a positive fold lifts the child).
    tip = _moved(_matrix(folded, "arm"), np.array([[60.0, 15.0, 0.0]]))[0]
    assert tip[2] > 15.0


def test_arc_model_lifts_the_axis_and_pin_does_not():
    from laminate.fold.solve import solve_fold

    b = laminate.build(laminate.load_design(THREE))
    gap = b.hinges[0].gap
    mats = {m: np.asarray(solve_fold(b, {"base-arm": math.pi / 2}, model=m).poses["arm"]) for m in ("arc", "pin")}
    assert mats["arc"][:3, :3] == pytest.approx(mats["pin"][:3, :3])
    # The arc turns about a line axis_height(gap, 90 deg) above the pin's: the arm sits that far
    # rotated by 90 deg off the pin's position, |shift| = sqrt(2) * height.
    shift = np.linalg.norm(mats["arc"][:3, 3] - mats["pin"][:3, 3])
    assert shift == pytest.approx(math.sqrt(2) * axis_height(gap, math.pi / 2), rel=1e-6)


def test_spm_preview_through_its_servo_mounts_matches_the_kinematics(tmp_path):
    from spm_mechanism.cli.preview import link_motions

    b = laminate.build(laminate.load_design(DESIGNS / "spm.py"))
    mid = flexible_mid_plane(b.design.layup)
    r, out = _preview(tmp_path, SPM, "--fold", "servo1=25", "--fold", "servo2=-40")
    assert r.exit_code == 0, r.output
    folded = _manifest(out)["folded"]
    assert folded["hinge_model"] == "pin" and folded["dof"] == 2 and folded["root"] is None
    assert folded["mounts"]["servo1"] == {"angle_deg": pytest.approx(25.0), "body": "crank1"}
    ref = link_motions(math.radians(25), math.radians(-40), mid)
    for body in b.design.bodies:
        pts = np.array([[x, y, z] for x, y in body.outline.exterior.coords for z in (0.0, b.design.layup.thickness)])
        gap = np.linalg.norm(_moved(_matrix(folded, body.name), pts) - _moved(ref[body.name], pts), axis=1)
        assert gap.max() < 0.01, body.name


@pytest.mark.parametrize(
    "args, message",
    [
        (["--fold", "servo1=10"], "under-constrains the mechanism (2 degrees of freedom"),
        (["--fold", "servo1=10", "--fold", "servo2=10", "--hinge-model", "arc"], "residual"),
        (["--fold", "servo1=10", "--fold", "servo2=5", "--fold", "coupler-plate=80"], "over-constrains"),
        (["--fold", "servo1=10", "--root", "plate"], "held by its mounts"),
    ],
)
def test_spm_bad_driver_sets_exit_2_in_one_line(tmp_path, args, message):
    r, out = _preview(tmp_path, SPM, *args)
    assert r.exit_code == 2, r.output
    assert message in r.output and len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def _accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    data = np.frombuffer(binary, dtype="<f4", count=acc["count"] * width, offset=start)
    return data.reshape(acc["count"], width)


def test_animate_writes_a_gltf_animation_the_validator_accepts(tmp_path):
    r, out = _preview(tmp_path, SPM, "--fold", "servo1=30", "--fold", "servo2=-20", "--animate",
                      "--frames", "30", "--seconds", "1.5")
    assert r.exit_code == 0, r.output
    data = (out / "folded.glb").read_bytes()
    (json_len,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20:20 + json_len])
    binary = data[20 + json_len + 8:]
    (anim,) = doc["animations"]
    nodes = {n["name"]: i for i, n in enumerate(doc["nodes"])}
    folded = _manifest(out)["folded"]
    for body in ("crank1", "coupler", "plate", "crank2"):
        paths = {c["target"]["path"]: anim["samplers"][c["sampler"]] for c in anim["channels"]
                 if c["target"]["node"] == nodes[body]}
        assert set(paths) == {"translation", "rotation"}
        times = _accessor(doc, binary, paths["translation"]["input"])[:, 0]
        assert len(times) == 30 and times[0] == 0.0 and times[-1] == pytest.approx(1.5)
        assert np.all(np.diff(times) > 0)
        # The last keyframe is the manifest's pose (glTF in metres).
        last = _accessor(doc, binary, paths["translation"]["output"])[-1]
        assert last == pytest.approx(_matrix(folded, body)[:3, 3] * 1e-3, abs=1e-7)
        quats = _accessor(doc, binary, paths["rotation"]["output"])
        assert np.linalg.norm(quats, axis=1) == pytest.approx(np.ones(30), abs=1e-6)
    rc, reports = _validate([out / "folded.glb"])
    assert rc == 0 and reports[0]["errors"] == 0, reports


def test_animate_needs_a_fold_and_enough_frames(tmp_path):
    r, out = _preview(tmp_path, THREE, "--animate")
    assert r.exit_code == 2 and "--animate needs a pose" in r.output and not out.exists()
    r, out = _preview(tmp_path, THREE, "--fold", "base-arm=10", "--animate", "--frames", "5")
    assert r.exit_code == 2 and "--frames 5" in r.output and not out.exists()


def test_collisions_are_red_listed_and_strict_exits_3(tmp_path):
    r, out = _preview(tmp_path, THREE, "--fold", "base-arm=180", "--fold", "arm-tip=180", "--strict")
    assert r.exit_code == 3, r.output
    assert "bodies base and tip collide" in r.output
    assert [c["bodies"] for c in _manifest(out)["folded"]["collisions"]] == [["base", "tip"]]
    assert _red_fraction((out / "folded.png").read_bytes()) > 0.01
    assert _red_fraction((out / "flat.png").read_bytes()) == 0.0
    r, out = _preview(tmp_path, THREE, "--fold", "base-arm=90", "--strict", name="clear")
    assert r.exit_code == 0, r.output
    assert _manifest(out)["folded"]["collisions"] == []
    assert _red_fraction((out / "folded.png").read_bytes()) == 0.0


def test_flat_png_is_cropped_to_the_part(tmp_path):
    r, out = _preview(tmp_path, THREE)
    assert r.exit_code == 0, r.output
    img = np.asarray(Image.open(out / "flat.png").convert("RGB"), dtype=int)
    ink = np.any(img < 250, axis=2)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    h, w = ink.shape
    assert rows[0] <= 13 and h - 1 - rows[-1] <= 13 and cols[0] <= 13 and w - 1 - cols[-1] <= 13
    # Cropping cuts blank margin only: the uncropped canvas (8 x 6 in at 120 dpi) holds as much ink.
    from laminate.io.mesh import flat_solids
    from laminate.io.render import render_png

    b = laminate.build(laminate.load_design(THREE))
    whole = np.asarray(Image.open(io.BytesIO(render_png(flat_solids(b), title="three-link: flat", crop=False)))
                       .convert("RGB"), dtype=int)
    assert whole.shape[:2] == (720, 960) and (h, w) < whole.shape[:2]
    assert ink.sum() == pytest.approx(np.any(whole < 250, axis=2).sum(), rel=0.01)


def test_flat_preview_fills_its_picture(tmp_path):
    # Issue 21: the flat preview was a 670 x 295 strip (a sheet seen edge-on from 28 degrees,
    # in a corner of matplotlib's 3D axes) under a floating "1.95 mm thick".
    r, out = _preview(tmp_path, THREE)
    assert r.exit_code == 0, r.output
    w, h = Image.open(out / "flat.png").size
    assert w >= 900 and h >= 0.6 * w


def test_validate_prints_the_degrees_of_freedom():
    r = runner.invoke(app, ["validate", SPM])
    assert r.exit_code == 0, r.output
    assert "mechanism: 2 degrees of freedom (3 hinges, mounts servo1, servo2, 1 closed loop)" in r.output
    r = runner.invoke(app, ["validate", THREE])
    assert "mechanism: 2 degrees of freedom (2 hinges, 0 closed loops)" in r.output


def test_named_hinges_key_the_fold_and_the_manifest(tmp_path):
    text = (DESIGNS / "three-link.toml").read_text().replace(
        'bodies = ["base", "arm"]', 'bodies = ["base", "arm"]\nname = "shoulder"')
    path = tmp_path / "named.toml"
    path.write_text(text)
    r, out = _preview(tmp_path, str(path), "--fold", "shoulder=30")
    assert r.exit_code == 0, r.output
    hinges = _manifest(out)["folded"]["hinges"]
    assert hinges["shoulder"] == {"angle_deg": pytest.approx(30.0), "bodies": ["base", "arm"]}
    assert set(hinges) == {"shoulder", "arm-tip"}
    r, _ = _preview(tmp_path, str(path), "--fold", "base-arm=30", name="old")
    assert r.exit_code == 2 and "no hinge named 'base-arm' (hinges: shoulder, arm-tip)" in r.output
