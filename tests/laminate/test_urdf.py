"""URDF export of tree mechanisms, parsed back with yourdfpy: its forward kinematics are the preview's."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

import laminate
from laminate.fold.tree import fold_transforms, fold_tree
from laminate.io.mesh import flat_solids
from laminate.io.urdf import urdf_model, write_urdf

from .conftest import DESIGNS
from .test_mjcf import vertex_design

yourdfpy = pytest.importorskip("yourdfpy")


def shift(origin_mm) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = origin_mm
    return t


@pytest.mark.parametrize("design", ["three-link.toml", "hinge-coupon.toml", "chain.py"])
def test_urdf_forward_kinematics_match_the_fold(design, tmp_path):
    b = laminate.build(laminate.load_design(DESIGNS / design))
    model = urdf_model(b)
    path = write_urdf(model, tmp_path / "robot.urdf")
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    assert set(robot.link_map) == {body.name for body in b.design.bodies}
    assert set(robot.actuated_joint_names) == {h.name for h in b.hinges}
    tree = fold_tree(b)
    rng = np.random.default_rng(3)
    for _ in range(5):
        angles = {ax.name: float(rng.uniform(-1, 1) * ax.range_rad) for ax in tree.axes}
        robot.update_cfg(angles)
        want = fold_transforms(tree, angles, "pin")
        root = tree.root
        for body, t in want.items():
            got = robot.get_transform(body, root)  # link frame in the root link's (= flat) frame, metres
            got_mm = got.copy()
            got_mm[:3, 3] *= 1e3
            expected = t @ shift(model.link_origins[body])
            assert np.allclose(got_mm[:3, :3], expected[:3, :3], atol=1e-9)
            assert np.allclose(got_mm[:3, 3], expected[:3, 3], atol=1e-6)
    mass = sum(link.inertial.mass for link in robot.robot.links)
    want_mass = sum(s.volume * b.design.layup.layers[s.layer_index].material.density * 1e-6 for s in flat_solids(b))
    assert mass == pytest.approx(want_mass, rel=1e-9)


def test_urdf_refuses_a_loop():
    with pytest.raises(laminate.DesignError, match="URDF holds trees only: hinge c-d closes a loop"):
        urdf_model(laminate.build(vertex_design()))


def test_urdf_refuses_mounts(tmp_path):
    from laminate.cli import app

    out = tmp_path / "spm.urdf"
    r = CliRunner().invoke(app, ["export", str(DESIGNS / "spm.py"), "-f", "urdf", "--out", str(out)])
    assert r.exit_code == 2 and "mounts (servo1, servo2)" in r.output and "--format mjcf" in r.output
    assert list(tmp_path.iterdir()) == []


def test_cli_export_urdf(tmp_path):
    from laminate.cli import app

    out = tmp_path / "ros" / "three.urdf"
    r = CliRunner().invoke(app, ["export", str(DESIGNS / "three-link.toml"), "-f", "urdf", "--out", str(out)])
    assert r.exit_code == 0, r.output
    robot = yourdfpy.URDF.load(str(out), load_meshes=True)  # meshes resolve beside the file
    assert len(robot.scene.geometry) == 3
