"""3D previews (issue 4): solids per body and layer, GLB/STL, folded states, collisions, CLI."""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon
from typer.testing import CliRunner

import laminate
from laminate.cli import app
from laminate.fold.tree import fold_tree
from laminate.geometry import polygons
from laminate.io.mesh import (
    GLTF_SCALE,
    collisions,
    flat_solids,
    folded_solids,
    hinged_pairs,
    to_glb,
    to_stl,
)
from laminate.io.render import render_png
from laminate.tolerance import TOL

from .conftest import DESIGNS, ROOT, chain_mapping

TOOLS = ROOT / "tools"
VALIDATOR = TOOLS / "gltf_validate.mjs"


def _expected_volume(b: laminate.Build) -> float:
    return sum(lb.device.area * lb.layer.thickness for lb in b.layers)


def _check_solid(s) -> trimesh.Trimesh:
    mesh = s.trimesh()
    assert mesh.is_watertight, s.name
    assert mesh.is_winding_consistent, s.name
    assert mesh.volume > 0, s.name  # outward normals
    assert mesh.volume == pytest.approx(s.volume, rel=1e-9)
    return mesh


# --------------------------------------------------------------------------- flat solids


def test_flat_solids_are_watertight_and_add_up(builds):
    for b in builds.values():
        solids = flat_solids(b)
        bounds = b.design.layup.z_bounds()
        names = [s.name for s in solids]
        assert len(names) == len(set(names))
        for s in solids:
            mesh = _check_solid(s)
            share = b.body_device(s.body, s.layer_index)
            z0, z1 = bounds[s.layer_index]
            assert s.volume == pytest.approx(share.area * (z1 - z0), rel=1e-9)
            assert mesh.bounds[0][2] == pytest.approx(z0) and mesh.bounds[1][2] == pytest.approx(z1)
            assert s.color == b.layers[s.layer_index].layer.material.color
        # Every layer of every body is there: the total is the sum of area x thickness.
        assert sum(s.volume for s in solids) == pytest.approx(_expected_volume(b), rel=1e-9)


def test_every_hole_is_real(builds):
    # A prism over a polygon with k holes has genus k: each hole goes through.
    for b in builds.values():
        for s in flat_solids(b):
            share = b.body_device(s.body, s.layer_index)
            parts = polygons(share)
            assert s.manifold.genus() == sum(len(p.interiors) for p in parts) - (len(parts) - 1), s.name
    three = flat_solids(builds["three-link"])
    base = next(s for s in three if s.name == "base/rigid-top")
    assert base.manifold.genus() >= 3  # the square hole and two rivet holes at least


# --------------------------------------------------------------------------- export


def _glb_json(data: bytes) -> dict:
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data)
    chunk_len, chunk_type = struct.unpack_from("<II", data, 12)
    assert chunk_type == 0x4E4F534A  # "JSON"
    return json.loads(data[20:20 + chunk_len])


def test_glb_has_named_nodes_and_material_colours(builds):
    b = builds["three-link"]
    solids = flat_solids(b)
    doc = _glb_json(to_glb(solids))
    node_names = {n["name"] for n in doc["nodes"] if "mesh" in n}
    assert node_names == {s.name for s in solids}
    colours = {m["name"]: m["pbrMetallicRoughness"]["baseColorFactor"] for m in doc["materials"]}
    for s in solids:
        hexes = [round(c * 255) for c in colours[s.material][:3]]
        assert "#" + "".join(f"{c:02x}" for c in hexes) == s.color


def test_glb_and_stl_round_trip_volumes(builds):
    b = builds["chain-5"]
    solids = flat_solids(b)
    loaded = trimesh.load(io.BytesIO(to_glb(solids)), file_type="glb")
    by_name = {name: loaded.geometry[geom] for name, geom in
               ((n, loaded.graph[n][1]) for n in loaded.graph.nodes_geometry)}
    for s in solids:
        m = by_name[s.name]
        assert m.is_watertight
        assert m.volume / GLTF_SCALE**3 == pytest.approx(s.volume, rel=1e-5)  # float32 in the file
    stl = trimesh.load(io.BytesIO(to_stl(solids)), file_type="stl")
    assert stl.volume == pytest.approx(_expected_volume(b), rel=1e-5)


def test_repeated_panels_share_meshes_and_every_node_lies_where_its_solid_does():
    """Regression (issue 24, instancing): a tessellation's copies of a panel are one mesh in
    the GLB, and each node's mesh under its matrix is its own solid's, vertex by vertex."""
    b = laminate.build(laminate.load_design(DESIGNS / "miura.py", rows=4, cols=4))
    solids = flat_solids(b)
    for motions in (None, {s.body: np.array([[0.0, -1.0, 0.0, 5.0], [1.0, 0.0, 0.0, -3.0], [0.0, 0.0, 1.0, 2.0],
                                             [0.0, 0.0, 0.0, 1.0]]) for s in solids[::3]}):
        doc = _glb_json(to_glb(solids, motions))
        assert len([n for n in doc["nodes"] if "mesh" in n]) == len(solids)
        assert len(doc["meshes"]) < len(solids) / 2  # 16 panels: corners, edges and inner ones of two kinds
        loaded = trimesh.load(io.BytesIO(to_glb(solids, motions)), file_type="glb")
        for s in solids:
            transform, geom = loaded.graph[s.name]
            world = trimesh.transform_points(loaded.geometry[geom].vertices, transform) / GLTF_SCALE
            mesh = s.manifold.to_mesh64()
            want = np.asarray(mesh.vert_properties)[:, :3]
            if motions is not None and s.body in motions:
                want = trimesh.transform_points(want, motions[s.body])
            assert world.shape == want.shape
            assert np.abs(world - want).max() < 1e-4  # float32 metres in the file
            assert np.array_equal(loaded.geometry[geom].faces, np.asarray(mesh.tri_verts))


def _node() -> str | None:
    node = shutil.which("node")
    if node is None:
        if os.environ.get("CI"):
            pytest.fail("node is not installed but CI is set: the glTF validator test must run in CI")
        pytest.skip("node is not installed (the glTF validator needs it; CI runs this test)")
    if not (TOOLS / "node_modules" / "gltf-validator").is_dir():
        pytest.fail("the glTF validator is not installed: run `make test` (it runs `npm ci` in tools/)")
    return node


def _validate(paths: list[Path]) -> tuple[int, list[dict]]:
    proc = subprocess.run([_node(), str(VALIDATOR), *map(str, paths)], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    reports = [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]
    return proc.returncode, reports


def test_glb_files_pass_the_khronos_validator(builds, tmp_path):
    paths = []
    for name, b in builds.items():
        solids = flat_solids(b)
        (tmp_path / f"{name}-flat.glb").write_bytes(to_glb(solids))
        paths.append(tmp_path / f"{name}-flat.glb")
    b = builds["three-link"]
    (tmp_path / "folded.glb").write_bytes(to_glb(folded_solids(b, {"base-arm": 2.0, "arm-tip": -1.0})))
    paths.append(tmp_path / "folded.glb")
    rc, reports = _validate(paths)
    assert len(reports) == len(paths)
    for r in reports:
        assert r["errors"] == 0, r
    assert rc == 0


def test_validator_harness_reports_errors(builds, tmp_path):
    # The check above must be able to fail: a GLB whose JSON points past its buffer is an error.
    data = bytearray(to_glb(flat_solids(builds["three-link"])))
    doc = _glb_json(bytes(data))
    doc["accessors"][0]["count"] *= 1000
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    old_len = struct.unpack_from("<I", data, 12)[0]
    rest = bytes(data[20 + old_len:])
    broken = struct.pack("<4sII", b"glTF", 2, 20 + len(text) + len(rest)) + struct.pack("<II", len(text), 0x4E4F534A)
    bad = tmp_path / "broken.glb"
    bad.write_bytes(broken + text + rest)
    rc, reports = _validate([bad])
    assert rc == 1 and reports[0]["errors"] > 0


# --------------------------------------------------------------------------- folded states


def test_folded_solids_stay_watertight_and_keep_volume(builds):
    for name, b in builds.items():
        tree = fold_tree(b)
        # Up to 90 deg each way, alternating: tabs and zig-zags that cannot reach one another.
        angles = {ax.name: (-1) ** i * min(0.5 * math.pi, 0.9 * ax.range_rad) for i, ax in enumerate(tree.axes)}
        flat = flat_solids(b)
        folded = folded_solids(b, angles, solids=flat)
        assert [s.name for s in folded] == [s.name for s in flat]
        bounds = b.design.layup.z_bounds()
        for f, s in zip(folded, flat):
            _check_solid(f)
            if f.role != "flexible":
                assert f.volume == pytest.approx(s.volume, rel=1e-9), f.name
                continue
            # Bending keeps the mid-plane's length; a layer w above it shrinks by (1 - w phi / L)
            # along the arc (the bending strain), so its volume changes by that much in the strip.
            z0, z1 = bounds[f.layer_index]
            w = 0.5 * (z0 + z1) - tree.mid_plane
            share = b.body_device(f.body, f.layer_index)
            change = slack = 0.0
            for ax in tree.axes:
                if f.body in (ax.parent, ax.child):
                    phi = angles[ax.name]
                    bent = share.intersection(_half_strip(ax, f.body == ax.parent)).area * (z1 - z0)
                    change += bent * (-w * phi / ax.gap)
                    # Facets sag at most TOL.chord inside the arc of radius gap / phi.
                    slack += bent * 2 * TOL.chord * abs(phi) / ax.gap
            assert f.volume == pytest.approx(s.volume + change, abs=slack + 1e-9), f.name
        assert not collisions(folded, hinged_pairs(b)), name


def _half_strip(ax, parent_side: bool) -> Polygon:
    """The half of a hinge's gap on one side of the hinge line, in the plane."""
    o, n, d = np.asarray(ax.origin[:2]), np.asarray(ax.normal[:2]), np.asarray(ax.direction[:2])
    s0, s1 = (-0.5 * ax.gap, 0.0) if parent_side else (0.0, 0.5 * ax.gap)
    return Polygon([tuple(o + s * n + t * d) for s, t in ((s0, 0), (s1, 0), (s1, ax.length), (s0, ax.length))])


def test_collisions_by_body_pair(builds):
    b = builds["three-link"]
    # A zig-zag stacks the three links: nothing collides, faces just touch.
    assert collisions(folded_solids(b, {"base-arm": math.pi, "arm-tip": -math.pi}), hinged_pairs(b)) == ()
    # Folding both hinges the same way drives the tip into the base.
    found = collisions(folded_solids(b, {"base-arm": math.pi, "arm-tip": math.pi}), hinged_pairs(b))
    assert [c.bodies for c in found] == [("base", "tip")]
    tip_area = b.design.body("tip").outline.area
    assert 0.1 * tip_area < found[0].volume < tip_area * b.design.layup.thickness
    assert ("rigid-top", "rigid-top") in found[0].layers
    # An ideal pin ignores the flexure's length: at 180 deg the rigid layers pass through each other.
    pin = collisions(folded_solids(b, {"base-arm": math.pi}, model="pin"), hinged_pairs(b))
    assert ("base", "arm") in [c.bodies for c in pin]


def test_hinged_flexible_halves_are_not_a_collision(builds):
    # A rigid pose of two hinged bodies (pin model) overlaps their flexible halves near the
    # hinge; that is the sheet bending, and only non-hinged pairs would count it.
    b = builds["three-link"]
    folded = folded_solids(b, {"base-arm": 0.5}, model="pin")
    assert collisions(folded, hinged_pairs(b)) == ()
    assert [c.bodies for c in collisions(folded, ())] == [("base", "arm")]


@settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(12.0, 30.0), min_size=2, max_size=3), st.floats(12.0, 25.0),
       st.floats(-1.0, 1.0), st.floats(-math.pi, math.pi))
def test_generated_chains_fold_cleanly(lengths, width, frac, angle):
    d = laminate.design_from_mapping(chain_mapping(lengths, [width] * len(lengths), angle=angle, rivets=False))
    b = laminate.build(d)
    tree = fold_tree(b)
    angles = {tree.axes[0].name: frac * math.pi}
    folded = folded_solids(b, angles)
    for s in folded:
        _check_solid(s)
    # Layers off the mid-plane stretch or shrink in the bend (see above); the total stays close.
    assert sum(s.volume for s in folded) == pytest.approx(_expected_volume(b), rel=2e-2)
    assert collisions(folded, hinged_pairs(b)) == ()
    # Folding back returns the flat state.
    back = folded_solids(b, {tree.axes[0].name: 0.0})
    for s, f in zip(back, flat_solids(b)):
        assert s.trimesh().bounds == pytest.approx(f.trimesh().bounds, abs=10 * TOL.merge)


def test_render_png_draws_something(builds):
    from PIL import Image

    png = render_png(folded_solids(builds["three-link"], {"base-arm": 1.2}), title="t", dpi=50)
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    assert img.shape[0] > 100 and img.shape[1] > 100
    # Material colours appear (the fiberglass green), not just a white canvas.
    green = np.array([0xb8, 0xc7, 0x7a], dtype=float)
    close = np.linalg.norm(img / 255.0 - green / 255.0 * 0.9, axis=2) < 0.15
    assert close.mean() > 0.01


def test_preview_labels_keep_to_their_band_and_apart(builds):
    """Issue 21: matplotlib's 3D axes ran axis labels into tick labels (``15 y mm``,
    ``x mm60``). The picture's labels (axis triad, box size, scale bar) sit in a band below
    the part that no part pixel enters, as three groups of ink with blank columns between."""
    from PIL import Image

    for angles in ({"base-arm": 1.2}, {"base-arm": 3.1, "arm-tip": -3.1}):
        png = render_png(folded_solids(builds["three-link"], angles), title="t", crop=False)
        img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
        h, w, _ = img.shape
        colour = (img.max(axis=2) - img.min(axis=2)) > 30  # shaded material: the part's pixels
        ink = img.max(axis=2) < 200  # the labels' dark grey (and the part's outlines)
        band = h - 70  # the label band's top at 120 dpi (render_png's bottom margin)
        assert colour[:band].mean() > 0.01 and not colour[band:].any()
        cols = ink[band:].any(axis=0)
        edges = np.flatnonzero(np.diff(np.r_[0, cols.astype(int), 0]))
        runs = list(zip(edges[::2], edges[1::2]))
        groups = [runs[0]]  # ink runs closer than 12 px are one label
        for a, b in runs[1:]:
            groups = groups[:-1] + [(groups[-1][0], b)] if a - groups[-1][1] < 12 else groups + [(a, b)]
        assert len(groups) == 3, groups
        assert groups[0][1] < 0.15 * w and groups[2][0] > 0.7 * w  # triad at the left, scale bar at the right


# --------------------------------------------------------------------------- CLI

runner = CliRunner()


def test_cli_preview_writes_flat_and_folded(tmp_path):
    out = tmp_path / "pv"
    r = runner.invoke(app, ["preview", str(DESIGNS / "three-link.toml"), "--out", str(out),
                            "--fold", "base-arm=180", "--fold", "arm-tip=180"])
    assert r.exit_code == 0, r.output
    for stem in ("flat", "folded"):
        for ext in ("glb", "stl", "png"):
            assert (out / f"{stem}.{ext}").stat().st_size > 0
    assert "bodies base and tip collide" in r.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert [c["bodies"] for c in manifest["folded"]["collisions"]] == [["base", "tip"]]
    assert manifest["flat"]["volume_mm3"] == pytest.approx(
        _expected_volume(laminate.build(laminate.load_design(DESIGNS / "three-link.toml"))), rel=1e-6)
    # Running again replaces the earlier preview.
    r = runner.invoke(app, ["preview", str(DESIGNS / "chain.py"), "-p", "n=3", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["flat.glb", "flat.png", "flat.stl", "manifest.json"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--fold", "base-tip=10"], "no hinge named 'base-tip' (hinges: base-arm, arm-tip)"),
        (["--fold", "base-arm=270"], "base-arm=270: beyond the hinge's range of +-180 deg"),
        (["--fold", "base-arm=ten"], "angle 'ten' is not a number of degrees"),
        (["--fold", "base-arm"], "must look like HINGE=DEG"),
        (["--fold", "base-arm=10", "--fold", "base-arm=20"], "base-arm is given twice (10 and 20 deg)"),
        (["--fold", "base-arm=10", "--root", "hand"], "root body 'hand' is not in the design"),
        (["--hinge-model", "spring"], "--hinge-model 'spring' is unknown"),
    ],
)
def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "pv"
    r = runner.invoke(app, ["preview", str(DESIGNS / "three-link.toml"), "--out", str(out), *args])
    assert r.exit_code == 2
    assert message in r.output
    assert len(r.output.strip().splitlines()) == 1 and "Traceback" not in r.output
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_cli_folds_a_loop_of_hinges(tmp_path):
    sq = lambda x, y: [[x, y], [x + 20, y], [x + 20, y + 20], [x, y + 20]]  # noqa: E731
    text = ['name = "loop"', 'layup = "paper"']
    for n, x, y in (("a", 0, 0), ("b", 20, 0), ("c", 20, 20), ("d", 0, 20)):
        text += ["[[bodies]]", f'name = "{n}"', f"outline = {sq(x, y)}"]
    for p in (("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")):
        text += ["[[hinges]]", f'bodies = ["{p[0]}", "{p[1]}"]']
    path = tmp_path / "loop.toml"
    path.write_text("\n".join(text) + "\n")
    # Four panels round one vertex: one degree of freedom; driving a-b folds the line through it.
    r = runner.invoke(app, ["preview", str(path), "--out", str(tmp_path / "pv"), "--fold", "a-b=30"])
    assert r.exit_code == 0, r.output
    folded = json.loads((tmp_path / "pv" / "manifest.json").read_text())["folded"]
    assert folded["dof"] == 1 and folded["residual_mm"] < 1e-3 and folded["hinge_model"] == "pin"
    assert folded["hinges"]["c-d"]["angle_deg"] == pytest.approx(30.0, abs=1e-6)
    # Two drivers over-constrain it: one line, exit 2, nothing written.
    r = runner.invoke(app, ["preview", str(path), "--out", str(tmp_path / "pv2"), "--fold", "a-b=30", "--fold", "b-c=10"])
    assert r.exit_code == 2 and "over-constrains" in r.output and not (tmp_path / "pv2").exists()
    assert len(r.output.strip().splitlines()) == 1


def test_castellated_hinge_bends_only_its_free_flexure():
    # Rigid tabs interleave across a castellated hinge: only the central flexure is free
    # to bend, so the fold uses flex_length; at the hinge's range nothing collides.
    mapping = chain_mapping([30, 30], [24, 24], rivets=False)
    mapping["hinges"] = [{"bodies": ["b0", "b1"], "type": "castellated", "flex_length_mm": 1.0,
                          "pitch_mm": 4.0, "range_deg": 100}]
    b = laminate.build(laminate.design_from_mapping(mapping))
    ax = fold_tree(b).axis("b0-b1")
    assert ax.gap == pytest.approx(1.0) and b.hinges[0].gap > ax.gap
    for phi in (ax.range_rad, -ax.range_rad):
        folded = folded_solids(b, {"b0-b1": phi})
        for s in folded:
            _check_solid(s)
        assert collisions(folded, hinged_pairs(b)) == ()


@given(st.lists(st.tuples(st.integers(0, 5), st.sampled_from(["rigid", "flexible"]),
                          st.tuples(*[st.floats(0, 12, allow_nan=False)] * 3),
                          st.tuples(*[st.floats(0.5, 6, allow_nan=False)] * 3)), min_size=1, max_size=14),
       st.lists(st.tuples(st.integers(0, 5), st.integers(0, 5)), max_size=4))
@settings(max_examples=40, deadline=None)
def test_collisions_find_every_pair_a_check_of_all_pairs_finds(cubes, hinged):
    """collisions() asks only the bodies whose boxes meet (a tree over their plans):
    it finds what comparing every pair of bodies and layers finds, in the same order."""
    import manifold3d

    from laminate.io.mesh import Solid, default_min_volume

    solids = [Solid(f"b{k}", f"{role}-{n}", n, role, "m", "#808080", size[2],
                    manifold3d.Manifold.cube(size).translate(at))
              for n, (k, role, at, size) in enumerate(cubes)]
    hinged = [(f"b{a}", f"b{b}") for a, b in hinged if a != b]
    limit = default_min_volume(solids)
    names = list(dict.fromkeys(s.body for s in solids))
    pairs = {frozenset(p) for p in hinged}
    want = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            total, where = 0.0, []
            for sa in (s for s in solids if s.body == a):
                for sb in (s for s in solids if s.body == b):
                    if frozenset((a, b)) in pairs and sa.role == sb.role == "flexible":
                        continue
                    v = float((sa.manifold ^ sb.manifold).volume())
                    if v > limit:
                        total, where = total + v, [*where, (sa.layer, sb.layer)]
            if where:
                want.append(((a, b), pytest.approx(total), tuple(where)))
    got = [(c.bodies, c.volume, c.layers) for c in collisions(solids, hinged)]
    assert got == want
