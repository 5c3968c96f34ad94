"""MuJoCo export: every design loads in MuJoCo, and its kinematics are the preview's."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import laminate
from laminate.fold.tree import fold_transforms, fold_tree, turn_about
from laminate.io.mesh import flat_solids
from laminate.io.mjcf import design_model, hinge_angles, hinge_stiffness, mjcf_model, write_mjcf
from laminate.layup import flexible_mid_plane

from .conftest import DESIGNS

mujoco = pytest.importorskip("mujoco")

runner = CliRunner()


def load(model, tmp_path, name="model.xml"):
    path = write_mjcf(model, tmp_path / name)
    return mujoco.MjModel.from_xml_path(str(path))


def set_angles(m, data, angles):
    for name, value in angles.items():
        try:
            data.qpos[m.joint(name).qposadr[0]] = value
        except KeyError:
            pass  # a closing hinge: no joint


def body_error_mm(m, data, motions) -> float:
    """Largest gap (mm) between MuJoCo's body frames and 4x4 motions (mm), over the flat pattern's
    corners at +-50 mm (so rotation errors count as distances)."""
    corners = np.array([[x, y, z] for x in (-50, 50) for y in (-50, 50) for z in (0, 5)], dtype=float)
    worst = 0.0
    for name, t in motions.items():
        b = m.body(name).id
        ours = corners @ data.xmat[b].reshape(3, 3).T + data.xpos[b] * 1e3
        want = corners @ np.asarray(t)[:3, :3].T + np.asarray(t)[:3, 3]
        worst = max(worst, float(np.max(np.linalg.norm(ours - want, axis=1))))
    return worst


def closure_error_mm(m, data) -> float:
    """Largest distance between the two sites of every connect equality, mm."""
    worst = 0.0
    for i in range(m.neq):
        a, b = m.eq_obj1id[i], m.eq_obj2id[i]
        worst = max(worst, float(np.linalg.norm(data.site_xpos[a] - data.site_xpos[b])) * 1e3)
    return worst


def shipped_tree_builds():
    out = {p.stem: laminate.build(laminate.load_design(p)) for p in sorted(DESIGNS.glob("*.toml"))}
    out["chain"] = laminate.build(laminate.load_design(DESIGNS / "chain.py"))
    out["spm"] = laminate.build(laminate.load_design(DESIGNS / "spm.py"))
    return out


@pytest.fixture(scope="module")
def shipped():
    return shipped_tree_builds()


def vertex_design() -> laminate.Design:
    """Four squares round a vertex at (20, 20): a loop of four hinges."""
    sq = {"a": (0, 0), "b": (20, 0), "c": (20, 20), "d": (0, 20)}
    bodies = [{"name": n, "outline": [[x, y], [x + 20, y], [x + 20, y + 20], [x, y + 20]]} for n, (x, y) in sq.items()]
    hinges = [{"bodies": list(p)} for p in (("a", "b"), ("b", "c"), ("c", "d"), ("d", "a"))]
    return laminate.design_from_mapping({"name": "vertex", "layup": "paper", "bodies": bodies, "hinges": hinges})


def generic_vertex_design() -> laminate.Design:
    """A degree-4 vertex off the square's centre: four unequal sectors, one loop, one degree of freedom."""
    v, p0, p1, p2, p3 = (22, 18), (22, 0), (40, 21), (17, 40), (0, 16)
    bodies = {"a": [(0, 0), p0, v, p3], "b": [p0, (40, 0), p1, v], "c": [v, p1, (40, 40), p2],
              "d": [p3, v, p2, (0, 40)]}
    return laminate.design_from_mapping({
        "name": "vertex4", "layup": "paper",
        "bodies": [{"name": n, "outline": [list(p) for p in pts]} for n, pts in bodies.items()],
        "hinges": [{"bodies": list(p)} for p in (("a", "b"), ("b", "c"), ("c", "d"), ("d", "a"))]})


def solver_qpos(state) -> dict[str, float]:
    """Joint positions of a fold solver state: every hinge angle and mount angle."""
    return {**state.angles, **state.mounts}


def test_every_shipped_design_loads_flat_at_qpos_zero(shipped, tmp_path):
    for name, b in shipped.items():
        m = load(design_model(b), tmp_path, f"{name}.xml")
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        assert m.nbody - 1 == len(b.design.bodies), name
        assert {m.body(i).name for i in range(1, m.nbody)} == {body.name for body in b.design.bodies}
        mounts = len(getattr(b.design, "mounts", ()))
        assert m.njnt + m.neq // 2 == len(b.hinges) + mounts, name  # each joint a joint or a closure
        if not mounts:
            assert body_error_mm(m, data, {body.name: np.eye(4) for body in b.design.bodies}) < 1e-9


def test_masses_are_volumes_times_densities(shipped, tmp_path):
    for name, b in shipped.items():
        m = load(design_model(b), tmp_path, f"{name}.xml")
        for body in b.design.bodies:
            solids = [s for s in flat_solids(b) if s.body == body.name]
            want = sum(s.volume * b.design.layup.layers[s.layer_index].material.density * 1e-6 for s in solids)
            assert m.body_mass[m.body(body.name).id] == pytest.approx(want, rel=1e-9)
            com = m.body_ipos[m.body(body.name).id] * 1e3  # body frame = flat frame: the com lies over the body
            assert body.outline.buffer(1e-6).contains(laminate.geometry.Point(*com[:2])) or \
                body.outline.convex_hull.contains(laminate.geometry.Point(*com[:2]))
            assert 0.0 < com[2] < b.design.layup.thickness
            assert np.all(m.body_inertia[m.body(body.name).id] > 0)


@pytest.mark.parametrize("fmt", ["mjcf", "urdf"])
def test_masses_use_the_designs_own_material_densities(tmp_path, fmt):
    """Issue 20: a ``[materials.fiberglass] density = 18500`` gave the built-in density's mass, and
    a material of the design's own was a KeyError.  Each body's mass is its layers' volumes times
    the densities the design's tables give, in both formats, read back from the file written."""
    import tomllib

    text = (DESIGNS / "three-link.toml").read_text()
    base = tomllib.loads(text)
    own = dict(base, layup={
        "name": "own", "materials": {"fiberglass": {"density": 18500}, "film-z": {"density": 2500, "modulus": 3.0}},
        "layers": [{"name": "rigid", "material": "fiberglass", "role": "rigid", "thickness": 0.762},
                   {"name": "flex", "material": "film-z", "role": "flexible", "thickness": 0.127},
                   {"name": "top", "material": "fiberglass", "role": "rigid", "thickness": 0.762}]})
    b = laminate.build(laminate.design_from_mapping(own))
    solids = flat_solids(b)
    density = {"fiberglass": 18.5, "film-z": 2.5}  # g/cm^3, from the tables above
    assert {s.material for s in solids} == set(density)
    if fmt == "mjcf":
        model = load(design_model(b), tmp_path)
        got = {body.name: float(model.body_mass[model.body(body.name).id]) for body in b.design.bodies}
    else:
        from laminate.io.urdf import urdf_model, write_urdf

        root = ET.parse(write_urdf(urdf_model(b), tmp_path / "robot.urdf")).getroot()
        got = {link.get("name"): float(link.find("inertial/mass").get("value")) for link in root.iter("link")}
    for body in b.design.bodies:
        want = sum(s.volume * density[s.material] * 1e-6 for s in solids if s.body == body.name)
        default = sum(s.volume * laminate.MATERIALS["fiberglass"].density * 1e-6
                      for s in solids if s.body == body.name and s.material == "fiberglass")
        assert got[body.name] == pytest.approx(want, rel=1e-9)
        assert got[body.name] > 5 * default  # not the built-in fiberglass's (1.85 g/cm^3) mass


def test_inertia_and_meshes_agree_with_trimesh(shipped):
    """Our tetrahedron sums against trimesh's mass properties; our STL read back by trimesh."""
    import io

    import trimesh

    from laminate.io.inertia import body_meshes

    b = shipped["three-link"]
    solids = flat_solids(b)
    inertia, stl = body_meshes(solids, [body.name for body in b.design.bodies])
    for body in b.design.bodies:
        mine = [s for s in solids if s.body == body.name]
        mass, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
        for s in mine:
            rho = b.design.layup.layers[s.layer_index].material.density * 1e-6
            mp = s.trimesh().mass_properties
            m, c = mp["volume"] * rho, np.asarray(mp["center_mass"]) * 1e-3
            mass += m
            first += m * c
            second += np.asarray(mp["inertia"]) * rho * 1e-6 + m * (c @ c * np.eye(3) - np.outer(c, c))
        com = first / mass
        want = second - mass * (com @ com * np.eye(3) - np.outer(com, com))
        got = inertia[body.name]
        assert got.mass == pytest.approx(mass, rel=1e-9)
        assert got.com == pytest.approx(com, abs=1e-12)
        assert got.tensor == pytest.approx(want, rel=1e-6, abs=1e-15)
        back = trimesh.load(io.BytesIO(stl[body.name]), file_type="stl")
        assert back.volume == pytest.approx(sum(s.volume for s in mine), rel=1e-5)


def test_joint_stiffness_range_and_axes_come_from_the_hinges(shipped, tmp_path):
    b = shipped["three-link"]
    m = load(design_model(b), tmp_path)
    tree = fold_tree(b)
    for i, rep in enumerate(b.hinges):
        j = m.joint(rep.name)
        assert m.jnt_stiffness[j.id] == pytest.approx(hinge_stiffness(b, i), rel=1e-5)
        assert m.jnt_range[j.id] == pytest.approx([-rep.range_rad, rep.range_rad])
        ax = tree.axis(rep.name)
        assert m.jnt_axis[j.id] == pytest.approx(ax.direction)
        assert m.jnt_pos[j.id] * 1e3 == pytest.approx(ax.origin, abs=1e-9)
        assert ax.origin[2] == pytest.approx(flexible_mid_plane(b.design.layup))
        assert m.dof_damping[j.dofadr[0]] > 0


@pytest.fixture(scope="module")
def tree_models(shipped, tmp_path_factory):
    """MuJoCo models of the shipped tree designs (not the mounted SPM), loaded once."""
    folder = tmp_path_factory.mktemp("trees")
    out = {}
    for name, b in shipped.items():
        if not getattr(b.design, "mounts", ()):
            m = load(design_model(b), folder, f"{name}.xml")
            out[name] = (b, m, mujoco.MjData(m))
    return out


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_tree_poses_match_the_preview_fold(tree_models, seed):
    rng = np.random.default_rng(seed)
    for name, (b, m, data) in tree_models.items():
        tree = fold_tree(b)
        angles = {ax.name: float(rng.uniform(-1, 1) * ax.range_rad) for ax in tree.axes}
        set_angles(m, data, angles)
        mujoco.mj_forward(m, data)
        assert body_error_mm(m, data, fold_transforms(tree, angles, "pin")) < 0.01, name


def test_loop_closes_by_equalities_and_folds_along_a_line(tmp_path):
    b = laminate.build(vertex_design())
    model = design_model(b)
    assert model.closures and len(model.closures) == 1
    m = load(model, tmp_path)
    assert m.neq == 2 and m.njnt == 3  # two connects on the closing hinge line
    mid = flexible_mid_plane(b.design.layup)
    for phi in np.radians([-150, -60, 0, 35, 120, 179]):
        up = turn_about([20.0, 0.0, mid], (0.0, 1.0, 0.0), -phi)  # b and c turn about x = 20
        poses = {"a": np.eye(4), "b": up, "c": up, "d": np.eye(4)}
        angles = hinge_angles(b, poses)
        assert angles["a-b"] == pytest.approx(phi) and angles["c-d"] == pytest.approx(phi)
        assert angles["b-c"] == pytest.approx(0.0, abs=1e-12) and angles["d-a"] == pytest.approx(0.0, abs=1e-12)
        data = mujoco.MjData(m)
        set_angles(m, data, angles)
        mujoco.mj_forward(m, data)
        assert closure_error_mm(m, data) < 0.01
        assert body_error_mm(m, data, poses) < 0.01
    # A pose that does not close the loop shows up as a violation the equalities measure.
    data = mujoco.MjData(m)
    set_angles(m, data, {"a-b": 0.5, "b-c": 0.3})
    mujoco.mj_forward(m, data)
    assert closure_error_mm(m, data) > 1.0


def test_solver_poses_of_a_loop_close_in_mujoco(tmp_path):
    from laminate.fold.solve import solve_fold

    b = laminate.build(generic_vertex_design())
    m = load(design_model(b), tmp_path)
    assert m.neq == 2
    for deg in (-120, -45, 20, 75, 140):
        state = solve_fold(b, {"a-b": math.radians(deg)}, model="pin")
        assert all(abs(v) > 1e-3 for v in state.angles.values())  # a generic vertex: every crease folds
        data = mujoco.MjData(m)
        set_angles(m, data, solver_qpos(state))
        mujoco.mj_forward(m, data)
        assert closure_error_mm(m, data) < 0.01
        assert body_error_mm(m, data, state.poses) < 0.01


def test_mounted_spm_design_matches_the_fold_solver(tmp_path):
    from laminate.fold.solve import solve_fold

    b = laminate.build(laminate.load_design(DESIGNS / "spm.py"))
    model = design_model(b)
    m = load(model, tmp_path)
    assert {"servo1", "servo2"} <= set(model.joints) and m.nu == 0 and m.neq == 2
    rng = np.random.default_rng(5)
    for t1, t2 in np.radians(rng.uniform(-75, 75, (12, 2))):
        state = solve_fold(b, {"servo1": t1, "servo2": t2}, model="pin")
        data = mujoco.MjData(m)
        set_angles(m, data, solver_qpos(state))
        mujoco.mj_forward(m, data)
        assert closure_error_mm(m, data) < 0.01
        assert body_error_mm(m, data, state.poses) < 0.01


def test_reference_pose_must_turn_about_the_hinge_lines():
    b = laminate.build(vertex_design())
    shifted = np.eye(4)
    shifted[0, 3] = 0.5
    with pytest.raises(laminate.DesignError, match=r"hinge a-b: the reference pose moves its line by 0\.5"):
        mjcf_model(b, poses={"a": np.eye(4), "b": shifted, "c": shifted, "d": np.eye(4)})


def test_cli_export_mjcf_writes_a_model_mujoco_loads(tmp_path):
    from laminate.cli import app

    out = tmp_path / "m" / "three.xml"
    r = runner.invoke(app, ["export", str(DESIGNS / "three-link.toml"), "--format", "mjcf", "--out", str(out)])
    assert r.exit_code == 0, r.output
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nmesh == 3 and sorted(p.name for p in out.parent.iterdir()) == [
        "three.arm.stl", "three.base.stl", "three.tip.stl", "three.xml"]
    root = ET.parse(out).getroot()
    assert root.find("compiler").get("angle") == "radian"


@pytest.mark.parametrize("design, folds", [
    ("spm.py", ["servo1=30", "servo2=-20"]),
    ("three-link.toml", ["base-arm=90", "arm-tip=-45"]),
])
def test_cli_export_stores_the_solved_pose_as_a_keyframe(tmp_path, design, folds):
    from laminate.cli import app
    from laminate.cli.preview import parse_folds
    from laminate.fold.solve import solve_fold

    out = tmp_path / "model.xml"
    args = [a for f in folds for a in ("--fold", f)]
    r = runner.invoke(app, ["export", str(DESIGNS / design), "-f", "mjcf", *args, "--out", str(out)])
    assert r.exit_code == 0, r.output
    m = mujoco.MjModel.from_xml_path(str(out))
    data = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, data, m.key("pose").id)
    mujoco.mj_forward(m, data)
    b = laminate.build(laminate.load_design(DESIGNS / design))
    state = solve_fold(b, parse_folds(folds), model="pin")
    assert body_error_mm(m, data, state.poses) < 0.01 and closure_error_mm(m, data) < 0.01


@pytest.mark.parametrize("args, message", [
    (["--format", "step"], "--format 'step' is unknown"),
    (["--format", "mjcf", "--root", "nope"], "root body 'nope' is not in the design"),
    (["--format", "mjcf", "--fold", "nope=10"], "no hinge named 'nope'"),
    (["--format", "urdf", "--fold", "base-arm=10"], "URDF has no stored poses"),
])
def test_cli_export_bad_input_exits_2_and_writes_nothing(tmp_path, args, message):
    from laminate.cli import app

    out = tmp_path / "x" / "model.xml"
    r = runner.invoke(app, ["export", str(DESIGNS / "three-link.toml"), *args, "--out", str(out)])
    assert r.exit_code == 2 and message in r.output and "Traceback" not in r.output
    assert not out.parent.exists() or not any(out.parent.iterdir())


def test_cli_export_refuses_a_folder_as_out(tmp_path):
    from laminate.cli import app

    r = runner.invoke(app, ["export", str(DESIGNS / "three-link.toml"), "--format", "mjcf", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "is a folder" in r.output
    assert list(tmp_path.iterdir()) == []
