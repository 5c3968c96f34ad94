"""``spm preview`` (issue 4): the SPM flat pattern posed by the linkage, collisions, sweep."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon
from typer.testing import CliRunner

import laminate
from laminate.io.mesh import (
    body_shapes,
    collisions,
    default_min_volume,
    flat_solids,
    hinged_pairs,
    posed_solids,
    shape_collisions,
)
from laminate.layup import flexible_mid_plane
from spm_mechanism.cli import app
from spm_mechanism.cli.preview import link_motions
from spm_mechanism.kinematics.linkage import fold_angles, workspace_grid
from spm_mechanism.pattern import default_design, hinge_overfolds, sweep

from ..laminate.test_preview import _check_solid, _validate

runner = CliRunner()


@pytest.fixture(scope="module")
def spm():
    b = laminate.build(laminate.load_design(default_design()))
    return b, flat_solids(b)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2))
def test_links_share_their_hinge_lines_and_o(t1, t2):
    b = laminate.build(laminate.load_design(default_design()))
    mid = flexible_mid_plane(b.design.layup)
    m = link_motions(t1, t2, mid)
    o = np.array([0.0, 0.0, mid, 1.0])
    for t in m.values():
        assert t[:3, :3] @ t[:3, :3].T == pytest.approx(np.eye(3), abs=1e-9)
        assert t @ o == pytest.approx([0, 0, 0, 1], abs=1e-9)  # O goes to the chassis origin
    for h in b.hinges:
        # Points of the hinge line, in the flexible mid-plane, land in the same place for both links.
        (x0, y0), (x1, y1) = h.line.coords[0], h.line.coords[-1]
        for f in (0.0, 0.5, 1.0):
            p = np.array([x0 + f * (x1 - x0), y0 + f * (y1 - y0), mid, 1.0])
            assert m[h.bodies[0]] @ p == pytest.approx(m[h.bodies[1]] @ p, abs=1e-9)


def test_posed_solids_are_watertight_and_rigid(spm):
    b, flat = spm
    posed = posed_solids(flat, link_motions(0.3, -0.4, flexible_mid_plane(b.design.layup)))
    for p, f in zip(posed, flat):
        _check_solid(p)
        assert p.volume == pytest.approx(f.volume, rel=1e-9)
    assert sum(s.volume for s in flat) == pytest.approx(
        sum(lb.device.area * lb.layer.thickness for lb in b.layers), rel=1e-9)


def test_collision_check_finds_overlapping_links(spm):
    # Turn crank 2 (flat sector -90..0 deg) by 180 deg about the z axis through O: it lands
    # on the coupler's sector (90..180 deg); they share no hinge, so it is a collision.
    b, flat = spm
    turn = np.diag([-1.0, -1.0, 1.0, 1.0])
    posed = posed_solids(flat, {"crank2": turn})
    limit = default_min_volume(flat)
    pairs = hinged_pairs(b)
    found = {c.bodies: c for c in collisions(posed, pairs, limit, skip=pairs)}
    assert ("coupler", "crank2") in found
    turned = Polygon([(-x, -y) for x, y in b.design.body("crank2").outline.exterior.coords])
    overlap = b.design.body("coupler").outline.intersection(turned).area
    # Every layer of each meets the same layer of the other over the overlap of the outlines (less holes).
    assert 0.5 * overlap * b.design.layup.thickness < found[("coupler", "crank2")].volume
    assert found[("coupler", "crank2")].volume <= overlap * b.design.layup.thickness + 1e-6
    # The body-level check used by the sweep agrees.
    shapes = body_shapes(flat)
    moved = {k: (v.moved(turn) if k == "crank2" else v) for k, v in shapes.items()}
    fast = dict(shape_collisions(moved, pairs, limit, skip=pairs))
    assert fast[("coupler", "crank2")] == pytest.approx(found[("coupler", "crank2")].volume, rel=1e-6)


def test_hinges_past_their_range_are_reported(spm):
    b, _ = spm
    t1, t2 = workspace_grid(math.radians(89.0), 7)
    records = hinge_overfolds(b, t1, t2)
    folds = fold_angles(t1, t2)
    expected = sum(int(np.sum(np.abs(folds[f"{h.bodies[0]}-{h.bodies[1]}"]) > h.range_rad + 1e-9)) for h in b.hinges)
    assert len(records) == expected
    for r in records:
        assert abs(r["fold_deg"]) > r["range_deg"]
    assert hinge_overfolds(b, 0.0, 0.0) == []  # the design's workspace fits its hinges


def test_sweep_records_are_poses_of_the_grid(spm):
    b, flat = spm
    limit = math.radians(75.0)
    records = sweep(b, flat, limit, 3, default_min_volume(flat))
    grid = {(round(math.degrees(a), 6), round(math.degrees(c), 6)) for a, c in zip(*workspace_grid(limit, 3))}
    names = {x.name for x in b.design.bodies}
    hinged = {frozenset(p) for p in hinged_pairs(b)}
    for r in records:
        assert (r["theta1_deg"], r["theta2_deg"]) in grid
        assert set(r["bodies"]) <= names
        if "volume_mm3" in r:
            assert frozenset(r["bodies"]) not in hinged and r["volume_mm3"] > 0


def test_cli_writes_the_files_and_valid_glb(tmp_path):
    out = tmp_path / "spm"
    r = runner.invoke(app, ["preview", "20", "-15", "--out", str(out), "--sweep", "2"])
    assert r.exit_code == 0, r.output
    for stem in ("flat", "folded"):
        for ext in ("glb", "stl", "png"):
            assert (out / f"{stem}.{ext}").stat().st_size > 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["folded"]["theta_deg"] == [20.0, -15.0]
    assert manifest["sweep"]["n"] == 2 and "sweep:" in r.output
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    rc, reports = _validate([out / "flat.glb", out / "folded.glb"])
    assert rc == 0 and all(x["errors"] == 0 for x in reports), reports


@pytest.mark.parametrize(
    "args, message",
    [
        (["abc", "0"], "THETA1 'abc' is not a number of degrees"),
        (["0", "nan"], "THETA2 = nan is not a finite number"),
        (["0", "0", "--sweep", "1"], "--sweep 1: give 0 (off) or at least 2"),
        (["0", "0", "--min-volume", "-1"], "--min-volume -1 mm^3 must be zero or positive"),
        (["0", "0", "-p", "workspace_deg=95"], "workspace_deg = 95 must be in (0, 90)"),
    ],
)
def test_cli_bad_input(tmp_path, args, message):
    out = tmp_path / "spm"
    r = runner.invoke(app, ["preview", *args, "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert message in r.output and len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_spm_preview_manifest_names_the_tool_version_and_the_design_hash(tmp_path):
    import hashlib

    from spm_mechanism.cli import app
    from spm_mechanism.pattern import default_design

    r = CliRunner().invoke(app, ["preview", "20", "-15", "--out", str(tmp_path / "p")])
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "p" / "manifest.json").read_text())
    assert m["kind"] == "spm preview" and m["format_version"] == 2
    assert m["tool_version"] not in (None, "", "unknown")
    assert m["design_sha256"] == hashlib.sha256(open(default_design(), "rb").read()).hexdigest()
